"""Plan execution as it ran before it was stepped in C (git a029f64): a Python loop that
sets the arm targets and reads ``data.contact`` every ``check_every`` steps. Kept only as
the reference ``execute`` is tested against; not part of the library.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import mujoco
import numpy as np

from dexnoma.planning.execute import ExecuteConfig, ExecutionResult, reset_arm_scene
from dexnoma.planning.trajectory import JointTrajectory
from dexnoma.planning.world import ObjectPlacement, table_direction
from dexnoma.sim.scene import ROLE_ARM, ROLE_HAND, ROLE_OBJECT, ROLE_TABLE, Scene
from dexnoma.sim.trial import quat_angle_deg, tilt_deg


def _pair_names(scene: Scene, data: mujoco.MjData, depth: float, during_push: bool) -> set[str]:
    if not data.ncon:
        return set()
    g = data.contact.geom[: data.ncon]
    deep = data.contact.dist[: data.ncon] < -depth
    r1, r2 = scene.geom_role[g[:, 0]], scene.geom_role[g[:, 1]]
    out = set()
    arm = (r1 == ROLE_ARM) | (r2 == ROLE_ARM)
    if (arm & deep).any():
        out.add("arm")
    hand = (r1 == ROLE_HAND) | (r2 == ROLE_HAND)
    if (hand & ((r1 == ROLE_TABLE) | (r2 == ROLE_TABLE)) & deep).any():
        out.add("hand-table")
    ho = hand & ((r1 == ROLE_OBJECT) | (r2 == ROLE_OBJECT)) & deep
    if ho.any() and not during_push:
        out.add("hand-object-before-push")
    return out


def reference_execute(
    scene: Scene,
    traj: JointTrajectory,
    placement: ObjectPlacement,
    u_world,
    config: ExecuteConfig | None = None,
    recorder: Callable[[mujoco.MjData, str], None] | None = None,
    data: mujoco.MjData | None = None,
) -> ExecutionResult:
    """``execute`` as it ran before it stepped in C (per-step Python loop)."""
    cfg = ExecuteConfig() if config is None else config
    u = table_direction(u_world)
    t_start = time.perf_counter()
    model = scene.model
    if data is None:
        data = mujoco.MjData(model)
        reset_arm_scene(scene, data, traj.arm[0], traj.hand[0], placement.qpos())
    else:
        lo, hi = scene.ctrl_range[:, 0], scene.ctrl_range[:, 1]
        data.ctrl[scene.finger_ctrl] = np.clip(traj.hand[0], lo, hi)
    t_begin = float(data.time)
    start_pose = data.qpos[scene.object_qpos : scene.object_qpos + 7].copy()
    c0 = data.xipos[scene.object_body].copy()
    q0 = data.qpos[scene.object_qpos + 3 : scene.object_qpos + 7].copy()
    target = c0 + cfg.push_distance * u
    push = traj.phase("push")
    t_push = (traj.times[push[0]], traj.times[push[1]]) if push else (np.inf, np.inf)
    hold = traj.phase("hold")
    t_hold_end = traj.times[hold[1]] if hold else traj.duration
    n_steps = int(np.ceil(traj.duration / model.opt.timestep))
    collisions: set[str] = set()
    contact_checks = contact_hits = 0
    track_err = 0.0
    c_end = q_end = None
    step_times = (np.arange(n_steps) + 1) * model.opt.timestep  # trajectory time
    targets = traj.arm_targets(step_times)  # (n_steps, 7), interpolated once
    for k in range(n_steps):
        t = step_times[k]
        data.ctrl[scene.arm_ctrl] = targets[k]
        mujoco.mj_step(model, data)
        if k % cfg.check_every:
            continue
        in_push = t_push[0] <= t <= t_push[1]
        phase = "push" if in_push else ("before" if t < t_push[0] else "after")
        collisions |= _pair_names(scene, data, cfg.collision_depth, phase != "before")
        track_err = max(track_err, float(np.abs(data.qpos[scene.arm_qpos] - targets[k]).max()))
        if in_push:
            contact_checks += 1
            roles = scene.geom_role[data.contact.geom[: data.ncon]]
            contact_hits += bool(
                (
                    ((roles[:, 0] == ROLE_HAND) & (roles[:, 1] == ROLE_OBJECT))
                    | ((roles[:, 1] == ROLE_HAND) & (roles[:, 0] == ROLE_OBJECT))
                ).any()
            )
        if c_end is None and t >= t_hold_end:
            c_end = data.xipos[scene.object_body].copy()
            q_end = data.qpos[scene.object_qpos + 3 : scene.object_qpos + 7].copy()
        if recorder is not None:
            recorder(data, phase)
    if c_end is None:
        c_end = data.xipos[scene.object_body].copy()
        q_end = data.qpos[scene.object_qpos + 3 : scene.object_qpos + 7].copy()
    final = data.qpos[scene.object_qpos : scene.object_qpos + 7].copy()
    dist = float(np.linalg.norm((c_end - target)[:2]))
    rot = quat_angle_deg(q0, q_end)
    tilt = tilt_deg(q_end)  # the object starts upright, so this is yaw-invariant
    if not np.isfinite(final).all():
        reason = "numerical_nan"
    elif tilt > cfg.topple_tilt_deg:
        reason = "toppled"
    elif rot > cfg.max_rotation_deg:
        reason = "rotated"
    elif dist > cfg.success_distance:
        moved = float(np.linalg.norm((c_end - c0)[:2]))
        reason = "not_moved" if moved < 0.02 else "off_target"
    else:
        reason = "ok"
    return ExecutionResult(
        success=reason == "ok",
        reason=reason,
        distance_to_target=dist,
        displacement=float(np.linalg.norm((c_end - c0)[:2])),
        rotation_deg=rot,
        tilt_deg=tilt,
        collision=bool(collisions),
        collisions=sorted(collisions),
        hand_object_contact_fraction=contact_hits / contact_checks if contact_checks else 0.0,
        tracking_error_max=track_err,
        initial_object_pose=start_pose,
        final_object_pose=final,
        sim_time=float(data.time) - t_begin,
        wall_time=time.perf_counter() - t_start,
    )
