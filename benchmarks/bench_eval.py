"""`dexnoma eval` time per object, and the ranking's roll-outs against bare C stepping.

    python benchmarks/bench_eval.py [--objects procedural:4] [--methods M,...] [--workers 2]
        [--backend local|ray] [--skip-eval] [--skip-rollouts]

Goals (issue "a push in seconds"): ``dexnoma eval`` <= 20 s per object for the five
default methods on 2 cores; the 39 ContactDB scans in <= 15 minutes (``--objects
DIR``); ranking roll-outs >= 0.8x bare C stepping of the same pushes.

1. The protocol as ``dexnoma eval --objects OBJECTS`` runs it (under the gap, 3
   directions × 5 trials, the default methods, ``--workers`` roll-out threads, no frames,
   no metrics; ``--backend ray``: ``--workers`` Ray tasks of one thread), in a fresh
   folder: wall time in total and per object.
2. On one built-in object: the Eq. 3 roll-outs of 200 planned model samples, timed three
   ways on ``--workers`` threads: bare C stepping (every push's control sequence to its
   end, one ``mujoco.rollout`` call over all of them, one ``MjData`` per thread), the
   ranking's roll-outs run to their end (``PushJob.rollouts`` without early stop), and the
   ranking as it runs (early stop). It prints each time, the steps simulated per second,
   and bare / ranking.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch
from conditions import conditions


def eval_time(objects: str, methods: tuple[str, ...], workers: int, backend: str) -> None:
    from dexnoma.eval.protocol import ProtocolConfig, run_protocol

    if backend == "ray":  # one roll-out thread per task, `workers` tasks at a time
        config = ProtocolConfig(methods=methods, workers=1, frames=False, metrics=False)
        kwargs = {"backend": "ray", "ray_workers": workers}
    else:
        config = ProtocolConfig(methods=methods, workers=workers, frames=False, metrics=False)
        kwargs = {}
    out = tempfile.mkdtemp(prefix="bench_eval_")
    t0 = time.perf_counter()
    result = run_protocol(objects, out, config, **kwargs)
    total = time.perf_counter() - t0
    n = len(result.objects)
    rate = sum(r["successes"] for r in result.records) / max(
        sum(r["num_trials"] for r in result.records), 1
    )
    how = "Ray workers" if backend == "ray" else "roll-out threads"
    print(
        f"eval of {n} objects ({objects}), methods {','.join(methods)}, backend {backend}, "
        f"{workers} {how}: {total:.1f} s, {total / max(n, 1):.1f} s per object (goal <= 20 s); "
        f"{len(result.records)} cells, success over all methods {100 * rate:.1f} %"
    )


def rollout_ratio(workers: int, n: int) -> None:
    import mujoco
    from mujoco import rollout as mj_rollout

    from dexnoma.baselines.methods import MethodContext, model_candidates
    from dexnoma.objects.decompose import convex_decomposition
    from dexnoma.objects.load import load_object
    from dexnoma.objects.make import ProceduralConfig, make_objects
    from dexnoma.planning.execute import reset_arm_scene
    from dexnoma.planning.push import PushJob, PushJobConfig
    from dexnoma.planning.world import ObjectPlacement
    from dexnoma.sim.rollouts import ACTUATORS, get_state

    folder = tempfile.mkdtemp(prefix="bench_eval_obj_")
    obj = make_objects(ProceduralConfig(n=1, seed=1000), folder)[0]
    mesh, _ = load_object(Path(folder) / obj["file"])
    parts = list(convex_decomposition(mesh).parts)
    u, place = np.array([1.0, 0.0, 0.0]), ObjectPlacement()
    job = PushJob(mesh, parts, PushJobConfig(workers=workers))
    cands = model_candidates(MethodContext(mesh), u, n, 0)
    plans = [p for p in job.plan_all(cands, u, place) if p.feasible]
    model, scene = job.scene.model, job.scene
    states, controls = [], []
    data = mujoco.MjData(model)
    for p in plans:  # each push's initial state and control sequence, as execute builds them
        traj = job.timed(p).starting_at("descend")
        reset_arm_scene(scene, data, traj.arm[0], traj.hand[0], place.qpos())
        steps = int(np.ceil(traj.duration / model.opt.timestep))
        ctrl = np.repeat(get_state(model, data, ACTUATORS)[None], steps, axis=0)
        ctrl[:, scene.arm_ctrl] = traj.arm_targets((np.arange(steps) + 1) * model.opt.timestep)
        states.append(get_state(model, data))
        controls.append(ctrl)
    longest = max(len(c) for c in controls)
    padded = np.stack([np.vstack([c, np.repeat(c[-1:], longest - len(c), 0)]) for c in controls])
    bare_steps = sum(len(c) for c in controls)
    datas = [mujoco.MjData(model) for _ in range(workers)]
    t0 = time.perf_counter()
    mj_rollout.rollout(model, datas, np.stack(states), padded, control_spec=ACTUATORS)
    t_bare = (time.perf_counter() - t0) * bare_steps / padded.shape[0] / longest  # unpadded
    rows = {}
    for name, early in (("ranking, to the end", False), ("ranking (early stop)", True)):
        if not hasattr(job.config, "rollout_stop_early"):  # a checkout from before it
            if early:
                continue
        else:
            job.set_config(replace(job.config, rollout_stop_early=early))
        t0 = time.perf_counter()
        res = job.rollouts(plans, place)
        sec = time.perf_counter() - t0
        rows[name] = (sec, sum(round(r.sim_time / model.opt.timestep) for r in res))
    print(
        f"Eq. 3 roll-outs of {len(plans)} feasible plans of {obj['name']} on {workers} "
        f"threads ({bare_steps} steps to their ends):"
    )
    print(
        f"  {'bare C stepping':>22}: {t_bare:6.2f} s ({bare_steps / t_bare / 1e3:5.1f} k steps/s)"
    )
    for name, (sec, steps) in rows.items():
        print(
            f"  {name:>22}: {sec:6.2f} s ({steps / sec / 1e3:5.1f} k steps/s, {steps} steps); "
            f"bare / this = {t_bare / sec:.2f} (goal >= 0.8)"
        )


def main() -> None:
    from dexnoma.eval.defaults import DEFAULT_METHODS

    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--objects", default="procedural:4")
    ap.add_argument("--methods", default=",".join(DEFAULT_METHODS))
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--n", type=int, default=200)
    ap.add_argument("--backend", default="local", choices=("local", "ray"))
    ap.add_argument("--skip-eval", action="store_true")
    ap.add_argument("--skip-rollouts", action="store_true")
    args = ap.parse_args()
    torch.set_num_threads(1)
    print(conditions(f"roll-out threads {args.workers}"))
    if not args.skip_rollouts:
        rollout_ratio(args.workers, args.n)
    if not args.skip_eval:
        eval_time(args.objects, tuple(args.methods.split(",")), args.workers, args.backend)


if __name__ == "__main__":
    main()
