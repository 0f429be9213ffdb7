"""The report's tables of a protocol run, shared by the Markdown and the HTML report.

    rows = table_rows(result)                 # Table VI: per object and direction
    agg = aggregates(result, "category")      # {method: {kind: {rate, ci95, ...}}}
    for title, header, rows in sections(result): ...

A rate is successes / trials over the cells it covers; an infeasible cell counts as T
failed trials. Every rate carries a 95 % interval (``dexnoma.eval.stats``): Wilson per
method and group, and for the aggregate over all objects a bootstrap over objects.
"""

from __future__ import annotations

import math

import numpy as np

from dexnoma.eval.stats import bootstrap_rate, default_pairs, paired_difference, wilson
from dexnoma.objects.category import CATEGORIES


def cell_text(record: dict | None) -> str:
    """``"s/T"``, ``"-"`` (infeasible) or ``"err"`` (the method failed to run)."""
    if record is None:
        return ""
    if record.get("error"):
        return "err"
    if not record["feasible"]:
        return "-"
    return f"{record['successes']}/{record['num_trials']}"


def _by_key(records: list[dict]) -> dict[tuple[str, int, str], dict]:
    return {(r["object_id"], int(r["direction_index"]), r["method"]): r for r in records}


def table_rows(result) -> list[dict]:
    """Table VI: per object and direction, ``{method: cell_text}``."""
    cells = _by_key(result.records)
    rows = []
    for obj in result.objects:
        if obj.get("error"):
            continue
        oid = obj["object_id"]
        for d in range(result.config.directions):
            per = {m: cells.get((oid, d, m)) for m in result.methods}
            if not any(per.values()):
                continue
            deg = next(r["direction_deg"] for r in per.values() if r is not None)
            rows.append(
                {
                    "object_id": oid,
                    "category": obj.get("category") or "",
                    "direction_index": d,
                    "direction_deg": deg,
                    "cells": {m: cell_text(r) for m, r in per.items()},
                }
            )
    return rows


def _rate(successes: int, trials: int) -> dict:
    p = successes / trials if trials else math.nan
    err = math.sqrt(p * (1 - p) / trials) if trials else math.nan
    lo, hi = wilson(successes, trials)
    return {"successes": successes, "trials": trials, "rate": p, "stderr": err, "ci95": [lo, hi]}


def aggregates(result, by: str = "category") -> dict[str, dict[str, dict]]:
    """``{method: {group: {successes, trials, rate, stderr, ci95, cells, infeasible}}}``
    with groups the object kinds (``by="category"``, plus ``"all"``) or the directions.
    ``ci95`` is Wilson's; ``"all"`` also has ``ci95_objects``, a bootstrap over objects."""
    out: dict[str, dict[str, dict]] = {}
    for m in result.methods:
        groups: dict[str, list[dict]] = {}
        for r in result.records:
            if r["method"] != m:
                continue
            key = (r.get("category") or "?") if by == "category" else _dir_label(r)
            groups.setdefault(key, []).append(r)
            if by == "category":
                groups.setdefault("all", []).append(r)
        order = _group_order(groups, by)
        out[m] = {}
        for g in order:
            rs = groups[g]
            agg = _rate(sum(r["successes"] for r in rs), sum(r["num_trials"] for r in rs))
            agg["cells"] = len(rs)
            agg["infeasible"] = sum(1 for r in rs if not r["feasible"])
            if g == "all":
                agg["ci95_objects"] = list(bootstrap_rate(rs, m)[1:])
            out[m][g] = agg
    return out


def _dir_label(r: dict) -> str:
    return f"d{r['direction_index']} ({r['direction_deg']:g}°)"


def _group_order(groups: dict, by: str) -> list[str]:
    if by != "category":
        return sorted(groups)
    known = [c for c in CATEGORIES if c in groups]
    other = sorted(g for g in groups if g not in CATEGORIES and g != "all")
    return known + other + (["all"] if "all" in groups else [])


