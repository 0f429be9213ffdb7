"""What the feedback push costs against the open-loop replay, side by side in one process:
the same feasible plans of the shipped model's samples rolled out both ways (the ranking's
roll-outs, one thread), and one closed-loop episode per object.

    OMP_NUM_THREADS=1 python benchmarks/bench_closed_loop.py --objects 2 [--n 64]

Prints per object the roll-out time per plan (open, closed, ratio) and the time split of a
closed-loop episode under the gap, with the conditions (threads, load, commit).
"""

from __future__ import annotations

import argparse
import sys
import time
from functools import partial
from pathlib import Path

import numpy as np


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--objects", type=int, default=2)
    p.add_argument("--n", type=int, default=64)
    p.add_argument("--seed", type=int, default=7)
    p.add_argument("--workdir", default="/tmp/dexnoma-bench-closed-loop")
    args = p.parse_args(argv)

    from conditions import conditions

    from dexnoma.baselines.methods import MethodContext, get_method
    from dexnoma.control.episode import run_episode
    from dexnoma.control.feedback import LoopConfig, controller_for, feedback_executor
    from dexnoma.control.tracker import PoseTracker
    from dexnoma.data.units import list_objects
    from dexnoma.objects.decompose import convex_decomposition
    from dexnoma.objects.load import load_object
    from dexnoma.planning.push import PushJob, PushJobConfig
    from dexnoma.planning.world import ObjectPlacement
    from dexnoma.sim.reality import PhysicsDraw, perturbed_scene

    print(conditions())
    method, loop = get_method("dexnoma"), LoopConfig()
    u = np.array([1.0, 0.0, 0.0])
    workdir = Path(args.workdir) / f"procedural_{args.objects}_{args.seed}"
    entries = list_objects(f"procedural:{args.objects}:{args.seed}", workdir)
    for entry in entries:
        mesh, _ = load_object(entry.path)
        parts = list(convex_decomposition(mesh).parts)
        job = PushJob(mesh, parts, PushJobConfig(workers=1))
        ctx = MethodContext(mesh, parts=parts)
        here = ObjectPlacement()
        cands = method.candidates(ctx, u, args.n, 0)
        plans = job.plan_all(cands, u, here)
        feasible = sum(p.feasible for p in plans)
        closed = feedback_executor(
            controller_for(job, loop), partial(PoseTracker, loop.tracker, 0), here
        )
        t0 = time.perf_counter()
        job.rollouts(plans, here)
        t_open = (time.perf_counter() - t0) / max(feasible, 1)
        t0 = time.perf_counter()
        job.rollouts(plans, here, executor=closed)
        t_closed = (time.perf_counter() - t0) / max(feasible, 1)
        print(f"{entry.object_id}: {feasible}/{len(plans)} feasible; roll-out per plan: "
              f"open {1e3 * t_open:.1f} ms, closed {1e3 * t_closed:.1f} ms, "
              f"closed/open {t_closed / t_open:.2f}")  # fmt: skip
        world = perturbed_scene(job.scene, PhysicsDraw(friction_object=0.8, com_shift=(0.0, 0.01)))
        actual = ObjectPlacement(0.008, -0.006, np.radians(3.0))

        def fn(pl, u_obj, k, ctx=ctx):
            return method.candidates(ctx, u_obj, args.n, 100 + k)

        t0 = time.perf_counter()
        ep = run_episode(job, loop, fn, world, here, actual, u, PoseTracker(loop.tracker, 1))
        stages = {
            k: round(sum(o.timings.get(k, 0.0) for o in ep.outcomes), 2)
            for k in ("plan", "rank", "execute")
        }
        wall = time.perf_counter() - t0
        print(f"  episode: {ep.reason} ({ep.end}) in {len(ep.pushes)} push(es), "
              f"{wall:.1f} s wall (sampling included), stages {stages}")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
