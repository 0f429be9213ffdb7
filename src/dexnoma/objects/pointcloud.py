"""Surface point clouds: sampling from meshes, farthest-point sampling, loading clouds.

An object may be given as a mesh or only as a point cloud (``.npy``, ``.npz``, ``.ply``,
``.xyz``, ``.txt``); :func:`load_geometry` returns either, and :func:`to_point_cloud` turns
either into a fixed-size cloud, so a cloud is accepted wherever the model needs geometry
(the BPS encoding). Clouds are ``(N, 3)`` float64 arrays in metres, in the object frame.

Randomness comes only from the ``seed`` argument (an int or a ``numpy.random.Generator``).
"""

from __future__ import annotations

import os
from pathlib import Path

import fpsample
import numpy as np
import trimesh

from dexnoma.errors import ConfigError, MeshError

CLOUD_SUFFIXES = (".npy", ".npz", ".ply", ".xyz", ".txt")
MIN_POINTS = 64
MIN_EXTENT, MAX_EXTENT = 0.01, 1.0  # m, largest side of the bounding box

Seed = int | np.random.Generator | None


def _rng(seed: Seed) -> np.random.Generator:
    return seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)


def farthest_point_sampling(points, n: int, start: int = 0) -> np.ndarray:
    """Indices of ``n`` points chosen greedily, each farthest from those already chosen.

    ``fpsample.fps_sampling`` (exact FPS, in float32; a tie between equally far points,
    as on a lattice, may break differently from numpy's first-index ``argmax``).

    Args:
        points: ``(N, 3)`` array.
        n: how many to keep, ``1 <= n <= N``.
        start: index of the first point (deterministic; pass a random one for variety).

    Returns:
        ``(n,)`` int64 indices, ``start`` first.
    """
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ConfigError(f"farthest_point_sampling needs (N, 3) points; got {pts.shape}")
    if not 1 <= n <= len(pts) or not 0 <= start < len(pts):
        raise ConfigError(
            f"farthest_point_sampling: need 1 <= n <= {len(pts)}, 0 <= start < {len(pts)}"
        )
    if n == 1:
        return np.array([start], dtype=np.int64)
    idx = fpsample.fps_sampling(np.ascontiguousarray(pts, dtype=np.float32), n, start_idx=start)
    return idx.astype(np.int64)


def sample_surface(
    mesh: trimesh.Trimesh, n: int, *, seed: Seed = 0, fps_factor: int = 0
) -> tuple[np.ndarray, np.ndarray]:
    """``n`` points on the surface of ``mesh`` and their unit face normals, ``(n, 3)`` each.

    Area-weighted uniform sampling; with ``fps_factor > 1`` it first draws
    ``fps_factor * n`` points and keeps ``n`` of them by farthest-point sampling (more even
    coverage, slower).
    """
    if n < 1 or fps_factor < 0:
        raise ConfigError(f"sample_surface: n={n} must be >= 1 and fps_factor={fps_factor} >= 0")
    rng = _rng(seed)
    tris = np.asarray(mesh.vertices, dtype=np.float64)[np.asarray(mesh.faces)]
    cross = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
    area2 = np.linalg.norm(cross, axis=1)
    if len(tris) == 0 or not np.isfinite(area2).all() or area2.sum() <= 0:
        raise MeshError("mesh has no surface area to sample; check that it has faces")
    m = n * fps_factor if fps_factor > 1 else n
    cdf = np.cumsum(area2)
    face = np.minimum(np.searchsorted(cdf, rng.random(m) * cdf[-1], side="right"), len(tris) - 1)
    r1, r2 = np.sqrt(rng.random(m)), rng.random(m)
    t = tris[face]
    pts = t[:, 0] * (1 - r1)[:, None] + t[:, 1] * (r1 * (1 - r2))[:, None]
    pts += t[:, 2] * (r1 * r2)[:, None]
    normals = cross[face] / area2[face, None]
    if m > n:
        keep = farthest_point_sampling(pts, n, start=int(rng.integers(m)))
        pts, normals = pts[keep], normals[keep]
    return pts, normals


def validate_point_cloud(points, *, min_points: int = MIN_POINTS, source: str = "cloud"):
    """Check a cloud: a finite ``(N, 3)`` array of at least ``min_points`` points whose
    largest extent is 1 cm to 1 m; returns it as float64, else raises :class:`MeshError`."""
    pts = np.asarray(points)
    if pts.ndim != 2 or pts.shape[1] != 3 or not np.issubdtype(pts.dtype, np.number):
        raise MeshError(f"{source}: expected an (N, 3) array of xyz points, got {pts.shape}")
    pts = pts.astype(np.float64)
    if not np.isfinite(pts).all():
        raise MeshError(f"{source}: contains NaN or infinite coordinates; remove those points")
    if len(pts) < min_points:
        raise MeshError(f"{source}: {len(pts)} points; give at least {min_points}")
    ext = float(np.ptp(pts, axis=0).max())
    if not MIN_EXTENT <= ext <= MAX_EXTENT:
        hint = 0.001 if ext > MAX_EXTENT else 10.0
        raise MeshError(
            f"{source}: size {ext:.4g} (largest extent) is outside 0.01-1 m; "
            f"pass the units factor, e.g. --scale {hint:g}"
        )
    return pts


