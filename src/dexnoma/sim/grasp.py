"""Grasp tests: DexGraspNet-style external forces and a 0.2 m lift.

Both start at the grasp pose and squeeze: the finger targets ramp over ``close_time``
from the pose's joints to ``closing_targets`` = ``2 q − q_open``, where ``q_open`` backs
every finger within ``contact_search`` of the object ``close_margin`` off it along its
steepest joint-space retreat (``opened_joints``), so the squeeze closes about as far
along the same joint line (DexGraspBench's squeeze, ``sim/dexgraspbench.py``).

Validation runs them in scenes with DexGraspBench's hand and contact model and the mass
from the object's volume (``sim/grasp_validate.py``: ``ours_physics``).

- force test (``force_trial``, a scene without table and gravity):
  for each of ±x, ±y, ±z separately, settle ``settle_time`` (closing) then apply
  ``m · force_accel`` to the object for ``force_time``; it passes if the object's centre
  moves less than ``max_translation`` and turns less than ``max_rotation_deg`` in every
  direction.
- lift test (``lift_trial``, the normal table scene): settle (closing), raise the wrist
  ``lift_height`` at ``lift_speed``, hold ``hold_time``; it passes if the object's centre
  rose at least ``lift_height − lift_tolerance``.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import asdict, dataclass

import mujoco
import numpy as np

from dexnoma.sim.scene import HAND_PREFIX, ROLE_HAND, ROLE_OBJECT, Scene, SceneConfig
from dexnoma.sim.trial import NumericalGuard, TrialResult, penetration_failure, quat_angle_deg

DIRECTIONS = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1.0]])


@dataclass(frozen=True)
class GraspConfig:
    close_margin: float = 0.01
    close_time: float = 0.1
    contact_search: float = 0.02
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
    """A push-scene config without table and gravity (validation builds its grasp scenes
    with DexGraspBench's contact model instead: ``sim/grasp_validate.py``)."""
    return dataclasses.replace(config, table=False, gravity=(0.0, 0.0, 0.0))


@dataclass(frozen=True)
class Contact:
    """One MuJoCo contact: ``dist`` (m, negative inside), ``pos (3,)``, ``normal (3,)``
    from the hand into the object (hand–hand: MuJoCo's frame), ``hand_body``,
    ``other_body`` (model body ids)."""

    dist: float
    pos: np.ndarray
    normal: np.ndarray
    hand_body: int
    other_body: int


def scene_contacts(
    scene: Scene, data: mujoco.MjData, margin: float = 0.0
) -> tuple[list[Contact], list[Contact]]:
    """Hand–object and hand–hand contacts of the state in ``data`` (re-run ``mj_forward``
    with the object geoms' margin and gap at ``margin``; restored afterwards)."""
    m = scene.model
    obj_g = np.where(scene.geom_role == ROLE_OBJECT)[0]
    old_margin, old_gap = m.geom_margin[obj_g].copy(), m.geom_gap[obj_g].copy()
    m.geom_margin[obj_g] = margin
    m.geom_gap[obj_g] = margin
    try:
        mujoco.mj_forward(m, data)
        ho, hh = [], []
        for k in range(data.ncon):
            c = data.contact[k]
            g1, g2 = int(c.geom[0]), int(c.geom[1])
            r1, r2 = scene.geom_role[g1], scene.geom_role[g2]
            b1, b2 = int(m.geom_bodyid[g1]), int(m.geom_bodyid[g2])
            normal = np.array(c.frame[:3])  # from geom1 to geom2
            if r1 == ROLE_HAND and r2 == ROLE_OBJECT:
                ho.append(Contact(float(c.dist), np.array(c.pos), normal, b1, b2))
            elif r2 == ROLE_HAND and r1 == ROLE_OBJECT:
                ho.append(Contact(float(c.dist), np.array(c.pos), -normal, b2, b1))
            elif r1 == ROLE_HAND and r2 == ROLE_HAND:
                hh.append(Contact(float(c.dist), np.array(c.pos), normal, b1, b2))
    finally:
        m.geom_margin[obj_g] = old_margin
        m.geom_gap[obj_g] = old_gap
        mujoco.mj_forward(m, data)
    return ho, hh


def finger_chains(scene: Scene) -> list[np.ndarray]:
    """Per fingertip of the hand spec, the body ids of its finger (the tip up to, not
    including, the palm body), tip first."""
    m = scene.model
    out = []
    for tip in scene.hand.tip_bodies:
        b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, HAND_PREFIX + tip)
        chain = []
        while b > 0 and b != scene.palm_body:
            chain.append(b)
            b = int(m.body_parentid[b])
        out.append(np.array(chain, dtype=np.int64))
    return out


