"""What every trial shares: the result record, the initial-penetration check and the
numerical-trouble checks (NaN, MuJoCo warnings, exploding velocities), on a live
``MjData`` (``NumericalGuard``) or on recorded roll-out states (``recorded_trouble``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass, field

import mujoco
import numpy as np

from dexnoma.sim.rollouts import warning_names
from dexnoma.sim.scene import ROLE_HAND, ROLE_OBJECT, ROLE_TABLE, Scene

# Failure reasons (the ``reason`` label); a success has reason "ok".
REASONS = (
    "ok",
    "penetration_object",  # the pose starts > max_initial_penetration inside the object
    "penetration_table",  # ... or inside the table
    "penetration_self",  # grasp (DexGraspBench): hand-hand contact deeper than 1 cm at the start
    "numerical_nan",  # NaN/inf in the state
    "numerical_warning",  # a MuJoCo warning counter went up (bad qacc, contact buffer, ...)
    "numerical_velocity",  # a velocity above max_velocity (m/s or rad/s)
    "toppled",  # the object's up axis tilted more than topple_tilt_deg
    "rotated",  # the object turned more than max_rotation_deg (without toppling)
    "not_moved",  # the object's centre moved less than not_moved_distance
    "off_target",  # moved, but ended farther than success_distance from the target
    "collision",  # arm execution: the arm hit anything, or the hand the table (safety stop)
    "dropped",  # grasp: the object left the hand
    "slipped",  # grasp: the object moved more than the grasp threshold
)

_BAD_STATE = ("mjWARN_BADQACC", "mjWARN_BADQPOS", "mjWARN_BADQVEL")  # MuJoCo reset the state


@dataclass
class TrialResult:
    """One simulated trial. Distances in m, angles in degrees, times in s."""

    success: bool
    reason: str
    final_object_pose: np.ndarray = field(default_factory=lambda: np.full(7, np.nan))
    distance_to_target: float = float("nan")
    displacement: float = float("nan")
    rotation_deg: float = float("nan")
    tilt_deg: float = float("nan")
    toppled: bool = False
    hand_table_contact: bool = False
    initial_penetration: float = 0.0
    initial_penetration_object: float = 0.0
    initial_penetration_table: float = 0.0
    num_hand_object_contacts: int = 0
    contact_fraction: float = 0.0
    sim_time: float = 0.0
    wall_time: float = 0.0
    steps: int = 0
    detail: str = ""

    def to_dict(self) -> dict:
        d = asdict(self)
        d["final_object_pose"] = np.asarray(self.final_object_pose).tolist()
        return d


def initial_penetration(scene: Scene, data: mujoco.MjData) -> tuple[float, float]:
    """Depths (m, ≥ 0) of the deepest hand–object and hand–table contact after
    ``mj_forward``, from MuJoCo's contact distances."""
    s = contact_summary(scene, data)
    return -s["min_dist_hand_object"], -s["min_dist_hand_table"]


def penetration_failure(
    scene: Scene, data: mujoco.MjData, limit: float, result: TrialResult
) -> bool:
    """Fill the initial-penetration fields; ``True`` (and the reason) if over ``limit``."""
    pen_obj, pen_table = initial_penetration(scene, data)
    result.initial_penetration_object = pen_obj
    result.initial_penetration_table = pen_table
    result.initial_penetration = max(pen_obj, pen_table)
    if pen_obj > limit or pen_table > limit:
        which = "object" if pen_obj >= pen_table else "table"
        result.success = False
        result.reason = f"penetration_{which}"
        result.detail = f"starts {1000 * max(pen_obj, pen_table):.1f} mm inside the {which}"
        return True
    return False


class NumericalGuard:
    """Checks a running trial for NaN, new MuJoCo warnings and exploding velocities."""

    def __init__(
        self, max_velocity: float, max_angular_velocity: float = 1000.0, linear_dofs=None
    ) -> None:
        self.max_velocity = max_velocity
        self.max_angular_velocity = max_angular_velocity
        self.linear_dofs = linear_dofs
        self._lin: np.ndarray | None = None

    def check(self, data: mujoco.MjData) -> tuple[str, str] | None:
        """``(reason, detail)`` on trouble, else ``None``."""
        trouble = warning_trouble(warning_names(data))
        if trouble is not None:
            return trouble
        if not (np.isfinite(data.qpos).all() and np.isfinite(data.qvel).all()):
            return "numerical_nan", "NaN/inf in the state"
        if self._lin is None or self._lin.shape != data.qvel.shape:
            self._lin = linear_mask(data.qvel.shape[0], self.linear_dofs)
        return _velocity_trouble(
            np.abs(data.qvel)[None], self._lin, self.max_velocity, self.max_angular_velocity
        )[1]


def linear_mask(nv: int, linear_dofs=None) -> np.ndarray:
    """``(nv,)`` True at the translational dofs."""
    lin = np.zeros(nv, dtype=bool)
    if linear_dofs is not None:
        lin[linear_dofs] = True
    return lin


