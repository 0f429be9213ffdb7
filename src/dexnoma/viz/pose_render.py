"""Static pictures of hand poses on an object (matplotlib, no GPU or GL needed).

The hand is drawn from its collision primitives (what the energy and MuJoCo see), the
object from its mesh, the table as a grey square at z = 0, the push direction as an
arrow and ``v_palm`` as a short arrow from the palm.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import torch
import trimesh

from dexnoma.hand.geoms import BOX, CAPSULE, CYLINDER, SPHERE
from dexnoma.hand.model import HandModel


def hand_meshes(hand: HandModel, pose: np.ndarray) -> list[trimesh.Trimesh]:
    """Collision primitives of one pose ``(D,)`` as meshes in the pose frame."""
    h = hand.to(torch.float64, "cpu")
    rot, pos = h.forward_kinematics(torch.as_tensor(pose, dtype=torch.float64)[None])
    out = []
    for g in h.geoms:
        if g.kind == BOX:
            m = trimesh.creation.box(extents=2 * g.size)
        elif g.kind == CAPSULE:
            m = trimesh.creation.capsule(height=2 * g.size[1], radius=g.size[0], count=[8, 8])
        elif g.kind == CYLINDER:
            m = trimesh.creation.cylinder(radius=g.size[0], height=2 * g.size[1], sections=12)
        elif g.kind == SPHERE:
            m = trimesh.creation.icosphere(subdivisions=1, radius=g.size[0])
        else:
            m = trimesh.Trimesh(g.vertices, g.faces, process=False)
        T_link_geom = np.eye(4)
        T_link_geom[:3, :3], T_link_geom[:3, 3] = g.rot, g.pos
        T_frame_link = np.eye(4)
        T_frame_link[:3, :3] = rot[0, g.link].numpy()
        T_frame_link[:3, 3] = pos[0, g.link].numpy()
        m.apply_transform(T_frame_link @ T_link_geom)
        out.append(m)
    return out


def _draw(ax, mesh: trimesh.Trimesh, color, alpha: float) -> None:
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    tris = mesh.vertices[mesh.faces]
    normals = mesh.face_normals
    light = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    shade = 0.55 + 0.45 * np.clip(normals @ light, 0, 1)
    rgb = np.asarray(color)[None, :3] * shade[:, None]
    ax.add_collection3d(
        Poly3DCollection(tris, facecolors=np.c_[rgb, np.full(len(rgb), alpha)], edgecolors="none")
    )


def render_poses(
    path: str | Path,
    hand: HandModel,
    obj: trimesh.Trimesh,
    poses: np.ndarray,
    direction: tuple[float, float] | None = None,
    titles: list[str] | None = None,
    views: tuple[tuple[float, float], ...] = ((25, -60),),
    cols: int = 4,
) -> Path:
    """Write a PNG grid: one panel per pose (and per view). Returns the path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(poses) * len(views)
    cols = min(cols, n)
    rows = math.ceil(n / cols)
    fig = plt.figure(figsize=(3.6 * cols, 3.6 * rows))
    lo, hi = obj.bounds
    center = (lo + hi) / 2
    half = max(float(np.max(hi - lo)) / 2 + 0.12, 0.15)
    panel = 0
    h64 = hand.to(torch.float64, "cpu")
    for k, pose in enumerate(poses):
        for elev, azim in views:
            panel += 1
            ax = fig.add_subplot(rows, cols, panel, projection="3d")
            table = trimesh.creation.box(extents=[2 * half, 2 * half, 0.002])
            table.apply_translation([center[0], center[1], -0.001])
            _draw(ax, table, (0.8, 0.8, 0.8), 0.25)
            _draw(ax, obj, (0.35, 0.55, 0.85), 0.9)
            for m in hand_meshes(hand, pose):
                _draw(ax, m, (0.9, 0.55, 0.3), 0.85)
            if direction is not None:
                d = np.array([direction[0], direction[1], 0.0])
                start = np.array([center[0], center[1], hi[2] + 0.02]) - 0.05 * d
                ax.quiver(*start, *(0.1 * d), color="green", linewidth=2)
            rot, pos = h64.forward_kinematics(torch.as_tensor(pose, dtype=torch.float64)[None])
            v = h64.palm_normal(None, rot)[0].numpy()
            ax.quiver(*pos[0, h64.palm_index].numpy(), *(0.06 * v), color="magenta", linewidth=1.5)
            ax.set_xlim(center[0] - half, center[0] + half)
            ax.set_ylim(center[1] - half, center[1] + half)
            ax.set_zlim(0, 2 * half)
            ax.set_box_aspect((1, 1, 1))
            ax.view_init(elev, azim)
            ax.set_xticks([]), ax.set_yticks([]), ax.set_zticks([])
            if titles is not None:
                ax.set_title(titles[k], fontsize=8)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