def method_metrics(result) -> dict[str, dict]:
    """Per method: feasible-cell fraction, candidates feasible, survey metrics of the
    chosen poses (means over feasible cells) and the sampling latency."""
    out = {}
    for m in result.methods:
        rs = [r for r in result.records if r["method"] == m]
        feas = [r for r in rs if r["feasible"]]
        mets = [r["metrics"] for r in feas if r.get("metrics")]

        def mean(values):
            values = [v for v in values if v is not None and math.isfinite(v)]
            return sum(values) / len(values) if values else math.nan

        out[m] = {
            "cells": len(rs),
            "feasible_cells": len(feas),
            "candidate_feasible_fraction": mean(
                [r["num_feasible"] / r["num_candidates"] for r in rs if r["num_candidates"]]
            ),
            "penetration_depth_mm": mean([1e3 * x["penetration_depth"] for x in mets]),
            "num_contacts": mean([x["num_contacts"] for x in mets]),
            "contact_ratio": mean([x["contact_ratio"] for x in mets]),
            "q1": mean([x.get("q1") for x in mets]),
            "candidates_cluster_entropy": mean([x.get("candidates_cluster_entropy") for x in mets]),
            "sampling_seconds": mean([r.get("sampling_seconds") for r in rs]),
            "cell_seconds": mean([r["seconds"]["total"] for r in rs if "seconds" in r]),
        }
    return out


def failure_reasons(result) -> dict[str, dict[str, int]]:
    """Per method: how the trials ended (``ok``, ``toppled``, ..., ``infeasible``); for the
    safety stops also ``collision, push ok``: those whose push alone would have succeeded
    (what the rule that a collision fails a trial changed)."""
    out: dict[str, dict[str, int]] = {}
    for r in result.records:
        counts = out.setdefault(r["method"], {})
        if r.get("error"):
            counts["error"] = counts.get("error", 0) + r["num_trials"]
            continue
        for t in r["trials"]:
            counts[t["reason"]] = counts.get(t["reason"], 0) + 1
            if t["reason"] == "collision" and t.get("push_reason") == "ok":
                counts["collision, push ok"] = counts.get("collision, push ok", 0) + 1
    return out


def fmt_number(x, digits: int = 3) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "n/a"
    return f"{x:.{digits}g}" if isinstance(x, float) else str(x)


def pct(x: float) -> str:
    return "n/a" if x is None or not math.isfinite(x) else f"{100 * x:.0f}"


def _rate_text(a: dict | None) -> str:
    """``"47% [33, 61] (21/45)"``: rate, 95 % interval (over objects for "all"), counts."""
    if a is None or not a["trials"]:
        return ""
    lo, hi = a.get("ci95_objects") or a["ci95"]
    return f"{pct(a['rate'])}% [{pct(lo)}, {pct(hi)}] ({a['successes']}/{a['trials']})"


def calibration(result) -> dict[str, dict]:
    """Per method, over its feasible cells with a prediction: the mean predicted success
    (the ranking's roll-out(s) of the chosen plan in the planning world), the realised
    success of the same cells' trials (Wilson interval), and the realised success of the
    cells predicted to succeed (p ≥ ½) and to fail."""
    out = {}
    for m in result.methods:
        rs = [r for r in result.records if r["method"] == m and r.get("predicted")]
        if not rs:
            continue
        p = [r["predicted"]["p_success"] for r in rs]
        s = sum(r["successes"] for r in rs)
        n = sum(r["num_trials"] for r in rs)
        row = {"cells": len(rs), "predicted": sum(p) / len(p), **_rate(s, n)}
        for label, keep in (("if_predicted_success", True), ("if_predicted_failure", False)):
            sub = [r for r, q in zip(rs, p, strict=True) if (q >= 0.5) == keep]
            row[label] = _rate(sum(r["successes"] for r in sub), sum(r["num_trials"] for r in sub))
            row[label]["cells"] = len(sub)
        out[m] = row
    return out


RELIABILITY_BINS = 10


def reliability(result) -> dict[str, list[dict]]:
    """Per method with predictions, the reliability table: its cells binned by predicted
    success in deciles (``[0, 0.1)`` … ``[0.9, 1]``), each bin's cells, mean prediction and
    realised success of its trials (Wilson interval); empty bins are left out."""
    out = {}
    for m in result.methods:
        rs = [r for r in result.records if r["method"] == m and r.get("predicted")]
        if not rs:
            continue
        bins: dict[int, list] = {}
        for r in rs:
            q = r["predicted"]["p_success"]
            bins.setdefault(min(int(q * RELIABILITY_BINS), RELIABILITY_BINS - 1), []).append(r)
        out[m] = [
            {
                "bin": [b / RELIABILITY_BINS, (b + 1) / RELIABILITY_BINS],
                "cells": len(sub),
                "predicted": sum(r["predicted"]["p_success"] for r in sub) / len(sub),
                **_rate(sum(r["successes"] for r in sub), sum(r["num_trials"] for r in sub)),
            }
            for b, sub in sorted(bins.items())
        ]
    return out


