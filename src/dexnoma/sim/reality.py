"""The reality gap: the world that executes differs from the world that plans and ranks.

    gap = RealityGap()                                   # mode "gap"; "wide", "nominal" (none)
    draw = draw_physics(gap.physics, rng)                # one trial's world, PhysicsDraw
    real = perturbed_scene(scene, draw)                  # a Scene with a perturbed MjModel copy

A draw scales the sliding, torsional and rolling friction of the object and table geoms by
``friction_object`` and of the hand geoms by ``friction_hand`` (MuJoCo takes the larger
coefficient of a contact pair: object–table is the scaled 0.5, hand–object the hand's),
the object's mass and inertia by ``mass``, and shifts its centre of mass by ``com_shift``
(x, y of the object frame, i.e. in the table plane for the upright object), at most so far
that the object still stands: ``standing_draw`` keeps the shifted centre of mass at least
``STANDING_MARGIN`` inside the footprint the object rests on (a real object with an
off-centre mass stood on the table before the robot came; a draw that tipped it over by
itself would fail every method: ``benchmarks/gap_at_rest.py``). The scene's
``MjModel`` is copied, never changed in place; ``mj_setConst`` refreshes the constants.
Ranges and where they come from: ``docs/eval.md`` ("Reality gap"). The perceived mesh
(sampling, planning and ranking on a degraded copy) is ``dexnoma.objects.perceive``.
"""

from __future__ import annotations

import copy
from dataclasses import asdict, dataclass, field, replace

import mujoco
import numpy as np

from dexnoma.errors import ConfigError
from dexnoma.objects.perceive import PerceptionConfig
from dexnoma.sim.scene import ROLE_HAND, ROLE_OBJECT, ROLE_TABLE, Scene

REALITY_MODES = ("gap", "wide", "nominal")


@dataclass(frozen=True)
class PhysicsGap:
    """Ranges of one trial's physics draw (factors uniform in ``[lo, hi]``; ``com_xy`` m:
    uniform in ``±com_xy`` on x and y)."""

    friction_object: tuple[float, float] = (0.6, 1.4)
    friction_hand: tuple[float, float] = (0.6, 1.4)
    mass: tuple[float, float] = (0.5, 2.0)
    com_xy: float = 0.015

    def validate(self) -> None:
        for name in ("friction_object", "friction_hand", "mass"):
            lo, hi = getattr(self, name)
            if not 0.0 < lo <= hi <= 10.0:
                raise ConfigError(f"reality gap {name} range must satisfy 0 < lo <= hi <= 10")
        if not 0.0 <= self.com_xy <= 0.05:
            raise ConfigError(f"reality gap com_xy must be in [0, 0.05] m, got {self.com_xy}")


# a gap wider than the one the rankers assume (their prior is PhysicsGap()): issue 29
WIDE_PHYSICS = PhysicsGap(friction_object=(0.4, 1.6), friction_hand=(0.4, 1.6), mass=(0.3, 3.0))


@dataclass(frozen=True)
class RealityGap:
    """``mode="gap"``: every trial executes in a world drawn from ``physics`` on the true
    mesh, while sampling, planning and ranking see ``perception``'s degraded mesh;
    ``mode="wide"``: the same with ``WIDE_PHYSICS`` (friction × U[0.4, 1.6], mass ×
    U[0.3, 3]), wider than the rankers' prior; ``mode="nominal"``: no gap (the placement
    noise of the protocol applies in both)."""

    mode: str = "gap"
    physics: PhysicsGap = field(default_factory=PhysicsGap)
    perception: PerceptionConfig = field(default_factory=PerceptionConfig)

    @property
    def enabled(self) -> bool:
        return self.mode != "nominal"

    @staticmethod
    def from_mode(mode: str) -> RealityGap:
        if mode not in REALITY_MODES:
            raise ConfigError(f"--reality {mode!r}: use {', '.join(REALITY_MODES)}")
        if mode == "wide":
            return RealityGap(mode=mode, physics=WIDE_PHYSICS)
        return RealityGap(mode=mode)

    def validate(self) -> None:
        if self.mode not in REALITY_MODES:
            raise ConfigError(f"--reality {self.mode!r}: use {', '.join(REALITY_MODES)}")
        self.physics.validate()
        self.perception.validate()

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class PhysicsDraw:
    """One world: friction factors (object/table, hand), mass factor, CoM shift (m, x y)."""

    friction_object: float = 1.0
    friction_hand: float = 1.0
    mass: float = 1.0
    com_shift: tuple[float, float] = (0.0, 0.0)

    def to_dict(self) -> dict:
        return {
            "friction_object": round(self.friction_object, 4),
            "friction_hand": round(self.friction_hand, 4),
            "mass": round(self.mass, 4),
            "com_shift": [round(float(v), 5) for v in self.com_shift],
        }


