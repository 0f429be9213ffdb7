"""The compiled scene and its lookups: names, geom roles, joint/actuator/sensor addresses.

    scene = index_scene(model, config, hand_spec, "floating")   # after compiling the spec
    scene.reset(data, pose)                                      # floating mount only

``dexnoma.sim.scene`` builds the ``MjSpec`` and calls :func:`index_scene`; everything here
is re-exported there. The contact sensors (``SENSOR_*``) are what lets a roll-out stepped
in C (``mujoco.rollout``) report contacts: each records ``[found, mindist]`` per step
(number of matching contacts, and the smallest contact distance in m; 0 when none).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

from dexnoma.errors import ConfigError
from dexnoma.hand.spec import HandSpec
from dexnoma.sim.scene_config import SceneConfig
from dexnoma.types import pose_matrix

HAND_PREFIX = "hand/"
OBJECT_BODY = "object"
TABLE_GEOM = "table"
MOCAP_BODY = "wrist_target"

ARM_PREFIX = "arm/"

# geom roles in Scene.geom_role
ROLE_OTHER, ROLE_HAND, ROLE_OBJECT, ROLE_TABLE, ROLE_ARM = 0, 1, 2, 3, 4

# contact sensors (data "found dist", reduce "mindist": 2 values each)
SENSOR_HAND_OBJECT = "contacts/hand_object"  # the hand's subtree with the object body
SENSOR_HAND_TABLE = "contacts/hand_table"  # the hand's subtree with the table geom
SENSOR_ARM_PREFIX = "contacts/arm/"  # one per colliding arm body, with anything


@dataclass
class Scene:
    """A compiled scene and the indices the validators need.

    ``geom_role (ngeom,)``: ROLE_HAND / ROLE_OBJECT / ROLE_TABLE / ROLE_ARM / ROLE_OTHER per
    geom. ``finger_qpos (J,)``, ``finger_dof (J,)``, ``finger_ctrl (J,)``: addresses of the
    hand joints (pose order) and their actuators. ``palm_qpos`` / ``palm_dof``: the palm
    free joint (floating mount; -1 on an arm), ``object_qpos`` / ``object_dof``: the
    object's free joint. ``arm_qpos (A,)``, ``arm_dof (A,)``, ``arm_ctrl (A,)``: the arm
    joints (bodies named ``arm/…``) and their actuators; empty for the floating mount.
    ``sensor_hand_object``, ``sensor_hand_table`` (``sensordata`` addresses of
    ``[found, mindist]``; -1 without the sensors), ``sensor_arm (B,)``: the same per
    colliding arm body.
    """

    model: mujoco.MjModel
    config: SceneConfig
    hand: HandSpec
    mount: str
    geom_role: np.ndarray
    object_body: int
    object_qpos: int
    object_dof: int
    palm_body: int
    palm_qpos: int
    palm_dof: int
    mocap: int
    finger_qpos: np.ndarray
    finger_dof: np.ndarray
    finger_ctrl: np.ndarray
    ctrl_range: np.ndarray
    object_mass: float
    object_com: np.ndarray  # (3,) centre of mass in the object frame
    linear_dofs: np.ndarray  # dof indices that are translations (free-joint xyz, slides)
    arm_qpos: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    arm_dof: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    arm_ctrl: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    sensor_hand_object: int = -1
    sensor_hand_table: int = -1
    sensor_arm: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))

    def make_data(self) -> mujoco.MjData:
        return mujoco.MjData(self.model)

    def reset(self, data: mujoco.MjData, pose: np.ndarray, joint_targets=None) -> None:
        """Put the object at its object-frame pose and the hand at ``pose (9 + J,)``.

        Velocities, warnings and time are reset; the mocap target sits at the palm and the
        finger actuators hold ``joint_targets`` (default the pose's joints, clipped to the
        control range). Runs ``mj_forward``. Floating mount only (an arm places the palm
        through its joints: ``dexnoma.planning.execute``).
        """
        if self.palm_qpos < 0:
            raise ConfigError("Scene.reset places a floating hand; this scene has an arm mount")
        mujoco.mj_resetData(self.model, data)
        pose = np.asarray(pose, dtype=np.float64)
        t, quat = pose_to_pos_quat(pose)
        q = pose[9:]
        data.qpos[self.object_qpos : self.object_qpos + 7] = (0, 0, 0, 1, 0, 0, 0)
        data.qpos[self.palm_qpos : self.palm_qpos + 3] = t
        data.qpos[self.palm_qpos + 3 : self.palm_qpos + 7] = quat
        data.qpos[self.finger_qpos] = q
        data.mocap_pos[self.mocap] = t
        data.mocap_quat[self.mocap] = quat
        targets = q if joint_targets is None else np.asarray(joint_targets, dtype=np.float64)
        data.ctrl[self.finger_ctrl] = np.clip(targets, self.ctrl_range[:, 0], self.ctrl_range[:, 1])
        mujoco.mj_forward(self.model, data)

    def object_center(self, data: mujoco.MjData) -> np.ndarray:
        """``(3,)`` world position of the object's centre of mass."""
        return data.xipos[self.object_body].copy()

    def object_center_at(self, object_qpos: np.ndarray) -> np.ndarray:
        """``(3,)`` world centre of mass of the object at its free-joint pose ``(7,)``
        (what ``object_center`` reads after ``mj_kinematics`` there)."""
        mat = np.empty(9)
        mujoco.mju_quat2Mat(mat, object_qpos[3:] / np.linalg.norm(object_qpos[3:]))
        return object_qpos[:3] + mat.reshape(3, 3) @ self.object_com

    def object_pose(self, data: mujoco.MjData) -> np.ndarray:
        """``(7,)`` object free-joint pose ``[pos, quat wxyz]`` in the world (= object frame)."""
        return data.qpos[self.object_qpos : self.object_qpos + 7].copy()


