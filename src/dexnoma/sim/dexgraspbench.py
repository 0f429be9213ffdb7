"""The grasp test of DexGraspBench (the BODex authors' benchmark), as its code defines it.

    scene = build_dgb_scene(mesh, parts, DexGraspBenchConfig())
    res = dgb_trial(scene, scene.make_data(), grasp_pose)          # TrialResult
    pre, grasp, squeeze = grasp_stages(scene, data, grasp_pose)   # (D,) each

Scene (``DexGraspBench/src/util/hand_util.py``, ``config/task/eval.yaml``): gravity off,
4 ms, implicitfast, elliptic cone, impratio 10, 2 noslip iterations; sliding friction 0.6
and torsional 0.02 with condim 4 on every geom; hand geoms ``solref (0.005, 1)``,
``solimp (0.5, 0.99, 0.0001)``; the hand collides with itself (Menagerie's excludes); the
object is one free body of its convex parts with its mass set to 0.1 kg (inertia scaled
with it); the Menagerie Allegro's position servos at kp 5, joint damping 0.1; the palm's
free joint welded to a mocap body (``solimp (0.9, 0.95, 0.001, 0.5, 2)``).

Test (``fc_mocap.py``, ``base.py``): at the pre-grasp, fail at once if any hand–object or
hand–hand contact distance is below ``-max_penetration`` (1 cm). Then for each of −x, +x,
−y, +y, −z, +z: reset to the pre-grasp, move pre-grasp → grasp in 10 interpolated targets
of 10 steps (0.4 s), grasp → squeeze the same way, apply ``force_accel · m`` (10 · 0.1 N)
along the direction and step 10 × 50 steps (2 s); after every 50 steps the object's
position must be within 5 cm and its orientation within 15° of the pose it had at the
pre-grasp, else the test stops and fails.

DexGraspBench's ``main`` evaluates the pre-grasp and squeeze stored with a grasp (BODex's
format) and defines neither. Our poses carry one configuration, the grasp, so the two are
derived by a rule (``pregrasp_rule``, named in every grasp summary):

- ``dexnoma`` (default, our own rule): the pre-grasp opens each finger within
  ``contact_search`` of the object towards the hand's open pose until it is
  ``pregrasp_distance`` clear (``sim.grasp.opened_joints``); squeeze = 2 · grasp −
  pre-grasp, so the squeeze closes along the same path;
- ``baseline``: DexGraspBench's ``baseline`` branch for single-pose methods
  (``src/task/convert_format.py``, DexGraspNet and Frogger): pre-grasp = 0.9 · q and
  squeeze = 1.1 · q in the hand joints.

A given pre-grasp (a pose file's ``pregrasp`` label) wins over either; its squeeze is
2 · grasp − pre-grasp.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass

import mujoco
import numpy as np
import trimesh
from scipy.spatial.transform import Rotation, Slerp

from dexnoma.assets import compile_spec, load_robot_spec
from dexnoma.errors import ConfigError
from dexnoma.hand.spec import get_hand_spec
from dexnoma.sim.grasp import opened_joints, scene_contacts
from dexnoma.sim.scene import (
    HAND_PREFIX,
    MOCAP_BODY,
    OBJECT_BODY,
    TABLE_GEOM,
    Scene,
    SceneConfig,
    _add_object,
    _mount_floating,
    index_scene,
    pose_to_pos_quat,
)
from dexnoma.sim.trial import NumericalGuard, TrialResult, quat_angle_deg
from dexnoma.types import pose_matrix

PREGRASP_RULES = {
    "dexnoma": "fingers within 2 cm back off 1 cm; squeeze = 2·grasp − pre-grasp (dexnoma's)",
    "baseline": "pre-grasp = 0.9·q, squeeze = 1.1·q (DexGraspBench's baseline branch)",
}
# DexGraspBench's order of the six force directions
DGB_DIRECTIONS = np.array([[-1.0, 0, 0], [1, 0, 0], [0, -1, 0], [0, 1, 0], [0, 0, -1], [0, 0, 1]])


@dataclass(frozen=True)
class DexGraspBenchConfig:
    """DexGraspBench's settings (defaults = its ``eval.yaml`` and Allegro MJCF).

    Attributes:
        timestep, impratio, noslip_iterations: physics options.
        friction: (sliding, torsional) on every geom (condim 4).
        object_mass: kg, whatever the object's size.
        finger_kp, joint_damping: the hand's position servos and joint damping (MuJoCo
            4's linear term); joint_damping_poly: its two higher-order terms, 0 as in the
            reference's XML (``(0.1, 0.1)`` reproduces the bug fixed on 2026-12-19).
        max_penetration: pre-grasp contact distance below −this fails at once (m).
        interp_targets, interp_steps: targets per stage and steps per target.
        force_accel: force = force_accel · object_mass (N), 10 in DexGraspBench.
        force_checks, check_steps: checks during the force phase and steps between them.
        max_translation, max_rotation_deg: success thresholds (m, degrees).
        pregrasp_rule: how the pre-grasp and squeeze are derived from a grasp
            (``PREGRASP_RULES``; module docstring).
        pregrasp_distance: how far (m) the ``dexnoma`` rule's pre-grasp backs the
            near-contact hand geoms off the object; contact_search: which geoms count as
            near (m).
        max_velocity: numerical guard (m/s); a faster object or hand fails the trial.
        gravity, table, object_mass None: the same physics with gravity (hand bodies
            gravity-compensated), a table plane at z = 0 and the mass from the object's
            volume at 500 kg/m³: the scenes of our own grasp tests (``sim/grasp_validate.py``).
    """

    timestep: float = 0.004
    impratio: float = 10.0
    noslip_iterations: int = 2
    friction: tuple[float, float] = (0.6, 0.02)
    object_mass: float | None = 0.1
    finger_kp: float = 5.0
    joint_damping: float = 0.1
    joint_damping_poly: tuple[float, float] = (0.0, 0.0)
    max_penetration: float = 0.01
    interp_targets: int = 10
    interp_steps: int = 10
    force_accel: float = 10.0
    force_checks: int = 10
    check_steps: int = 50
    max_translation: float = 0.05
    max_rotation_deg: float = 15.0
    pregrasp_rule: str = "dexnoma"
    pregrasp_distance: float = 0.01
    contact_search: float = 0.02
    max_velocity: float = 20.0
    gravity: bool = False
    table: bool = False

    def validate(self) -> None:
        if not 1e-4 <= self.timestep <= 0.02:
            raise ConfigError(f"timestep must be in [1e-4, 0.02] s, got {self.timestep}")
        if (self.object_mass is not None and self.object_mass <= 0) or self.finger_kp <= 0:
            raise ConfigError("object_mass and finger_kp must be positive")
        if min(self.interp_targets, self.interp_steps, self.force_checks, self.check_steps) < 1:
            raise ConfigError(
                "interp_targets, interp_steps, force_checks, check_steps must be >= 1"
            )
        if self.pregrasp_rule not in PREGRASP_RULES:
            raise ConfigError(
                f"pre-grasp rule {self.pregrasp_rule!r}: use {' or '.join(PREGRASP_RULES)}"
            )
        if self.pregrasp_distance < 0 or self.max_penetration < 0:
            raise ConfigError("pregrasp_distance and max_penetration must be >= 0 (m)")

    def to_dict(self) -> dict:
        return asdict(self)


def build_dgb_scene(
    object_mesh: trimesh.Trimesh,
    parts: Sequence[trimesh.Trimesh],
    config: DexGraspBenchConfig | None = None,
    *,
    hand: str = "allegro",
    density: float = 500.0,
) -> Scene:
    """Compile DexGraspBench's scene (module docstring) as a floating-mount :class:`Scene`.

    ``parts``: the object's convex parts in the object frame; ``object_mesh`` gives the
    centre of mass and the shape of the inertia, scaled to ``object_mass`` (or, with
    ``object_mass`` None, the mass at ``density`` kg/m³).
    """
    config = DexGraspBenchConfig() if config is None else config
    config.validate()
    if not parts:
        raise ConfigError("the object has no convex parts; run the convex decomposition first")
    hspec = get_hand_spec(hand)
    root = mujoco.MjSpec()
    root.modelname = "dexgraspbench_scene"
    opt = root.option
    opt.timestep = config.timestep
    opt.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    opt.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    opt.impratio = config.impratio
    opt.noslip_iterations = config.noslip_iterations
    if config.gravity:
        opt.gravity = [0.0, 0.0, -9.81]
    else:
        opt.gravity = [0.0, 0.0, 0.0]
        opt.disableflags = int(mujoco.mjtDisableBit.mjDSBL_GRAVITY)
    root.visual.global_.offwidth = 1280
    root.visual.global_.offheight = 960
    root.worldbody.add_light(pos=[0.3, -0.3, 1.5], dir=[-0.2, 0.2, -1], castshadow=1)
    # without a table, a non-colliding placeholder keeps the Scene's geom roles complete
    on = 1 if config.table else 0
    root.worldbody.add_geom(
        name=TABLE_GEOM, type=mujoco.mjtGeom.mjGEOM_PLANE, size=[1.0, 1.0, 0.01],
        group=0 if on else 5, contype=on, conaffinity=on, rgba=[0.75, 0.7, 0.62, 1],
    )  # fmt: skip
    # one free body of the convex parts; its mass is rescaled to object_mass below
    _add_object(root, object_mesh, parts, SceneConfig(density=density))
    hand_mj = load_robot_spec(hspec.menagerie_name, hspec.entry)
    for geom in hand_mj.geoms:
        geom.solref[:2] = [0.005, 1.0]
        geom.solimp[:3] = [0.5, 0.99, 0.0001]
    for joint in hand_mj.joints:
        # MuJoCo 4's damping is [linear, two higher-order terms] (compiled to dof_damping
        # and dof_dampingpoly): DexGraspBench's hand XML sets the linear one only
        joint.damping[:] = [config.joint_damping, *config.joint_damping_poly]
    for body in hand_mj.bodies:
        body.gravcomp = 1.0 if config.gravity else 0.0
    for act in hand_mj.actuators:
        act.gainprm[0] = config.finger_kp
        act.biasprm[1] = -config.finger_kp
    _mount_floating(root, hand_mj, hspec)
    eq = root.add_equality(
        type=mujoco.mjtEq.mjEQ_WELD,
        objtype=mujoco.mjtObj.mjOBJ_BODY,
        name1=MOCAP_BODY,
        name2=HAND_PREFIX + hspec.root_body,
    )
    eq.data = np.array([0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 1.0, 0.0])
    eq.solimp = [0.9, 0.95, 0.001, 0.5, 2.0]
    for geom in root.geoms:  # every geom, DexGraspBench's _set_friction
        geom.friction[:2] = config.friction
        geom.condim = 4
    model = compile_spec(root, f"the {hand} DexGraspBench scene")
    obj = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, OBJECT_BODY)
    if config.object_mass is not None:
        model.body_inertia[obj] *= config.object_mass / model.body_mass[obj]
        model.body_mass[obj] = config.object_mass
    return index_scene(model, _scene_config(config), hspec, "floating")


def _scene_config(config: DexGraspBenchConfig) -> SceneConfig:
    """The same physics in ``SceneConfig``'s terms (recorded on the Scene; not rebuilt)."""
    mu, torsional = config.friction
    return SceneConfig(
        timestep=config.timestep, cone="elliptic", iterations=100, ls_iterations=50,
        friction_object=mu, friction_table=mu, friction_hand=mu, torsional_friction=torsional,
        weld_timeconst=0.02, hand_gravcomp=config.gravity, finger_kp=config.finger_kp,
        table=config.table, gravity=(0.0, 0.0, -9.81 if config.gravity else 0.0),
    )  # fmt: skip


