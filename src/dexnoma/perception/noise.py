"""A depth camera's errors on a clean z-depth image.

    noisy = add_depth_noise(depth, K, DepthNoise(), np.random.default_rng(0))

The model (``docs/perception.md``, with its sources):

- **axial noise** of standard deviation ``σ(z, θ) = a + b (z − z0)² + c θ² / (√z (π/2 − θ)²)``
  (m), z the depth, θ the angle between the surface normal and the viewing ray: Nguyen,
  Izadi and Lovell's model of a structured-light camera (3DIMPVT 2012; a = 1.2 mm,
  b = 1.9 mm/m², z0 = 0.4 m, c = 0.1 mm·√m). It grows with the square of the distance, as
  an active stereo camera's does (Intel's D400 RMS error ``z² · subpixel / (f · baseline)``
  is 1.3 mm at 0.6 m for a D435, against 1.3 mm here);
- **edge dropout**: pixels within ``edge_band`` pixels of a depth discontinuity larger
  than ``edge_jump`` lose their measurement with probability ``edge_dropout`` (the
  invalid band that the projector's and the second imager's occlusion leave at object
  borders); pixels seen at a grazing angle above ``max_incidence_deg`` are dropped;
- ``dropout``: a fraction of the remaining pixels lose their measurement at random;
- ``quantum`` (m): the stream's depth unit (1 mm for RealSense's default).

Lateral (in-image) noise is left out: at these distances it is under a pixel.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from dexnoma.errors import ConfigError
from dexnoma.perception.camera import Intrinsics


@dataclass(frozen=True)
class DepthNoise:
    """Parameters of the model in the module docstring (SI units)."""

    a: float = 0.0012
    b: float = 0.0019
    z0: float = 0.4
    c: float = 0.0001
    edge_jump: float = 0.01
    edge_band: int = 1
    edge_dropout: float = 0.9
    max_incidence_deg: float = 80.0
    dropout: float = 0.01
    quantum: float = 0.001

    def validate(self) -> None:
        if min(self.a, self.b, self.c, self.edge_jump, self.quantum) < 0:
            raise ConfigError("depth noise parameters must be non-negative")
        if not (0 <= self.edge_dropout <= 1 and 0 <= self.dropout < 1):
            raise ConfigError("depth noise dropout probabilities must lie in [0, 1)")

    def to_dict(self) -> dict:
        return asdict(self)


def incidence_angles(depth: np.ndarray, K: Intrinsics) -> np.ndarray:
    """``(H, W)`` angle (rad) between each pixel's surface normal (from the neighbours'
    back-projected points) and its viewing ray; π/2 where it cannot be estimated."""
    h, w = depth.shape
    v, u = np.mgrid[0:h, 0:w]
    P = np.stack([(u - K.cx) * depth / K.fx, (v - K.cy) * depth / K.fy, depth], axis=-1)
    du = np.zeros_like(P)
    dv = np.zeros_like(P)
    du[:, 1:-1] = P[:, 2:] - P[:, :-2]
    dv[1:-1] = P[2:] - P[:-2]
    n = np.cross(du, dv)
    norm_n = np.linalg.norm(n, axis=-1)
    ray = P / np.maximum(np.linalg.norm(P, axis=-1, keepdims=True), 1e-12)
    with np.errstate(invalid="ignore", divide="ignore"):
        cos = np.abs(np.sum(n * ray, axis=-1)) / norm_n
    angle = np.arccos(np.clip(np.nan_to_num(cos, nan=0.0), 0.0, 1.0))
    valid = depth > 0
    neighbours_valid = np.zeros_like(valid)
    neighbours_valid[1:-1, 1:-1] = (
        valid[1:-1, 2:] & valid[1:-1, :-2] & valid[2:, 1:-1] & valid[:-2, 1:-1]
    )
    angle[~neighbours_valid | (norm_n == 0)] = np.pi / 2
    return angle


def depth_edges(depth: np.ndarray, jump: float, band: int) -> np.ndarray:
    """``(H, W)`` bool: pixels within ``band`` of a neighbour whose depth differs by more
    than ``jump`` (a missing measurement counts as far)."""
    from scipy import ndimage

    far = np.where(depth > 0, depth, 1e3)
    size = 2 * max(band, 1) + 1
    spread = ndimage.maximum_filter(far, size=size) - ndimage.minimum_filter(far, size=size)
    return (spread > jump) & (depth > 0)


def add_depth_noise(depth, K: Intrinsics, noise: DepthNoise, rng: np.random.Generator):
    """``(H, W)`` a noisy copy of the clean z-depth ``depth`` (m, 0: no measurement)."""
    noise.validate()
    depth = np.asarray(depth, dtype=np.float64)
    valid = depth > 0
    theta = np.minimum(incidence_angles(depth, K), np.radians(89.0))
    z = np.where(valid, depth, 1.0)
    sigma = noise.a + noise.b * (z - noise.z0) ** 2
    sigma = sigma + noise.c * theta**2 / (np.sqrt(z) * (np.pi / 2 - theta) ** 2)
    out = depth + sigma * rng.standard_normal(depth.shape)
    drop = theta > np.radians(noise.max_incidence_deg)
    if noise.edge_dropout > 0:
        edges = depth_edges(depth, noise.edge_jump, noise.edge_band)
        drop |= edges & (rng.random(depth.shape) < noise.edge_dropout)
    if noise.dropout > 0:
        drop |= rng.random(depth.shape) < noise.dropout
    if noise.quantum > 0:
        out = np.round(out / noise.quantum) * noise.quantum
    out[~valid | drop] = 0.0
    return np.maximum(out, 0.0)
