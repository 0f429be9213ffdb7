"""The object as a robot would perceive it: a degraded copy of the true mesh.

    seen = perceived_mesh(mesh, PerceptionConfig(), seed=7)   # object frame, watertight
    scaled = scale_axes(mesh, (1.05, 0.97, 1.02))              # per-axis, about the frame

Model (``docs/eval.md``, "Reality gap"): the mesh is re-meshed to edges of at most
``max_edge`` (so that the noise has support everywhere, also on an 8-vertex box), scaled
per axis by factors drawn from ``U[scale]`` (a depth camera's reconstruction gets the size
wrong by a few per cent: calibration, edge bleeding) and every vertex is moved along its
normal by a smooth random field of standard deviation ``normal_noise``, clipped at 2σ
(depth noise after fusion: ``smoothing`` passes of neighbour averaging make it spatially
correlated, as TSDF fusion does); vertices on the table plane stay on it (the camera sees
the table the object stands on, not its underside). The result is re-normalised into the
object frame convention (bounding-box centre at x = y = 0, lowest point z = 0) as a
perception pipeline would define the frame from what it sees. Displacement along normals
keeps a closed mesh closed for noise below the feature size, so mass properties, SDF and
convex decomposition stay valid.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import trimesh

from dexnoma.errors import ConfigError

_SUPPORT_BAND = 1e-4  # m: vertices this close to z = 0 are on the table plane


@dataclass(frozen=True)
class PerceptionConfig:
    """Perception error. ``scale``: range of the per-axis factor; ``normal_noise`` (m):
    std of the displacement along vertex normals; ``smoothing``: neighbour-averaging
    passes of the noise field; ``max_edge`` (m): re-meshing edge length before the noise."""

    scale: tuple[float, float] = (0.93, 1.07)
    normal_noise: float = 0.0015
    smoothing: int = 2
    max_edge: float = 0.006

    def validate(self) -> None:
        lo, hi = self.scale
        if not 0.5 <= lo <= hi <= 1.5:
            raise ConfigError(f"perception scale range must lie in [0.5, 1.5], got {self.scale}")
        if not 0.0 <= self.normal_noise <= 0.01:
            raise ConfigError(f"normal_noise must be in [0, 0.01] m, got {self.normal_noise}")
        if self.smoothing < 0 or self.max_edge <= 0:
            raise ConfigError("smoothing must be >= 0 and max_edge > 0")

    def to_dict(self) -> dict:
        return asdict(self)


def scale_axes(mesh: trimesh.Trimesh, factors) -> trimesh.Trimesh:
    """A copy of ``mesh`` scaled by ``factors (3,)`` about the object-frame origin (the
    bottom stays at z = 0, the xy centre at 0)."""
    out = mesh.copy()
    out.apply_transform(np.diag([*np.asarray(factors, dtype=np.float64), 1.0]))
    return out


def renormalize(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """Translate so that the bounding box's xy centre is at 0 and the lowest point at z = 0."""
    lo, hi = mesh.bounds
    mesh.apply_translation([-(lo[0] + hi[0]) / 2, -(lo[1] + hi[1]) / 2, -lo[2]])
    return mesh


def _smooth_field(mesh: trimesh.Trimesh, field: np.ndarray, passes: int) -> np.ndarray:
    """``passes`` rounds of ``f ← (f + mean of the neighbours' f) / 2`` on the vertex graph."""
    import scipy.sparse as sp

    n = len(mesh.vertices)
    e = mesh.edges_unique
    adj = sp.coo_matrix(
        (np.ones(2 * len(e)), (np.r_[e[:, 0], e[:, 1]], np.r_[e[:, 1], e[:, 0]])), (n, n)
    ).tocsr()
    deg = np.maximum(np.asarray(adj.sum(axis=1)).ravel(), 1.0)
    for _ in range(passes):
        field = 0.5 * field + 0.5 * (adj @ field) / deg
    return field


def perceived_mesh(
    mesh: trimesh.Trimesh, config: PerceptionConfig | None = None, seed: int = 0
) -> trimesh.Trimesh:
    """The degraded copy of ``mesh`` (object frame) described in the module docstring;
    same ``seed``, same mesh."""
    config = PerceptionConfig() if config is None else config
    config.validate()
    rng = np.random.default_rng(seed)
    v, f = trimesh.remesh.subdivide_to_size(
        np.asarray(mesh.vertices), np.asarray(mesh.faces), config.max_edge, max_iter=12
    )
    fine = trimesh.Trimesh(v, f, process=True)
    factors = rng.uniform(*config.scale, size=3)
    fine = scale_axes(fine, factors)
    if config.normal_noise > 0:
        noise = _smooth_field(fine, rng.standard_normal(len(fine.vertices)), config.smoothing)
        noise = np.clip(noise / max(float(noise.std()), 1e-12), -2.0, 2.0) * config.normal_noise
        normals = np.asarray(fine.vertex_normals)
        moved = fine.vertices + noise[:, None] * normals
        support = fine.vertices[:, 2] < _SUPPORT_BAND  # what rests on the table stays there
        moved[support, 2] = 0.0
        fine = trimesh.Trimesh(moved, fine.faces, process=False)
    return renormalize(fine)


def surface_deviation(a: trimesh.Trimesh, b: trimesh.Trimesh, n: int = 2000) -> float:
    """RMS distance (m) from ``n`` surface samples of ``a`` to the surface of ``b``."""
    points, _ = trimesh.sample.sample_surface(a, n, seed=0)
    _, dist, _ = trimesh.proximity.closest_point(b, points)
    return float(np.sqrt(np.mean(dist**2)))
