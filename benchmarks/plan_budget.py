"""How many validity checks the approach search needs: the basis of ``MotionConfig``'s
work budget (``max_checks``), which replaced a 0.2 s time limit.

    OMP_NUM_THREADS=1 python benchmarks/plan_budget.py [--objects 4] [--n 100] [--seed 0]

For built-in procedural objects (seeds 1000…), samples ``--n`` poses from the shipped
model for a push along +x and plans every one with an unbounded search budget. The
search of a seeded query proceeds identically whatever its budget, so a query solved
after C checks is solved by every budget ≥ C and by none below: one run gives the
feasibility at every budget. Prints the checks to solution (median, p90, p99, max), the
seconds per check, and the plannable fraction at a ladder of budgets.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--objects", type=int, default=4)
    ap.add_argument("--n", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    torch.set_num_threads(1)

    from dexnoma.baselines.methods import MethodContext, model_candidates
    from dexnoma.objects.decompose import convex_decomposition
    from dexnoma.objects.load import load_object
    from dexnoma.objects.make import ProceduralConfig, make_objects
    from dexnoma.planning.motion import MotionConfig
    from dexnoma.planning.plan import PlanConfig
    from dexnoma.planning.push import PushJob, PushJobConfig
    from dexnoma.planning.world import ObjectPlacement

    unbounded = MotionConfig(max_checks=10**7, time_cap=120.0)  # the simplifier as shipped
    config = PushJobConfig(plan=replace(PlanConfig(), motion=unbounded), seed=args.seed)
    u = np.array([1.0, 0.0, 0.0])
    folder = tempfile.mkdtemp(prefix="plan_budget_")
    objects = make_objects(ProceduralConfig(n=args.objects, seed=1000 + args.seed), folder)
    solved, failed, seconds = [], 0, []
    for obj in objects:
        mesh, _ = load_object(Path(folder) / obj["file"])
        job = PushJob(mesh, list(convex_decomposition(mesh).parts), config)
        cands = model_candidates(MethodContext(mesh), u, args.n, args.seed)
        t0 = time.perf_counter()
        checks0 = job.planner.checker.checks
        plans = job.plan_all(cands, u, ObjectPlacement())
        seconds.append((time.perf_counter() - t0, job.planner.checker.checks - checks0))
        for p in plans:
            if p.reason == "ok":
                solved.append(p.search_checks)
            elif p.reason == "no_approach_path":
                failed += 1
        print(f"{obj['file']}: {sum(p.feasible for p in plans)}/{len(plans)} feasible")
    c = np.array(solved)
    reached = len(c) + failed
    print(f"queries reaching the approach search: {reached} (solved {len(c)}, unsolved {failed})")
    q = np.percentile(c, [50, 90, 99])
    print(f"checks to solution: median {q[0]:.0f}, p90 {q[1]:.0f}, p99 {q[2]:.0f}, max {c.max()}")
    t, n = map(sum, zip(*seconds, strict=True))
    print(f"planning wall time per collision check (all stages): {1e6 * t / n:.1f} us")
    print("(checks of the search only; the simplifier spends up to its own budget after it)")
    for b in (500, 1000, 2000, 4000, 6000, 10000, 20000, 50000):
        print(f"budget {b:>6}: {np.sum(c <= b)}/{reached} approach searches solved")


if __name__ == "__main__":
    main()
