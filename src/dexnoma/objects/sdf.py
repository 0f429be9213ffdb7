"""Signed distance field of an object: a grid read by trilinear interpolation.

Sign convention: **positive outside the object, negative inside, zero on the surface**;
distances in metres, in the object frame. The gradient of the field is the outward unit
normal near the surface.

:class:`ObjectSDF` samples the signed distance on a regular grid over the padded bounding
box (:func:`dexnoma.objects.mesh_sdf.build_sdf_grid`, exact distances from libigl) and
reads it by trilinear interpolation in torch (any device, float32 or float64). A read is
one operation that returns the value and its analytic gradient together
(:class:`TrilinearSDF`, a ``torch.autograd.Function``): the backward pass is one multiply,
not autograd through an interpolation kernel. Outside the grid box the value is the
distance to the box plus the value at the clamped point: continuous, positive, growing like
the distance. :meth:`ObjectSDF.exact` gives exact (non-grid) signed distances, in numpy,
for refinement and validation.

Grid: isotropic spacing ``h = longest padded side / (resolution - 1)``; defaults
``resolution=96``, ``padding=0.02`` m, so ``h`` is 0.7 mm for a 3 cm object, 1.5 mm for a
10 cm one and 3.6 mm for 30 cm. Grids are cached on disk as ``.npz`` keyed by a hash of
the mesh and the grid parameters, in ``$DEXNOMA_CACHE_DIR/sdf`` (default
``~/.cache/dexnoma/sdf``). See ``docs/geometry.md`` for measured accuracy and speed.
"""

from __future__ import annotations

import hashlib
import os
import warnings
from pathlib import Path

import numpy as np
import torch
import trimesh
from torch import Tensor

from dexnoma.atomic import atomic_savez
from dexnoma.errors import ConfigError
from dexnoma.objects import mesh_sdf
from dexnoma.objects.mesh_sdf import build_sdf_grid

SDF_FORMAT_VERSION = 2
CORNER_TABLE_MAX_CELLS = 1 << 22
"""Grids with at most this many cells read their 8 corners from one ``(cells, 8)`` table."""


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
        self._copies: dict[tuple[torch.device, torch.dtype], _GridTensors] = {}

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
    def negative_box(self) -> np.ndarray:
        """``(2, 3)`` box outside of which the field is non-negative: the cells with a
        negative corner (empty box at the origin when no node is negative)."""
        neg = np.argwhere(self._grid.detach().cpu().numpy() < 0)
        if len(neg) == 0:
            return np.stack([self._origin, self._origin])
        return self._origin + self.spacing * np.stack([neg.min(0) - 1, neg.max(0) + 1])

    @property
    def device(self) -> torch.device:
        return self._grid.device

    @property
    def dtype(self) -> torch.dtype:
        return self._grid.dtype

    def to(self, device=None, dtype: torch.dtype | None = None) -> ObjectSDF:
        """A copy on ``device`` / in ``dtype`` (sharing the mesh)."""
        return ObjectSDF(
            self._grid.to(device=device, dtype=dtype), self._origin, self.spacing, self.mesh
        )

    # -- queries --------------------------------------------------------------------------
    def _tensors(self, device: torch.device, dtype: torch.dtype) -> _GridTensors:
        """The grid's read-side tensors on ``device`` in ``dtype`` (made once, kept)."""
        key = (device, dtype)
        if key not in self._copies:
            self._copies[key] = _GridTensors.make(self, device, dtype)
        return self._copies[key]

    def query(self, points: Tensor) -> Tensor:
        """Signed distance ``(...)`` at points ``(..., 3)`` (m, object frame), differentiable
        w.r.t. ``points`` (first order: the analytic gradient of the trilinear read)."""
        if not (points.is_floating_point() and points.shape[-1:] == (3,)):
            raise ConfigError(f"SDF points must be a float tensor (..., 3); got {points.shape}")
        grid = self._tensors(points.device, points.dtype)
        if torch.is_grad_enabled() and points.requires_grad:
            return TrilinearSDF.apply(points, grid)
        return grid.read(points, with_grad=False)[0]

    def query_with_grad(self, points: Tensor) -> tuple[Tensor, Tensor]:
        """Signed distance ``(...)`` and its gradient ``(..., 3)`` w.r.t. the points, both
        detached (for optimisers that apply the chain rule themselves)."""
        if not (points.is_floating_point() and points.shape[-1:] == (3,)):
            raise ConfigError(f"SDF points must be a float tensor (..., 3); got {points.shape}")
        with torch.no_grad():
            return self._tensors(points.device, points.dtype).read(points.detach())

    def normals(self, points: Tensor) -> Tensor:
        """Unit gradient ``(..., 3)`` of the field: the outward normal near the surface."""
        _, grad = self.query_with_grad(points)
        return grad / grad.norm(dim=-1, keepdim=True).clamp_min(1e-12)

    def exact(self, points) -> np.ndarray:
        """Exact signed distance ``(...)`` (float64 numpy, not differentiable) from the mesh
        (libigl, :func:`dexnoma.objects.mesh_sdf.signed_distance`)."""
        if self.mesh is None:
            raise ConfigError("this SDF has no mesh; build it with ObjectSDF.from_mesh(mesh)")
        if isinstance(points, Tensor):
            points = points.detach().cpu().numpy()
        pts = np.asarray(points, dtype=np.float64)
        return mesh_sdf.signed_distance(self.mesh, pts.reshape(-1, 3)).reshape(pts.shape[:-1])


