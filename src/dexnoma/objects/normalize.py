"""Stable poses and normalisation to the object frame (DESIGN.md section 3).

Object frame: the object rests in a stable pose on the table, z = 0 is the table (the
mesh's minimum z), and the origin is at the centre of the axis-aligned bounding box in xy.

Stable poses come from ``trimesh.poses.compute_stable_poses`` with ``sigma = 0``
(deterministic): each hull face whose support region contains the projected centre of
mass is a pose, with the probability that a random drop lands on it (the solid angle of
its basin). A finely faceted round object gives many near-identical poses (a cylinder
rolling on its side); :func:`num_stable_poses` merges poses whose table normals are within
``merge_angle_deg`` of each other (chained) before counting those with non-negligible
probability.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
import trimesh

from dexnoma.errors import ConfigError, MeshError

Pose = Literal["stable", "keep", "auto"] | int


@dataclass(frozen=True)
class Normalized:
    """A mesh in the object frame and the transform that took the input there.

    ``T_obj_input`` ``(4, 4)`` maps input-frame points to the object frame:
    ``p_obj = T_obj_input @ [p_input, 1]``; its inverse maps back.
    ``pose_probability`` is the drop probability of the chosen stable pose (``None`` when
    the input orientation was kept).
    """

    mesh: trimesh.Trimesh
    T_obj_input: np.ndarray
    pose_probability: float | None


def center_of_mass(mesh: trimesh.Trimesh) -> np.ndarray:
    """Centre of mass ``(3,)`` of a uniform solid; for an open mesh, of its convex hull."""
    if mesh.is_watertight and abs(mesh.volume) > 0:
        return np.asarray(mesh.center_mass, dtype=float)
    return np.asarray(mesh.convex_hull.center_mass, dtype=float)


def stable_poses(
    mesh: trimesh.Trimesh, min_probability: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """Stable resting poses, most probable first.

    Returns ``(T (K, 4, 4), probability (K,))``; ``T`` takes the input mesh to rest on
    z = 0 in that pose. Only poses with probability >= ``min_probability`` are returned.
    """
    transforms, probs = trimesh.poses.compute_stable_poses(
        mesh, center_mass=center_of_mass(mesh), sigma=0.0, n_samples=1
    )
    transforms = np.asarray(transforms, dtype=float).reshape(-1, 4, 4)
    probs = np.asarray(probs, dtype=float).reshape(-1)
    order = np.argsort(-probs, kind="stable")
    transforms, probs = transforms[order], probs[order]
    keep = probs >= min_probability
    return transforms[keep], probs[keep]


def stable_pose_groups(
    mesh: trimesh.Trimesh, merge_angle_deg: float = 15.0
) -> list[tuple[float, np.ndarray]]:
    """Stable poses merged by their table normal; ``[(probability, down (3,)), ...]``.

    ``down`` is the input-frame direction that points into the table in the group's most
    probable pose. Poses are chained: two poses whose down directions differ by less than
    ``merge_angle_deg`` are in one group. Sorted by probability, largest first.
    """
    transforms, probs = stable_poses(mesh)
    if len(probs) == 0:
        return []
    # down direction in the input frame: R^T (0, 0, -1)
    down = -transforms[:, 2, :3]
    down /= np.linalg.norm(down, axis=1, keepdims=True)
    cos = np.clip(down @ down.T, -1.0, 1.0)
    adjacent = cos > np.cos(np.deg2rad(merge_angle_deg))
    labels = -np.ones(len(probs), dtype=int)
    for start in range(len(probs)):
        if labels[start] >= 0:
            continue
        stack = [start]
        labels[start] = start
        while stack:
            i = stack.pop()
            for j in np.flatnonzero(adjacent[i] & (labels < 0)):
                labels[j] = start
                stack.append(int(j))
    groups = []
    for label in np.unique(labels):
        members = np.flatnonzero(labels == label)
        best = members[np.argmax(probs[members])]
        groups.append((float(probs[members].sum()), down[best]))
    groups.sort(key=lambda g: -g[0])
    return groups


def num_stable_poses(
    mesh: trimesh.Trimesh, min_probability: float = 0.01, merge_angle_deg: float = 15.0
) -> int:
    """Number of distinct stable poses with probability >= ``min_probability``.

    A box gives 6, a cylinder 3 (two caps and its rolling side), a sphere 1.
    """
    groups = stable_pose_groups(mesh, merge_angle_deg=merge_angle_deg)
    return sum(1 for p, _ in groups if p >= min_probability)


def rests_stably(mesh: trimesh.Trimesh, tol: float | None = None) -> bool:
    """Whether ``mesh`` as placed is at rest on the plane z = min z.

    True iff the support points (the vertices within ``tol`` of min z; default 0.1 % of
    the largest extent) span a polygon and the centre of mass projects into it (within
    ``tol``). Balancing on a point or an edge (a cone on its tip) does not count.
    """
    from scipy.spatial import ConvexHull, QhullError

    v = np.asarray(mesh.vertices, dtype=float)
    scale = float(np.max(mesh.extents))
    tol = max(1e-3 * scale, 1e-7) if tol is None else float(tol)
    support = v[v[:, 2] <= v[:, 2].min() + tol][:, :2]
    if len(support) < 3:
        return False
    try:
        hull = ConvexHull(support)
    except (QhullError, ValueError):  # collinear: an edge
        return False
    if hull.volume <= tol * tol:  # (area in 2-D) a sliver is an edge
        return False
    com = center_of_mass(mesh)[:2]
    eq = hull.equations  # (F, 3): n . x + d <= 0 inside
    return bool(np.all(eq[:, :2] @ com + eq[:, 2] <= tol))


def _yaw_alignment(mesh: trimesh.Trimesh) -> np.ndarray:
    """Rotation ``(4, 4)`` about z aligning the minimum-area xy rectangle, long side on x."""
    pts = np.asarray(mesh.convex_hull.vertices, dtype=float)[:, :2]
    T2, rect = trimesh.bounds.oriented_bounds_2D(pts)
    R2 = np.asarray(T2, dtype=float)[:2, :2]
    if rect[1] > rect[0] + 1e-12:
        R2 = np.array([[0.0, -1.0], [1.0, 0.0]]) @ R2
    if np.linalg.det(R2) < 0:  # keep a proper rotation
        R2 = np.diag([1.0, -1.0]) @ R2
    T = np.eye(4)
    T[:2, :2] = R2
    return T


def normalize_mesh(mesh: trimesh.Trimesh, pose: Pose = "stable") -> Normalized:
    """Move ``mesh`` into the object frame.

    ``pose``: ``"stable"`` rests it in its most probable stable pose; an int ``k`` in its
    k-th most probable one; ``"keep"`` keeps the input orientation (for meshes authored
    z-up, resting on their base) and raises ``MeshError`` if it does not rest stably;
    ``"auto"`` keeps the input orientation when it rests stably and otherwise takes the
    most probable stable pose (what the pipeline commands use, so that a bottle authored
    standing stays standing).
    For stable poses the yaw is canonical: the minimum-area xy rectangle is axis-aligned
    with its long side along x. Then min z = 0 and the xy bounding-box centre is 0.
    """
    probability: float | None = None
    if pose == "auto":
        pose = "keep" if rests_stably(mesh) else "stable"
    if pose == "keep":
        T_rot = np.eye(4)
    elif pose == "stable" or (isinstance(pose, int | np.integer) and not isinstance(pose, bool)):
        index = 0 if pose == "stable" else int(pose)
        transforms, probs = stable_poses(mesh)
        if not 0 <= index < len(probs):
            raise ConfigError(f"stable pose index {index} out of range; the mesh has {len(probs)}")
        T_rot = transforms[index].copy()
        probability = float(probs[index])
        rotated = mesh.copy()
        rotated.apply_transform(T_rot)
        T_rot = _yaw_alignment(rotated) @ T_rot
    else:
        raise ConfigError(
            f"pose must be 'stable', 'keep', 'auto' or a stable pose index, got {pose!r}"
        )

    placed = mesh.copy()
    placed.apply_transform(T_rot)
    lo, hi = placed.bounds
    T_shift = np.eye(4)
    T_shift[:3, 3] = [-(lo[0] + hi[0]) / 2, -(lo[1] + hi[1]) / 2, -lo[2]]
    T = T_shift @ T_rot
    out = mesh.copy()
    out.apply_transform(T)
    v = np.array(out.vertices)
    v[:, 2] -= v[:, 2].min()  # exact zero on the table despite round-off
    out.vertices = v
    if pose == "keep" and not rests_stably(out):
        raise MeshError(
            "the mesh does not rest stably in its input orientation (its centre of mass is "
            "not over a support face); use pose 'stable' or a stable pose index"
        )
    T[2, 3] -= float(np.min(mesh.vertices @ T[2, :3] + T[2, 3]))
    return Normalized(mesh=out, T_obj_input=T, pose_probability=probability)
