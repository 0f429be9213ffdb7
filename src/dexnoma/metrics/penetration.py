"""Hand–object penetration (survey §2.1, "Mesh Penetration"): depth and volume.

Frames and units: poses ``[t, rot6d, q]`` and the object's :class:`ObjectSDF` are in the
same frame (the object frame); distances in m, volumes in m³.

- **Penetration depth** of a pose: over hand surface points ``x`` (area-uniform on the
  collision primitives plus their extreme points, :meth:`HandModel.surface_points`), the
  depth ``d(x) = max(0, −sdf_obj(x))``. ``max_depth = max_x d(x)`` (the survey's PD);
  ``mean_depth`` is the mean of ``d`` over the points inside the object (0 when none).
- **Inter-penetration volume**: ``Vol(H ∩ O)`` estimated on a voxel lattice of edge ``v``
  (centres at ``(i + ½) v`` on every axis, so the lattice does not move with the hand):
  ``v³ ×`` the number of voxel centres with ``sdf_obj < 0`` and inside a hand primitive.
  Only the intersection of the hand's and the object's bounding boxes is voxelised.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from dexnoma.errors import ConfigError
from dexnoma.metrics._inputs import float_array, integer, pose_batch, positive


@dataclass(frozen=True)
class PenetrationConfig:
    """Parameters of the penetration metrics.

    Attributes:
        num_surface_points: hand surface samples for the depth (plus primitive corners and
            poles when ``with_corners``; those make the depth exact for flat objects).
        surface_seed: seed of the surface sampling.
        with_corners: add every primitive's extreme points (``hand.contacts.geom_corners``).
        voxel_size: voxel edge ``v`` for the volume, m (1 mm as in the survey).
        chunk: voxel centres evaluated at once (memory bound).
    """

    num_surface_points: int = 2048
    surface_seed: int = 0
    with_corners: bool = True
    voxel_size: float = 1e-3
    chunk: int = 1 << 18

    def __post_init__(self) -> None:
        integer(self.num_surface_points, "num_surface_points", 1)
        integer(self.surface_seed, "surface_seed", 0)
        positive(self.voxel_size, "voxel_size (m)")
        integer(self.chunk, "chunk", 1)


@dataclass(frozen=True)
class DepthStats:
    """Per pose ``(B,)``: ``max_depth`` and ``mean_depth`` (m), ``num_inside`` points."""

    max_depth: np.ndarray
    mean_depth: np.ndarray
    num_inside: np.ndarray


def depth_stats(object_sdf_values) -> DepthStats:
    """Depth statistics from the object's signed distance at hand points.

    Args:
        object_sdf_values: ``(B, P)`` (or ``(P,)``, one pose) signed distances, negative
            inside the object, m.

    Returns:
        :class:`DepthStats` with ``(B,)`` arrays (``(1,)`` for a ``(P,)`` input).
    """
    if isinstance(object_sdf_values, Tensor):
        object_sdf_values = object_sdf_values.detach().cpu().numpy()
    d = np.atleast_2d(np.asarray(object_sdf_values, dtype=np.float64))
    if d.ndim != 2 or d.shape[1] == 0:
        raise ConfigError(f"object_sdf_values must be (B, P) with P >= 1; got {d.shape}")
    if not np.isfinite(d).all():
        raise ConfigError("object_sdf_values has NaN or infinite values; pass finite numbers")
    depth = np.maximum(-d, 0.0)
    inside = d < 0
    n = inside.sum(axis=1)
    mean = np.where(n > 0, depth.sum(axis=1) / np.maximum(n, 1), 0.0)
    return DepthStats(depth.max(axis=1), mean, n)


def voxel_overlap_volume(
    inside_a: Callable[[Tensor], Tensor],
    inside_b: Callable[[Tensor], Tensor],
    bounds,
    voxel_size: float,
    chunk: int = 1 << 18,
    device: torch.device | str | None = None,
) -> float:
    """Volume (m³) of ``A ∩ B`` by counting voxel centres inside both.

    Args:
        inside_a, inside_b: map float64 points ``(M, 3)`` to ``(M,)`` values that are
            negative exactly inside the solid (a signed distance, or a negated depth).
            ``inside_a`` is evaluated on every centre and ``inside_b`` only on those inside
            ``A``, so pass the cheaper one first.
        bounds: ``(2, 3)`` lower and upper corner of the box to voxelise, m.
        voxel_size: voxel edge ``v``, m; centres on the lattice ``(i + ½) v``.
        chunk: centres evaluated at once.
        device: where the centres are made (float64); default the CPU.
    """
    v = positive(voxel_size, "voxel_size (m)")
    b = float_array(bounds, "bounds", (3,))
    if len(b) != 2:
        raise ConfigError(f"bounds must be (2, 3) [lower, upper]; got {b.shape}")
    first = np.ceil(b[0] / v - 0.5).astype(np.int64)  # first centre >= lower corner
    last = np.floor(b[1] / v - 0.5).astype(np.int64)
    counts = last - first + 1
    if (counts <= 0).any():
        return 0.0
    axes = [
        torch.arange(first[k], last[k] + 1, dtype=torch.float64, device=device) for k in range(3)
    ]
    per_slab = int(counts[1] * counts[2])
    step = max(1, chunk // per_slab)
    total = 0
    for i0 in range(0, int(counts[0]), step):
        grid = torch.meshgrid(axes[0][i0 : i0 + step], axes[1], axes[2], indexing="ij")
        pts = (torch.stack(grid, dim=-1).reshape(-1, 3) + 0.5) * v
        pts = pts[inside_a(pts) < 0]
        if len(pts):
            total += int((inside_b(pts) < 0).sum())
    return total * v**3


def hand_bounds(hand, pose) -> np.ndarray:
    """``(B, 2, 3)`` axis-aligned box of the hand's collision primitives per pose (each
    primitive's local bounding box, rotated and enclosed), in the pose frame, m."""
    from dexnoma.hand.geoms import geom_frames

    link_rot, link_pos = hand.forward_kinematics(pose_batch(hand, pose))
    gs = hand.geom_set
    rot, pos = geom_frames(gs, link_rot, link_pos)  # (B, G, 3, 3), (B, G, 3)
    half = (rot.abs() @ gs.bounding_half_extents[..., None]).squeeze(-1)
    lo, hi = (pos - half).amin(dim=1), (pos + half).amax(dim=1)
    return torch.stack([lo, hi], dim=1).detach().cpu().numpy().astype(np.float64)


