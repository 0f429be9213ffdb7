"""Push-validation throughput: the validator vs stepping the same scene, side by side.

    python benchmarks/bench_validate.py [--workers 2] [--trials 64] [--repeats 2]
    python benchmarks/bench_validate.py --poses POSES.npz --object MESH --trials 32

Default workload: a 10 x 8 x 6 cm box and ``--trials`` Halton perturbations of an analytic
flat-palm +x push pose (every trial simulates the full push). Rows, same scene, same poses,
same number of steps per trial, ``--workers`` threads each, best of ``--repeats``
(interleaved):

- ``validator``: ``push_trials`` (reset, penetration check, controls, ``mujoco.rollout``,
  judgment from the recorded states and contact sensors): what ``dexnoma validate`` runs;
- ``per-step loop``: the validator before it stepped in C (``tests/sim/push_reference.py``:
  the mocap moved and ``data.contact`` read from Python), in a thread pool;
- ``bare loop``: reset, then per step the same mocap update and ``mj_step`` in Python;
- ``C rollout``: ``mujoco.rollout`` of the same precomputed controls, nothing else (the
  same pushes stepped in C: the like-for-like reference);
- ``C rollout still``: the same roll-outs with the wrist held at its start;
- ``C mj_step``: reset, then ``mj_step(model, data, nstep)`` in one call (wrist still, so
  no pushing contacts: cheaper physics, an upper bound on the step rate).

The last line gives the constraint solver's mean iterations per step, pushing and still
(one trial stepped in Python): the push's physics, not the stepping, is what the two
``still`` rows do not pay.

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


def _controls(scene, poses, u, cfg):
    """The validator's initial states and controls for ``poses`` (all simulated)."""
    from dexnoma.sim.push import _prepare
    from dexnoma.sim.trial import NumericalGuard

    data = scene.make_data()
    guard = NumericalGuard(cfg.max_velocity, cfg.max_angular_velocity, scene.linear_dofs)
    prepared = [_prepare(scene, data, p, u, cfg, guard) for p in poses]
    keep = [(s0, c) for _, s0, c in prepared if s0 is not None]
    return np.array([k[0] for k in keep]), np.array([k[1] for k in keep])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--trials", type=int, default=64)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--poses", default=None)
    ap.add_argument("--object", default=None)
    args = ap.parse_args()
    os.environ.setdefault(
        "MENAGERIE_ROOT", str(Path(__file__).resolve().parents[2] / "shared/menagerie")
    )
    from push_reference import reference_push_trial

    from dexnoma.sim.push import PushConfig, push_trials
    from dexnoma.sim.rollouts import WRIST_AND_FINGERS

    load0 = os.getloadavg()
    scene, poses, direction = _workload(args)
    cfg = PushConfig()
    m = scene.model
    n_settle, n_push, n_hold = cfg.num_steps(m.opt.timestep)
    total = n_settle + n_push + n_hold
    u = np.array([direction[0], direction[1], 0.0])
    step = cfg.distance / n_push
    state0, control = _controls(scene, poses, u, cfg)
    datas = [scene.make_data() for _ in range(args.workers)]
    pool = mujoco.rollout.Rollout(nthread=args.workers if args.workers > 1 else 0)

    def validator():
        return push_trials(scene, poses, u, cfg, workers=args.workers)

    def per_step(d, pose):
        return reference_push_trial(scene, d, pose, u, cfg)

    def bare_loop(d, pose):
        scene.reset(d, pose)
        w0 = d.mocap_pos[scene.mocap].copy()
        mp = d.mocap_pos[scene.mocap]
        for k in range(total):
            j = k - n_settle
            if 0 <= j < n_push:
                mp[:] = w0 + ((j + 1) * step) * u
            mujoco.mj_step(m, d)

    def c_rollout():
        pool.rollout(
            m, datas[: max(1, pool.nthread)], state0, control, control_spec=WRIST_AND_FINGERS
        )

    still = control.copy()  # the same roll-outs with the wrist held where it starts
    col = m.nu + 3 * scene.mocap
    still[:, :, col : col + 3] = control[:, :1, col : col + 3]

    def c_still():
        pool.rollout(
            m, datas[: max(1, pool.nthread)], state0, still, control_spec=WRIST_AND_FINGERS
        )

    def c_step(d, pose):
        scene.reset(d, pose)
        mujoco.mj_step(m, d, nstep=total)

    rows = {
        "validator": (validator, False, len(poses)),
        "per-step loop": (per_step, True, len(poses)),
        "bare loop": (bare_loop, True, len(poses)),
        "C rollout": (c_rollout, False, len(state0)),
        "C rollout still": (c_still, False, len(state0)),
        "C mj_step": (c_step, True, len(poses)),
    }
    best, results = dict.fromkeys(rows, np.inf), None
    for _ in range(args.repeats):  # rows interleaved, so a change of load hits them all
        for name, (fn, pooled, _n) in rows.items():
            if pooled:
                sec, out = _pool_run(scene, fn, list(poses), args.workers)
            else:
                t0 = time.perf_counter()
                out = fn()
                sec = time.perf_counter() - t0
            best[name] = min(best[name], sec)
            if name == "validator":
                results = out
    rates = {name: rows[name][2] / best[name] for name in rows}
    pool.close()
    iters = {}
    for name, ctl in (("push", control[0]), ("still", still[0])):
        d = datas[0]
        mujoco.mj_setState(m, d, state0[0], mujoco.mjtState.mjSTATE_FULLPHYSICS)
        d.qacc_warmstart[:] = 0
        n_it = []
        for k in range(total):
            mujoco.mj_setState(m, d, ctl[k], WRIST_AND_FINGERS)
            mujoco.mj_step(m, d)
            n_it.append(int(d.solver_niter[0]))
        iters[name] = float(np.mean(n_it[n_settle : n_settle + n_push]))
    simulated = sum(r.steps == total for r in results)
    print(
        f"scene: {m.ngeom} geoms, nv {m.nv}, timestep {m.opt.timestep} s, "
        f"{total} steps/trial ({total * m.opt.timestep:.2f} s simulated); "
        f"{len(poses)} trials ({simulated} fully simulated, "
        f"{sum(r.success for r in results)} successes), {args.workers} threads, "
        f"{os.cpu_count()} CPUs; load average {load0[0]:.2f} -> {os.getloadavg()[0]:.2f}"
    )
    for name, tps in rates.items():
        print(f"{name:>15}: {tps:8.1f} push trials/s  ({tps * total / 1000:.1f} k steps/s)")
    v = rates["validator"]
    print(
        f"validator / C rollout = {v / rates['C rollout']:.3f}; "
        f"validator / C mj_step = {v / rates['C mj_step']:.3f}; "
        f"validator / bare loop = {v / rates['bare loop']:.3f}; "
        f"validator / per-step loop = {v / rates['per-step loop']:.3f}"
    )
    print(
        f"solver iterations per step during the push phase: {iters['push']:.2f} pushing, "
        f"{iters['still']:.2f} with the wrist still"
    )


if __name__ == "__main__":
    main()