def _reliability_table(result) -> list[list[str]]:
    return [
        [m, f"{pct(b['bin'][0])}–{pct(b['bin'][1])}%", str(b["cells"]),
         f"{pct(b['predicted'])}%", _rate_text(b)]
        for m, bins in reliability(result).items()
        for b in bins
    ]  # fmt: skip


def _ceiling_section(result) -> list[tuple[str, list[str], list[list[str]]]]:
    """The ceiling's table where ``--ceiling`` ran (``eval/ceiling.py``), else none."""
    from dexnoma.eval.ceiling import ceiling_summary

    if not result.ceiling:
        return []
    c = ceiling_summary(result.ceiling, result.records)
    T = result.config.trials
    rows = [
        ["oracle (best candidate per cell)", f"{pct(c['oracle'])}%", f"{c['cells']} cells"],
        ["pool mean (a random feasible pick)", f"{pct(c['pool_mean'])}%", ""],
        [
            f"candidates succeeding in ≥ {c['robust_need']} of {T} worlds",
            f"{pct(c['robust_candidates'])}%",
            "",
        ],  # fmt: skip
        ["cells with such a candidate", f"{pct(c['cells_with_robust'])}%", ""],
    ]
    for m, x in c["methods"].items():
        rows.append([
            f"{m}: its choice in hindsight (trials)",
            f"{pct(x['hindsight_success'])}% ({pct(x['trial_success'])}%)",
            f"{x['better_candidates']:.1f} candidates better, percentile {pct(x['percentile'])}",
        ])  # fmt: skip
    title = (
        "Ceiling: every feasible candidate in its cell's trial worlds, in hindsight "
        "(--ceiling; an analysis, never a method)"
    )
    return [(title, ["what", "success", ""], rows)]


def paired_rows(result) -> list:
    """The report's paired differences (``stats.default_pairs``), as ``PairedDifference``."""
    pairs = (paired_difference(result.records, a, b) for a, b in default_pairs(result.methods))
    return [d for d in pairs if d is not None]


def _paired_table(result) -> list[list[str]]:
    rows = []
    for d in paired_rows(result):
        rows.append([
            f"{d.a} − {d.b}", f"{d.trials} ({d.objects} obj.)", f"{pct(d.rate_a)}%",
            f"{pct(d.rate_b)}%", f"{100 * d.difference:+.0f}", f"[{pct(d.lo)}, {pct(d.hi)}]",
            f"{d.a_only} / {d.b_only}", f"{d.mcnemar_p:.3g}",
            f"{d.objects_better} / {d.objects_worse}", f"{d.sign_p:.3g}",
        ])  # fmt: skip
    return rows


def _calibration_table(result) -> list[list[str]]:
    def sub(a):
        if not a["trials"]:
            return "no cells"
        return f"{pct(a['rate'])}% ({a['successes']}/{a['trials']}, {a['cells']} cells)"

    return [
        [m, str(c["cells"]), f"{pct(c['predicted'])}%", _rate_text(c),
         sub(c["if_predicted_success"]), sub(c["if_predicted_failure"])]
        for m, c in calibration(result).items()
    ]  # fmt: skip


def _infeasible_text(a: dict | None) -> str:
    return "" if a is None else f"{a['infeasible']}/{a['cells']}"


