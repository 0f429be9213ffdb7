"""Robust labels: each pose pushed in M worlds drawn from the gap's prior, not once.

    cfg = WorldsConfig(worlds=8, seed=0)
    worlds = label_worlds(cfg)                       # the M worlds every pose meets (paired)
    labels = world_labels(mesh, parts, poses, u, cfg, ValidateConfig())
    labels["p_success"]                              # (N,) fraction of the worlds

A world (``LabelWorld``) is what the robot does not know exactly about the object in front
of it: the physics (friction of object/table and hand, mass, centre of mass: a
``PhysicsDraw`` of ``physics``, kept standing by ``sim.reality.standing_draw``), where it
stands (the object displaced by up to ``noise_xy`` and turned by up to ``noise_yaw_deg``
while the hand moves as planned), and its shape (the mesh the pose was made for, scaled
per axis within ``scale``: the perceived mesh's error; a pose that starts inside the
larger object is backed off along the push until it clears it, as the hand would meet the
object earlier). The draws come from
``hash_seed("label-worlds", seed)`` alone, so every pose of every object meets the same M
worlds (paired labels), and no stream of ``dexnoma eval`` ever draws them. Each world is
the validation's own push trial (``sim/push.py``) in its own compiled, perturbed scene.

Labels: ``p_success`` ``(N,)`` and ``p_topple`` ``(N,)``, the fractions of the M worlds;
``world_success`` ``(N, M)`` and ``world_reason`` ``(N, M)``, the verdict in each (the
failure mix is their histogram). Get a Grip's y_PGS and GraspQP's "at least half" are both
read off ``p_success``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

from dexnoma.errors import ConfigError
from dexnoma.sim.reality import PhysicsDraw, PhysicsGap, draw_physics

BACKOFF_MARGIN = 0.002  # m: clearance of a pose backed out of a larger world's object


@dataclass(frozen=True)
class WorldsConfig:
    """``worlds`` (M) drawn from ``physics``, placement noise (m, degrees) and the
    per-axis ``scale`` range, seeded by ``seed``."""

    worlds: int = 8
    seed: int = 0
    physics: PhysicsGap = field(default_factory=PhysicsGap)
    noise_xy: float = 0.01
    noise_yaw_deg: float = 5.0
    scale: tuple[float, float] = (0.93, 1.07)

    def validate(self) -> None:
        if isinstance(self.worlds, bool) or not isinstance(self.worlds, int) or self.worlds < 1:
            raise ConfigError(f"--worlds must be an integer >= 1, got {self.worlds!r}")
        self.physics.validate()
        lo, hi = self.scale
        if not 0.5 <= lo <= hi <= 1.5:
            raise ConfigError("label worlds' scale range must satisfy 0.5 <= lo <= hi <= 1.5")
        if not (0 <= self.noise_xy <= 0.05 and 0 <= self.noise_yaw_deg <= 45):
            raise ConfigError("label worlds' placement noise must be in [0, 5 cm] and [0, 45°]")

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class LabelWorld:
    """One world: its physics, the object's offset ``(dx, dy, dyaw_rad)`` from where the
    pose expects it, and the per-axis scale ``(3,)`` of its shape."""

    physics: PhysicsDraw
    offset: tuple[float, float, float]
    scale: tuple[float, float, float]

    def to_dict(self) -> dict:
        return {
            "physics": self.physics.to_dict(),
            "offset": [round(float(v), 6) for v in self.offset],
            "scale": [round(float(v), 5) for v in self.scale],
        }


def label_worlds(config: WorldsConfig) -> list[LabelWorld]:
    """The ``config.worlds`` worlds, the same for every pose and object (the first M of a
    longer list are those of a shorter one)."""
    from dexnoma.eval.config import hash_seed

    rng = np.random.default_rng(hash_seed("label-worlds", config.seed))
    out = []
    for _ in range(config.worlds):
        physics = draw_physics(config.physics, rng)
        nx, ny, nyaw = rng.uniform(-1.0, 1.0, 3)
        s = rng.uniform(*config.scale, 3)
        offset = (
            config.noise_xy * nx,
            config.noise_xy * ny,
            math.radians(config.noise_yaw_deg * nyaw),
        )
        out.append(LabelWorld(physics, tuple(float(v) for v in offset), tuple(float(v) for v in s)))
    return out


def offset_poses(poses: np.ndarray, u_dir, offset) -> tuple[np.ndarray, np.ndarray]:
    """Poses ``(N, 9 + J)`` and the direction ``(3,)`` in the frame of an object displaced
    by ``offset (dx, dy, dyaw)``: the hand and the push stay where they were planned in
    the table frame, the object moved."""
    dx, dy, yaw = offset
    c, s = math.cos(yaw), math.sin(yaw)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    poses = np.array(poses, dtype=np.float64, copy=True)
    poses[:, :3] = (poses[:, :3] - [dx, dy, 0.0]) @ R  # R^T (t − t_off), row-wise
    poses[:, 3:6] = poses[:, 3:6] @ R
    poses[:, 6:9] = poses[:, 6:9] @ R
    u = np.asarray(u_dir, dtype=np.float64) @ R
    return poses, u


def world_scene(mesh, parts, world: LabelWorld, validate_config):
    """The validation scene of ``world``: the mesh scaled per axis, its physics drawn."""
    from dexnoma.objects.perceive import scale_axes
    from dexnoma.sim.reality import perturbed_scene
    from dexnoma.sim.scene import build_scene

    scaled = scale_axes(mesh, world.scale)
    scene = build_scene(
        scaled,
        [scale_axes(p, world.scale) for p in parts],
        validate_config.scene,
        hand=validate_config.hand,
    )
    return perturbed_scene(scene, world.physics)


def world_labels(
    mesh, parts, poses: np.ndarray, u_dir, config: WorldsConfig, validate_config,
    workers: int | None = None,
) -> dict[str, np.ndarray]:  # fmt: skip
    """The robust labels of the module docstring for push (or pull) ``poses (N, 9 + J)``
    along ``u_dir``."""
    from dexnoma.sim.push import push_trials

    config.validate()
    poses = np.asarray(poses, dtype=np.float64)
    worlds = label_worlds(config)
    success = np.zeros((len(poses), len(worlds)), dtype=bool)
    reason = np.empty((len(poses), len(worlds)), dtype="<U24")
    topple = np.zeros_like(success)
    for m, world in enumerate(worlds):
        scene = world_scene(mesh, parts, world, validate_config)
        moved, u = offset_poses(poses, u_dir, world.offset)
        results = push_trials(scene, moved, u, validate_config.push, workers)
        # a pose made for a smaller object starts inside this one: the hand meets the
        # object earlier along the push (backed off by the depth and BACKOFF_MARGIN);
        # where that is not enough (the fingers over its top) the failure stands
        inside = [i for i, r in enumerate(results) if r.reason == "penetration_object"]
        if inside:
            depth = np.array([results[i].initial_penetration_object for i in inside])
            back = moved[inside].copy()
            back[:, :3] -= (depth + BACKOFF_MARGIN)[:, None] * u[None, :]
            again = push_trials(scene, back, u, validate_config.push, workers)
            for i, r in zip(inside, again, strict=True):
                results[i] = r
        success[:, m] = [r.success for r in results]
        reason[:, m] = [r.reason for r in results]
        topple[:, m] = [r.toppled for r in results]
    return {
        "p_success": success.mean(axis=1),
        "p_topple": topple.mean(axis=1),
        "world_success": success,
        "world_reason": reason,
    }


def worlds_summary_of(labels: dict[str, np.ndarray], num_original: int) -> dict:
    """The originals' robust labels summed up: mean ``p_success``, how many succeed in at
    least half the worlds (GraspQP's rule), the failure mix over every (pose, world)."""
    p = labels["p_success"][:num_original]
    reasons = labels["world_reason"][:num_original]
    kinds, counts = np.unique(reasons[reasons != "ok"], return_counts=True)
    return {
        "num_poses": int(num_original),
        "worlds": int(reasons.shape[1]) if reasons.ndim == 2 else 0,
        "mean_p_success": float(p.mean()) if len(p) else 0.0,
        "robust": int((p >= 0.5).sum()),
        "always": int((p == 1.0).sum()),
        "failure_mix": {str(k): int(c) for k, c in zip(kinds, counts, strict=True)},
    }
