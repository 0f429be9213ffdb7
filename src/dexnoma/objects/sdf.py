"""Signed distance field of an object: a grid read by differentiable trilinear interpolation.

Sign convention: **positive outside the object, negative inside, zero on the surface**;
distances in metres, in the object frame. The gradient of the field is the outward unit
normal near the surface.

:class:`ObjectSDF` samples the signed distance on a regular grid over the padded bounding
box and reads it by trilinear interpolation in torch (any device, float32 or float64,
differentiable w.r.t. the points). Outside the grid box the value is the distance to the
box plus the value at the clamped point: continuous, positive, growing like the distance.
:meth:`ObjectSDF.exact` gives exact (non-grid) signed distances, in numpy, for near-surface
refinement and validation (:mod:`dexnoma.objects.mesh_distance`).

Grid: isotropic spacing ``h = longest padded side / (resolution - 1)``; defaults
``resolution=96``, ``padding=0.02`` m, so ``h`` is 0.7 mm for a 3 cm object, 1.5 mm for a
10 cm one and 3.6 mm for 30 cm. Nodes within ``2 h`` of the surface hold exact distances;
farther ones the exact distance to the best triangle of a coarse-to-fine search (exact
except near medial surfaces, within 0.25 mm there in our tests). Node signs come from ray
winding numbers along x, y and z (majority vote), so touching or overlapping parts count
as their union. Grids are cached on disk as ``.npz`` keyed by a hash of the mesh and the
grid parameters, in ``$DEXNOMA_CACHE_DIR/sdf`` (default ``~/.cache/dexnoma/sdf``).
See ``docs/geometry.md`` for measured accuracy and speed.
"""

from __future__ import annotations

import hashlib
import os
import warnings
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
import trimesh
from torch import Tensor

from dexnoma.atomic import atomic_savez
from dexnoma.errors import ConfigError
from dexnoma.objects.mesh_distance import MeshDistance, inside_by_rays

SDF_FORMAT_VERSION = 1
_CORNERS = [(i, j, k) for i in (0, 1) for j in (0, 1) for k in (0, 1)]


def default_cache_dir() -> Path:
    """``$DEXNOMA_CACHE_DIR/sdf``, or ``~/.cache/dexnoma/sdf``."""
    env = os.environ.get("DEXNOMA_CACHE_DIR")
    return (Path(env) if env else Path.home() / ".cache" / "dexnoma") / "sdf"


def mesh_key(mesh: trimesh.Trimesh, resolution: int, padding: float) -> str:
    """Cache key: sha256 of the vertices, faces and grid parameters (32 hex digits)."""
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(mesh.vertices, dtype=np.float64).tobytes())
    h.update(np.ascontiguousarray(mesh.faces, dtype=np.int64).tobytes())
    h.update(f"v{SDF_FORMAT_VERSION} r{resolution} p{float(padding)!r}".encode())
    return h.hexdigest()[:32]


def _nodes(origin: np.ndarray, spacing: float, index: list[np.ndarray]) -> np.ndarray:
    axes = [origin[i] + spacing * index[i] for i in range(3)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)


def _coarse_to_fine(dist: MeshDistance, origin: np.ndarray, spacing: float, shape) -> np.ndarray:
    """Unsigned distance ``(nx * ny * nz,)`` of every node to the best triangle of a
    coarse-to-fine search: KD-tree candidates on a coarse lattice (stride 2^k, about 16k
    nodes), then at each finer level the closest triangles of the 8 enclosing coarser nodes
    followed by a closest-feature walk. An upper bound of the distance, exact except near
    medial surfaces (where the candidates are all nearly as close)."""
    stride = 1 << max(0, int(np.ceil(np.log2(max(shape) / 24))))
    best = np.zeros(shape, dtype=np.int64)
    prev = None
    while True:
        index = [np.unique(np.r_[np.arange(0, n, stride), n - 1]) for n in shape]
        pts = _nodes(origin, spacing, index).reshape(-1, 3)
        if prev is None:
            d, face, _, _ = dist.nearest_upper(pts)
        else:
            corners = []
            for ax in range(3):
                j = np.searchsorted(prev[ax], index[ax], side="right") - 1
                lo = prev[ax][j]
                hi = prev[ax][np.minimum(j + 1, len(prev[ax]) - 1)]
                corners.append((lo, np.where(lo == index[ax], lo, hi)))
            cand = np.stack(
                [best[np.ix_(corners[0][a], corners[1][b], corners[2][c])].ravel()
                 for a, b, c in _CORNERS],
                axis=1,
            )  # fmt: skip
            same = (cand == cand[:, :1]).all(axis=1)  # one candidate: take it as it is
            d, face = np.empty(len(pts)), cand[:, 0].copy()
            d[same] = dist.best_of(pts[same], cand[same, :1])[0]
            mixed = np.flatnonzero(~same)
            found = dist.descend(pts[mixed], dist.best_of(pts[mixed], cand[mixed]))
            d[mixed], face[mixed] = found[0], found[1]
        best[np.ix_(*index)] = face.reshape([len(i) for i in index])
        if stride == 1:
            return d
        prev, stride = index, stride // 2


