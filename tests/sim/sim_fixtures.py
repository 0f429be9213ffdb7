"""Analytic scene pieces for the sim tests: a box on the table and a flat-palm push pose."""

from __future__ import annotations

import numpy as np
import trimesh

BOX_EXTENTS = (0.10, 0.08, 0.06)  # lies on its largest face, long side along x
GAP = 0.002  # palm face to box face
PALM_Z = 0.105  # palm origin height: the palm box spans z in [0.01, 0.105]


def box_mesh() -> trimesh.Trimesh:
    box = trimesh.creation.box(BOX_EXTENTS)
    box.apply_translation([0, 0, BOX_EXTENTS[2] / 2])
    return box


def pose_from(rot: np.ndarray, t, q: np.ndarray) -> np.ndarray:
    pose = np.zeros(25)
    pose[:3] = t
    pose[3:6], pose[6:9] = rot[:, 0], rot[:, 1]
    pose[9:] = q
    return pose


def hand_front(scene, q: np.ndarray) -> float:
    """How far (m, along +x of the palm frame) the hand reaches in front of the palm
    origin within the box's y/z band, from the compiled collision geoms."""
    from dexnoma.sim.scene import ROLE_HAND

    data = scene.make_data()
    lift = 1.0  # far above the table and the box
    scene.reset(data, pose_from(np.eye(3), [0, 0, lift], q))
    m = scene.model
    half_y = BOX_EXTENTS[1] / 2
    corners = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)])
    front = -np.inf
    for g in np.where(scene.geom_role == ROLE_HAND)[0]:
        c, h = m.geom_aabb[g, :3], m.geom_aabb[g, 3:]
        w = data.geom_xpos[g] + (c + h * corners) @ data.geom_xmat[g].reshape(3, 3).T
        in_band = w[:, 1].min() < half_y and w[:, 1].max() > -half_y
        if in_band and w[:, 2].min() - lift + PALM_Z < BOX_EXTENTS[2]:
            front = max(front, float(w[:, 0].max()))
    return front


def flat_pose(scene, q: np.ndarray) -> np.ndarray:
    """Palm normal +x, fingers straight up, the hand's front GAP behind the box's −x face."""
    front = hand_front(scene, q)
    return pose_from(np.eye(3), [-BOX_EXTENTS[0] / 2 - GAP - front, 0.0, PALM_Z], q)
