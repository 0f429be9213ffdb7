"""What every trial shares: the result record, the initial-penetration check and the
numerical-trouble checks (NaN, MuJoCo warnings, exploding velocities).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import mujoco
import numpy as np

from dexnoma.sim.scene import ROLE_HAND, ROLE_OBJECT, ROLE_TABLE, Scene

# Failure reasons (the ``reason`` label); a success has reason "ok".
REASONS = (
    "ok",
    "penetration_object",  # the pose starts > max_initial_penetration inside the object
    "penetration_table",  # ... or inside the table
    "numerical_nan",  # NaN/inf in the state
    "numerical_warning",  # a MuJoCo warning counter went up (bad qacc, contact buffer, ...)
    "numerical_velocity",  # a velocity above max_velocity (m/s or rad/s)
    "toppled",  # the object's up axis tilted more than topple_tilt_deg
    "rotated",  # the object turned more than max_rotation_deg (without toppling)
    "not_moved",  # the object's centre moved less than not_moved_distance
    "off_target",  # moved, but ended farther than success_distance from the target
    "dropped",  # grasp: the object left the hand
    "slipped",  # grasp: the object moved more than the grasp threshold
)

_WARNING_NAMES = {int(v): k for k, v in mujoco.mjtWarning.__members__.items() if k != "mjNWARNING"}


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
        counts = data.warning.number  # (mjNWARNING,), vectorised: the per-item loop is slow
        if counts.any():
            names = [_WARNING_NAMES.get(i, str(i)) for i, c in enumerate(counts.tolist()) if c]
            if any(n in ("mjWARN_BADQACC", "mjWARN_BADQPOS", "mjWARN_BADQVEL") for n in names):
                return "numerical_nan", "MuJoCo reset the state: " + ", ".join(names)
            return "numerical_warning", "MuJoCo warnings: " + ", ".join(names)
        if not (np.isfinite(data.qpos).all() and np.isfinite(data.qvel).all()):
            return "numerical_nan", "NaN/inf in the state"
        v = np.abs(data.qvel)
        if self._lin is None or self._lin.shape != v.shape:
            self._lin = np.zeros(v.shape, dtype=bool)
            if self.linear_dofs is not None:
                self._lin[self.linear_dofs] = True
        lin = self._lin
        vlin = float(v[lin].max()) if lin.any() else 0.0
        vang = float(v[~lin].max()) if (~lin).any() else 0.0
        if vlin > self.max_velocity:
            return "numerical_velocity", f"speed {vlin:.3g} m/s > {self.max_velocity:g}"
        if vang > self.max_angular_velocity:
            return "numerical_velocity", f"{vang:.3g} rad/s > {self.max_angular_velocity:g}"
        return None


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
