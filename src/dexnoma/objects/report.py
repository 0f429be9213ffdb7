"""A summary of one mesh in the object frame: what ``dexnoma objects inspect`` prints."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import trimesh

from dexnoma.objects.category import categorize
from dexnoma.objects.mesh import (
    RepairReport,
    component_summary,
    load_mesh_with_report,
    solid_volume,
)
from dexnoma.objects.normalize import Pose, normalize_mesh, num_stable_poses

MAX_LISTED_COMPONENTS = 20


@dataclass(frozen=True)
class MeshReport:
    """Object-frame facts about a mesh (metres, m^3).

    ``components``: the largest ``MAX_LISTED_COMPONENTS`` entries of
    :func:`dexnoma.objects.mesh.component_summary`; ``num_components`` counts them all.
    """

    extents: tuple[float, float, float]
    watertight: bool
    volume: float
    volume_method: str
    num_faces: int
    num_vertices: int
    num_components: int
    components: tuple[dict[str, Any], ...]
    category: str
    num_stable_poses: int
    repair: RepairReport | None = None
    num_convex_parts: int | None = None

    def to_dict(self) -> dict[str, Any]:
        """Plain snake_case dict for ``--json`` (``None`` fields dropped)."""
        d = asdict(self)
        d["extents"] = [float(x) for x in self.extents]
        d["components"] = [dict(c) for c in self.components]
        return {k: v for k, v in d.items() if v is not None}


def report_mesh(
    mesh: trimesh.Trimesh, repair: RepairReport | None = None, num_convex_parts: int | None = None
) -> MeshReport:
    """Summarise an object-frame mesh (call :func:`normalize_mesh` first)."""
    volume, method = solid_volume(mesh)
    components = component_summary(mesh)
    ext = np.asarray(mesh.extents, dtype=float)
    return MeshReport(
        extents=(float(ext[0]), float(ext[1]), float(ext[2])),
        watertight=bool(mesh.is_watertight),
        volume=volume,
        volume_method=method,
        num_faces=len(mesh.faces),
        num_vertices=len(mesh.vertices),
        num_components=len(components),
        components=tuple(components[:MAX_LISTED_COMPONENTS]),
        category=categorize(ext),
        num_stable_poses=num_stable_poses(mesh),
        repair=repair,
        num_convex_parts=num_convex_parts,
    )


def inspect_file(
    path: str | Path, *, scale: float = 1.0, pose: Pose = "stable", decompose: bool = False
) -> MeshReport:
    """Load, repair and normalise ``path``, then report it (optionally with CoACD parts)."""
    mesh, repair = load_mesh_with_report(path, scale=scale)
    normalized = normalize_mesh(mesh, pose=pose).mesh
    parts = None
    if decompose:
        from dexnoma.objects.decompose import convex_decomposition

        parts = len(convex_decomposition(normalized).parts)
    return report_mesh(normalized, repair=repair, num_convex_parts=parts)
