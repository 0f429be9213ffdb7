"""Plan-execution roll-outs (Eq. 3 ranking): ``execute`` (stepped in C) vs the former loop.

    python benchmarks/bench_execute.py [--repeats 5] [--part descend]

An 8 x 8 x 12 cm box, the fixed spatula pose pushing +x, planned and timed by ``PushJob``;
the roll-out from phase ``--part`` (``descend``: what the ranking simulates). Rows, one
thread, interleaved, best of ``--repeats`` (4 roll-outs each): ``execute`` and the former
per-step Python loop (``tests/planning/execute_reference.py``), with their ratio.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "planning"))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--part", default="descend")
    args = ap.parse_args()
    os.environ.setdefault(
        "MENAGERIE_ROOT", str(Path(__file__).resolve().parents[2] / "shared/menagerie")
    )
    import trimesh
    from execute_reference import reference_execute

    from dexnoma.baselines.fixed import spatula_pose
    from dexnoma.hand.model import load_hand
    from dexnoma.planning.execute import execute
    from dexnoma.planning.push import PushJob
    from dexnoma.planning.world import ObjectPlacement

    load0 = os.getloadavg()[0]
    box = trimesh.creation.box((0.08, 0.08, 0.12))
    box.apply_translation((0.0, 0.0, 0.06))
    job = PushJob(box, [box])
    u = np.array([1.0, 0.0, 0.0])
    plan = job.planner.plan(spatula_pose(load_hand("allegro"), np.asarray(box.vertices), u), u)
    traj = job.timed(plan).starting_at(args.part)
    steps = int(np.ceil(traj.duration / job.scene.model.opt.timestep))
    rows = {"execute": execute, "per-step loop": reference_execute}
    best = dict.fromkeys(rows, np.inf)
    for _ in range(args.repeats):
        for name, fn in rows.items():
            t0 = time.perf_counter()
            for _ in range(4):
                res = fn(job.scene, traj, ObjectPlacement(), u)
            best[name] = min(best[name], (time.perf_counter() - t0) / 4)
    print(
        f"roll-out from {args.part!r}: {steps} steps ({traj.duration:.2f} s simulated), "
        f"{res.reason}; 1 thread; load average {load0:.2f} -> {os.getloadavg()[0]:.2f}"
    )
    for name, sec in best.items():
        print(f"{name:>14}: {1000 * sec:7.1f} ms per roll-out ({steps / sec / 1000:.1f} k steps/s)")
    print(f"per-step loop / execute = {best['per-step loop'] / best['execute']:.2f}")


if __name__ == "__main__":
    main()
