"""Grasp tests: DexGraspNet-style external forces and a 0.2 m lift.

Both start at the grasp pose with the finger targets closed by ``close_margin`` toward the
contacts: for every hand geom within ``contact_search`` of the object, the finger joints
move (least squares through the contact-point Jacobian) so that the point moves
``close_margin`` toward the object. Tightening makes the fingers squeeze.

- force test (``force_trial``, a scene without table and gravity, ``force_scene_config``):
  for each of ±x, ±y, ±z separately, settle ``settle_time`` then apply ``m · force_accel``
  to the object for ``force_time``; it passes if the object's centre moves less than
  ``max_translation`` and turns less than ``max_rotation_deg`` in every direction.
- lift test (``lift_trial``, the normal table scene): settle, raise the wrist
  ``lift_height`` at ``lift_speed``, hold ``hold_time``; it passes if the object's centre
  rose at least ``lift_height − lift_tolerance``.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import asdict, dataclass

import mujoco
import numpy as np

from dexnoma.sim.scene import ROLE_HAND, ROLE_OBJECT, Scene, SceneConfig
from dexnoma.sim.trial import NumericalGuard, TrialResult, penetration_failure, quat_angle_deg

DIRECTIONS = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1.0]])


@dataclass(frozen=True)
class GraspConfig:
    close_margin: float = 0.005
    contact_search: float = 0.01
    max_joint_step: float = 0.3
    settle_time: float = 0.3
    force_time: float = 0.5
    force_accel: float = 9.81
    max_translation: float = 0.02
    max_rotation_deg: float = 15.0
    lift_height: float = 0.2
    lift_speed: float = 0.1
    hold_time: float = 0.5
    lift_tolerance: float = 0.03
    max_initial_penetration: float = 0.001
    max_velocity: float = 10.0
    max_angular_velocity: float = 1000.0

    def to_dict(self) -> dict:
        return asdict(self)


def force_scene_config(config: SceneConfig) -> SceneConfig:
    """The scene for the force test: no table, no gravity."""
    return dataclasses.replace(config, table=False, gravity=(0.0, 0.0, 0.0))


def closing_targets(scene: Scene, data: mujoco.MjData, config: GraspConfig) -> np.ndarray:
    """``(J,)`` finger targets moving the near-contact points ``close_margin`` inward.

    ``data`` must hold the grasp pose (after ``mj_forward``).
    """
    m = scene.model
    q = data.qpos[scene.finger_qpos].copy()
    hand_g = np.where(scene.geom_role == ROLE_HAND)[0]
    obj_g = np.where(scene.geom_role == ROLE_OBJECT)[0]
    com = scene.object_center(data)
    rows = []
    fromto = np.zeros(6)
    jacp = np.zeros((3, m.nv))
    for g in hand_g:
        best, best_ft = np.inf, None
        for o in obj_g:
            dist = mujoco.mj_geomDistance(m, data, int(g), int(o), config.contact_search, fromto)
            if dist < best:
                best, best_ft = dist, fromto.copy()
        if best >= config.contact_search or best_ft is None:
            continue
        p = best_ft[:3]
        n = best_ft[3:] - p if best > 1e-4 else com - p
        if np.linalg.norm(n) < 1e-9:
            continue
        n = n / np.linalg.norm(n)
        mujoco.mj_jac(m, data, jacp, None, p, int(m.geom_bodyid[g]))
        rows.append(n @ jacp[:, scene.finger_dof])
    if not rows:
        return q
    A = np.asarray(rows)
    dq = np.linalg.lstsq(A, np.full(len(rows), config.close_margin), rcond=1e-6)[0]
    dq = np.clip(dq, -config.max_joint_step, config.max_joint_step)
    return np.clip(q + dq, scene.ctrl_range[:, 0], scene.ctrl_range[:, 1])


def _start(scene, data, pose, config, res) -> np.ndarray | None:
    pose = np.asarray(pose, dtype=np.float64)
    if not np.isfinite(pose).all():
        res.reason, res.detail = "numerical_nan", "the pose has NaN/inf values"
        return None
    scene.reset(data, pose)
    if penetration_failure(scene, data, config.max_initial_penetration, res):
        return None
    targets = closing_targets(scene, data, config)
    scene.reset(data, pose, joint_targets=targets)
    return targets


def _steps(scene, data, n, guard, before=None):
    for k in range(n):
        if before is not None:
            before(k)
        mujoco.mj_step(scene.model, data)
        if k % 10 == 9:
            trouble = guard.check(data)
            if trouble is not None:
                return trouble
    return guard.check(data)


def force_trial(
    scene: Scene, data: mujoco.MjData, pose: np.ndarray, config: GraspConfig | None = None
) -> TrialResult:
    """The six-direction external-force test on a table-less, gravity-free ``scene``."""
    config = GraspConfig() if config is None else config
    t0 = time.perf_counter()
    res = TrialResult(success=False, reason="ok")
    guard = NumericalGuard(config.max_velocity, config.max_angular_velocity, scene.linear_dofs)
    dt = scene.model.opt.timestep
    targets = _start(scene, data, pose, config, res)
    worst_shift = worst_rot = 0.0
    steps = 0
    if targets is not None:
        force = scene.object_mass * config.force_accel
        for direction in DIRECTIONS:
            scene.reset(data, pose, joint_targets=targets)
            trouble = _steps(scene, data, int(round(config.settle_time / dt)), guard)
            c0, q0 = scene.object_center(data), scene.object_pose(data)[3:]
            if trouble is None:
                data.xfrc_applied[scene.object_body, :3] = force * direction
                trouble = _steps(scene, data, int(round(config.force_time / dt)), guard)
            steps += int(round((config.settle_time + config.force_time) / dt))
            if trouble is not None:
                res.reason, res.detail = trouble
                break
            shift = float(np.linalg.norm(scene.object_center(data) - c0))
            rot = quat_angle_deg(q0, scene.object_pose(data)[3:])
            worst_shift, worst_rot = max(worst_shift, shift), max(worst_rot, rot)
        else:
            res.displacement, res.rotation_deg = worst_shift, worst_rot
            res.final_object_pose = scene.object_pose(data)
            ok = worst_shift <= config.max_translation and worst_rot <= config.max_rotation_deg
            res.success, res.reason = ok, ("ok" if ok else "slipped")
    res.steps, res.sim_time = steps, steps * dt
    res.wall_time = time.perf_counter() - t0
    return res


def lift_trial(
    scene: Scene, data: mujoco.MjData, pose: np.ndarray, config: GraspConfig | None = None
) -> TrialResult:
    """Close, lift the wrist ``lift_height`` from the table, hold; the object must follow."""
    config = GraspConfig() if config is None else config
    t0 = time.perf_counter()
    res = TrialResult(success=False, reason="ok")
    guard = NumericalGuard(config.max_velocity, config.max_angular_velocity, scene.linear_dofs)
    dt = scene.model.opt.timestep
    if _start(scene, data, pose, config, res) is not None:
        c0 = scene.object_center(data)
        wrist0 = data.mocap_pos[scene.mocap].copy()
        n_settle = int(round(config.settle_time / dt))
        n_lift = max(1, int(round(config.lift_height / config.lift_speed / dt)))
        n_hold = int(round(config.hold_time / dt))
        dz = config.lift_height / n_lift

        def move(k: int) -> None:
            j = k - n_settle
            if 0 <= j < n_lift:
                data.mocap_pos[scene.mocap, 2] = wrist0[2] + (j + 1) * dz

        trouble = _steps(scene, data, n_settle + n_lift + n_hold, guard, move)
        res.steps = n_settle + n_lift + n_hold
        res.sim_time = float(data.time)
        if trouble is not None:
            res.reason, res.detail = trouble
        else:
            c1 = scene.object_center(data)
            res.final_object_pose = scene.object_pose(data)
            res.displacement = float(c1[2] - c0[2])
            res.rotation_deg = quat_angle_deg(np.array([1.0, 0, 0, 0]), res.final_object_pose[3:])
            ok = res.displacement >= config.lift_height - config.lift_tolerance
            res.success, res.reason = ok, ("ok" if ok else "dropped")
    res.wall_time = time.perf_counter() - t0
    return res
