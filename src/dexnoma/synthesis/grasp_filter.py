"""Which synthesised grasps will hold: a kinematic filter before any physics test.

    scores = grasp_scores(mesh, parts, poses)          # {name: (n,)}
    keep = scores["predicted_hold"]

A grasp is predicted to hold when its squeeze can balance on the object with at least
``min_squeeze_force`` of normal force (``sim/squeeze.py``: an LP over the grasp's MuJoCo
contacts, friction pyramids and the servos' torques) and its joints are within the hand's
limits to ``max_joint_violation`` (the optimiser's E_joints is a penalty: annealed grasps
end up to 1 rad out, a configuration the hand cannot take). No dynamics run, so the filter
reads no test's outcome. Measured on 736 grasps of 23 scans (``docs/sim.md``, "A squeeze
filter"): it keeps 16 %, and 59 % of those pass DexGraspBench's test against 15 % of all.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, replace

import numpy as np
import trimesh

from dexnoma.errors import ConfigError
from dexnoma.sim.dexgraspbench import DexGraspBenchConfig, build_dgb_scene
from dexnoma.sim.grasp import _finger_joints
from dexnoma.sim.squeeze import SqueezeConfig, plan_squeeze


@dataclass(frozen=True)
class GraspFilterConfig:
    """Attributes:
    min_squeeze_force: the least planned total normal force (N) of a kept grasp.
    max_joint_violation: the most a kept grasp's joints may be outside their limits (rad).
    squeeze: the plan's settings (``grasp_scores`` sets its ``kp`` to the test's servos').
    """

    min_squeeze_force: float = 30.0
    max_joint_violation: float = 0.01
    squeeze: SqueezeConfig = field(default_factory=SqueezeConfig)

    def validate(self) -> None:
        if self.min_squeeze_force < 0 or self.max_joint_violation < 0:
            raise ConfigError("min_squeeze_force and max_joint_violation must be >= 0")
        self.squeeze.validate()

    def to_dict(self) -> dict:
        return asdict(self)


def predicts_hold(
    force: np.ndarray, violation: np.ndarray, config: GraspFilterConfig | None = None
) -> np.ndarray:
    """The filter's rule, ``(n,)`` bool: a planned squeeze ``force (n,)`` (N) of at least
    ``min_squeeze_force`` (and above 0: no plan, no hold) and a ``violation (n,)`` (rad) of
    at most ``max_joint_violation``."""
    config = GraspFilterConfig() if config is None else config
    return (np.asarray(force) >= max(config.min_squeeze_force, 1e-9)) & (
        np.asarray(violation) <= config.max_joint_violation
    )


def grasp_scores(
    mesh: trimesh.Trimesh,
    parts: Sequence[trimesh.Trimesh],
    poses: np.ndarray,
    hand: str = "allegro",
    config: GraspFilterConfig | None = None,
    dgb: DexGraspBenchConfig | None = None,
) -> dict[str, np.ndarray]:
    """Per grasp of ``poses (n, D)`` (object frame, ``parts`` the object's convex parts):

    - ``squeeze_force (n,)``: the planned total normal force (N), 0 without a plan;
    - ``squeeze_min_finger_force (n,)``: the weakest finger in contact's share (N), 0 without;
    - ``joint_violation (n,)``: the largest distance of a joint outside its limits (rad);
    - ``predicted_hold (n,)`` bool: both within the config's bounds.

    ``dgb``: the DexGraspBench settings of the test the scores predict (default its own);
    the plan's servo stiffness is theirs (``finger_kp``). A pose with a non-finite value
    has no plan (and an infinite joint violation).
    """
    config = GraspFilterConfig() if config is None else config
    config.validate()
    dgb = DexGraspBenchConfig() if dgb is None else dgb
    squeeze = replace(config.squeeze, kp=dgb.finger_kp)
    poses = np.asarray(poses, dtype=np.float64)
    if poses.ndim != 2:
        raise ConfigError(f"poses must be (n, D), got shape {poses.shape}")
    scene = build_dgb_scene(mesh, parts, dgb, hand=hand)
    if poses.shape[1] != 9 + len(scene.finger_qpos):
        raise ConfigError(
            f"poses have {poses.shape[1]} values; the {hand} hand's are "
            f"{9 + len(scene.finger_qpos)}"
        )
    data = scene.make_data()
    lo, hi = scene.model.jnt_range[_finger_joints(scene)].T
    force = np.zeros(len(poses))
    weakest = np.zeros(len(poses))
    finite = np.isfinite(poses).all(axis=1)
    for i in np.flatnonzero(finite):
        plan = plan_squeeze(scene, data, poses[i], squeeze)
        if plan is not None:
            force[i], weakest[i] = plan.normal_force, plan.min_finger_force
    violation = np.maximum(0.0, np.maximum(lo - poses[:, 9:], poses[:, 9:] - hi).max(axis=1))
    violation[~finite] = np.inf
    return {
        "squeeze_force": force,
        "squeeze_min_finger_force": weakest,
        "joint_violation": violation,
        "predicted_hold": predicts_hold(force, violation, config),
    }