def grasp_stages(
    scene: Scene,
    data: mujoco.MjData,
    pose: np.ndarray,
    config: DexGraspBenchConfig | None = None,
    pregrasp: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(pre-grasp, grasp, squeeze)`` poses ``(D,)`` for a grasp ``pose (D,)``.

    ``pregrasp`` (optional, ``(D,)``): a given pre-grasp; otherwise ``pregrasp_rule``'s
    (module docstring). The squeeze is ``2 grasp − pre-grasp`` in the joints (the
    ``baseline`` rule: ``1.1 grasp``) with the grasp's wrist; joint targets beyond the
    limits are clipped by the servos.
    """
    config = DexGraspBenchConfig() if config is None else config
    grasp = np.asarray(pose, dtype=np.float64)
    if pregrasp is None and config.pregrasp_rule == "baseline":
        pre, squeeze = grasp.copy(), grasp.copy()
        pre[9:], squeeze[9:] = 0.9 * grasp[9:], 1.1 * grasp[9:]
        return pre, grasp, squeeze
    if pregrasp is None:
        pre = grasp.copy()
        pre[9:] = opened_joints(scene, data, grasp, config.pregrasp_distance, config.contact_search)
    else:
        pre = np.asarray(pregrasp, dtype=np.float64)
        if pre.shape != grasp.shape:
            raise ConfigError(f"pregrasp must have the pose's shape {grasp.shape}, got {pre.shape}")
    squeeze = grasp.copy()
    squeeze[9:] = 2 * grasp[9:] - pre[9:]
    return pre, grasp, squeeze


def _move(scene: Scene, data, a: np.ndarray, b: np.ndarray, config: DexGraspBenchConfig) -> None:
    """DexGraspBench's ``control_hand_with_interp``: ``interp_targets`` targets from ``a``
    to ``b`` (excluding ``a``), wrist slerped, each held for ``interp_steps`` steps."""
    n = config.interp_targets
    s = np.linspace(0.0, 1.0, n + 1)[1:]
    (pa, qa), (pb, qb) = pose_to_pos_quat(a), pose_to_pos_quat(b)
    same_wrist = np.allclose(pose_matrix(a), pose_matrix(b))
    if not same_wrist:
        rots = Slerp([0.0, 1.0], Rotation.from_quat(np.stack([qa, qb]), scalar_first=True))(s)
        quats = rots.as_quat(scalar_first=True)
    lo, hi = scene.ctrl_range[:, 0], scene.ctrl_range[:, 1]
    for k, f in enumerate(s):
        if not same_wrist:
            data.mocap_pos[scene.mocap] = (1 - f) * pa + f * pb
            data.mocap_quat[scene.mocap] = quats[k]
        data.ctrl[scene.finger_ctrl] = np.clip((1 - f) * a[9:] + f * b[9:], lo, hi)
        mujoco.mj_step(scene.model, data, config.interp_steps)


def _moved(start: np.ndarray, now: np.ndarray) -> tuple[float, float]:
    return float(np.linalg.norm(now[:3] - start[:3])), quat_angle_deg(start[3:], now[3:])


def dgb_trial(
    scene: Scene,
    data: mujoco.MjData,
    pose: np.ndarray,
    config: DexGraspBenchConfig | None = None,
    pregrasp: np.ndarray | None = None,
) -> TrialResult:
    """DexGraspBench's six-direction test of one grasp ``pose (D,)`` on its ``scene``.

    ``displacement`` / ``rotation_deg``: the largest object shift (m) and turn (deg) seen
    at any check; ``initial_penetration``: the deepest pre-grasp contact (m, hand–object
    or hand–hand). Reasons: ``ok``, ``penetration_object``, ``penetration_self``,
    ``slipped``, ``numerical_*``.
    """
    config = DexGraspBenchConfig() if config is None else config
    t0 = time.perf_counter()
    res = TrialResult(success=False, reason="ok")
    pose = np.asarray(pose, dtype=np.float64)
    if not np.isfinite(pose).all() or (pregrasp is not None and not np.isfinite(pregrasp).all()):
        res.reason, res.detail = "numerical_nan", "the pose has NaN/inf values"
        return res
    pre, grasp, squeeze = grasp_stages(scene, data, pose, config, pregrasp)
    scene.reset(data, pre)
    ho, hh = scene_contacts(scene, data, margin=0.0)
    d_ho = min([c.dist for c in ho], default=0.0)
    d_hh = min([c.dist for c in hh], default=0.0)
    res.initial_penetration_object = max(0.0, -d_ho)
    res.initial_penetration = max(0.0, -d_ho, -d_hh)
    if min(d_ho, d_hh) < -config.max_penetration:
        which = "object" if d_ho <= d_hh else "self"
        res.reason = f"penetration_{which}"
        res.detail = f"the pre-grasp starts {-1000 * min(d_ho, d_hh):.1f} mm deep ({which})"
        res.wall_time = time.perf_counter() - t0
        return res
    start = scene.object_pose(data)
    guard = NumericalGuard(config.max_velocity, 1000.0, scene.linear_dofs)
    force = config.force_accel * config.object_mass
    worst_shift = worst_rot = 0.0
    steps = 0
    for direction in DGB_DIRECTIONS:
        scene.reset(data, pre)
        _move(scene, data, pre, grasp, config)
        _move(scene, data, grasp, squeeze, config)
        steps += 2 * config.interp_targets * config.interp_steps
        data.xfrc_applied[scene.object_body, :3] = force * direction
        held = True
        for _ in range(config.force_checks):
            mujoco.mj_step(scene.model, data, config.check_steps)
            steps += config.check_steps
            trouble = guard.check(data)
            if trouble is not None:
                res.reason, res.detail = trouble
                break
            shift, rot = _moved(start, scene.object_pose(data))
            worst_shift, worst_rot = max(worst_shift, shift), max(worst_rot, rot)
            if shift >= config.max_translation or rot >= config.max_rotation_deg:
                held = False
                break
        if res.reason != "ok" or not held:
            break
    res.displacement, res.rotation_deg = worst_shift, worst_rot
    res.final_object_pose = scene.object_pose(data)
    if res.reason == "ok":
        res.success = held
        res.reason = "ok" if held else "slipped"
    res.steps, res.sim_time = steps, steps * config.timestep
    res.wall_time = time.perf_counter() - t0
    return res
