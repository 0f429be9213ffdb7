"""Tables, plots and reports of a protocol run (``dexnoma.eval.protocol``).

    paths, summary = write_report(result, "REPORT")

Writes into REPORT:

- ``table.csv`` / the Table-VI-style table: one row per object and direction, one column
  per method, each cell the successes out of T, ``-`` when no plan was feasible (as in
  the paper), ``err`` when the method could not run on the object;
- ``results.csv``: one row per (object, direction, method) with the metrics;
- ``success_by_kind.png`` and ``success_by_direction.png``: bars like paper Fig. 6;
- ``report.md`` and ``report.html``: the tables, aggregates per object kind (flat,
  volumetric, tall), the survey metrics per method, the plots and, in the HTML, rendered
  frames (pre-contact configuration and final state of the first trial) of a few
  successes and failures (``report_html.py``);
- ``summary.json``: the machine-readable summary (what ``--json`` prints).

A rate is successes / trials over the cells it covers; an infeasible cell counts as T
failed trials. Every rate carries its 95 % interval (``dexnoma.eval.stats``): Wilson per
method and kind or direction, a bootstrap over objects for the aggregate ("all"); the
bars show these intervals. ``rates.csv`` lists every rate with its interval and
``paired.csv`` the paired differences (``tables.paired_rows``).
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

from dexnoma.eval.report_html import html_report
from dexnoma.eval.tables import (  # noqa: F401  (the report's public names)
    aggregates,
    calibration,
    cell_text,
    intro_lines,
    paired_rows,
    reliability,
    sections,
    table_rows,
)

# ------------------------------------------------------------------ files


def write_csv(result, out: Path) -> tuple[Path, Path]:
    from dexnoma.atomic import atomic_path

    rows = table_rows(result)
    table = out / "table.csv"
    with atomic_path(table) as tmp, open(tmp, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["object_id", "category", "direction_deg", *result.methods])
        for row in rows:
            w.writerow(
                [row["object_id"], row["category"], row["direction_deg"]]
                + [row["cells"][m] for m in result.methods]
            )
    long = out / "results.csv"
    cols = [
        "object_id", "category", "direction_index", "direction_deg", "method", "feasible",
        "successes", "num_trials", "num_candidates", "num_feasible", "chosen_score", "error",
        "penetration_depth", "num_contacts", "contact_ratio", "q1",
        "candidates_cluster_entropy", "sampling_seconds", "seconds_total", "trial_reasons",
    ]  # fmt: skip
    with atomic_path(long) as tmp, open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols)
        w.writeheader()
        for r in result.records:
            mets = r.get("metrics") or {}
            w.writerow(
                {
                    **{k: r.get(k) for k in cols[:12]},
                    **{k: mets.get(k) for k in cols[12:17]},
                    "sampling_seconds": r.get("sampling_seconds"),
                    "seconds_total": r.get("seconds", {}).get("total"),
                    "trial_reasons": ";".join(t["reason"] for t in r["trials"]),
                }
            )
    return table, long


def write_plots(result, out: Path) -> list[Path]:
    """Grouped bars with 95 % interval whiskers (Wilson; over objects for "all")."""
    from dexnoma.eval.figures import interval_bars

    paths = []
    for by, name, title in (
        ("category", "success_by_kind.png", "success rate per object kind (95 % intervals)"),
        ("direction", "success_by_direction.png", "success rate per push direction (95 %)"),
    ):
        agg = aggregates(result, by)
        if not any(agg.values()):
            continue
        table = {
            m: {g: (a["rate"], *(a.get("ci95_objects") or a["ci95"])) for g, a in groups.items()}
            for m, groups in agg.items()
        }
        paths.append(interval_bars(table, out / name, title=title))
    bins = reliability(result)
    if bins:
        from dexnoma.eval.figures import reliability_diagram

        paths.append(reliability_diagram(bins, out / "reliability.png"))
    return paths


def write_rates_csv(result, out: Path) -> tuple[Path, Path]:
    """``rates.csv`` (method, group, rate, interval, counts) and ``paired.csv``."""
    from dexnoma.atomic import atomic_path

    rates = out / "rates.csv"
    with atomic_path(rates) as tmp, open(tmp, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["method", "by", "group", "successes", "trials", "rate", "ci95_lo",
                    "ci95_hi", "interval"])  # fmt: skip
        for by in ("category", "direction"):
            for m, groups in aggregates(result, by).items():
                for g, a in groups.items():
                    lo, hi = a.get("ci95_objects") or a["ci95"]
                    kind = "bootstrap_objects" if "ci95_objects" in a else "wilson"
                    w.writerow([m, by, g, a["successes"], a["trials"], _json_num(a["rate"]),
                                _json_num(lo), _json_num(hi), kind])  # fmt: skip
    paired = out / "paired.csv"
    rows = [d.to_dict() for d in paired_rows(result)]
    with atomic_path(paired) as tmp, open(tmp, "w", newline="") as f:
        if rows:
            w = csv.DictWriter(f, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
    return rates, paired


def markdown(result, plots: list[Path]) -> str:
    out = ["# DexNoMa evaluation", "", *(f"{x}  " for x in intro_lines(result)), ""]
    for p in plots:
        out += [f"![{p.stem}]({p.name})", ""]
    for title, header, rows in sections(result):
        out += [f"## {title}", "", "| " + " | ".join(header) + " |"]
        out.append("|" + "---|" * len(header))
        out += ["| " + " | ".join(row) + " |" for row in rows]
        out.append("")
    return "\n".join(out)


def summary(result, out: Path) -> dict:
    kinds = aggregates(result, "category")
    return {
        "out": str(out),
        "num_objects": sum(1 for o in result.objects if not o.get("error")),
        "num_cells": len(result.records),
        "new_cells": result.new_cells,
        "methods": list(result.methods),
        "skipped_methods": dict(result.skipped_methods),
        "reality": result.config.reality.mode,
        "rank": result.config.rank,
        "candidate_budget": result.config.n,
        "success_rate": {m: _json_num(g.get("all", {}).get("rate")) for m, g in kinds.items()},
        "success_rate_ci95": {
            m: [_json_num(v) for v in g["all"]["ci95_objects"]]
            for m, g in kinds.items()
            if "all" in g
        },
        "success_rate_ci95_wilson": {
            m: [_json_num(v) for v in g["all"]["ci95"]] for m, g in kinds.items() if "all" in g
        },
        "trials": {m: g.get("all", {}).get("trials", 0) for m, g in kinds.items()},
        "success_rate_by_kind": {
            m: {k: _json_num(a["rate"]) for k, a in g.items() if k != "all"}
            for m, g in kinds.items()
        },
        "infeasible_cells": {m: g.get("all", {}).get("infeasible", 0) for m, g in kinds.items()},
        "paired_differences": [d.to_dict() for d in paired_rows(result)],
        "calibration": {
            m: {
                "cells": c["cells"],
                "predicted": _json_num(c["predicted"]),
                "realised": _json_num(c["rate"]),
            }
            for m, c in calibration(result).items()
        },  # fmt: skip
        "reliability": {
            m: [
                {
                    k: _json_num(v) if isinstance(v, float) else v
                    for k, v in b.items()
                    if k in ("bin", "cells", "predicted", "rate", "trials")
                }
                for b in bins
            ]
            for m, bins in reliability(result).items()
        },  # fmt: skip
        "ceiling": ceiling_json(result),
        "seconds": round(result.seconds, 2),
    }


def ceiling_json(result) -> dict | None:
    """The ceiling table (``eval/ceiling.py``) rounded for ``summary.json``, or ``None``."""
    from dexnoma.eval.ceiling import ceiling_summary

    if not result.ceiling:
        return None

    def rounded(d: dict) -> dict:
        return {k: _json_num(v) if isinstance(v, float) else v for k, v in d.items()}

    c = ceiling_summary(result.ceiling, result.records)
    return {**rounded(c), "methods": {m: rounded(x) for m, x in c["methods"].items()}}


def _json_num(x):
    return None if x is None or not math.isfinite(x) else round(float(x), 4)


def write_report(result, out: str | Path) -> tuple[dict[str, Path], dict]:
    """Write every output of the module docstring; returns ``(paths, summary)``."""
    from dataclasses import replace

    from dexnoma.atomic import atomic_write_text
    from dexnoma.eval.ceiling import ceiling_rows

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if not result.ceiling:  # a folder where --ceiling ran: its rows of these cells
        result = replace(result, ceiling=ceiling_rows(out, result.records))
    table, long = write_csv(result, out)
    rates, paired = write_rates_csv(result, out)
    plots = write_plots(result, out)
    paths = {"table_csv": table, "results_csv": long, "rates_csv": rates, "paired_csv": paired}
    paths.update({p.stem: p for p in plots})
    paths["markdown"] = atomic_write_text(out / "report.md", markdown(result, plots))
    paths["html"] = atomic_write_text(out / "report.html", html_report(result, plots))
    info = summary(result, out)
    paths["summary"] = atomic_write_text(out / "summary.json", json.dumps(info, indent=1))
    return paths, info
