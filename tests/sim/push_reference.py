"""The push test as the validator ran it before it stepped in C (git a029f64): a Python
loop that moves the mocap wrist step by step and reads ``data.contact`` every
``check_every`` steps. Kept only as the reference the roll-out validator is tested
against (``test_push_rollout.py``); not part of the library.
"""

from __future__ import annotations

import time

import mujoco
import numpy as np

from dexnoma.sim.push import PushConfig
from dexnoma.sim.scene import ROLE_HAND, ROLE_OBJECT, ROLE_TABLE, Scene
from dexnoma.sim.trial import (
    NumericalGuard,
    TrialResult,
    penetration_failure,
    quat_angle_deg,
    tilt_deg,
)


def reference_push_trial(
    scene: Scene,
    data: mujoco.MjData,
    pose: np.ndarray,
    u_dir,
    config: PushConfig | None = None,
) -> TrialResult:
    """The validator's push test as it ran before roll-outs (per-step Python loop)."""
    config = PushConfig() if config is None else config
    u = np.array([u_dir[0], u_dir[1], 0.0]) / np.hypot(u_dir[0], u_dir[1])
    t_start = time.perf_counter()
    res = TrialResult(success=False, reason="ok")
    pose = np.asarray(pose, dtype=np.float64)
    guard = NumericalGuard(config.max_velocity, config.max_angular_velocity, scene.linear_dofs)
    if not np.isfinite(pose).all():
        res.reason, res.detail = "numerical_nan", "the pose has NaN/inf values"
        res.wall_time = time.perf_counter() - t_start
        return res
    scene.reset(data, pose)
    trouble = guard.check(data)
    if trouble is None and penetration_failure(scene, data, config.max_initial_penetration, res):
        res.wall_time = time.perf_counter() - t_start
        return res
    model = scene.model
    c0 = scene.object_center(data)
    q0 = scene.object_pose(data)[3:]
    target = c0 + config.distance * u
    wrist0 = data.mocap_pos[scene.mocap].copy()
    n_settle, n_push, n_hold = config.num_steps(model.opt.timestep)
    total = n_settle + n_push + n_hold
    step_len = config.distance / n_push
    role = scene.geom_role
    every = config.check_every
    mocap_pos = data.mocap_pos[scene.mocap]  # a view: writes go to MuJoCo
    max_contacts = 0
    contact_checks = push_checks = 0
    hand_table = False
    k = 0
    while k < total and trouble is None:
        chunk_end = min(total, k + every)
        if chunk_end <= n_settle or k >= n_settle + n_push:  # wrist still: step in C
            mujoco.mj_step(model, data, nstep=chunk_end - k)
            k = chunk_end
        while k < chunk_end:
            j = k - n_settle
            if 0 <= j < n_push:
                mocap_pos[:] = wrist0 + ((j + 1) * step_len) * u
            mujoco.mj_step(model, data)
            k += 1
        trouble = guard.check(data)
        ncon = data.ncon
        if ncon:
            g = data.contact.geom[:ncon]
            r1, r2 = role[g[:, 0]], role[g[:, 1]]
            hand = (r1 == ROLE_HAND) | (r2 == ROLE_HAND)
            n_ho = int((hand & ((r1 == ROLE_OBJECT) | (r2 == ROLE_OBJECT))).sum())
            hand_table |= bool((hand & ((r1 == ROLE_TABLE) | (r2 == ROLE_TABLE))).any())
        else:
            n_ho = 0
        max_contacts = max(max_contacts, n_ho)
        if n_settle <= k - 1 < n_settle + n_push:
            push_checks += 1
            contact_checks += n_ho > 0
    res.steps = k
    res.sim_time = float(data.time)
    res.num_hand_object_contacts = max_contacts
    res.contact_fraction = contact_checks / push_checks if push_checks else 0.0
    res.hand_table_contact = hand_table
    if trouble is not None:
        res.reason, res.detail = trouble
        res.wall_time = time.perf_counter() - t_start
        return res
    final = scene.object_pose(data)
    c1 = scene.object_center(data)
    res.final_object_pose = final
    res.distance_to_target = float(np.linalg.norm((c1 - target)[:2]))
    res.displacement = float(np.linalg.norm((c1 - c0)[:2]))
    res.rotation_deg = quat_angle_deg(q0, final[3:])
    res.tilt_deg = tilt_deg(final[3:])
    res.toppled = res.tilt_deg > config.topple_tilt_deg
    if res.toppled:
        res.reason = "toppled"
    elif res.rotation_deg > config.max_rotation_deg:
        res.reason = "rotated"
    elif res.distance_to_target > config.success_distance:
        res.reason = "not_moved" if res.displacement < config.not_moved_distance else "off_target"
    else:
        res.success, res.reason = True, "ok"
    res.wall_time = time.perf_counter() - t_start
    return res