def draw_physics(gap: PhysicsGap, rng: np.random.Generator) -> PhysicsDraw:
    """One world of ``gap`` from ``rng`` (five uniforms, always in this order)."""
    u = rng.uniform(0.0, 1.0, size=5)

    def lerp(r, x):
        return float(r[0] + (r[1] - r[0]) * x)

    return PhysicsDraw(
        friction_object=lerp(gap.friction_object, u[0]),
        friction_hand=lerp(gap.friction_hand, u[1]),
        mass=lerp(gap.mass, u[2]),
        com_shift=(float(gap.com_xy * (2 * u[3] - 1)), float(gap.com_xy * (2 * u[4] - 1))),
    )


STANDING_MARGIN = 0.003  # m: the shifted centre of mass stays this far inside the footprint
SETTLE_STEPS = 50  # steps the unperturbed object settles before its contacts are read


def footprint(scene: Scene) -> np.ndarray:
    """``(K, 2)`` the object's footprint in its frame: the convex hull (counter-clockwise)
    of its contact points with the table when it rests, unperturbed, at the origin;
    fewer than 3 points when it rests on a point or a line (a ball, a lying cylinder)."""
    from scipy.spatial import ConvexHull, QhullError

    model = scene.model
    data = mujoco.MjData(model)
    o = scene.object_qpos
    data.qpos[o : o + 7] = (0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0)
    mujoco.mj_forward(model, data)
    if len(scene.arm_ctrl):  # the arm (and the hand) hold their rest pose, far above
        data.ctrl[scene.arm_ctrl] = data.qpos[scene.arm_qpos]
    lo, hi = scene.ctrl_range[:, 0], scene.ctrl_range[:, 1]
    data.ctrl[scene.finger_ctrl] = np.clip(data.qpos[scene.finger_qpos], lo, hi)
    for _ in range(SETTLE_STEPS):
        mujoco.mj_step(model, data)
    role = scene.geom_role
    pts = []
    for c in data.contact[: data.ncon]:
        pair = {role[c.geom1], role[c.geom2]}
        if pair == {ROLE_OBJECT, ROLE_TABLE}:
            pts.append(c.pos[:2])
    if len(pts) < 3:
        return np.zeros((0, 2))
    xy = data.qpos[o : o + 2]
    w, _, _, z = data.qpos[o + 3 : o + 7]
    yaw = 2.0 * np.arctan2(z, w)
    R = np.array([[np.cos(yaw), np.sin(yaw)], [-np.sin(yaw), np.cos(yaw)]])  # world -> object
    local = (np.asarray(pts) - xy) @ R.T
    try:
        return local[ConvexHull(local).vertices]
    except (QhullError, ValueError):  # collinear: a line to stand on
        return np.zeros((0, 2))


def standing_draw(scene: Scene, draw: PhysicsDraw, margin: float = STANDING_MARGIN) -> PhysicsDraw:
    """``draw`` with its centre-of-mass shift scaled down (towards none) so that the shifted
    centre stays ``margin`` inside the object's ``footprint``; no shift when even the
    unshifted centre is not that far inside (a ball rests on a point)."""
    shift = np.asarray(draw.com_shift, dtype=np.float64)
    if not shift.any():
        return draw
    hull = footprint(scene)
    if len(hull) < 3:
        return replace(draw, com_shift=(0.0, 0.0))
    edges = np.roll(hull, -1, axis=0) - hull
    normals = np.stack([edges[:, 1], -edges[:, 0]], axis=1)  # outward for a CCW hull
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    c0 = np.asarray(scene.object_com, dtype=np.float64)[:2]
    slack = -margin - np.einsum("ij,ij->i", normals, c0 - hull)  # >= 0 inside with margin
    if (slack < 0).any():
        return replace(draw, com_shift=(0.0, 0.0))
    rate = normals @ shift
    grow = rate > 1e-12
    s = float(min(1.0, (slack[grow] / rate[grow]).min())) if grow.any() else 1.0
    return replace(draw, com_shift=(float(s * shift[0]), float(s * shift[1])))


def perturbed_model(scene: Scene, draw: PhysicsDraw) -> mujoco.MjModel:
    """A copy of ``scene.model`` with ``draw`` applied (module docstring; the caller
    passes a ``standing_draw``)."""
    model = copy.copy(scene.model)
    role = scene.geom_role
    surface = (role == ROLE_OBJECT) | (role == ROLE_TABLE)
    model.geom_friction[surface] *= draw.friction_object
    model.geom_friction[role == ROLE_HAND] *= draw.friction_hand
    b = scene.object_body
    model.body_mass[b] *= draw.mass
    model.body_inertia[b] *= draw.mass
    model.body_ipos[b, :2] += np.asarray(draw.com_shift, dtype=np.float64)
    mujoco.mj_setConst(model, mujoco.MjData(model))
    return model


def perturbed_scene(scene: Scene, draw: PhysicsDraw) -> Scene:
    """``scene`` with its model replaced by :func:`perturbed_model` of the
    :func:`standing_draw` of ``draw`` (indices unchanged)."""
    draw = standing_draw(scene, draw)
    model = perturbed_model(scene, draw)
    com = np.asarray(scene.object_com, dtype=np.float64).copy()
    com[:2] += np.asarray(draw.com_shift)
    return replace(
        scene, model=model, object_mass=float(model.body_mass[scene.object_body]), object_com=com
    )
