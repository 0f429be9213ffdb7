"""Object placement on the table and the object-frame → world transforms.

    placement = ObjectPlacement(x=0.0, y=0.0, yaw=0.0)        # S_obj
    T_world_palm = world_palm_pose(pose_obj, placement)          # (4, 4)
    u_obj = placement.direction_to_object(u_world)               # (3,)

A pose ``[t, rot6d, q]`` is expressed in the object frame (origin at the bounding-box
centre in xy, z = 0 on the table). The object stands on the table at ``(x, y)`` turned
``yaw`` about z, so ``T_world_obj`` is a planar rigid motion and directions in the table
plane map by the same rotation.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from dexnoma.types import PushDirection, pose_matrix


@dataclass(frozen=True)
class ObjectPlacement:
    """The object's initial configuration S_obj on the table (m, rad)."""

    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0

    def to_dict(self) -> dict:
        return asdict(self)

    def rotation(self) -> np.ndarray:
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

    def T_world_obj(self) -> np.ndarray:
        T = np.eye(4)
        T[:3, :3] = self.rotation()
        T[:3, 3] = (self.x, self.y, 0.0)
        return T

    def qpos(self) -> np.ndarray:
        """``(7,)`` the object's free-joint pose ``[pos, quat wxyz]``."""
        return np.array([self.x, self.y, 0.0, np.cos(self.yaw / 2), 0.0, 0.0, np.sin(self.yaw / 2)])

    def direction_to_object(self, u_world) -> np.ndarray:
        return self.rotation().T @ table_direction(u_world)

    def direction_to_world(self, u_obj) -> np.ndarray:
        return self.rotation() @ table_direction(u_obj)

    @staticmethod
    def from_qpos(qpos: np.ndarray) -> ObjectPlacement:
        """The planar placement of a free-joint pose (yaw of the object's x axis)."""
        w, x, y, z = qpos[3:7]
        yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
        return ObjectPlacement(float(qpos[0]), float(qpos[1]), float(yaw))


def table_direction(u) -> np.ndarray:
    """A unit direction ``(3,)`` in the table plane (``dexnoma.types.PushDirection``)."""
    return PushDirection.of(u).vector


def world_palm_pose(pose_obj: np.ndarray, placement: ObjectPlacement) -> np.ndarray:
    """``T_world_palm (4, 4)`` of an object-frame pose for the object at ``placement``."""
    return placement.T_world_obj() @ pose_matrix(pose_obj)
