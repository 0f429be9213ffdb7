"""Load, validate, check units of and repair triangle meshes.

The pipeline for a file is :func:`read_mesh` (file-level checks, one ``Trimesh``) then
:func:`prepare_mesh` (finite vertices, ``scale``, units, repair, non-zero volume);
:func:`load_mesh` does both. Every problem a user can fix raises a ``MeshError`` (or its
subclass ``UnitsError``) whose one-line message names the fix.

Units are metres. A mesh whose largest extent lies outside [``MIN_EXTENT``, ``MAX_EXTENT``]
= [1 cm, 1 m] is refused with a suggested ``--scale``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh

from dexnoma.errors import ConfigError, MeshError, UnitsError

SUPPORTED_SUFFIXES: tuple[str, ...] = (".obj", ".stl", ".ply", ".off", ".glb", ".gltf")
MIN_EXTENT = 0.01
MAX_EXTENT = 1.0
# A solid whose convex-hull volume is below this fraction of (largest extent)^3 is flat.
_FLAT_VOLUME_FRACTION = 1e-6
# (name, factor to metres), tried in this order when a mesh is too large.
_LARGE_UNITS: tuple[tuple[str, float], ...] = (
    ("millimetres", 0.001),
    ("centimetres", 0.01),
    ("inches", 0.0254),
)


@dataclass(frozen=True)
class RepairReport:
    """What :func:`repair_mesh` changed, and the state it left the mesh in."""

    merged_vertices: int  # counts are of what was removed; watertight_before: as read
    removed_degenerate_faces: int
    removed_duplicate_faces: int
    removed_unreferenced_vertices: int
    holes_filled: bool
    watertight_before: bool
    watertight: bool
    winding_consistent: bool


def read_mesh(path: str | Path) -> trimesh.Trimesh:
    """Read one triangle mesh from OBJ/STL/PLY/OFF/GLB/GLTF; a scene is concatenated.

    Returns the raw mesh (``process=False``: nothing merged or removed yet) with finite
    vertices and at least one face.
    """
    p = Path(path)
    if not p.exists():
        raise MeshError(f"mesh file not found: {p}; check the path")
    if p.is_dir():
        raise MeshError(f"{p} is a folder, not a mesh file; pass one mesh file")
    suffix = p.suffix.lower()
    if suffix not in SUPPORTED_SUFFIXES:
        raise MeshError(
            f"unsupported mesh format {suffix or '(no suffix)'!r} for {p.name}; "
            f"use one of {', '.join(SUPPORTED_SUFFIXES)}"
        )
    if p.stat().st_size == 0:
        raise MeshError(f"mesh file is empty: {p}; re-export the mesh")
    try:
        loaded = trimesh.load(str(p), force="mesh", process=False)
    except Exception as exc:  # trimesh raises many types for unreadable files
        detail = str(exc).splitlines()[0][:120] if str(exc) else type(exc).__name__
        raise MeshError(
            f"could not read {p.name} as a {suffix[1:].upper()} mesh ({detail}); "
            "check that it is a valid mesh file"
        ) from None
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise MeshError(
            f"{p.name} contains no triangles (a text file, a point cloud or an empty scene?); "
            "pass a triangle mesh"
        )
    validate_mesh(loaded, name=p.name)
    return loaded


def validate_mesh(mesh: trimesh.Trimesh, name: str = "mesh") -> None:
    """Check that ``mesh`` has faces and only finite vertex coordinates."""
    if not isinstance(mesh, trimesh.Trimesh):
        raise MeshError(f"{name} is a {type(mesh).__name__}, not a triangle mesh")
    if len(mesh.faces) == 0 or len(mesh.vertices) == 0:
        raise MeshError(f"{name} has no faces; pass a triangle mesh")
    bad = ~np.isfinite(np.asarray(mesh.vertices))
    if bad.any():
        rows = int(bad.any(axis=1).sum())
        raise MeshError(
            f"{name} has {rows} {'vertex' if rows == 1 else 'vertices'} with NaN/inf coordinates; "
            "fix or re-export the mesh with finite vertices"
        )


def scale_mesh(mesh: trimesh.Trimesh, scale: float) -> trimesh.Trimesh:
    """A copy of ``mesh`` scaled uniformly about the origin by ``scale`` (> 0)."""
    try:
        s = float(scale)
    except (TypeError, ValueError):
        s = float("nan")
    if not (math.isfinite(s) and s > 0):
        raise ConfigError(f"scale must be a positive finite number, got {scale!r}")
    out = mesh.copy()
    if s != 1.0:
        out.apply_scale(s)
    return out


def suggest_scale(largest_extent: float) -> tuple[str, float] | None:
    """The unit a mesh of this largest extent is probably in, and its factor to metres."""
    e = float(largest_extent)
    if not math.isfinite(e) or e <= 0:
        return None
    if e > MAX_EXTENT:
        fits = [(n, f) for n, f in _LARGE_UNITS if MIN_EXTENT <= e * f <= MAX_EXTENT]
        if not fits:
            return None
        metric = [(n, f) for n, f in fits if n != "inches"] or fits
        # prefer the reading closest (in log scale) to a hand-sized 10 cm object
        return min(metric, key=lambda nf: abs(math.log10(e * nf[1] / 0.1)))
    if e < MIN_EXTENT:
        power = round(math.log10(0.1 / e))
        return ("a unit larger than metres", float(10.0**power))
    return None


def check_units(mesh: trimesh.Trimesh, name: str = "mesh") -> None:
    """Refuse a mesh whose largest extent is outside 1 cm - 1 m (probably not metres)."""
    e = float(np.max(mesh.extents))
    if MIN_EXTENT <= e <= MAX_EXTENT:
        return
    guess = suggest_scale(e)
    if guess is None:
        raise UnitsError(
            f"{name}: largest extent {e:.4g} (m?) is outside 1 cm - 1 m; "
            "pass --scale to convert the mesh to metres"
        )
    unit, factor = guess
    raise UnitsError(
        f"{name}: largest extent {e:.4g} (m?) looks like {unit}; pass --scale {factor:g} "
        "(objects must be 1 cm - 1 m across, in metres)"
    )


def _safe_step(mesh: trimesh.Trimesh, step: Callable[[trimesh.Trimesh], object]) -> trimesh.Trimesh:
    """``step`` applied to a copy, or ``mesh`` itself where the step would open a closed mesh."""
    out = mesh.copy()
    step(out)
    if len(out.faces) == 0 or (mesh.is_watertight and not out.is_watertight):
        return mesh
    return out


def repair_mesh(mesh: trimesh.Trimesh) -> tuple[trimesh.Trimesh, RepairReport]:
    """Repair what is safely repairable, on a copy.

    Merges duplicate vertices, removes degenerate and duplicate faces and unreferenced
    vertices, fills small holes, makes winding consistent and normals point outwards.
    A step that would turn a watertight mesh into an open one (merging coincident but
    distinct vertices of a closed scan, say) is skipped.
    """
    watertight_before = bool(mesh.is_watertight)
    m = mesh.copy()
    if not m.nondegenerate_faces().any():
        raise MeshError("every face of the mesh is degenerate (zero area); pass a solid mesh")
    n0 = len(m.vertices)
    m = _safe_step(m, lambda c: c.merge_vertices())
    merged = n0 - len(m.vertices)
    f0 = len(m.faces)
    m = _safe_step(m, lambda c: c.update_faces(c.nondegenerate_faces()))
    removed_degenerate = f0 - len(m.faces)
    f1 = len(m.faces)
    m = _safe_step(m, lambda c: c.update_faces(c.unique_faces()))
    removed_duplicate = f1 - len(m.faces)
    n1 = len(m.vertices)
    m.remove_unreferenced_vertices()
    removed_unref = n1 - len(m.vertices)

    holes_filled = False
    if not m.is_watertight:
        trimesh.repair.fill_holes(m)
        holes_filled = bool(m.is_watertight)
    trimesh.repair.fix_normals(m, multibody=True)
    if m.is_watertight and m.volume < 0:
        m.invert()
    report = RepairReport(
        merged_vertices=merged,
        removed_degenerate_faces=removed_degenerate,
        removed_duplicate_faces=removed_duplicate,
        removed_unreferenced_vertices=removed_unref,
        holes_filled=holes_filled,
        watertight_before=watertight_before,
        watertight=bool(m.is_watertight),
        winding_consistent=bool(m.is_winding_consistent),
    )
    return m, report


def hull_volume(mesh: trimesh.Trimesh) -> float:
    """Volume of the convex hull in m^3; 0 when the points are flat or degenerate."""
    try:
        return float(mesh.convex_hull.volume)
    except Exception:  # qhull refuses coplanar / collinear points
        return 0.0


def solid_volume(mesh: trimesh.Trimesh) -> tuple[float, str]:
    """The enclosed volume in m^3 and how it was measured (``"mesh"`` or ``"convex_hull"``).

    A watertight mesh gives its exact volume; an open one gives the volume of its convex
    hull, an upper bound.
    """
    if mesh.is_watertight:
        return abs(float(mesh.volume)), "mesh"
    return hull_volume(mesh), "convex_hull"


def check_volume(mesh: trimesh.Trimesh, name: str = "mesh") -> None:
    """Refuse a flat or degenerate mesh (zero enclosed volume)."""
    e = float(np.max(mesh.extents))
    floor = max(_FLAT_VOLUME_FRACTION * e**3, 1e-15)
    volume, _ = solid_volume(mesh)
    if hull_volume(mesh) <= floor or volume <= floor:
        raise MeshError(
            f"{name} has zero volume (flat or degenerate; smallest extent "
            f"{float(np.min(mesh.extents)):.3g} m); pass a closed solid with thickness"
        )


def prepare_mesh(
    mesh: trimesh.Trimesh, *, name: str = "mesh", scale: float = 1.0, repair: bool = True
) -> tuple[trimesh.Trimesh, RepairReport | None]:
    """Validate, scale, check units, repair and check the volume of an in-memory mesh."""
    validate_mesh(mesh, name=name)
    out = scale_mesh(mesh, scale)
    check_units(out, name=name)
    report = None
    # a flat mesh makes trimesh divide by its zero volume; that is reported, not warned
    with np.errstate(divide="ignore", invalid="ignore"):
        if repair:
            out, report = repair_mesh(out)
        check_volume(out, name=name)
    return out, report


def load_mesh_with_report(
    path: str | Path, *, scale: float = 1.0, repair: bool = True
) -> tuple[trimesh.Trimesh, RepairReport | None]:
    """:func:`read_mesh` then :func:`prepare_mesh`; also returns what the repair did."""
    raw = read_mesh(path)
    return prepare_mesh(raw, name=Path(path).name, scale=scale, repair=repair)


def load_mesh(path: str | Path, *, scale: float = 1.0, repair: bool = True) -> trimesh.Trimesh:
    """Load a checked, repaired mesh in metres (``scale`` is applied before the unit check)."""
    return load_mesh_with_report(path, scale=scale, repair=repair)[0]


def component_summary(mesh: trimesh.Trimesh) -> list[dict[str, float | int | bool]]:
    """One entry per connected component: ``num_faces``, ``watertight``, ``volume`` (m^3).

    Sorted by face count, largest first.
    """
    parts = mesh.split(only_watertight=False)
    rows = []
    for part in parts:
        volume, _ = solid_volume(part)
        rows.append(
            {
                "num_faces": len(part.faces),
                "watertight": bool(part.is_watertight),
                "volume": volume,
            }
        )
    rows.sort(key=lambda r: -int(r["num_faces"]))
    return rows