def closing_targets(scene: Scene, data: mujoco.MjData, config: GraspConfig) -> np.ndarray:
    """``(J,)`` finger targets that squeeze: ``2 q − q_open(close_margin)``.

    ``q_open`` backs every finger within ``contact_search`` of the object ``close_margin``
    off it (:func:`opened_joints`); mirroring it about the grasp closes the fingers by
    about as much, along the same joint line (DexGraspBench's squeeze). Each
    joint moves at most ``max_joint_step``; targets are clipped to the control range.
    ``data`` is left at the grasp pose.
    """
    pose = np.concatenate([_palm_of(scene, data), data.qpos[scene.finger_qpos]])
    q = pose[9:]
    opened = opened_joints(scene, data, pose, config.close_margin, config.contact_search)
    dq = np.clip(q - opened, -config.max_joint_step, config.max_joint_step)
    return np.clip(q + dq, scene.ctrl_range[:, 0], scene.ctrl_range[:, 1])


def _palm_of(scene: Scene, data: mujoco.MjData) -> np.ndarray:
    """``(9,)`` ``[t, rot6d]`` of the palm in ``data`` (floating mount)."""
    rot = data.xmat[scene.palm_body].reshape(3, 3)
    return np.concatenate([data.xpos[scene.palm_body], rot[:, 0], rot[:, 1]])


def _finger_joints(scene: Scene) -> np.ndarray:
    """``(J,)`` model joint ids in pose order."""
    m = scene.model
    by_adr = {int(m.jnt_qposadr[j]): j for j in range(m.njnt)}
    return np.array([by_adr[int(a)] for a in scene.finger_qpos], dtype=np.int64)


def _finger_joint_masks(scene: Scene) -> list[np.ndarray]:
    """Per finger chain, a ``(J,)`` mask of the pose joints that move it."""
    bodies = scene.model.jnt_bodyid[_finger_joints(scene)]
    return [np.isin(bodies, chain) for chain in finger_chains(scene)]


def finger_clearance(scene: Scene, data: mujoco.MjData, chain: np.ndarray, cap: float) -> float:
    """Smallest distance (m, capped at ``cap``) from the geoms of ``chain`` to the object at
    the kinematics in ``data`` (``mj_kinematics`` must have run)."""
    m = scene.model
    hand_g = np.where(scene.geom_role == ROLE_HAND)[0]
    obj_g = np.where(scene.geom_role == ROLE_OBJECT)[0]
    best = cap
    for g in hand_g[np.isin(m.geom_bodyid[hand_g], chain)]:
        for o in obj_g:
            best = min(best, mujoco.mj_geomDistance(m, data, int(g), int(o), cap, None))
    return float(best)


