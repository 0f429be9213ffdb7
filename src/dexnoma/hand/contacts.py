"""Contact candidates (paper Table II) and hand surface points, in link frames.

Allegro, per Table II: 96 per fingertip uniform on the tip hemisphere, 16 per non-tip
finger link (the paper's links 1, 2, 3, 5, 6, 7, 9, 10, 11, 14, 15) uniform on the link's
collision surface, 128 on the palm surface. Every candidate has an outward unit normal.
Deterministic given a seed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from dexnoma.hand.geom_sampling import sample_surface, sample_tip_hemisphere
from dexnoma.hand.geoms import (
    BOX,
    CAPSULE,
    CYLINDER,
    MESH,
    SPHERE,
    CollisionGeom,
)
from dexnoma.hand.spec import HandSpec

REGION_TIP, REGION_LINK, REGION_PALM = 0, 1, 2
REGION_NAMES = ("tip", "link", "palm")


@dataclass(frozen=True)
class ContactCandidates:
    """``C`` candidates: ``points (C, 3)`` and ``normals (C, 3)`` in their link frames,
    ``link (C,)`` link index, ``region (C,)`` one of ``REGION_TIP/LINK/PALM``."""

    points: Tensor
    normals: Tensor
    link: Tensor
    region: Tensor
    link_names: tuple[str, ...]

    def __len__(self) -> int:
        return int(self.points.shape[0])

    def per_link(self) -> dict[str, tuple[Tensor, Tensor]]:
        """``{link name: (points (n, 3), normals (n, 3))}`` for links that carry candidates."""
        out = {}
        for i in torch.unique(self.link).tolist():
            sel = self.link == i
            out[self.link_names[i]] = (self.points[sel], self.normals[sel])
        return out

    def to(self, dtype=None, device=None) -> ContactCandidates:
        return ContactCandidates(
            self.points.to(dtype=dtype, device=device),
            self.normals.to(dtype=dtype, device=device),
            self.link.to(device),
            self.region.to(device),
            self.link_names,
        )


def _geoms_of(geoms: list[CollisionGeom], link: int) -> list[CollisionGeom]:
    found = [g for g in geoms if g.link == link]
    if not found:
        raise ValueError(f"link {link} has no collision geoms")
    return found


def sample_contact_candidates(
    spec: HandSpec, link_names: tuple[str, ...], geoms: list[CollisionGeom], seed: int = 0
) -> ContactCandidates:
    """Sample the candidates for ``spec`` (tips, finger links, palm, in that order)."""
    rng = np.random.default_rng(seed)
    pts, nrm, links, regions = [], [], [], []

    def add(p: np.ndarray, n: np.ndarray, link: int, region: int) -> None:
        pts.append(p)
        nrm.append(n)
        links.append(np.full(len(p), link))
        regions.append(np.full(len(p), region))

    for name in spec.tip_bodies:
        link = link_names.index(name)
        tip_geoms = _geoms_of(geoms, link)
        if spec.tip_mode == "hemisphere":
            round_geoms = [g for g in tip_geoms if g.kind in (CAPSULE, SPHERE)]
            if len(round_geoms) != 1:
                raise ValueError(f"{name}: hemisphere tips need exactly one capsule/sphere geom")
            p, n = sample_tip_hemisphere(round_geoms[0], spec.num_tip_candidates, rng)
        else:
            p, n, _ = sample_surface(tip_geoms, spec.num_tip_candidates, rng)
        add(p, n, link, REGION_TIP)
    for name in spec.finger_link_bodies:
        link = link_names.index(name)
        p, n, _ = sample_surface(_geoms_of(geoms, link), spec.num_link_candidates, rng)
        add(p, n, link, REGION_LINK)
    palm = link_names.index(spec.palm_body)
    p, n, _ = sample_surface(_geoms_of(geoms, palm), spec.num_palm_candidates, rng)
    add(p, n, palm, REGION_PALM)
    return ContactCandidates(
        points=torch.as_tensor(np.concatenate(pts)),
        normals=torch.as_tensor(np.concatenate(nrm)),
        link=torch.as_tensor(np.concatenate(links)),
        region=torch.as_tensor(np.concatenate(regions)),
        link_names=link_names,
    )


@dataclass(frozen=True)
class SurfacePoints:
    """Area-uniform points on all collision geoms: ``points (P, 3)``, ``normals (P, 3)`` in
    link frames, ``link (P,)``. Used for hand→object and hand→table penetration."""

    points: Tensor
    normals: Tensor
    link: Tensor

    def to(self, dtype=None, device=None) -> SurfacePoints:
        return SurfacePoints(
            self.points.to(dtype=dtype, device=device),
            self.normals.to(dtype=dtype, device=device),
            self.link.to(device),
        )


def sample_hand_surface(
    geoms: list[CollisionGeom], n: int, seed: int = 0, with_corners: bool = False
) -> SurfacePoints:
    """``n`` points area-uniform over the whole hand's collision surface.

    With ``with_corners`` the geoms' extreme points are appended (:func:`geom_corners`):
    where a convex primitive first touches a plane or a convex object, so penetration
    terms over these points miss no corner that random samples might skip.
    """
    p, nrm, which = sample_surface(geoms, n, np.random.default_rng(seed))
    link = np.array([geoms[k].link for k in which])
    if with_corners:
        cp, cn, cl = zip(*(geom_corners(g) for g in geoms), strict=True)
        p, nrm = np.concatenate([p, *cp]), np.concatenate([nrm, *cn])
        link = np.concatenate([link, *cl])
    return SurfacePoints(torch.as_tensor(p), torch.as_tensor(nrm), torch.as_tensor(link))


def geom_corners(geom: CollisionGeom) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Extreme points of a primitive in its link frame: a box's (or mesh bounding box's) 8
    corners; for capsules, cylinders and spheres 6 axis poles plus 8 points around each
    end. Returns points ``(k, 3)``, outward unit normals ``(k, 3)``, link ``(k,)``."""
    s = geom.size
    if geom.kind in (BOX, MESH):
        signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
        local = signs * s + (geom.center if geom.center is not None else 0.0)
        normals = signs / np.sqrt(3.0)
    else:
        r = s[0]
        half = s[1] if geom.kind in (CAPSULE, CYLINDER) else 0.0
        phi = np.linspace(0, 2 * np.pi, 8, endpoint=False)
        ring = np.stack([np.cos(phi), np.sin(phi), np.zeros(8)], -1)
        pts, nrm = [], []
        for z in (-half, half):
            pts.append(ring * r + [0, 0, z])
            nrm.append(ring)
        cap = half + (r if geom.kind in (CAPSULE, SPHERE) else 0.0)
        pts.append(np.array([[0, 0, cap], [0, 0, -cap]]))
        nrm.append(np.array([[0, 0, 1.0], [0, 0, -1.0]]))
        local, normals = np.concatenate(pts), np.concatenate(nrm)
    return (local @ geom.rot.T + geom.pos, normals @ geom.rot.T, np.full(len(local), geom.link))
