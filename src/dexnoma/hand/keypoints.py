"""Self-penetration keypoints: spheres that cover each collision geom.

A box is covered by spheres of radius equal to its smallest half-extent, on a grid over
its two larger axes; a capsule/cylinder by spheres of its radius along its axis; a sphere
by itself. Geoms thinner than ``min_radius`` (bracket plates of a few mm) get none: their
tiny spheres would multiply the pairs (LEAP: 1,385 spheres, 547k pairs) for geometry
their thicker neighbours already cover. Pairs are checked only between *non-adjacent*
links: not the same link, not parent and child, not excluded from contact in the MJCF,
not already overlapping at the canonical open pose (structural overlaps, e.g. of
neighbouring knuckles), and reachable: closer than ``margin`` in at least one of a set of
random joint configurations (:func:`keep_reachable_pairs`).
E_spen = Σ_pairs max(0, r_i + r_j − ‖c_i − c_j‖).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from dexnoma.hand.geoms import BOX, CAPSULE, CYLINDER, MESH, SPHERE, CollisionGeom


@dataclass(frozen=True)
class SelfPenetrationKeypoints:
    """``K`` spheres: ``centers (K, 3)`` in link frames, ``radii (K,)``, ``link (K,)``, and
    ``pairs (M, 2)`` long: the keypoint pairs that may not overlap."""

    centers: Tensor
    radii: Tensor
    link: Tensor
    pairs: Tensor

    def to(self, dtype=None, device=None) -> SelfPenetrationKeypoints:
        return SelfPenetrationKeypoints(
            self.centers.to(dtype=dtype, device=device),
            self.radii.to(dtype=dtype, device=device),
            self.link.to(device),
            self.pairs.to(device),
        )


def _line(half_len: float, radius: float) -> np.ndarray:
    n = max(1, int(np.ceil(half_len / max(radius, 1e-9))))
    return np.linspace(-half_len + radius, half_len - radius, n) if n > 1 else np.zeros(1)


def geom_spheres(geom: CollisionGeom) -> tuple[np.ndarray, np.ndarray]:
    """Sphere centres ``(k, 3)`` (link frame) and radii ``(k,)`` covering one geom."""
    if geom.kind in (BOX, MESH):
        half = geom.size
        order = np.argsort(half)  # smallest first
        r = float(half[order[0]])
        a = _line(float(half[order[1]]), r)
        b = _line(float(half[order[2]]), r)
        grid = np.zeros((len(a) * len(b), 3))
        aa, bb = np.meshgrid(a, b, indexing="ij")
        grid[:, order[1]], grid[:, order[2]] = aa.ravel(), bb.ravel()
        center = geom.center if geom.center is not None else 0.0
        local = grid + center
    elif geom.kind in (CAPSULE, CYLINDER):
        r = float(geom.size[0])
        extra = r if geom.kind == CAPSULE else 0.0
        z = _line(float(geom.size[1]) + extra, r)
        local = np.stack([np.zeros_like(z), np.zeros_like(z), z], -1)
    elif geom.kind == SPHERE:
        r, local = float(geom.size[0]), np.zeros((1, 3))
    else:  # pragma: no cover - geoms are filtered on extraction
        raise ValueError(geom.kind)
    return local @ geom.rot.T + geom.pos, np.full(len(local), r)


def _thickness(geom: CollisionGeom) -> float:
    return float(geom.size.min() if geom.kind in (BOX, MESH) else geom.size[0])


def build_keypoints(
    geoms: list[CollisionGeom],
    parent: tuple[int, ...],
    excluded: set[frozenset[int]],
    open_centers_fn,
    min_radius: float = 0.0,
) -> SelfPenetrationKeypoints:
    """Keypoints for a hand.

    Args:
        geoms: the collision geoms.
        parent: parent link index per link (-1 for the root).
        excluded: link pairs excluded from contact in the MJCF.
        open_centers_fn: maps ``(K, 3)`` link-frame centres and ``(K,)`` links to ``(K, 3)``
            positions at the open pose, to drop structural overlaps.
        min_radius: geoms thinner than this (m) carry no spheres.
    """
    centers, radii, links = [], [], []
    for g in geoms:
        if _thickness(g) < min_radius:
            continue
        c, r = geom_spheres(g)
        centers.append(c)
        radii.append(r)
        links.append(np.full(len(r), g.link))
    c = np.concatenate(centers)
    r = np.concatenate(radii)
    link = np.concatenate(links)
    i, j = np.triu_indices(len(r), k=1)
    li, lj = link[i], link[j]
    adjacent = (li == lj) | (np.asarray(parent)[li] == lj) | (np.asarray(parent)[lj] == li)
    for a, b in excluded:
        a, b = sorted((a, b))
        adjacent |= (np.minimum(li, lj) == a) & (np.maximum(li, lj) == b)
    world = open_centers_fn(c, link)
    overlap = np.linalg.norm(world[i] - world[j], axis=1) < r[i] + r[j]
    keep = ~adjacent & ~overlap
    return SelfPenetrationKeypoints(
        centers=torch.as_tensor(c),
        radii=torch.as_tensor(r),
        link=torch.as_tensor(link),
        pairs=torch.as_tensor(np.stack([i[keep], j[keep]], -1)),
    )


def keep_reachable_pairs(
    keypoints: SelfPenetrationKeypoints, sampled_centers: Tensor, margin: float
) -> SelfPenetrationKeypoints:
    """Only the pairs that come within ``margin`` (m) of overlapping in at least one of the
    sampled configurations ``sampled_centers (N, K, 3)`` (link-frame centres placed by FK
    of random joint configurations, fixed root). Sphere pairs on fingers that never meet
    (an index tip and the little finger's base) cost as much as those that do. Spheres
    left in no pair are dropped and the pairs renumbered."""
    i, j = keypoints.pairs[:, 0], keypoints.pairs[:, 1]
    k = len(keypoints.radii)
    closest = torch.full((k, k), float("inf"))
    for chunk in sampled_centers.float().split(256):  # float32: µm rounding vs a cm margin
        closest = torch.minimum(closest, torch.cdist(chunk, chunk).amin(0))
    gap = closest.to(keypoints.radii)[i, j] - keypoints.radii[i] - keypoints.radii[j]
    pairs = keypoints.pairs[gap < margin]
    used = torch.unique(pairs)  # spheres in no pair: nothing to transform
    new_index = torch.full((len(keypoints.radii),), -1, dtype=torch.long)
    new_index[used] = torch.arange(len(used))
    return SelfPenetrationKeypoints(
        keypoints.centers[used], keypoints.radii[used], keypoints.link[used], new_index[pairs]
    )


def self_penetration(keypoints: SelfPenetrationKeypoints, world_centers: Tensor) -> Tensor:
    """Σ over pairs of sphere overlap depth. ``world_centers (B, K, 3)`` → ``(B,)``."""
    a = world_centers[:, keypoints.pairs[:, 0]]
    b = world_centers[:, keypoints.pairs[:, 1]]
    depth = keypoints.radii[keypoints.pairs].sum(-1) - (a - b).norm(dim=-1)
    return depth.clamp_min(0).sum(-1)
