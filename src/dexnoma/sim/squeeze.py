"""Can the grasp's squeeze balance on the object? The contact forces planned by an LP.

    plan = plan_squeeze(scene, data, grasp_pose)       # SqueezePlan, or None

DexGraspBench squeezes to ``2 q_grasp − q_pre`` with position servos of stiffness ``kp``:
held at the grasp, the joints push with torques ``τ ≈ kp (q_squeeze − q_grasp)``, and the
object stays only if the contact forces those torques make can sum to zero on it. Most of
our failing grasps fail there: the squeeze alone pushes the object out (``docs/sim.md``).
This module asks the question kinematically, as BODex's contact-force energy does: at the
grasp's MuJoCo contacts (within ``contact_distance``; ``p_i`` on the hand, ``n_i`` into the
object), find forces ``f_i`` in ``edges``-sided friction pyramids of coefficient
``friction`` that

- balance on the object: ``Σ f_i = 0`` and ``Σ (p_i − c) × f_i = 0`` (no load);
- need joint torques ``τ = Σ J_iᵀ f_i`` (``J_i (3, J)``: the contact point's Jacobian in the
  finger joints; palm contacts need none, they only react) with ``|τ / kp|`` at most
  ``max_joint_step`` per joint and ``q_grasp ± τ / kp`` inside the control and joint ranges
  (a squeeze the servos can command from a pre-grasp the joints can take);
- push as hard as possible (``objective``).

A linear programme (scipy's HiGHS) per grasp, a few milliseconds with the contact search.
No dynamics run: the plan reads the grasp's geometry only, so it may select grasps before a
physics test without reading that test's outcome. Its total force is a grasp quality: of
224 synthesised grasps, 3 % of those without a plan passed DexGraspBench's test and 60 % of
those with one (``synthesis/grasp_filter.py``, ``docs/sim.md``). (Squeezing *along* the
planned torques, a pre-grasp ``q_grasp − τ / kp``, measured no better than the test's own
per-finger retreat, so the plan only predicts.)
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import mujoco
import numpy as np
from scipy.optimize import linprog

from dexnoma.errors import ConfigError
from dexnoma.sim.grasp import _finger_joints, finger_chains, scene_contacts
from dexnoma.sim.scene import Scene


@dataclass(frozen=True)
class SqueezeConfig:
    """Attributes:
    kp: the servos' stiffness (N·m/rad) the test squeezes with (DexGraspBench: 5).
    contact_distance: hand–object contacts nearer than this count (m).
    friction: μ of the planned pyramids (below the test's 0.6 for margin).
    edges: sides of each friction pyramid.
    max_joint_step: the largest ``|q_grasp − q_pre|`` of a joint (rad).
    objective: ``"total"`` (the largest total normal force of the finger contacts) or
        ``"min_finger"`` (the largest smallest per-finger normal force over the fingers
        in contact, ties broken by the total).
    min_force: a plan pushing less than this in total (N) is no plan (``None``); only that
        (the grasp filter's threshold on the same force is ``GraspFilterConfig``'s).
    """

    kp: float = 5.0
    contact_distance: float = 0.004
    friction: float = 0.5
    edges: int = 8
    max_joint_step: float = 0.2
    objective: str = "total"
    min_force: float = 0.5

    def validate(self) -> None:
        if self.kp <= 0 or self.friction <= 0 or self.max_joint_step <= 0:
            raise ConfigError("kp, friction and max_joint_step must be positive")
        if self.edges < 3:
            raise ConfigError(f"edges must be >= 3, got {self.edges}")
        if self.contact_distance <= 0 or self.min_force < 0:
            raise ConfigError("contact_distance must be positive and min_force >= 0")
        if self.objective not in ("total", "min_finger"):
            raise ConfigError(f"objective must be 'total' or 'min_finger', got {self.objective!r}")

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class SqueezePlan:
    """The planned squeeze: ``forces (m, 3)`` on the object at ``points (m, 3)`` (world),
    ``finger (m,)`` (index into the hand's fingers, −1 for the palm), ``torques (J,)``
    (N·m), ``normal_force`` (N, total) and ``min_finger_force`` (N, over fingers in
    contact)."""

    points: np.ndarray
    forces: np.ndarray
    finger: np.ndarray
    torques: np.ndarray
    normal_force: float
    min_finger_force: float


def _pyramid(normal: np.ndarray, mu: float, edges: int) -> np.ndarray:
    """``(edges, 3)`` unit edge directions of the friction pyramid around ``normal``."""
    n = normal / np.linalg.norm(normal)
    a = np.array([1.0, 0, 0]) if abs(n[0]) < 0.9 else np.array([0, 1.0, 0])
    t1 = np.cross(n, a)
    t1 /= np.linalg.norm(t1)
    t2 = np.cross(n, t1)
    th = 2 * np.pi * np.arange(edges) / edges
    e = n + mu * (np.cos(th)[:, None] * t1 + np.sin(th)[:, None] * t2)
    return e / np.linalg.norm(e, axis=1, keepdims=True)


def plan_squeeze(
    scene: Scene, data: mujoco.MjData, pose: np.ndarray, config: SqueezeConfig | None = None
) -> SqueezePlan | None:
    """The squeeze plan of grasp ``pose (D,)`` (module docstring), ``None`` without one:
    fewer than two contacts, none on a finger (palm only), no balanced forces, an
    unbounded programme (forces that need no joint torque, e.g. along a straight finger,
    opposing each other), or less than ``min_force``. Leaves ``data`` at ``pose``. Changes
    the object's margins for a moment: one scene per thread.

    What it bounds is the force the servos can *sustain* within ``max_joint_step``: a
    contact force that needs no joint torque costs nothing, so near a singular finger the
    planned force can exceed what the squeeze would press with."""
    config = SqueezeConfig() if config is None else config
    config.validate()
    pose = np.asarray(pose, dtype=np.float64)
    if pose.ndim != 1 or not np.isfinite(pose).all():
        raise ConfigError("plan_squeeze needs one finite pose (D,)")
    m = scene.model
    scene.reset(data, pose)
    contacts, _ = scene_contacts(scene, data, margin=config.contact_distance)
    contacts = [c for c in contacts if c.dist < config.contact_distance]
    if len(contacts) < 2:
        return None
    chains = [set(ch.tolist()) for ch in finger_chains(scene)]
    centre = scene.object_center(data)
    scale = float(max(np.linalg.norm(c.pos - centre) for c in contacts)) + 1e-6
    nj = len(scene.finger_dof)
    edges = np.stack([_pyramid(c.normal, config.friction, config.edges) for c in contacts])
    cols, jac_t = [], []  # per contact: (6, E) object wrench, (J, E) joint torques per edge
    jacp = np.zeros((3, m.nv))
    for c, e in zip(contacts, edges, strict=True):
        r = (c.pos - centre) / scale
        cols.append(np.vstack([e.T, np.cross(r, e).T]))
        mujoco.mj_jac(m, data, jacp, None, c.pos, c.hand_body)
        jac_t.append(jacp[:, scene.finger_dof].T @ e.T)
    # the finger each contact is on (an index into the hand's tips), −1 for the palm
    finger = np.array(
        [next((k for k, ch in enumerate(chains) if c.hand_body in ch), -1) for c in contacts],
        dtype=np.int64,
    )
    ne = config.edges
    nv = len(contacts) * ne
    a_eq = np.hstack(cols)  # (6, nv)
    tau = np.hstack(jac_t) / config.kp  # (J, nv): Δq per unit edge force
    q = pose[9:]
    lo_j, hi_j = m.jnt_range[_finger_joints(scene)].T
    lo_c, hi_c = scene.ctrl_range.T
    step = config.max_joint_step
    ub = np.maximum(0.0, np.minimum.reduce([np.full(nj, step), hi_c - q, q - lo_j]))
    lb = np.minimum(0.0, np.maximum.reduce([np.full(nj, -step), lo_c - q, q - hi_j]))
    cn = 1.0 / np.sqrt(1.0 + config.friction**2)  # each edge's normal component
    fingers_in = sorted({int(f) for f in finger if f >= 0})
    if not fingers_in:
        return None
    # variables: λ (nv,), t (1,)
    a_ub = [np.hstack([tau, np.zeros((nj, 1))]), np.hstack([-tau, np.zeros((nj, 1))])]
    b_ub = [ub, -lb]
    cost = np.zeros(nv + 1)
    owner = np.repeat(finger, ne)
    # the palm's contacts only react: bounded so that the LP stays bounded
    bounds = [(0, None) if o >= 0 else (0, 1e3) for o in owner]
    if config.objective == "total":
        cost[:nv] = -cn * (owner >= 0)
        bounds.append((0, 0))
    else:
        for f in fingers_in:  # t − Σ_{i ∈ f} cn λ_i ≤ 0
            row = np.zeros(nv + 1)
            row[:nv] = -cn * (owner == f)
            row[nv] = 1.0
            a_ub.append(row[None])
            b_ub.append(np.zeros(1))
        cost[nv] = -1.0
        cost[:nv] = -1e-3 * cn * (owner >= 0)
        bounds.append((0, None))
    res = linprog(
        cost,
        A_ub=np.vstack(a_ub),
        b_ub=np.concatenate(b_ub),
        A_eq=np.hstack([a_eq, np.zeros((6, 1))]),
        b_eq=np.zeros(6),
        bounds=bounds,
        method="highs",
    )
    if res.status != 0:
        return None
    lam = res.x[:nv].reshape(len(contacts), ne)
    forces = np.einsum("ie,iek->ik", lam, edges)
    torques = config.kp * (tau @ res.x[:nv])
    per_finger = [cn * lam[finger == f].sum() for f in fingers_in]
    total = float(cn * lam[finger >= 0].sum())
    if total < config.min_force:
        return None
    return SqueezePlan(
        points=np.array([c.pos for c in contacts]),
        forces=forces,
        finger=finger,
        torques=torques,
        normal_force=total,
        min_finger_force=float(min(per_finger)),
    )
