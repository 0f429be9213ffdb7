"""Plan one candidate hand pose with the arm: IK, Cartesian segments, OMPL approach.

    planner = CandidatePlanner(mesh, parts, placement, ArmConfig(), PlanConfig())
    plan = planner.plan(pose_obj, u_world)        # CandidatePlan: feasible or its reason

Segments of a feasible plan (arm joints ``(K, 7)``, hand joints fixed at the pose's):

1. ``approach``: home → the approach pose, an OMPL joint-space path free of all contact;
2. ``descend``: a straight Cartesian line from the approach pose (``approach_back``
   behind the pre-contact pose along ``-u_dir`` and ``approach_up`` above it) to the
   pre-contact pose H; no hand–object contact except on its last ``contact_zone`` metres;
3. ``push``: H translated ``push_distance`` along ``u_dir`` (one waypoint per
   ``push_step``); hand–object contact allowed, arm and hand–table contact not;
4. ``retract``: back along ``-u_dir`` by ``retract_back``, then up by ``retract_up``, so
   the next approach starts clear of the object (dropped, not fatal, if it cannot be
   planned).

Checks run cheapest first; the first that fails names the reason (``REASONS``).
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field

import numpy as np

from dexnoma.planning.collision import CollisionChecker
from dexnoma.planning.ik import ArmIK, IKConfig
from dexnoma.planning.motion import MotionConfig, plan_joint_motion
from dexnoma.planning.ompl_query import query_seed
from dexnoma.planning.robot import ArmConfig, build_arm_scene
from dexnoma.planning.world import ObjectPlacement, table_direction, world_palm_pose
from dexnoma.sim.scene import SceneConfig

REASONS = (
    "ok",
    "out_of_reach",  # the flange is farther from the shoulder than the arm can reach
    "ik_failed",  # no joint solution for the pre-contact pose
    "pre_contact_collision",  # the arm or hand hits the table/object at H
    "push_ik_failed",  # a waypoint of the 20 cm push has no continuous IK solution
    "push_collision",  # the arm, or the hand with the table, collides during the push
    "approach_ik_failed",  # no IK for the approach pose or the descent line
    "descend_collision",  # the descent to H hits the object or the table
    "no_approach_path",  # OMPL found no collision-free path from home
)

SHOULDER_HEIGHT = 0.333  # Panda joint 2 above the base (m)
REACH = 0.855  # Panda reach from the shoulder to the flange (m)


@dataclass(frozen=True)
class PlanConfig:
    """Planning parameters (m, rad). ``max_joint_step``: largest joint change between two
    push waypoints before the IK solution counts as discontinuous. ``tolerance``: contact
    depth that counts as a collision; ``pre_contact_penetration``: the hand may be this
    deep in the object at H (the model's poses touch the surface; deeper is a collision)."""

    push_distance: float = 0.2
    push_step: float = 0.01
    approach_back: float = 0.05
    approach_up: float = 0.05
    descend_step: float = 0.01
    contact_zone: float = 0.01
    retract_back: float = 0.05
    retract_up: float = 0.15
    max_joint_step: float = 0.3
    tolerance: float = 1e-3
    pre_contact_penetration: float = 5e-3
    ik: IKConfig = field(default_factory=IKConfig)
    motion: MotionConfig = field(default_factory=MotionConfig)

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class CandidatePlan:
    """The plan of one pose; arm segments ``(K, 7)`` are empty when infeasible."""

    feasible: bool
    reason: str
    q_hand: np.ndarray
    T_world_palm: np.ndarray
    u_world: np.ndarray
    detail: str = ""
    approach: np.ndarray = field(default_factory=lambda: np.zeros((0, 7)))
    descend: np.ndarray = field(default_factory=lambda: np.zeros((0, 7)))
    push: np.ndarray = field(default_factory=lambda: np.zeros((0, 7)))
    retract: np.ndarray = field(default_factory=lambda: np.zeros((0, 7)))
    seconds: float = 0.0
    search_checks: int = 0  # validity checks the approach search spent (its work budget)
    time_capped: bool = False  # the approach search hit its safety-net time cap

    def segments(self) -> list[tuple[str, np.ndarray]]:
        return [
            ("approach", self.approach),
            ("descend", self.descend),
            ("push", self.push),
            ("retract", self.retract),
        ]


def plans_digest(plans: list[CandidatePlan]) -> str:
    """A 16-hex-digit fingerprint of plans: each one's reason and its joint waypoints
    (float64 bytes), so two runs can show they planned exactly the same."""
    import hashlib

    h = hashlib.blake2b(digest_size=8)
    for p in plans:
        h.update(p.reason.encode() + b"\0")
        for _, seg in p.segments():
            a = np.ascontiguousarray(seg, dtype=np.float64)
            h.update(len(a).to_bytes(4, "little") + a.tobytes())
    return h.hexdigest()


def palm_line(T0: np.ndarray, offset: np.ndarray, step: float) -> np.ndarray:
    """Poses ``(K, 4, 4)`` from just after ``T0`` to ``T0`` shifted by ``offset`` (world)."""
    n = max(1, int(np.ceil(np.linalg.norm(offset) / step)))
    out = np.repeat(T0[None], n, axis=0)
    out[:, :3, 3] += np.linspace(1.0 / n, 1.0, n)[:, None] * offset
    return out


class CandidatePlanner:
    """Plans candidates for one object placement (holds MuJoCo and mink state: one per
    thread or process)."""

    def __init__(
        self,
        mesh,
        parts,
        placement: ObjectPlacement,
        arm: ArmConfig | None = None,
        config: PlanConfig | None = None,
        scene_config: SceneConfig | None = None,
    ):
        self.arm = ArmConfig() if arm is None else arm
        self.config = PlanConfig() if config is None else config
        self.placement = placement
        self.scene = build_arm_scene(mesh, parts, self.arm, scene_config)
        self.ik = ArmIK(self.arm, self.config.ik)
        self.checker = CollisionChecker(self.scene, placement.qpos(), self.config.tolerance)
        base = self.arm.T_world_base()
        self.shoulder = base[:3, 3] + base[:3, 2] * SHOULDER_HEIGHT
        self.T_palm_flange = np.linalg.inv(self.arm.T_flange_palm())

    def set_placement(self, placement: ObjectPlacement) -> None:
        """Plan for the object at ``placement`` from now on."""
        self.placement = placement
        self.checker.set_object(placement.qpos())

    def plan(
        self,
        pose_obj: np.ndarray,
        u_world,
        q_start: np.ndarray | None = None,
        seed: int = 0,
    ) -> CandidatePlan:
        """Plan ``pose_obj (9 + J,)`` (object frame) for a push along ``u_world``; the
        approach starts at ``q_start (7,)`` (default the home configuration).

        The plan is a function of ``seed`` and the query alone (the pose, the direction,
        the start joints and the placement): OMPL is seeded from their hash, so the same
        candidate gets the same plan whatever was planned before it."""
        t0 = time.perf_counter()
        u = table_direction(u_world)
        T_pre = world_palm_pose(pose_obj, self.placement)
        plan = CandidatePlan(False, "ok", np.asarray(pose_obj[9:], float), T_pre, u)
        q_start = self.ik.home if q_start is None else np.asarray(q_start, dtype=np.float64)
        ompl_seed = query_seed(seed, pose_obj, u, q_start, self.placement.qpos())
        try:
            self._plan(plan, q_start, ompl_seed)
        finally:
            plan.seconds = time.perf_counter() - t0
        return plan

    def _fail(self, plan: CandidatePlan, reason: str, detail: str = "") -> None:
        plan.feasible, plan.reason, plan.detail = False, reason, detail

    def _retract(self, T_pre: np.ndarray, u: np.ndarray, q_end: np.ndarray) -> np.ndarray:
        """Joint waypoints ``(K, 7)`` backing off and lifting after the push (or empty)."""
        c, ik = self.config, self.ik
        T = T_pre.copy()
        T[:3, 3] += c.push_distance * u
        back = palm_line(T, -c.retract_back * u, c.descend_step)
        up = palm_line(back[-1], np.array([0.0, 0.0, c.retract_up]), c.descend_step)
        path, ok = ik.solve_path(np.concatenate([back, up]), q_end)
        if not ok or self.checker.first_collision(path, hand_object=np.inf) is not None:
            return np.zeros((0, 7))
        return path

    def _plan(self, plan: CandidatePlan, q_start: np.ndarray, ompl_seed: int) -> None:
        c, ik, checker = self.config, self.ik, self.checker
        T_pre, u = plan.T_world_palm, plan.u_world
        flange = (T_pre @ self.T_palm_flange)[:3, 3]
        reach = float(np.linalg.norm(flange - self.shoulder))
        if reach > REACH:
            return self._fail(plan, "out_of_reach", f"flange {reach:.3f} m from the shoulder")
        checker.set_hand(plan.q_hand)
        q_pre, ok = ik.solve(T_pre)
        if not ok:
            return self._fail(plan, "ik_failed")
        hit = checker.collides(q_pre, hand_object=c.pre_contact_penetration)
        if hit is not None:
            return self._fail(plan, "pre_contact_collision", hit)
        push, ok = ik.solve_path(palm_line(T_pre, c.push_distance * u, c.push_step), q_pre)
        if not ok:
            return self._fail(plan, "push_ik_failed", f"waypoint {len(push)}")
        steps = np.abs(np.diff(np.vstack([q_pre, push]), axis=0)).max(axis=1)
        if steps.max() > c.max_joint_step:
            return self._fail(plan, "push_ik_failed", f"joint jump {steps.max():.2f} rad")
        hit = checker.first_collision(push, hand_object=np.inf)  # the push is the contact
        if hit is not None:
            return self._fail(plan, "push_collision", f"{hit[1]} at waypoint {hit[0]}")
        # approach pose: back along -u and up; the descent is solved from H outwards
        offset = -c.approach_back * u + np.array([0.0, 0.0, c.approach_up])
        back, ok = ik.solve_path(palm_line(T_pre, offset, c.descend_step), q_pre)
        if not ok:
            return self._fail(plan, "approach_ik_failed")
        descend = np.vstack([back[::-1][1:], q_pre[None]])
        # no hand–object contact before the last contact_zone metres of the descent
        split = max(0, len(descend) - int(np.floor(c.contact_zone / c.descend_step + 1e-9)))
        hit = checker.first_collision(descend[:split]) or checker.first_collision(
            descend[split:], hand_object=np.inf
        )
        if hit is not None:
            return self._fail(plan, "descend_collision", hit[1])
        motion = plan_joint_motion(
            checker, q_start, back[-1], ik.lower, ik.upper, c.motion, seed=ompl_seed
        )
        plan.search_checks, plan.time_capped = motion.search_checks, motion.time_capped
        if motion.path is None:
            detail = "time cap reached" if motion.time_capped else f"{motion.search_checks} checks"
            return self._fail(plan, "no_approach_path", detail)
        plan.approach, plan.descend, plan.push = motion.path, descend, push
        plan.retract = self._retract(T_pre, u, push[-1])
        plan.feasible, plan.reason = True, "ok"