def pose_to_pos_quat(pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The palm position ``(3,)`` and wxyz quaternion ``(4,)`` of a pose ``[t, rot6d, q]``."""
    T = pose_matrix(pose)
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, T[:3, :3].reshape(-1))
    return T[:3, 3].copy(), quat


def index_scene(model, config: SceneConfig, hspec: HandSpec, mount: str) -> Scene:
    """The :class:`Scene` of a compiled ``model`` (names as ``build_scene`` gives them)."""

    def jid(name: str) -> int:
        return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)

    obj_body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, OBJECT_BODY)
    palm_body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, HAND_PREFIX + hspec.root_body)
    hand_bodies = {palm_body}
    for b in range(model.nbody):  # the subtree of the palm
        p = b
        while p > 0:
            if p == palm_body:
                hand_bodies.add(b)
                break
            p = int(model.body_parentid[p])
    role = np.zeros(model.ngeom, dtype=np.int8)
    for g in range(model.ngeom):
        b = int(model.geom_bodyid[g])
        if b == obj_body:
            role[g] = ROLE_OBJECT
        elif b in hand_bodies and (model.geom_contype[g] or model.geom_conaffinity[g]):
            role[g] = ROLE_HAND
        elif model.body(b).name.startswith(ARM_PREFIX) and (
            model.geom_contype[g] or model.geom_conaffinity[g]
        ):
            role[g] = ROLE_ARM
    role[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, TABLE_GEOM)] = ROLE_TABLE
    arm_j = [
        j
        for j in range(model.njnt)
        if model.body(int(model.jnt_bodyid[j])).name.startswith(ARM_PREFIX)
        and model.jnt_type[j] != mujoco.mjtJoint.mjJNT_FREE
    ]
    arm_ctrl = _actuators_of(model, arm_j, "arm")
    # finger joints in pose order = the hand model's own joint order (non-free joints)
    finger_j = [
        j
        for j in range(model.njnt)
        if int(model.jnt_bodyid[j]) in hand_bodies
        and model.jnt_type[j] != mujoco.mjtJoint.mjJNT_FREE
    ]
    ctrl = _actuators_of(model, finger_j, "hand")
    obj_j = jid("object_root")
    palm_j = jid(HAND_PREFIX + "root") if mount == "floating" else -1
    mocap_body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, MOCAP_BODY)
    return Scene(
        model=model,
        config=config,
        hand=hspec,
        mount=mount,
        geom_role=role,
        object_body=obj_body,
        object_qpos=int(model.jnt_qposadr[obj_j]),
        object_dof=int(model.jnt_dofadr[obj_j]),
        palm_body=palm_body,
        palm_qpos=int(model.jnt_qposadr[palm_j]) if palm_j >= 0 else -1,
        palm_dof=int(model.jnt_dofadr[palm_j]) if palm_j >= 0 else -1,
        mocap=int(model.body_mocapid[mocap_body]) if mocap_body >= 0 else -1,
        finger_qpos=np.array([model.jnt_qposadr[j] for j in finger_j], dtype=np.int64),
        finger_dof=np.array([model.jnt_dofadr[j] for j in finger_j], dtype=np.int64),
        finger_ctrl=np.array(ctrl, dtype=np.int64),
        ctrl_range=np.array([model.actuator_ctrlrange[a] for a in ctrl], dtype=np.float64),
        object_mass=float(model.body_mass[obj_body]),
        object_com=np.array(model.body_ipos[obj_body], dtype=np.float64),
        linear_dofs=_linear_dofs(model),
        arm_qpos=np.array([model.jnt_qposadr[j] for j in arm_j], dtype=np.int64),
        arm_dof=np.array([model.jnt_dofadr[j] for j in arm_j], dtype=np.int64),
        arm_ctrl=np.array(arm_ctrl, dtype=np.int64),
        sensor_hand_object=_sensor_adr(model, SENSOR_HAND_OBJECT),
        sensor_hand_table=_sensor_adr(model, SENSOR_HAND_TABLE),
        sensor_arm=np.array(
            [
                int(model.sensor_adr[i])
                for i in range(model.nsensor)
                if model.sensor(i).name.startswith(SENSOR_ARM_PREFIX)
            ],
            dtype=np.int64,
        ),
    )


def _sensor_adr(model, name: str) -> int:
    i = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, name)
    return int(model.sensor_adr[i]) if i >= 0 else -1


def _actuators_of(model, joints: list[int], what: str) -> list[int]:
    """The one actuator driving each joint (raises if a joint has none or several)."""
    out = []
    for j in joints:
        acts = [a for a in range(model.nu) if int(model.actuator_trnid[a, 0]) == j]
        if len(acts) != 1:
            raise ConfigError(f"{what} joint {model.joint(j).name} has {len(acts)} actuators")
        out.append(acts[0])
    return out


def _linear_dofs(model) -> np.ndarray:
    out = []
    for j in range(model.njnt):
        adr = int(model.jnt_dofadr[j])
        if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE:
            out += [adr, adr + 1, adr + 2]
        elif model.jnt_type[j] == mujoco.mjtJoint.mjJNT_SLIDE:
            out.append(adr)
    return np.array(out, dtype=np.int64)