def sections(result) -> list[tuple[str, list[str], list[list[str]]]]:
    """The report's tables as ``(title, header, rows)``, shared by Markdown and HTML."""
    methods = result.methods
    rows = table_rows(result)
    t6 = [
        [r["object_id"], r["category"], f"{r['direction_deg']:g}"]
        + [r["cells"][m] for m in methods]
        for r in rows
    ]
    kinds = aggregates(result, "category")
    groups = list(dict.fromkeys(g for m in methods for g in kinds.get(m, {})))
    by_kind = [[m] + [_rate_text(kinds[m].get(g)) for g in groups] for m in methods]
    dirs = aggregates(result, "direction")
    dgroups = list(dict.fromkeys(g for m in methods for g in dirs.get(m, {})))
    by_dir = [[m] + [_rate_text(dirs[m].get(g)) for g in dgroups] for m in methods]
    infeas = [[m] + [_infeasible_text(kinds[m].get(g)) for g in groups] for m in methods]
    mm = method_metrics(result)
    metric_cols = [
        ("feasible cells", lambda x: f"{x['feasible_cells']}/{x['cells']}"),
        ("feasible candidates", lambda x: fmt_number(x["candidate_feasible_fraction"])),
        ("penetration (mm)", lambda x: fmt_number(x["penetration_depth_mm"])),
        ("contacts", lambda x: fmt_number(x["num_contacts"])),
        ("contact ratio", lambda x: fmt_number(x["contact_ratio"])),
        ("Q1", lambda x: fmt_number(x["q1"])),
        ("cluster entropy (bits)", lambda x: fmt_number(x["candidates_cluster_entropy"])),
        ("sampling (s)", lambda x: fmt_number(x["sampling_seconds"])),
        ("cell (s)", lambda x: fmt_number(x["cell_seconds"])),
    ]
    metrics = [[m] + [f(mm[m]) for _, f in metric_cols] for m in methods]
    reasons = failure_reasons(result)
    names = sorted({k for v in reasons.values() for k in v}, key=lambda k: (k != "ok", k))
    why = [[m] + [str(reasons.get(m, {}).get(k, 0)) for k in names] for m in methods]
    paired_header = [
        "difference", "paired trials", "rate a", "rate b", "a − b (points)",
        "95 % CI (objects)", "discordant a / b", "McNemar p", "objects a>b / a<b", "sign p",
    ]  # fmt: skip
    calib_header = [
        "method", "cells", "predicted success", "realised [95 % CI]",
        "realised if predicted success", "realised if predicted failure",
    ]  # fmt: skip
    return [
        (
            "Success rate per object kind (%, [95 % interval: Wilson; over objects for "
            "'all'], successes/trials)",
            ["method", *groups],
            by_kind,
        ),
        (
            "Paired differences (same objects, directions, trials, worlds)",
            paired_header,
            _paired_table(result),
        ),
        (
            "Calibration: the ranking's roll-out of the chosen plan vs the realised trials",
            calib_header,
            _calibration_table(result),
        ),
        (
            "Reliability: the cells by predicted success (deciles) and their trials",
            ["method", "predicted", "cells", "mean predicted", "realised [95 % CI]"],
            _reliability_table(result),
        ),
        *_ceiling_section(result),
        ("Success rate per direction (%, [Wilson 95 %])", ["method", *dgroups], by_dir),
        (
            f"Successful trials out of {result.config.trials} (Table VI style; '-': no "
            "feasible plan)",
            ["object", "kind", "direction (°)", *methods],
            t6,
        ),
        ("Infeasible cells (no feasible plan) per kind", ["method", *groups], infeas),
        (
            "Survey metrics of the chosen poses (means over feasible cells)",
            ["method", *(c for c, _ in metric_cols)],
            metrics,
        ),
        ("How the trials ended", ["method", *names], why),
        *_closed_loop_section(result),
    ]


def closed_loop_stats(result) -> dict[str, dict]:
    """Per closed-loop method: trials, mean pushes per trial, median pushes per success,
    mean simulated seconds per trial (to the episode's end), and how episodes ended."""
    out: dict[str, dict] = {}
    for r in result.records:
        if not r["method"].endswith("-closed"):
            continue
        for t in r["trials"]:
            if "num_pushes" not in t:
                continue
            m = out.setdefault(r["method"], {"pushes": [], "wins": [], "time": [], "ends": {}})
            m["pushes"].append(t["num_pushes"])
            m["time"].append(t["episode_sim_time"])
            if t["success"]:
                m["wins"].append(t["num_pushes"])
            m["ends"][t["end"]] = m["ends"].get(t["end"], 0) + 1
    return {
        k: {
            "trials": len(v["pushes"]),
            "mean_pushes": float(np.mean(v["pushes"])),
            "median_pushes_per_success": float(np.median(v["wins"])) if v["wins"] else None,
            "mean_sim_seconds": float(np.mean(v["time"])),
            "ends": dict(sorted(v["ends"].items())),
        }
        for k, v in out.items()
    }


