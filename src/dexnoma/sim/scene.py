"""The shared MuJoCo scene: table, object, Allegro hand on a mount (see ``docs/sim.md``).

    scene = build_scene(object_mesh, parts, SceneConfig())   # parts: convex Trimeshes
    data = scene.make_data()
    scene.reset(data, pose)                                   # pose (25,) in the object frame

This module builds the ``mujoco.MjSpec``: a root spec with the physics options
(``scene_config``), the table (plane z = 0), the object as one free body whose geoms are
the convex parts, and the Menagerie hand spec attached through a *mount*. The
``floating`` mount gives the palm a free joint welded to a mocap body ``wrist_target``
(the wrist follows the mocap pose, fingers are held by the Menagerie position actuators).
An arm mount (a callable, e.g. ``dexnoma.planning.robot.franka_mount``) attaches the same
hand spec to an arm's flange instead; everything below the mount is unchanged. Contact
sensors (hand–object, hand–table, arm) let roll-outs stepped in C report contacts. The
compiled model is indexed by ``scene_index`` (the ``Scene``, names, roles), whose public
names are importable from here too.

Collision filtering: hand geoms ``contype 2 / conaffinity 1``, object ``1 / 3``, table
``1 / 2``, arm ``4 / 3``: hand–object, hand–table, object–table and arm–{table, object,
hand} collide; the hand does not collide with itself (its fingers are position-held, and
self-contacts only cost solver time), nor the arm with itself (joint limits and the IK
posture keep its links apart).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import mujoco
import numpy as np
import trimesh

from dexnoma.assets import compile_spec, load_robot_spec
from dexnoma.errors import ConfigError
from dexnoma.hand.spec import HandSpec, get_hand_spec
from dexnoma.sim.scene_config import _CONES, _INTEGRATORS, _SOLVERS, SceneConfig
from dexnoma.sim.scene_index import (
    ARM_PREFIX,
    HAND_PREFIX,
    MOCAP_BODY,
    OBJECT_BODY,
    ROLE_ARM,
    ROLE_HAND,
    ROLE_OBJECT,
    ROLE_OTHER,
    ROLE_TABLE,
    SENSOR_ARM_PREFIX,
    SENSOR_HAND_OBJECT,
    SENSOR_HAND_TABLE,
    TABLE_GEOM,
    Scene,
    index_scene,
    pose_to_pos_quat,
)

__all__ = [
    "ARM_PREFIX",
    "HAND_PREFIX",
    "MOCAP_BODY",
    "MOUNTS",
    "OBJECT_BODY",
    "ROLE_ARM",
    "ROLE_HAND",
    "ROLE_OBJECT",
    "ROLE_OTHER",
    "ROLE_TABLE",
    "SENSOR_ARM_PREFIX",
    "SENSOR_HAND_OBJECT",
    "SENSOR_HAND_TABLE",
    "TABLE_GEOM",
    "MountFn",
    "Scene",
    "SceneConfig",
    "add_contact_sensors",
    "build_scene",
    "index_scene",
    "object_inertial",
    "pose_to_pos_quat",
]


def object_inertial(mesh: trimesh.Trimesh, density: float) -> tuple[float, np.ndarray, np.ndarray]:
    """Mass (kg), centre of mass ``(3,)`` and inertia about it ``(3, 3)`` from the volume.

    An open mesh uses its convex hull (an upper bound, as ``objects inspect`` reports).
    """
    solid = mesh if mesh.is_watertight and mesh.volume > 0 else mesh.convex_hull
    props = solid.mass_properties  # density 1
    volume = float(props["volume"])
    return density * volume, np.asarray(props["center_mass"]), density * props["inertia"]


MountFn = Callable[[mujoco.MjSpec, mujoco.MjSpec, HandSpec], None]


def _mount_floating(root: mujoco.MjSpec, hand_spec: mujoco.MjSpec, hand: HandSpec) -> None:
    """Palm with a free joint, welded to the mocap body ``wrist_target``."""
    frame = root.worldbody.add_frame()
    palm = frame.attach_body(hand_spec.body(hand.root_body), HAND_PREFIX, "")
    palm.add_freejoint(name=HAND_PREFIX + "root")
    target = root.worldbody.add_body(name=MOCAP_BODY, mocap=True)
    target.add_site(name="wrist_target_site", size=[0.005, 0.005, 0.005], group=4)


MOUNTS: dict[str, MountFn] = {"floating": _mount_floating}


def build_scene(
    object_mesh: trimesh.Trimesh,
    parts: Sequence[trimesh.Trimesh],
    config: SceneConfig | None = None,
    *,
    hand: str = "allegro",
    mount: str | MountFn = "floating",
) -> Scene:
    """Compile the table + object + hand scene. ``parts`` are the object's convex parts
    (object frame); ``object_mesh`` gives the mass properties (density × volume).
    ``mount`` is ``"floating"`` or a mount function ``(root, hand_spec, hand) -> None``
    that attaches the hand (an arm mount names its bodies ``arm/…``).
    """
    config = SceneConfig() if config is None else config
    config.validate()
    if isinstance(mount, str):
        if mount not in MOUNTS:
            raise ConfigError(f"unknown mount {mount!r}; valid: {', '.join(MOUNTS)}")
        mount_fn, mount_name = MOUNTS[mount], mount
    else:
        mount_fn, mount_name = mount, getattr(mount, "mount_name", "arm")
    if not parts:
        raise ConfigError("the object has no convex parts; run the convex decomposition first")
    hspec = get_hand_spec(hand)
    root = mujoco.MjSpec()
    root.modelname = "dexnoma_scene"
    opt = root.option
    opt.timestep = config.timestep
    opt.integrator = _INTEGRATORS[config.integrator]
    opt.cone = _CONES[config.cone]
    opt.solver = _SOLVERS[config.solver]
    opt.iterations = config.iterations
    opt.ls_iterations = config.ls_iterations
    opt.gravity = list(config.gravity)
    root.visual.global_.offwidth = 1280
    root.visual.global_.offheight = 960

    root.worldbody.add_light(pos=[0.3, -0.3, 1.5], dir=[-0.2, 0.2, -1], castshadow=1)
    root.worldbody.add_geom(
        name=TABLE_GEOM,
        group=0 if config.table else 5,
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[config.table_size, config.table_size, 0.01],
        rgba=[0.75, 0.7, 0.62, 1],
        friction=[config.friction_table, 0.005, 0.0001],
        contype=1 if config.table else 0,
        conaffinity=2 if config.table else 0,
    )
    _add_object(root, object_mesh, parts, config)

    hand_mj = load_robot_spec(hspec.menagerie_name, hspec.entry)
    for geom in hand_mj.geoms:
        if geom.contype or geom.conaffinity:
            geom.contype, geom.conaffinity = 2, 1
            geom.friction = [config.friction_hand, 0.005, 0.0001]
    for act in hand_mj.actuators:
        act.gainprm[0] = config.finger_kp
        act.biasprm[1] = -config.finger_kp
    if config.hand_gravcomp:
        for body in hand_mj.bodies:
            body.gravcomp = 1.0
    mount_fn(root, hand_mj, hspec)
    if mount_name == "floating":
        eq = root.add_equality(
            type=mujoco.mjtEq.mjEQ_WELD,
            objtype=mujoco.mjtObj.mjOBJ_BODY,
            name1=MOCAP_BODY,
            name2=HAND_PREFIX + hspec.root_body,
        )
        # anchor 0, relpose = identity (both frames coincide), torquescale 1
        eq.data = np.array([0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 1.0, 0.0])
        eq.solref = [config.weld_timeconst, 1.0]
    add_contact_sensors(root, HAND_PREFIX + hspec.root_body)
    model = compile_spec(root, f"the {hand} scene")
    return index_scene(model, config, hspec, mount_name)


def _add_object(root, mesh: trimesh.Trimesh, parts, config: SceneConfig) -> None:
    mass, com, inertia = object_inertial(mesh, config.density)
    body = root.worldbody.add_body(name=OBJECT_BODY)
    body.add_freejoint(name="object_root")
    body.explicitinertial = True
    body.mass = mass
    body.ipos = com
    body.fullinertia = [
        inertia[0, 0],
        inertia[1, 1],
        inertia[2, 2],
        inertia[0, 1],
        inertia[0, 2],
        inertia[1, 2],
    ]
    for i, part in enumerate(parts):
        name = f"object_part_{i}"
        root.add_mesh(
            name=name,
            uservert=np.asarray(part.vertices, dtype=np.float32).reshape(-1),
            userface=np.asarray(part.faces, dtype=np.int32).reshape(-1),
        )
        body.add_geom(
            name=name,
            type=mujoco.mjtGeom.mjGEOM_MESH,
            meshname=name,
            mass=0.0,
            contype=1,
            conaffinity=3,
            condim=3,
            friction=[config.friction_object, config.torsional_friction, config.rolling_friction],
            rgba=[0.3, 0.55, 0.85, 1],
        )


def _contact_sensor(root, name: str, obj: tuple, ref: tuple | None = None) -> None:
    """A contact sensor ``[found, mindist]`` matching ``obj`` (``(mjtObj, name)``) and, if
    given, ``ref``; an ``mjOBJ_XBODY`` match is the body's whole subtree."""
    sensor = root.add_sensor(name=name, type=mujoco.mjtSensor.mjSENS_CONTACT)
    sensor.objtype, sensor.objname = obj
    if ref is not None:
        sensor.reftype, sensor.refname = ref
    fields = mujoco.mjtConDataField
    found_dist = (1 << int(fields.mjCONDATA_FOUND)) | (1 << int(fields.mjCONDATA_DIST))
    sensor.intprm[:3] = [found_dist, 1, 1]  # data "found dist", reduce "mindist", num 1


def add_contact_sensors(root: mujoco.MjSpec, palm_body: str) -> None:
    """The ``SENSOR_*`` contact sensors (``scene_index``): hand–object, hand–table and one
    per colliding arm body (with anything). They only read the contacts."""
    hand = (mujoco.mjtObj.mjOBJ_XBODY, palm_body)
    _contact_sensor(root, SENSOR_HAND_OBJECT, hand, (mujoco.mjtObj.mjOBJ_BODY, OBJECT_BODY))
    _contact_sensor(root, SENSOR_HAND_TABLE, hand, (mujoco.mjtObj.mjOBJ_GEOM, TABLE_GEOM))
    for body in root.bodies:
        if body.name.startswith(ARM_PREFIX) and any(g.contype or g.conaffinity for g in body.geoms):
            _contact_sensor(
                root,
                SENSOR_ARM_PREFIX + body.name[len(ARM_PREFIX) :],
                (mujoco.mjtObj.mjOBJ_BODY, body.name),
            )