def warning_trouble(names: Sequence[str]) -> tuple[str, str] | None:
    """The reason and detail for MuJoCo warnings ``names``; ``None`` when there are none."""
    if not names:
        return None
    if any(n in _BAD_STATE for n in names):
        return "numerical_nan", "MuJoCo reset the state: " + ", ".join(names)
    return "numerical_warning", "MuJoCo warnings: " + ", ".join(names)


def _velocity_trouble(speed: np.ndarray, lin: np.ndarray, max_v: float, max_w: float):
    """First row of ``speed (K, nv)`` (absolute qvel) over a limit: ``(row, (reason,
    detail))``, or ``(K, None)``."""
    vlin = speed[:, lin].max(axis=1) if lin.any() else np.zeros(len(speed))
    vang = speed[:, ~lin].max(axis=1) if (~lin).any() else np.zeros(len(speed))
    bad = np.flatnonzero((vlin > max_v) | (vang > max_w))
    if not len(bad):
        return len(speed), None
    k = int(bad[0])
    if vlin[k] > max_v:
        return k, ("numerical_velocity", f"speed {vlin[k]:.3g} m/s > {max_v:g}")
    return k, ("numerical_velocity", f"{vang[k]:.3g} rad/s > {max_w:g}")


def recorded_trouble(
    qpos: np.ndarray,
    qvel: np.ndarray,
    warned_from: int,
    warnings: Sequence[str],
    guard: NumericalGuard,
) -> tuple[int, tuple[str, str] | None]:
    """What ``guard.check`` would have said at a sequence of checks, from the recorded
    ``qpos (K, nq)`` and ``qvel (K, nv)`` at those checks; the ``warnings`` count from check
    ``warned_from`` on. Returns ``(first failing check, (reason, detail))`` or ``(K, None)``;
    at one check warnings come first, then NaN/inf, then speed (``check``'s order)."""
    k_max = len(qpos)
    warn = warning_trouble(warnings)
    k_warn = min(warned_from, k_max) if warn is not None else k_max
    finite = np.isfinite(qpos).all(axis=1) & np.isfinite(qvel).all(axis=1)
    bad = np.flatnonzero(~finite)
    k_nan = int(bad[0]) if len(bad) else k_max
    lin = linear_mask(qvel.shape[1], guard.linear_dofs)
    with np.errstate(invalid="ignore"):
        k_vel, vel = _velocity_trouble(
            np.abs(qvel[:k_nan]), lin, guard.max_velocity, guard.max_angular_velocity
        )
    first = min(k_warn, k_nan, k_vel)
    if first == k_max:
        return k_max, None
    if first == k_warn:
        return first, warn
    if first == k_nan:
        return first, ("numerical_nan", "NaN/inf in the state")
    return first, vel


def push_outcome(
    tilt: float,
    rotation: float,
    distance: float,
    displacement: float,
    *,
    topple_tilt_deg: float,
    max_rotation_deg: float,
    success_distance: float,
    not_moved_distance: float = 0.02,
) -> str:
    """The paper's push verdict (§III-A), first that applies: ``toppled`` (tilt, degrees),
    ``rotated``, then ``not_moved`` / ``off_target`` (xy distance of the centre to the
    target and its displacement, m), else ``ok``."""
    if tilt > topple_tilt_deg:
        return "toppled"
    if rotation > max_rotation_deg:
        return "rotated"
    if distance > success_distance:
        return "not_moved" if displacement < not_moved_distance else "off_target"
    return "ok"


def quat_angle_deg(q0: np.ndarray, q1: np.ndarray) -> float:
    """Angle (degrees) of the relative rotation between two wxyz quaternions."""
    q0 = q0 / np.linalg.norm(q0)
    q1 = q1 / np.linalg.norm(q1)
    c = min(1.0, abs(float(np.dot(q0, q1))))
    return float(np.degrees(2.0 * np.arccos(c)))


def tilt_deg(quat: np.ndarray) -> float:
    """Angle (degrees) between the body's z axis and world z for a wxyz quaternion."""
    mat = np.empty(9)
    mujoco.mju_quat2Mat(mat, quat / np.linalg.norm(quat))
    return float(np.degrees(np.arccos(np.clip(mat[8], -1.0, 1.0))))


def contact_summary(scene: Scene, data: mujoco.MjData) -> dict[str, float]:
    """Active contacts by pair kind: counts and the most negative distance (m)."""
    n = data.ncon
    out = {
        "hand_object": 0,
        "hand_table": 0,
        "min_dist_hand_object": 0.0,
        "min_dist_hand_table": 0.0,
    }
    if n == 0:
        return out
    geom = data.contact.geom[:n]
    dist = data.contact.dist[:n]
    r1, r2 = scene.geom_role[geom[:, 0]], scene.geom_role[geom[:, 1]]
    hand = (r1 == ROLE_HAND) | (r2 == ROLE_HAND)
    ho = hand & ((r1 == ROLE_OBJECT) | (r2 == ROLE_OBJECT))
    ht = hand & ((r1 == ROLE_TABLE) | (r2 == ROLE_TABLE))
    out["hand_object"] = int(ho.sum())
    out["hand_table"] = int(ht.sum())
    if ho.any():
        out["min_dist_hand_object"] = float(min(0.0, dist[ho].min()))
    if ht.any():
        out["min_dist_hand_table"] = float(min(0.0, dist[ht].min()))
    return out