def _read_npz(path: Path) -> np.ndarray:
    with np.load(path, allow_pickle=False) as z:
        keys = list(z.keys())
        if "points" in keys:
            return z["points"]
        if len(keys) == 1:
            return z[keys[0]]
    raise MeshError(f"{path}: .npz needs a 'points' array (N, 3); found {keys}")


def _read_text(path: Path) -> np.ndarray:
    try:
        rows = np.loadtxt(path, delimiter=None, comments="#", ndmin=2)
    except ValueError:
        rows = np.loadtxt(path, delimiter=",", comments="#", ndmin=2)
    if rows.shape[1] < 3:
        raise MeshError(f"{path}: expected at least 3 columns (x y z), got {rows.shape[1]}")
    return rows[:, :3]  # extra columns (normals, colours) are ignored


def load_point_cloud(
    path: str | os.PathLike, *, scale: float = 1.0, min_points: int = MIN_POINTS
) -> np.ndarray:
    """Read and validate an object's point cloud ``(N, 3)`` float64 from ``.npy``/``.npz``/
    ``.ply``/``.xyz``/``.txt``; coordinates are multiplied by ``scale`` (units to metres)."""
    pts = read_point_cloud(path, scale=scale)
    return validate_point_cloud(pts, min_points=min_points, source=str(path))


def read_point_cloud(
    path: str | os.PathLike, *, scale: float = 1.0, drop_invalid: bool = False
) -> np.ndarray:
    """The points ``(N, 3)`` of a cloud file (formats of ``load_point_cloud``) times
    ``scale``, of any extent (a camera's whole view), without the object checks;
    ``drop_invalid``: leave out non-finite points (a depth camera's missing pixels)."""
    path = Path(path)
    if not path.is_file():
        raise MeshError(f"{path}: no such file; give the path to a point cloud or mesh")
    suffix = path.suffix.lower()
    if suffix not in CLOUD_SUFFIXES:
        raise MeshError(f"{path}: unknown point-cloud format; use one of {CLOUD_SUFFIXES}")
    if not (np.isfinite(scale) and scale > 0):
        raise ConfigError(f"scale {scale!r} must be a positive number (e.g. 0.001 for mm)")
    try:
        if suffix == ".npy":
            pts = np.load(path, allow_pickle=False)
        elif suffix == ".npz":
            pts = _read_npz(path)
        elif suffix == ".ply":
            pts = np.asarray(trimesh.load(path, process=False).vertices)
        else:
            pts = _read_text(path)
    except MeshError:
        raise
    except Exception as exc:  # corrupt files surface as many exception types
        raise MeshError(f"{path}: could not be read as a point cloud ({exc})") from exc
    pts = np.asarray(pts)
    if pts.ndim != 2 or pts.shape[1] != 3 or not np.issubdtype(pts.dtype, np.number):
        raise MeshError(f"{path}: expected an (N, 3) array of xyz points, got {pts.shape}")
    pts = pts.astype(np.float64) * scale
    return pts[np.isfinite(pts).all(axis=1)] if drop_invalid else pts


def load_geometry(path: str | os.PathLike, *, scale: float = 1.0):
    """A ``trimesh.Trimesh`` if ``path`` holds a mesh with faces, else a validated point
    cloud ``(N, 3)`` float64 (point-cloud formats, or a ``.ply`` without faces)."""
    path = Path(path)
    if not path.is_file():
        raise MeshError(f"{path}: no such file; give the path to a mesh or point cloud")
    suffix = path.suffix.lower()
    if suffix in (".npy", ".npz", ".xyz", ".txt"):
        return load_point_cloud(path, scale=scale)
    if not (np.isfinite(scale) and scale > 0):
        raise ConfigError(f"scale {scale!r} must be a positive number (e.g. 0.001 for mm)")
    try:
        geom = trimesh.load(path, process=False, force=None)
    except Exception as exc:
        raise MeshError(f"{path}: not a readable mesh or point cloud ({exc})") from exc
    if isinstance(geom, trimesh.Scene):
        geom = geom.to_geometry() if geom.geometry else None
    if isinstance(geom, trimesh.Trimesh) and len(geom.faces) > 0:
        if not np.isfinite(geom.vertices).all():
            raise MeshError(f"{path}: mesh has non-finite vertices; repair or re-export it")
        if scale != 1.0:
            geom = geom.copy()
            geom.apply_scale(scale)
        return geom
    if isinstance(geom, trimesh.PointCloud | trimesh.Trimesh):
        return validate_point_cloud(np.asarray(geom.vertices) * scale, source=str(path))
    raise MeshError(f"{path}: holds no mesh or point cloud; export the object as OBJ/STL/PLY")


def to_point_cloud(geometry, n: int = 4096, *, seed: Seed = 0) -> np.ndarray:
    """``(n, 3)`` points from a mesh (area-weighted surface samples) or a cloud (itself if it
    has ``n`` points; farthest-point subsample if more; random repeats if fewer)."""
    if isinstance(geometry, trimesh.Trimesh):
        return sample_surface(geometry, n, seed=seed)[0]
    pts = validate_point_cloud(geometry, min_points=1)
    if len(pts) == n:
        return pts
    rng = _rng(seed)
    if len(pts) > n:
        return pts[farthest_point_sampling(pts, n, start=int(rng.integers(len(pts))))]
    extra = rng.integers(len(pts), size=n - len(pts))
    return np.concatenate([pts, pts[extra]])