def build_sdf_grid(mesh: trimesh.Trimesh, resolution: int = 96, padding: float = 0.02):
    """Signed distances on the padded bounding box of ``mesh``.

    Returns ``(grid (nx, ny, nz) float32, origin (3,) float64, spacing float)``; node
    ``(i, j, k)`` lies at ``origin + spacing * (i, j, k)``; ``max(nx, ny, nz) = resolution``.
    """
    if isinstance(resolution, bool) or not isinstance(resolution, int | np.integer):
        raise ConfigError(f"SDF resolution {resolution!r} must be an integer in 8..512")
    if not 8 <= resolution <= 512:
        raise ConfigError(f"SDF resolution {resolution} must be in 8..512 (default 96)")
    if not (np.isfinite(padding) and padding > 0):
        raise ConfigError(f"SDF padding {padding!r} m must be positive (default 0.02)")
    dist = MeshDistance(mesh)
    lo, hi = dist.vertices.min(axis=0) - padding, dist.vertices.max(axis=0) + padding
    spacing = float((hi - lo).max() / (resolution - 1))
    shape = tuple(int(s) for s in np.ceil((hi - lo) / spacing - 1e-9).astype(int) + 1)
    origin = (lo + hi) / 2 - spacing * (np.array(shape) - 1) / 2
    d = _coarse_to_fine(dist, origin, spacing, shape)
    band = np.flatnonzero(d < 2 * spacing)
    nodes = _nodes(origin, spacing, [np.arange(n) for n in shape]).reshape(-1, 3)
    d[band] = dist.closest(nodes[band], upper=d[band])[0]
    votes = sum(inside_by_rays(dist.tris, origin, spacing, shape, ax) for ax in range(3))
    grid = np.where(votes.reshape(-1) >= 2, -d, d).reshape(shape)
    return grid.astype(np.float32), origin, spacing


