"""Exact signed distances to a triangle mesh (libigl) and the SDF grid built from them.

Sign convention (as in :mod:`dexnoma.objects.sdf`): **positive outside, negative inside**,
metres, float64.

:func:`signed_distance` is ``igl.signed_distance`` (an AABB tree, exact closest points).
The sign is the angle-weighted pseudonormal of the closest feature (Bærentzen & Aanæs
2005) for a closed, consistently wound, single-piece mesh, and the generalised winding
number (Jacobson et al. 2013; inside where ``|w| > 0.5``) otherwise, so that several
touching or overlapping closed parts count as their union and small holes do not flip
whole regions.

:func:`build_sdf_grid` computes exact distances only where the grid needs them: on a
lattice of stride 8 everywhere, then at each halving of the stride only at the new nodes
that may lie within ``BAND_CELLS`` grid spacings ``h`` of the surface (a Lipschitz bound
from the coarser lattice: ``|d(x)| ≥ |d(c)| − |x − c|``, so every node with
``|d| < 2 h``, which includes every corner of a cell the surface crosses, is exact) or
where the coarser lattice's second differences predict an interpolation error above
``INTERPOLATION_ERROR · h`` (curved or kinked field: medial surfaces, concave parts).
The other new nodes take the trilinear interpolation of the coarser lattice.
"""

from __future__ import annotations

import itertools
import math

import igl
import numpy as np
import trimesh

from dexnoma.errors import ConfigError, MeshError

COARSE_STRIDE = 8
"""Stride (in grid spacings) of the lattice where every node is exact."""
BAND_CELLS = 2.0
"""New nodes that may lie within this many grid spacings of the surface are exact."""
INTERPOLATION_ERROR = 0.1
"""Target error (in grid spacings) of a node interpolated from the coarser lattice."""


def mesh_arrays(mesh: trimesh.Trimesh) -> tuple[np.ndarray, np.ndarray]:
    """``(vertices (V, 3) float64, faces (F, 3) int64)``, contiguous, checked."""
    v = np.ascontiguousarray(mesh.vertices, dtype=np.float64)
    f = np.ascontiguousarray(mesh.faces, dtype=np.int64)
    if f.ndim != 2 or f.shape[1:] != (3,) or len(f) == 0 or not np.isfinite(v).all():
        raise MeshError("mesh has no triangles or non-finite vertices; repair it first")
    return v, f


def sign_type(mesh: trimesh.Trimesh):
    """libigl's sign method for ``mesh``: pseudonormal for one closed consistently wound
    piece, the exact generalised winding number for anything else."""
    single = mesh.is_watertight and mesh.is_winding_consistent and mesh.body_count == 1
    if single:
        return igl.SIGNED_DISTANCE_TYPE_PSEUDONORMAL
    return igl.SIGNED_DISTANCE_TYPE_WINDING_NUMBER


def signed_distance(mesh: trimesh.Trimesh, points: np.ndarray) -> np.ndarray:
    """Exact signed distance ``(N,)`` float64 of points ``(N, 3)`` to ``mesh``."""
    v, f = mesh_arrays(mesh)
    return _signed(points, v, f, sign_type(mesh))


def _signed(points: np.ndarray, v: np.ndarray, f: np.ndarray, sign) -> np.ndarray:
    pts = np.ascontiguousarray(np.asarray(points, dtype=np.float64).reshape(-1, 3))
    if len(pts) == 0:
        return np.zeros(0)
    return igl.signed_distance(pts, v, f, sign)[0]


def grid_layout(vertices: np.ndarray, resolution: int, padding: float):
    """``(origin (3,), spacing, shape)`` of the grid over the padded bounding box:
    isotropic spacing, ``max(shape) = resolution``, centred on the box."""
    if isinstance(resolution, bool) or not isinstance(resolution, int | np.integer):
        raise ConfigError(f"SDF resolution {resolution!r} must be an integer in 8..512")
    if not 8 <= resolution <= 512:
        raise ConfigError(f"SDF resolution {resolution} must be in 8..512 (default 96)")
    if not (np.isfinite(padding) and padding > 0):
        raise ConfigError(f"SDF padding {padding!r} m must be positive (default 0.02)")
    lo, hi = vertices.min(axis=0) - padding, vertices.max(axis=0) + padding
    spacing = float((hi - lo).max() / (resolution - 1))
    shape = tuple(int(s) for s in np.ceil((hi - lo) / spacing - 1e-9).astype(int) + 1)
    origin = (lo + hi) / 2 - spacing * (np.array(shape) - 1) / 2
    return origin, spacing, shape


