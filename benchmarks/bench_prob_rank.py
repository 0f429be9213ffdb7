"""What ``dexnoma-prob``'s ranking costs against today's, side by side in one process: per
cell, the nominal ranking (one roll-out of every feasible plan, the ``dexnoma`` row's
ranking) and the second stage (the top k in K worlds, plus the held-out prediction).

    OMP_NUM_THREADS=1 python benchmarks/bench_prob_rank.py --objects DIR --limit 3

Prints per cell the feasible plans, both stages' seconds and roll-outs, and the ratio of
the two-stage ranking to the nominal one (the issue's goal: at most 2×).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--objects", required=True)
    p.add_argument("--limit", type=int, default=3, help="first N objects")
    p.add_argument("--directions", type=int, default=1)
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--workdir", default="/tmp/dexnoma-bench-prob")
    args = p.parse_args(argv)

    from conditions import conditions

    from dexnoma.baselines.methods import get_method
    from dexnoma.data.units import list_objects
    from dexnoma.eval.cells import ObjectRun, SharedResources
    from dexnoma.eval.config import ProtocolConfig, direction_vectors
    from dexnoma.eval.protocol import _preflight
    from dexnoma.planning.world import table_direction
    from dexnoma.ranking.robust import robust_choice

    config = ProtocolConfig(methods=("dexnoma",), frames=False, metrics=False,
                            workers=args.workers)  # fmt: skip
    prob = config.prob
    shared = SharedResources()
    _preflight(config, shared)
    t_one = t_two = 0.0
    workdir = Path(args.workdir)
    for entry in list_objects(args.objects, workdir)[: args.limit]:
        run = ObjectRun(entry, config, shared, config.methods, workdir)
        run._rank_world_scenes()  # compiled once per object, before the clock starts
        for d, u_world in enumerate(direction_vectors(3)[: args.directions]):
            _, _, plans, _ = run.source_plans(get_method("dexnoma"), d, u_world)
            u = table_direction(u_world)
            t0 = time.perf_counter()
            rolls = run.job.rollouts(plans, run.nominal)
            _, scores = run.job.score(plans, [rolls], u)
            t1 = time.perf_counter()
            worlds = run.rank_world_pairs(d, prob.worlds + prob.predict_worlds)
            _, entry_two, _ = robust_choice(run.job, plans, scores, worlds[: prob.worlds], prob,
                                            heldout=worlds[prob.worlds :])  # fmt: skip
            t2 = time.perf_counter()
            t_one, t_two = t_one + (t1 - t0), t_two + (t2 - t1)
            feasible = sum(p.feasible for p in plans)
            print(
                f"{entry.object_id} d{d}: {feasible} feasible; nominal {t1 - t0:.2f} s "
                f"({feasible} roll-outs), second stage {t2 - t1:.2f} s ({entry_two['rollouts']}"
                f" + {prob.predict_worlds} roll-outs); ratio {(t2 - t0) / (t1 - t0):.2f}",
                flush=True,
            )
    print(f"all cells: two-stage / nominal ranking = {(t_one + t_two) / t_one:.2f}")
    print(conditions(f"workers={args.workers}"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