class _GridTensors:
    """A grid laid out for reading on one device and dtype.

    ``corners``: ``(8, cells)`` corner values per cell (corner ``(a, b, c)`` in row
    ``4a + 2b + c``) when the grid has at most :data:`CORNER_TABLE_MAX_CELLS` cells, else the
    flat node values with ``offsets (8, 1)``; ``strides (3, 1)`` turn a cell index into a
    column. Reads work on ``(3, N)`` and ``(8, N)`` arrays: every step is a contiguous
    elementwise operation.
    """

    def __init__(self, corners, offsets, strides, lo, spacing, upper, cell_max):
        self.corners, self.offsets, self.strides = corners, offsets, strides
        self.lo, self.spacing, self.upper, self.cell_max = lo, spacing, upper, cell_max

    @classmethod
    def make(cls, sdf: ObjectSDF, device: torch.device, dtype: torch.dtype) -> _GridTensors:
        g = sdf.grid.to(device=device, dtype=dtype)
        nx, ny, nz = g.shape
        if (nx - 1) * (ny - 1) * (nz - 1) <= CORNER_TABLE_MAX_CELLS:
            cells = g.unfold(0, 2, 1).unfold(1, 2, 1).unfold(2, 2, 1)  # (cx, cy, cz, 2, 2, 2)
            corners, offsets = cells.reshape(-1, 8).T.contiguous(), None
            strides = [(ny - 1) * (nz - 1), nz - 1, 1]
        else:
            corners = g.reshape(-1)
            strides = [ny * nz, nz, 1]
            offsets = torch.tensor(
                [[a * strides[0] + b * nz + c] for a in (0, 1) for b in (0, 1) for c in (0, 1)],
                device=device,
            )
        n = torch.tensor(g.shape, dtype=dtype, device=device)[:, None]
        return cls(
            corners,
            offsets,
            torch.tensor(strides, device=device)[:, None],
            torch.as_tensor(sdf._origin, dtype=dtype, device=device)[:, None],
            sdf.spacing,
            n - 1,
            n - 2,
        )

    def read(self, points: Tensor, with_grad: bool = True) -> tuple[Tensor, Tensor | None]:
        """Value ``(...)`` and gradient ``(..., 3)`` (or ``None``) at points ``(..., 3)``."""
        u = (points.reshape(-1, 3).T - self.lo) / self.spacing  # (3, N), grid units
        uc = torch.minimum(torch.maximum(u, torch.zeros_like(self.upper)), self.upper)
        cell = torch.minimum(uc.floor(), self.cell_max)
        t = uc - cell  # (3, N) in [0, 1]; NaN stays NaN
        col = (torch.nan_to_num(cell).long() * self.strides).sum(0)
        if self.offsets is None:
            c = self.corners.index_select(1, col)  # (8, N)
        else:
            c = self.corners[col + self.offsets]
        tx, ty, tz = t[0], t[1], t[2]
        dz = c[1::2] - c[0::2]  # (4, N), rows (x, y) = 00, 01, 10, 11
        e = torch.addcmul(c[0::2], tz, dz)  # interpolated along z
        dy = e[1::2] - e[0::2]  # (2, N), rows x = 0, 1
        f = torch.addcmul(e[0::2], ty, dy)  # and along y
        dx = f[1] - f[0]
        value = torch.addcmul(f[0], tx, dx)
        r = (u - uc) * self.spacing  # outside the box: offset from the clamped point
        dist = torch.linalg.vector_norm(r, dim=0)
        value = (value + dist).reshape(points.shape[:-1])
        if not with_grad:
            return value, None
        gz = torch.addcmul(dz[0::2], ty, dz[1::2] - dz[0::2])  # (2, N)
        grad = torch.stack(
            [dx, torch.addcmul(dy[0], tx, dy[1] - dy[0]), torch.addcmul(gz[0], tx, gz[1] - gz[0])]
        )
        grad = grad * ((u == uc).to(u.dtype) / self.spacing)  # clamped axes: no gradient
        grad = torch.addcmul(grad, r, dist.clamp_min(torch.finfo(r.dtype).tiny).reciprocal())
        return value, grad.T.reshape(points.shape)


class TrilinearSDF(torch.autograd.Function):
    """``value = trilinear(grid, points)`` with the analytic gradient saved by the forward
    pass; the backward pass is ``grad_out · ∇value`` (first order only)."""

    @staticmethod
    def forward(ctx, points: Tensor, grid: _GridTensors) -> Tensor:
        value, grad = grid.read(points)
        ctx.save_for_backward(grad)
        return value

    @staticmethod
    @torch.autograd.function.once_differentiable
    def backward(ctx, grad_out: Tensor):
        (grad,) = ctx.saved_tensors
        return grad_out[..., None] * grad, None
