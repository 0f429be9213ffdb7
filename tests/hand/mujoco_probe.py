"""MuJoCo ground truth for the fitted-primitive tests: a hand with a floating base and a
small mocap sphere probe, and the probe's signed distance to the hand's real geoms."""

from __future__ import annotations

import numpy as np
import torch

from dexnoma.assets import compile_spec, load_robot_spec
from dexnoma.geometry.rotations import matrix_to_quat
from dexnoma.types import HandPose

PROBE = "dexnoma_probe"


class MujocoProbe:
    """The hand's real collision geoms in MuJoCo and a sphere probe of ``radius`` (m)."""

    def __init__(self, hand, radius: float) -> None:
        import mujoco

        spec = load_robot_spec(hand.spec.menagerie_name, hand.spec.entry)
        spec.body(hand.spec.root_body).add_freejoint()
        body = spec.worldbody.add_body(name=PROBE, mocap=True)
        body.add_geom(
            name=PROBE,
            type=mujoco.mjtGeom.mjGEOM_SPHERE,
            size=[radius, 0, 0],
            contype=0,
            conaffinity=0,
        )
        self.model = compile_spec(spec, "probe")
        self.data = mujoco.MjData(self.model)
        self.radius = radius
        self.probe = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, PROBE)
        names = [self.model.joint(j).name for j in range(1, self.model.njnt)]
        assert tuple(names) == hand.joint_names
        body_ids = {
            mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, n): i
            for i, n in enumerate(hand.link_names)
        }
        m = self.model
        self.hand_geoms = [
            g
            for g in range(m.ngeom)
            if int(m.geom_bodyid[g]) in body_ids and (m.geom_contype[g] or m.geom_conaffinity[g])
        ]
        self.geom_link = np.array([body_ids[int(m.geom_bodyid[g])] for g in self.hand_geoms])

    def set_pose(self, pose: torch.Tensor) -> None:
        """Place the hand at one ``(D,)`` pose vector (kinematics only)."""
        import mujoco

        hp = HandPose.from_vector(pose[None].to(torch.float64))
        self.data.qpos[:3] = hp.t[0].numpy()
        self.data.qpos[3:7] = matrix_to_quat(hp.rotation)[0].numpy()
        self.data.qpos[7:] = hp.q[0].numpy()
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_collision(self.model, self.data)

    def distances(self, centers: np.ndarray, distmax: float = 0.05) -> np.ndarray:
        """``(P, G)`` signed distance (m, negative = penetration) of the probe sphere at each
        centre to each real hand geom, capped at ``distmax``."""
        import mujoco

        out = np.empty((len(centers), len(self.hand_geoms)))
        mocap = self.model.body_mocapid[self.model.geom_bodyid[self.probe]]
        for i, c in enumerate(centers):
            self.data.mocap_pos[mocap] = c
            mujoco.mj_kinematics(self.model, self.data)
            for k, g in enumerate(self.hand_geoms):
                out[i, k] = mujoco.mj_geomDistance(
                    self.model, self.data, self.probe, g, distmax, None
                )
        return out