class ObjectSDF:
    """A signed distance grid (positive outside) with torch queries.

    Args:
        grid: ``(nx, ny, nz)`` signed distances at ``origin + spacing * (i, j, k)``, m.
        origin: ``(3,)`` position of node ``(0, 0, 0)`` in the object frame, m.
        spacing: node spacing, m.
        mesh: the mesh it came from (for :meth:`exact`), optional.

    Queries accept float points of any shape ``(..., 3)``, dtype and device; the grid is
    copied to the points' device and dtype once and kept (:meth:`to` moves it ahead).
    """

    def __init__(self, grid, origin, spacing: float, mesh: trimesh.Trimesh | None = None):
        g = torch.as_tensor(grid)
        if g.ndim != 3 or min(g.shape) < 2 or not g.is_floating_point():
            raise ConfigError(f"SDF grid must be a float (nx, ny, nz) array, n >= 2; got {g.shape}")
        self._grid = g
        self._origin = np.asarray(origin, dtype=np.float64).reshape(3)
        self.spacing = float(spacing)
        self.mesh = mesh
        self._exact: MeshDistance | None = None
        self._copies: dict[tuple[torch.device, torch.dtype], tuple[Tensor, ...]] = {}

    @classmethod
    def from_mesh(
        cls,
        mesh: trimesh.Trimesh,
        *,
        resolution: int = 96,
        padding: float = 0.02,
        cache: bool = True,
        cache_dir: str | os.PathLike | None = None,
    ) -> ObjectSDF:
        """Build (or read from the cache) the grid of a watertight mesh in the object frame."""
        if not cache:
            return cls(*build_sdf_grid(mesh, resolution, padding), mesh=mesh)
        root = Path(cache_dir) if cache_dir is not None else default_cache_dir()
        path = root / f"{mesh_key(mesh, resolution, padding)}.npz"
        if path.is_file():
            try:
                return cls.load(path, mesh=mesh)
            except (OSError, ValueError, KeyError):
                pass  # unreadable or stale entry: rebuild and overwrite it
        sdf = cls(*build_sdf_grid(mesh, resolution, padding), mesh=mesh)
        try:
            sdf.save(path)
        except OSError as exc:
            warnings.warn(f"SDF cache not written to {root}: {exc}", stacklevel=2)
        return sdf

    def save(self, path: str | os.PathLike) -> None:
        """Write ``.npz`` (grid float32, origin, spacing, version) atomically."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_savez(
            path,
            grid=self._grid.detach().cpu().numpy().astype(np.float32),
            origin=self._origin,
            spacing=np.float64(self.spacing),
            version=np.int64(SDF_FORMAT_VERSION),
        )

    @classmethod
    def load(cls, path: str | os.PathLike, mesh: trimesh.Trimesh | None = None) -> ObjectSDF:
        """Read a grid written by :meth:`save` (``allow_pickle=False``)."""
        with np.load(path, allow_pickle=False) as z:
            if int(z["version"]) != SDF_FORMAT_VERSION:
                raise ValueError(f"SDF file version {int(z['version'])} != {SDF_FORMAT_VERSION}")
            grid, origin, spacing = z["grid"], z["origin"], float(z["spacing"])
        if grid.ndim != 3 or origin.shape != (3,) or not np.isfinite(grid).all():
            raise ValueError(f"{path}: not an SDF grid")
        return cls(grid, origin, spacing, mesh=mesh)

    # -- properties -----------------------------------------------------------------------
    @property
    def grid(self) -> Tensor:
        """``(nx, ny, nz)`` signed distances at the nodes."""
        return self._grid

    @property
    def origin(self) -> Tensor:
        """``(3,)`` position of node ``(0, 0, 0)``, in the grid's dtype and device."""
        return torch.as_tensor(self._origin, dtype=self._grid.dtype, device=self._grid.device)

    @property
    def shape(self) -> tuple[int, int, int]:
        return tuple(self._grid.shape)

    @property
    def bounds(self) -> np.ndarray:
        """``(2, 3)`` lower and upper corners of the grid box, m."""
        return np.stack([self._origin, self._origin + self.spacing * (np.array(self.shape) - 1)])

    @property
    def device(self) -> torch.device:
        return self._grid.device

    @property
    def dtype(self) -> torch.dtype:
        return self._grid.dtype

    def to(self, device=None, dtype: torch.dtype | None = None) -> ObjectSDF:
        """A copy on ``device`` / in ``dtype`` (sharing the mesh and exact-distance data)."""
        out = ObjectSDF(self._grid.to(device=device, dtype=dtype), self._origin, self.spacing)
        out.mesh, out._exact = self.mesh, self._exact
        return out

    # -- queries --------------------------------------------------------------------------
    def _tensors(self, device: torch.device, dtype: torch.dtype) -> tuple[Tensor, ...]:
        """``(volume (1, 1, nz, ny, nx), lo (3,), hi (3,), scale (3,), shift (3,))`` on
        ``device`` in ``dtype``; ``scale * p + shift`` maps the box to ``[-1, 1]^3``."""
        key = (device, dtype)
        if key not in self._copies:
            vol = self._grid.to(device=device, dtype=dtype).permute(2, 1, 0).contiguous()
            lo = torch.as_tensor(self._origin, dtype=dtype, device=device)
            hi = lo + self.spacing * (torch.tensor(self.shape, device=device) - 1).to(dtype)
            scale = 2 / (hi - lo)
            self._copies[key] = (vol[None, None], lo, hi, scale, -1 - lo * scale)
        return self._copies[key]

    def query(self, points: Tensor) -> Tensor:
        """Signed distance ``(...)`` at points ``(..., 3)`` (m, object frame), differentiable
        w.r.t. ``points`` (first order; trilinear via ``grid_sample``)."""
        if not (points.is_floating_point() and points.shape[-1:] == (3,)):
            raise ConfigError(f"SDF points must be a float tensor (..., 3); got {points.shape}")
        vol, lo, hi, scale, shift = self._tensors(points.device, points.dtype)
        pc = torch.clamp(points, lo, hi)
        u = torch.addcmul(shift, pc, scale)  # x indexes the last volume axis
        inner = F.grid_sample(vol, u.reshape(1, -1, 1, 1, 3), align_corners=True)
        # outside the box: plus the distance to it (its gradient at 0 is 0; NaN stays NaN)
        return inner.reshape(points.shape[:-1]) + torch.linalg.vector_norm(points - pc, dim=-1)

    def query_with_grad(self, points: Tensor) -> tuple[Tensor, Tensor]:
        """Signed distance ``(...)`` and its gradient ``(..., 3)`` w.r.t. the points, both
        detached (for optimisers that apply the chain rule themselves)."""
        with torch.enable_grad():
            p = points.detach().requires_grad_(True)
            value = self.query(p)
            (grad,) = torch.autograd.grad(value.sum(), p)
        return value.detach(), grad

    def normals(self, points: Tensor) -> Tensor:
        """Unit gradient ``(..., 3)`` of the field: the outward normal near the surface."""
        _, grad = self.query_with_grad(points)
        return grad / grad.norm(dim=-1, keepdim=True).clamp_min(1e-12)

    def exact(self, points) -> np.ndarray:
        """Exact signed distance ``(...)`` (float64 numpy, not differentiable) from the mesh."""
        if self.mesh is None:
            raise ConfigError("this SDF has no mesh; build it with ObjectSDF.from_mesh(mesh)")
        if self._exact is None:
            self._exact = MeshDistance(self.mesh)
        if isinstance(points, Tensor):
            points = points.detach().cpu().numpy()
        return self._exact.signed_distance(np.asarray(points, dtype=np.float64))