def object_bounds(sdf) -> np.ndarray:
    """``(2, 3)`` box holding the object: the mesh bounds, else the SDF grid box."""
    if sdf.mesh is not None:
        return np.asarray(sdf.mesh.bounds, dtype=np.float64)
    return sdf.bounds


def hand_surface_points(hand, pose, config: PenetrationConfig = PenetrationConfig()) -> Tensor:
    """``(B, P, 3)`` hand surface points of ``config`` in the pose frame, m."""
    p = pose_batch(hand, pose)
    sp = hand.surface_points(config.num_surface_points, config.surface_seed, config.with_corners)
    link_rot, link_pos = hand.forward_kinematics(p)
    return hand.points_to_frame(link_rot, link_pos, sp.link, sp.points)


def penetration_depth(hand, pose, sdf, config: PenetrationConfig = PenetrationConfig()):
    """Hand-into-object penetration depth per pose.

    Args:
        hand: a :class:`~dexnoma.hand.model.HandModel`.
        pose: ``(B, D)`` or ``(D,)`` hand poses in the object frame.
        sdf: the object's :class:`~dexnoma.objects.sdf.ObjectSDF` (object frame).
        config: :class:`PenetrationConfig`.

    Returns:
        :class:`DepthStats` with ``(B,)`` arrays, m.
    """
    with torch.no_grad():
        d = sdf.query(hand_surface_points(hand, pose, config))
    return depth_stats(d.cpu().numpy())


def interpenetration_volume(
    hand, pose, sdf, config: PenetrationConfig = PenetrationConfig()
) -> np.ndarray:
    """``Vol(H ∩ O)`` per pose, ``(B,)`` m³ (voxel estimate, see the module docstring).

    The hand is its analytic collision primitives (:meth:`HandModel.penetration_depth`:
    inside iff the depth is > 0); the object is inside where ``sdf < 0``.
    """
    poses = pose_batch(hand, pose)
    box_obj = object_bounds(sdf)
    out = np.zeros(len(poses))
    with torch.no_grad():
        for b, box_hand in enumerate(hand_bounds(hand, poses)):
            lo, hi = np.maximum(box_hand[0], box_obj[0]), np.minimum(box_hand[1], box_obj[1])
            if (hi <= lo).any():
                continue
            one = poses[b : b + 1]

            def in_hand(p: Tensor, one: Tensor = one) -> Tensor:
                depth = hand.penetration_depth(one, p.to(hand.dtype)[None])[0]
                return torch.where(depth > 0, -depth, torch.ones_like(depth))

            box = np.stack([lo, hi])
            out[b] = voxel_overlap_volume(
                sdf.query, in_hand, box, config.voxel_size, config.chunk, hand.device
            )
    return out
