"""The ceiling of one open-loop choice: every feasible candidate rolled out, in hindsight,
in each of its cell's trial worlds (an analysis of ``dexnoma eval --ceiling``, never a
method row: it reads the trials' worlds, which no method may).

    rows = run_ceiling("procedural:8", "REPORT", ProtocolConfig(...))    # ceiling.jsonl
    table = ceiling_summary(rows, records)        # joined with the methods' cells

Per cell (object, direction) of the ``dexnoma`` pose source: the same samples and plans as
the method rows (``plans_digest`` agrees), and for each feasible plan its successes in the
cell's T trial worlds (true mesh, the trial's placement and standing physics draw), each
roll-out starting at the approach's end like the ranking's and ending once its verdict is
settled (``ExecuteConfig.stop_early``: a settled failure cannot turn into a success). The
summary gives the oracle (the best single candidate's success: an upper bound of any
selection from this pool), the pool's mean (what a random pick realises on average), the
fraction of candidates that succeed in at least ``robust_fraction`` of the worlds (4 of 5),
and, per method row, the rank of its chosen candidate among the pool by hindsight success.
Resumable: a finished cell is a line of ``ceiling.jsonl`` and is not run again.
"""

from __future__ import annotations

import json
import math
import os
import time
from pathlib import Path

import numpy as np

from dexnoma.errors import DexnomaError
from dexnoma.eval.cell_parts import warn

CEILING_NAME = "ceiling.jsonl"
ROBUST_FRACTION = 0.8  # a candidate "survives the gap" in >= 4 of 5 worlds


def hindsight_cell(run, d: int, u_world: np.ndarray) -> dict:
    """One cell's hindsight record: ``successes[i]`` of feasible candidate ``i`` (``None``
    for infeasible ones) over the cell's trial worlds, in ``run`` (an ``ObjectRun``)."""
    from dexnoma.baselines.methods import get_method
    from dexnoma.eval.config import trial_placements, trial_worlds
    from dexnoma.planning.plan import plans_digest
    from dexnoma.ranking.score import push_verdict
    from dexnoma.sim.reality import standing_draw

    cfg, oid = run.config, run.entry.object_id
    t0 = time.perf_counter()
    _, _, plans, _ = run.source_plans(get_method("dexnoma"), d, u_world)
    placements = trial_placements(cfg, oid, d)
    worlds = [
        w if w is None else standing_draw(run.true_scene, w) for w in trial_worlds(cfg, oid, d)
    ]
    scenes = run._trial_scenes(d, worlds)
    per_trial = [run.job.rollouts(plans, pl, scene=scenes[i]) for i, pl in enumerate(placements)]
    successes = [
        None if not p.feasible else int(sum(bool(t[i].success) for t in per_trial))
        for i, p in enumerate(plans)
    ]
    toppled = [
        None if not p.feasible else int(sum(push_verdict(t[i]) == "toppled" for t in per_trial))
        for i, p in enumerate(plans)
    ]
    return {
        "object_id": oid,
        "direction_index": d,
        "num_trials": cfg.trials,
        "num_candidates": len(plans),
        "num_feasible": int(sum(p.feasible for p in plans)),
        "plans_digest": plans_digest(plans),
        "successes": successes,
        "toppled": toppled,
        "rollouts": int(sum(r is not None for t in per_trial for r in t)),
        "seconds": round(time.perf_counter() - t0, 3),
    }


def _load(path: Path) -> dict[tuple[str, int], dict]:
    rows = {}
    if path.is_file():
        for line in path.read_text().splitlines():
            try:
                r = json.loads(line)
            except ValueError:
                continue  # a line cut by a crash: its cell runs again
            rows[(r["object_id"], r["direction_index"])] = r
    return rows


def _object_rows(entry, todo: list[int], config, out) -> list[dict]:
    """The hindsight records of one object's ``todo`` directions (none if it cannot load)."""
    from dataclasses import replace

    from dexnoma.eval.cells import ObjectRun, SharedResources
    from dexnoma.eval.config import direction_vectors
    from dexnoma.eval.protocol import _preflight

    shared = SharedResources()
    _preflight(replace(config, methods=("dexnoma",)), shared)
    try:
        run = ObjectRun(entry, config, shared, ("dexnoma",), out)
    except DexnomaError as exc:
        warn(f"object {entry.object_id} skipped by the ceiling: {exc}")
        return []
    dirs = direction_vectors(config.directions)
    return [hindsight_cell(run, d, dirs[d]) for d in todo]


def _ray_object_rows(entry, todo, config, out) -> list[dict]:
    """A Ray task: one object's hindsight cells on one CPU."""
    from dexnoma.eval.protocol import one_cpu

    return _object_rows(entry, todo, one_cpu(config), out)


