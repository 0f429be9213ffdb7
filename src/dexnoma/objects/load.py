"""One call from a mesh file to an object-frame mesh, as the pipeline commands need it."""

from __future__ import annotations

import os

import numpy as np
import trimesh

from dexnoma.objects.mesh import load_mesh
from dexnoma.objects.normalize import normalize_mesh


def load_object(
    path: str | os.PathLike, *, scale: float = 1.0, pose: str | int = "auto"
) -> tuple[trimesh.Trimesh, np.ndarray]:
    """Load, validate, repair and normalise a mesh into the object frame.

    Returns the mesh and ``T_obj_input (4, 4)``, the transform applied to the file's
    coordinates. ``pose``: see :func:`dexnoma.objects.normalize.normalize_mesh`.
    """
    mesh = load_mesh(path, scale=scale)
    normalized = normalize_mesh(mesh, pose=pose)
    return normalized.mesh, normalized.T_obj_input
