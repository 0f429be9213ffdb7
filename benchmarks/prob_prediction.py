"""The held-out prediction of ``dexnoma-prob`` for a report made before the method had it:
each cell's chosen plan rolled out in the ``predict_worlds`` worlds that follow its K
choosing worlds on the rankers' stream (exactly what ``ranking.robust.robust_choice``
does with ``heldout``), next to the in-sample prediction and the trials.

    python benchmarks/prob_prediction.py --objects ../shared/objects/contactdb --report R

The report's cells are re-planned as the rows planned them (a cell whose plans differ, by
``plans_digest``, is refused). Writes ``R/prob_heldout.jsonl`` (resumable) and prints the
calibration: mean in-sample prediction, mean held-out prediction, realised success.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--objects", required=True)
    p.add_argument("--report", required=True)
    p.add_argument("--method", default="dexnoma-prob")
    args = p.parse_args(argv)

    from conditions import conditions

    from dexnoma.baselines.methods import get_method
    from dexnoma.data.units import list_objects
    from dexnoma.eval.cells import ObjectRun, SharedResources
    from dexnoma.eval.config import ProtocolConfig, direction_vectors
    from dexnoma.eval.protocol import _preflight
    from dexnoma.planning.plan import plans_digest

    report = Path(args.report)
    saved = json.loads((report / "config.json").read_text())["config"]
    config = ProtocolConfig(directions=saved["directions"], trials=saved["trials"], n=saved["n"],
                            seed=saved["seed"], frames=False, metrics=False)  # fmt: skip
    prob = config.prob
    records = {
        (r["object_id"], r["direction_index"]): r
        for r in map(json.loads, (report / "results.jsonl").read_text().splitlines())
        if r["method"] == args.method and r.get("chosen") is not None
    }
    out = report / "prob_heldout.jsonl"
    done = {}
    if out.is_file():
        for line in out.read_text().splitlines():
            r = json.loads(line)
            done[(r["object_id"], r["direction_index"])] = r
    shared = SharedResources()
    _preflight(config, shared)
    dirs = direction_vectors(config.directions)
    for entry in list_objects(args.objects, report, seed=config.seed):
        keys = [(entry.object_id, d) for d in range(config.directions)]
        todo = [k[1] for k in keys if k in records and k not in done]
        if not todo:
            continue
        run = ObjectRun(entry, config, shared, (args.method,), report)
        for d in todo:
            rec = records[(entry.object_id, d)]
            _, _, plans, _ = run.source_plans(get_method(args.method), d, dirs[d])
            if plans_digest(plans) != rec["plans_digest"]:
                raise SystemExit(f"{entry.object_id} d{d}: the plans differ from the report's")
            worlds = run.rank_world_pairs(d, prob.worlds + prob.predict_worlds)[prob.worlds :]
            again = [
                run.job.rollouts([plans[rec["chosen"]]], pl, scene=scene)[0] for scene, pl in worlds
            ]
            row = {
                "object_id": entry.object_id,
                "direction_index": d,
                "in_sample": rec["predicted"]["p_success"],
                "heldout": sum(bool(r.success) for r in again) / len(again),
                "realised": rec["successes"] / rec["num_trials"],
            }
            with open(out, "a") as f:
                f.write(json.dumps(row) + "\n")
            done[(entry.object_id, d)] = row
            print(f"{entry.object_id} d{d}: {row}", flush=True)
    rows = [done[k] for k in records if k in done]
    n = len(rows)
    mean = {k: sum(r[k] for r in rows) / n for k in ("in_sample", "heldout", "realised")}
    print(
        f"{n} cells of {args.method}: mean predicted in sample {mean['in_sample']:.3f}, held "
        f"out ({prob.predict_worlds} worlds) {mean['heldout']:.3f}, realised "
        f"{mean['realised']:.3f}"
    )
    print(conditions())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