def ceiling_rows(out: str | Path, records: list[dict]) -> list[dict]:
    """The hindsight rows in ``out/ceiling.jsonl`` of the cells in ``records`` (none when
    ``--ceiling`` never ran there)."""
    done = _load(Path(out) / CEILING_NAME)
    keys = dict.fromkeys((r["object_id"], r["direction_index"]) for r in records)
    return [done[k] for k in keys if k in done]


def run_ceiling(
    objects: str,
    out: str | Path,
    config,
    backend: str = "local",
    address: str | None = None,
    ray_workers: int | None = None,
) -> list[dict]:
    """Run (or resume) the hindsight roll-outs of every cell into ``out/ceiling.jsonl``;
    returns the records of this run's objects × directions."""
    from dexnoma.data.units import list_objects

    out = Path(out)
    path = out / CEILING_NAME
    entries = list_objects(objects, out, seed=config.seed)
    done = _load(path)
    work = []
    for e in entries:
        todo = [d for d in range(config.directions) if (e.object_id, d) not in done]
        if todo:
            work.append((e, todo))

    def add(rows: list[dict]) -> None:
        for r in rows:
            with open(path, "a") as f:  # one fsynced line per finished cell
                f.write(json.dumps(r) + "\n")
                f.flush()
                os.fsync(f.fileno())
            done[(r["object_id"], r["direction_index"])] = r
            best = max((s for s in r["successes"] if s is not None), default=0)
            print(
                f"ceiling {r['object_id']} d{r['direction_index']}: best {best}/"
                f"{r['num_trials']} of {r['num_feasible']} feasible, {r['seconds']:.0f} s",
                flush=True,
            )

    if backend == "local":
        for e, todo in work:
            add(_object_rows(e, todo, config, out))
    elif work:
        from dexnoma.data.backends import ray_tasks

        tasks = {e.object_id: (e, todo, config, out) for e, todo in work}
        for _, rows in ray_tasks(_ray_object_rows, tasks, ray_workers, address):
            add(rows)
    keys = [(e.object_id, d) for e in entries for d in range(config.directions)]
    return [done[k] for k in keys if k in done]


def ceiling_summary(rows: list[dict], records: list[dict]) -> dict:
    """The ceiling table of hindsight ``rows`` joined with the method cells ``records``:
    ``oracle``, ``pool_mean``, ``robust_candidates`` (fraction of feasible candidates with
    at least ``robust_need`` = ``ROBUST_FRACTION`` · T of the worlds), ``cells_with_robust``
    and, per method row whose plans are the hindsight's: its choice's success in hindsight
    (``hindsight_success``) and in its trials (``trial_success``), the mean number of
    candidates strictly better than its choice (``better_candidates``) and its mean
    percentile among the pool (``percentile``, 0: none better)."""
    cells = oracle = pool = n_cand = robust = with_robust = trials = need = 0
    per_method: dict[str, dict] = {}
    by_cell: dict[tuple, list[dict]] = {}
    for r in records:
        by_cell.setdefault((r["object_id"], r["direction_index"]), []).append(r)
    for row in rows:
        T = row["num_trials"]
        need = math.ceil(ROBUST_FRACTION * T - 1e-9)
        got = [s for s in row["successes"] if s is not None]
        cells += 1
        trials += T
        if not got:
            continue
        best = max(got)
        oracle += best
        pool += sum(got) / len(got)  # a random pick's expected successes
        n_cand += len(got)
        robust += sum(s >= need for s in got)
        with_robust += best >= need
        for rec in by_cell.get((row["object_id"], row["direction_index"]), []):
            if rec.get("chosen") is None or rec.get("plans_digest") != row["plans_digest"]:
                continue  # another pose source, or plans that differ: no rank to give
            mine = row["successes"][rec["chosen"]]
            m = per_method.setdefault(
                rec["method"],
                {"cells": 0, "chosen": 0, "realised": 0, "trials": 0, "better": 0, "pct": 0.0},
            )
            m["cells"] += 1
            m["chosen"] += mine
            m["trials"] += T
            m["realised"] += rec["successes"]
            above = sum(s > mine for s in got)
            m["better"] += above
            m["pct"] += above / len(got)
    table = {
        "cells": cells,
        "trials": trials,
        "oracle": oracle / trials if trials else None,
        "pool_mean": pool / trials if trials else None,
        "robust_candidates": robust / n_cand if n_cand else None,
        "cells_with_robust": with_robust / cells if cells else None,
        "robust_need": need,
        "methods": {},
    }
    for name, m in per_method.items():
        table["methods"][name] = {
            "cells": m["cells"],
            "hindsight_success": m["chosen"] / m["trials"],
            "trial_success": m["realised"] / m["trials"],
            "better_candidates": m["better"] / m["cells"],
            "percentile": m["pct"] / m["cells"],
        }
    return table