def opened_joints(
    scene: Scene,
    data: mujoco.MjData,
    pose: np.ndarray,
    distance: float,
    search: float,
    iterations: int = 12,
    max_step: float = 1.0,
) -> np.ndarray:
    """``(J,)`` joints of ``pose`` with each finger backed ``distance`` off the object.

    Per finger within ``search`` of the object: at its nearest MuJoCo contact ``p``
    (found with the object's margin at ``search``; ``n`` the contact normal towards the
    object), the joint direction of steepest retreat
    ``u = −a / |a|``, ``a = nᵀ J_p`` (that finger's joints); the finger moves to
    ``q + s u`` (clipped to the joint limits) with the smallest ``s ∈ [0, max_step]`` rad
    (bisection) at which it is ``distance`` clear. Fingers farther than ``search`` stay.
    Leaves ``data`` at ``pose`` (after ``mj_forward``). Changes the model's object margins
    for a moment (``scene_contacts``): one scene per thread.
    """
    pose = np.asarray(pose, dtype=np.float64)
    q = pose[9:].copy()
    lo_q, hi_q = scene.model.jnt_range[_finger_joints(scene)].T
    out = q.copy()
    scene.reset(data, pose)
    contacts, _ = scene_contacts(scene, data, margin=search)
    for chain, mask in zip(finger_chains(scene), _finger_joint_masks(scene), strict=True):
        u = _retreat_direction(scene, data, contacts, chain, mask)
        if u is None:
            continue

        def moved(step: float, mask=mask, u=u) -> np.ndarray:
            return np.clip(q[mask] + step * u, lo_q[mask], hi_q[mask])

        def clear(step: float, chain=chain, mask=mask) -> float:
            data.qpos[scene.finger_qpos[mask]] = moved(step)
            mujoco.mj_kinematics(scene.model, data)
            c = finger_clearance(scene, data, chain, distance + 1e-3)
            data.qpos[scene.finger_qpos[mask]] = q[mask]
            return c

        lo, hi = 0.0, max_step
        if clear(hi) >= distance:
            for _ in range(iterations):
                mid = 0.5 * (lo + hi)
                lo, hi = (lo, mid) if clear(mid) >= distance else (mid, hi)
        out[mask] = moved(hi)
    mujoco.mj_forward(scene.model, data)
    return out


def _retreat_direction(scene: Scene, data, contacts, chain, mask) -> np.ndarray | None:
    """Unit joint direction ``(mask.sum(),)`` moving the finger's nearest contact point
    away from the object fastest (along MuJoCo's contact normal); ``None`` if the finger
    has no contact in ``contacts`` (found within the search margin)."""
    mine = [c for c in contacts if c.hand_body in set(chain.tolist())]
    if not mine:
        return None
    c = min(mine, key=lambda c: c.dist)
    m = scene.model
    jacp = np.zeros((3, m.nv))
    mujoco.mj_jac(m, data, jacp, None, c.pos, c.hand_body)
    a = c.normal @ jacp[:, scene.finger_dof[mask]]
    norm = float(np.linalg.norm(a))
    return None if norm < 1e-9 else -a / norm


def _start(scene, data, pose, config, res) -> np.ndarray | None:
    pose = np.asarray(pose, dtype=np.float64)
    if not np.isfinite(pose).all():
        res.reason, res.detail = "numerical_nan", "the pose has NaN/inf values"
        return None
    scene.reset(data, pose)
    if penetration_failure(scene, data, config.max_initial_penetration, res):
        return None
    return closing_targets(scene, data, config)


def _closing(scene: Scene, data, pose: np.ndarray, targets: np.ndarray, config: GraspConfig):
    """A step callback ramping the finger targets from the pose's joints to ``targets``
    over ``close_time`` (a step change kicks the object out of a fingertip grasp)."""
    q = np.clip(np.asarray(pose, dtype=np.float64)[9:], *scene.ctrl_range.T)
    n = max(1, int(round(config.close_time / scene.model.opt.timestep)))

    def before(k: int) -> None:
        if k < n:
            data.ctrl[scene.finger_ctrl] = q + (k + 1) / n * (targets - q)

    return before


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
            scene.reset(data, pose)
            close = _closing(scene, data, pose, targets, config)
            trouble = _steps(scene, data, int(round(config.settle_time / dt)), guard, close)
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
    targets = _start(scene, data, pose, config, res)
    if targets is not None:
        scene.reset(data, pose)
        close = _closing(scene, data, pose, targets, config)
        c0 = scene.object_center(data)
        wrist0 = data.mocap_pos[scene.mocap].copy()
        n_settle = int(round(config.settle_time / dt))
        n_lift = max(1, int(round(config.lift_height / config.lift_speed / dt)))
        n_hold = int(round(config.hold_time / dt))
        dz = config.lift_height / n_lift

        def move(k: int) -> None:
            close(k)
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
