"""Push-validation throughput: our validator vs a bare ``mj_step`` loop, side by side.

    python benchmarks/bench_validate.py [--workers 2] [--trials 64]
    python benchmarks/bench_validate.py --poses POSES.npz --object MESH --trials 32

Default workload: a 10 x 8 x 6 cm box and ``--trials`` Halton perturbations of an analytic
flat-palm +x push pose (every trial simulates the full push). Three rows, same scene, same
poses, same number of steps per trial, same thread pool (one MjData per thread):

- ``validator``: ``push_trial`` (penetration check, contact/numerical checks, metrics);
- ``bare loop``: reset, then per step the same mocap update and ``mj_step`` in Python;
- ``bare C``: reset, then ``mj_step(model, data, nstep)`` in one call (wrist still, so
  no pushing contacts: an upper bound on what stepping costs).

With ``--poses``, poses that start penetrating fail unsimulated, so the validator row is
not comparable with the bare rows there; the box workload is the like-for-like figure.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import mujoco
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "sim"))


def _workload(args):
    from dexnoma.sim.augment import AugmentConfig, perturb_pose
    from dexnoma.sim.scene import build_scene

    if args.poses:
        from dexnoma.objects.decompose import convex_decomposition
        from dexnoma.objects.load import load_object
        from dexnoma.posefile import load_poses

        pf = load_poses(args.poses)
        mesh, _ = load_object(args.object)
        scene = build_scene(mesh, convex_decomposition(mesh).parts)
        return scene, pf.poses[: args.trials].astype(np.float64), pf.direction
    from sim_fixtures import box_mesh, flat_pose

    from dexnoma.hand import load_hand

    mesh = box_mesh()
    scene = build_scene(mesh, [mesh])
    base = flat_pose(scene, load_hand("allegro").open_pose().numpy())
    base[0] -= 0.006
    lim = np.full(16, 3.0)
    poses = perturb_pose(base, -lim, lim, AugmentConfig(num_per_pose=args.trials))
    return scene, poses, (1.0, 0.0)


def _pool_run(scene, fn, poses, workers):
    import threading

    local = threading.local()

    def one(pose):
        d = getattr(local, "d", None)
        if d is None:
            d = local.d = scene.make_data()
        return fn(d, pose)

    t0 = time.perf_counter()
    with ThreadPoolExecutor(workers) as pool:
        out = list(pool.map(one, poses))
    return time.perf_counter() - t0, out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--trials", type=int, default=64)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--poses", default=None)
    ap.add_argument("--object", default=None)
    args = ap.parse_args()
    os.environ.setdefault(
        "MENAGERIE_ROOT", str(Path(__file__).resolve().parents[2] / "shared/menagerie")
    )
    from dexnoma.sim.push import PushConfig, push_trial

    scene, poses, direction = _workload(args)
    cfg = PushConfig()
    m = scene.model
    n_settle, n_push, n_hold = cfg.num_steps(m.opt.timestep)
    total = n_settle + n_push + n_hold
    u = np.array([direction[0], direction[1], 0.0])
    step = cfg.distance / n_push

    def validator(d, pose):
        return push_trial(scene, d, pose, u, cfg)

    def bare_loop(d, pose):
        scene.reset(d, pose)
        w0 = d.mocap_pos[scene.mocap].copy()
        mp = d.mocap_pos[scene.mocap]
        for k in range(total):
            j = k - n_settle
            if 0 <= j < n_push:
                mp[:] = w0 + ((j + 1) * step) * u
            mujoco.mj_step(m, d)
        return None

    def bare_c(d, pose):
        scene.reset(d, pose)
        mujoco.mj_step(m, d, nstep=total)
        return None

    rows = {}
    for name, fn in (("validator", validator), ("bare loop", bare_loop), ("bare C", bare_c)):
        best = np.inf
        for _ in range(args.repeats):
            sec, out = _pool_run(scene, fn, list(poses), args.workers)
            best = min(best, sec)
        rows[name] = (len(poses) / best, out)
    results = rows["validator"][1]
    simulated = sum(r.steps == total for r in results)
    print(
        f"scene: {m.ngeom} geoms, nv {m.nv}, timestep {m.opt.timestep} s, "
        f"{total} steps/trial ({total * m.opt.timestep:.2f} s simulated); "
        f"{len(poses)} trials ({simulated} fully simulated, "
        f"{sum(r.success for r in results)} successes), {args.workers} threads, "
        f"{os.cpu_count()} CPUs"
    )
    for name, (tps, _) in rows.items():
        print(f"{name:>10}: {tps:8.1f} trials/s  ({tps * total / 1000:.1f} k steps/s)")
    print(
        f"validator / bare loop = {rows['validator'][0] / rows['bare loop'][0]:.3f}; "
        f"validator / bare C = {rows['validator'][0] / rows['bare C'][0]:.3f}"
    )


if __name__ == "__main__":
    main()