def _closed_loop_section(result) -> list:
    stats = closed_loop_stats(result)
    if not stats:
        return []
    ends = sorted({e for v in stats.values() for e in v["ends"]})
    rows = [
        [m, str(v["trials"]), fmt_number(v["mean_pushes"], 2),
         "-" if v["median_pushes_per_success"] is None else f"{v['median_pushes_per_success']:g}",
         fmt_number(v["mean_sim_seconds"], 1), *(str(v["ends"].get(e, 0)) for e in ends)]
        for m, v in stats.items()
    ]  # fmt: skip
    header = ["method", "trials", "pushes per trial", "median pushes per success",
              "simulated s per trial", *(f"ended {e}" for e in ends)]  # fmt: skip
    return [("Closed loop: pushes, time and how the episodes ended", header, rows)]


def _reality_line(c) -> str:
    if not c.reality.enabled:
        return (
            "Reality: nominal (the world that executes is the one that plans and ranks, "
            "up to the placement noise)."
        )
    g = c.reality.physics
    return (
        "Reality: gap. Each trial executes on the true mesh in its own world: table/object "
        f"friction × U[{g.friction_object[0]:g}, {g.friction_object[1]:g}], hand friction × "
        f"U[{g.friction_hand[0]:g}, {g.friction_hand[1]:g}], mass and inertia × "
        f"U[{g.mass[0]:g}, {g.mass[1]:g}], centre of mass ± {g.com_xy * 100:g} cm (x, y); "
        f"{_perception_words(c)}; the same draws for every method."
    )


def _perception_words(c) -> str:
    if c.perception == "depth":
        rig, pipe = c.camera.rig, c.camera.pipeline
        return (
            f"sampling, planning and ranking see {rig.views} simulated depth camera(s) "
            f"({rig.width}×{rig.height}, {rig.fovy_deg:g}° vertical field of view, "
            f"{rig.distance:g} m from the workspace centre, {rig.elevation_deg:g}° down; "
            "axial noise growing with the square of the distance, dropout at depth edges) "
            f"and plan on its {pipe.reconstruction} reconstruction, where the camera sees it"
        )
    p = c.reality.perception
    return (
        "sampling, planning and ranking see a perceived mesh (per-axis scale × "
        f"U[{p.scale[0]:g}, {p.scale[1]:g}], {p.normal_noise * 1000:g} mm smooth noise "
        "along the normals)"
    )


def intro_lines(result) -> list[str]:
    c = result.config
    n_obj = sum(1 for o in result.objects if not o.get("error"))
    lines = [
        f"{n_obj} objects × {c.directions} directions × {len(result.methods)} methods × "
        f"{c.trials} trials; {c.push_distance * 100:g} cm pushes; {c.n} candidates per cell; "
        f"placement noise ±{c.noise.xy * 100:g} cm (x, y), ±{c.noise.yaw_deg:g}° yaw around "
        f"({c.nominal[0]:g}, {c.nominal[1]:g}) m, seed {c.seed}.",
        "Plans are made and ranked once per (object, direction, method) on the nominal "
        "placement and executed on each noisy one.",
        _reality_line(c),
        f"Candidate budget: {c.n} per cell for every sampled method (dexnoma rows and "
        f"noranking: {c.n} model samples; nn: {c.n} poses of the nearest training units; "
        f"grasp-model: {c.n} samples of the grasp model, ordered by analytic grasp "
        "quality and the squeeze plan, no roll-out); fixed constructs 1 pose; grasp: the "
        "synthesised grasp set, those the squeeze filter predicts to hold first (not "
        "validated as grasps).",
        f"Ranking score of dexnoma and dexnoma-robust: {c.rank} "
        f"({'α·L_goal + β·L_coll + γ·L_dir' if c.rank == 'eq3' else 'Eq. 3 + δ·L_fail'}); "
        f"dexnoma-eq3: the paper's Eq. 3; dexnoma-robust: terms averaged over "
        f"{c.rank_worlds} sampled worlds; dexnoma-raw: dexnoma's samples without the "
        "clearance step.",
        "Samples of the model rows: "
        + (
            "moved out of table and object by the clearance step."
            if c.clearance
            else "as sampled (--no-clearance)."
        ),
    ]
    for m, why in result.skipped_methods.items():
        lines.append(f"Method {m} skipped: it {why}.")
    for o in result.objects:
        if o.get("error"):
            lines.append(f"Object {o['object_id']} skipped: {o['error']}")
    errors = [r for r in result.records if r.get("error")]
    for r in errors[:10]:
        lines.append(
            f"Error ({r['object_id']} d{r['direction_index']} {r['method']}): {r['error']}"
        )
    return lines