def build_sdf_grid(mesh: trimesh.Trimesh, resolution: int = 96, padding: float = 0.02):
    """Signed distances on the padded bounding box of ``mesh``.

    Returns ``(grid (nx, ny, nz) float32, origin (3,) float64, spacing float)``; node
    ``(i, j, k)`` lies at ``origin + spacing * (i, j, k)``; ``max(nx, ny, nz) = resolution``.
    """
    v, f = mesh_arrays(mesh)
    origin, spacing, shape = grid_layout(v, resolution, padding)
    sign = sign_type(mesh)

    def exact(index: np.ndarray) -> np.ndarray:  # (N, 3) lattice indices → distances
        return _signed(origin + spacing * index, v, f, sign)

    s = COARSE_STRIDE
    ext = [-(-(n - 1) // s) * s + 1 for n in shape]  # lattice covering the grid, stride s
    coarse = np.stack(np.meshgrid(*[np.arange(0, e, s) for e in ext], indexing="ij"), -1)
    d = exact(coarse.reshape(-1, 3)).reshape(coarse.shape[:3])
    while s > 1:
        s //= 2
        d = _refine(d, s, spacing, exact)
    return d[: shape[0], : shape[1], : shape[2]].astype(np.float32), origin, spacing


def _refine(d: np.ndarray, s: int, spacing: float, exact) -> np.ndarray:
    """Values on the lattice of stride ``s`` from those ``d (m0, m1, m2)`` of stride ``2s``:
    trilinear midpoints, replaced by exact distances where a node may be near the surface
    or where the coarse field is not smooth enough for the midpoint to be within
    ``INTERPOLATION_ERROR`` spacings.

    A new node has a parity per axis (1: between two coarse nodes along that axis); its
    coarse neighbours are the ``2^k`` corners over its ``k`` odd axes, each ``s√k``
    spacings away, so ``max_c |d_c| − s√k·h`` bounds its distance from below, and
    ``max_c |Δ²d_c| / 8`` (second differences along the axes) estimates the error of the
    interpolation.
    """
    fine = d
    for ax in range(3):  # separable linear interpolation = trilinear
        a = np.moveaxis(fine, ax, 0)
        out = np.empty((2 * a.shape[0] - 1,) + a.shape[1:])
        out[0::2], out[1::2] = a, 0.5 * (a[:-1] + a[1:])
        fine = np.moveaxis(out, 0, ax)
    rough = np.zeros_like(d)  # max over axes of |second difference|
    for ax in range(3):
        a = np.moveaxis(d, ax, 0)
        if len(a) > 2:
            dd = np.abs(a[:-2] - 2 * a[1:-1] + a[2:])
            r = np.moveaxis(rough, ax, 0)
            r[1:-1] = np.maximum(r[1:-1], dd)
            r[0], r[-1] = np.maximum(r[0], dd[0]), np.maximum(r[-1], dd[-1])
    absd, todo = np.abs(d), []
    for parity in itertools.product((0, 1), repeat=3):
        k = sum(parity)
        if k == 0:
            continue  # the coarse nodes keep their values
        dist, curv = absd, rough
        for ax in range(3):
            if parity[ax]:
                lo, hi = [slice(None)] * 3, [slice(None)] * 3
                lo[ax], hi[ax] = slice(None, -1), slice(1, None)
                dist = np.maximum(dist[tuple(lo)], dist[tuple(hi)])
                curv = np.maximum(curv[tuple(lo)], curv[tuple(hi)])
        # + h / 2: room for the error of coarse values that were themselves interpolated
        near = dist - s * math.sqrt(k) * spacing < (BAND_CELLS + 0.5) * spacing
        rough_here = curv > 8 * INTERPOLATION_ERROR * spacing
        todo.append(2 * np.argwhere(near | rough_here) + np.array(parity))  # stride-s units
    index = np.concatenate(todo)
    if len(index):
        fine[tuple(index.T)] = exact(index * s)
    return fine
