"""Fitted collision primitives: few boxes, capsules and spheres that cover a hand's real
collision geometry, for the differentiable energy (DexGraspNet's approach for its hands).

MuJoCo collides a mesh geom as its convex hull, so a primitive covering the mesh vertices
covers what MuJoCo collides. Per link:

1. every collision geom becomes a group with its *cover points* (box corners, mesh
   vertices, points on the extreme circles of capsules, cylinders and spheres, all in the
   link frame) and its primitive: the geom itself, or for a mesh the smallest covering
   primitive (:func:`fit_primitive`);
2. groups are merged greedily, cheapest first, while the merged group's covering primitive
   is at most ``(1 + slack)`` times the two groups' volumes plus ``slack_volume``: thin
   bracket plates fold into the motor box they sit on, a link of 6 boxes becomes 1–2.

The fit is deterministic and takes milliseconds per hand (``docs/hand.md``). The MuJoCo
scene keeps the real geoms; only the torch energy uses these.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dexnoma.hand.geoms import BOX, CAPSULE, CYLINDER, MESH, SPHERE, CollisionGeom

MERGE_SLACK = 0.6
"""Relative volume a merge may add (0.6: the merged primitive ≤ 1.6 × the two parts)."""
MERGE_SLACK_VOLUME = 4e-6
"""Absolute volume a merge may add on top (m³; 4 cm³, a 2 mm plate of 20 × 100 mm)."""


@dataclass(frozen=True)
class Primitive:
    """A covering primitive in the link frame: MuJoCo ``size`` semantics, ``rot`` columns =
    the primitive's axes (capsule axis = column 2)."""

    kind: str
    size: np.ndarray
    pos: np.ndarray
    rot: np.ndarray

    @property
    def volume(self) -> float:
        s = self.size
        if self.kind == BOX:
            return float(8 * s[0] * s[1] * s[2])
        if self.kind == CAPSULE:
            return float(np.pi * s[0] ** 2 * 2 * s[1] + 4 / 3 * np.pi * s[0] ** 3)
        if self.kind == CYLINDER:
            return float(np.pi * s[0] ** 2 * 2 * s[1])
        return float(4 / 3 * np.pi * s[0] ** 3)


def _sphere_directions(n_ring: int = 16) -> np.ndarray:
    """Unit directions: poles, equator and two ±45° rings (``3 n_ring + 2``)."""
    phi = np.linspace(0, 2 * np.pi, n_ring, endpoint=False)
    rings = [
        np.stack([np.cos(phi) * np.cos(e), np.sin(phi) * np.cos(e), np.full(n_ring, np.sin(e))], -1)
        for e in (-np.pi / 4, 0.0, np.pi / 4)
    ]
    return np.concatenate([*rings, [[0, 0, 1.0], [0, 0, -1.0]]])


def cover_points(geom: CollisionGeom) -> np.ndarray:
    """Points whose covering primitive covers the geom, ``(k, 3)`` in the link frame.

    Exact extreme points for boxes and meshes (vertices); for round geoms points on their
    extreme circles and caps (a covering fit of these misses at most ~3 % of the radius).
    """
    s = geom.size
    if geom.kind == BOX:
        local = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * s
    elif geom.kind == MESH:
        local = geom.vertices
    elif geom.kind == SPHERE:
        local = s[0] * _sphere_directions()
    else:
        d = _sphere_directions()
        if geom.kind == CAPSULE:
            local = np.concatenate([s[0] * d + [0, 0, z] for z in (-s[1], s[1])])
        else:
            ring = d[np.abs(d[:, 2]) < 1e-12]
            local = np.concatenate([s[0] * ring + [0, 0, z] for z in (-s[1], s[1])])
    return local @ geom.rot.T + geom.pos


def _box_in_frame(points: np.ndarray, rot: np.ndarray) -> Primitive:
    local = points @ rot
    lo, hi = local.min(0), local.max(0)
    return Primitive(BOX, (hi - lo) / 2, rot @ ((hi + lo) / 2), rot)


def _capsule_along(points: np.ndarray, rot: np.ndarray) -> Primitive:
    """The smallest capsule along ``rot[:, 2]`` (centred on the points' cross-section box)
    that contains every point; a sphere when the points are round."""
    local = points @ rot
    mid_xy = (local[:, :2].min(0) + local[:, :2].max(0)) / 2
    rho = np.linalg.norm(local[:, :2] - mid_xy, axis=1)
    r = float(rho.max())
    cap = np.sqrt(np.maximum(r**2 - rho**2, 0.0))
    top, bottom = float((local[:, 2] - cap).max()), float((local[:, 2] + cap).min())
    if top <= bottom:  # every point within one sphere of radius r about the axis
        zc = (local[:, 2].max() + local[:, 2].min()) / 2
        center = rot @ np.array([*mid_xy, zc])
        r_sphere = float(np.linalg.norm(points - center, axis=1).max())
        return Primitive(SPHERE, np.array([r_sphere, 0.0, 0.0]), center, np.eye(3))
    center = rot @ np.array([*mid_xy, (top + bottom) / 2])
    return Primitive(CAPSULE, np.array([r, (top - bottom) / 2, 0.0]), center, rot)


def _principal_frames(points: np.ndarray) -> list[np.ndarray]:
    """Right-handed frames to try: the link frame and the points' principal axes, each with
    every axis in turn as the third (capsule) axis."""
    centered = points - points.mean(0)
    _, vecs = np.linalg.eigh(centered.T @ centered)  # ascending variance
    frames = []
    for base in (np.eye(3), vecs[:, ::-1]):
        for k in range(3):
            r = np.roll(base, -(k + 1), axis=1)  # column 2 = base axis k
            if np.linalg.det(r) < 0:
                r = r * np.array([1.0, -1.0, 1.0])
            frames.append(r)
    return frames


def _cylinder_along(points: np.ndarray, rot: np.ndarray) -> Primitive:
    """The smallest cylinder along ``rot[:, 2]`` (centred on the points' cross-section
    box) that contains every point."""
    local = points @ rot
    lo, hi = local.min(0), local.max(0)
    mid = (lo + hi) / 2
    r = float(np.linalg.norm(local[:, :2] - mid[:2], axis=1).max())
    return Primitive(CYLINDER, np.array([r, (hi[2] - lo[2]) / 2, 0.0]), rot @ mid, rot)


_FITTERS = {BOX: _box_in_frame, CAPSULE: _capsule_along, CYLINDER: _cylinder_along}


def fit_primitive(
    points: np.ndarray, kinds: tuple[str, ...] = (BOX, CAPSULE, CYLINDER)
) -> Primitive:
    """The smallest-volume box, capsule or cylinder (or sphere) containing
    ``points (k, 3)``, over the link frame's and the principal axes."""
    best = None
    for rot in _principal_frames(points):
        for kind in kinds:
            prim = _FITTERS[kind](points, rot)
            if best is None or prim.volume < best.volume - 1e-15:
                best = prim
    return best


def _as_primitive(geom: CollisionGeom) -> Primitive:
    return Primitive(geom.kind, geom.size, geom.pos, geom.rot)


def fit_link(
    geoms: list[CollisionGeom], slack: float | None = None, slack_volume: float = 0.0
) -> list[Primitive]:
    """Covering primitives of one link's collision geoms (see the module docstring); with
    ``slack`` ``None`` (the default) meshes are fitted and nothing is merged."""
    groups = []
    for g in geoms:
        pts = cover_points(g)
        groups.append((pts, fit_primitive(pts) if g.kind == MESH else _as_primitive(g)))
    while slack is not None and len(groups) > 1:
        best = None
        for i in range(len(groups)):
            for j in range(i + 1, len(groups)):
                pts = np.concatenate([groups[i][0], groups[j][0]])
                merged = fit_primitive(pts)
                budget = (1 + slack) * (groups[i][1].volume + groups[j][1].volume) + slack_volume
                excess = merged.volume - budget
                if excess <= 0 and (best is None or excess < best[0]):
                    best = (excess, i, j, pts, merged)
        if best is None:
            break
        _, i, j, pts, merged = best
        groups = [g for k, g in enumerate(groups) if k not in (i, j)] + [(pts, merged)]
    return [prim for _, prim in groups]


def fit_hand_geoms(
    geoms: list[CollisionGeom], slack: float | None = None, slack_volume: float = 0.0
) -> list[CollisionGeom]:
    """Fitted primitives of every link, as :class:`CollisionGeom` (``vertices=None``),
    named ``fit_<link>_<k>``, links in the order they first appear in ``geoms``."""
    out = []
    links = list(dict.fromkeys(g.link for g in geoms))
    for link in links:
        prims = fit_link([g for g in geoms if g.link == link], slack, slack_volume)
        for k, p in enumerate(prims):
            out.append(CollisionGeom(f"fit_{link}_{k}", link, p.kind, p.size, p.pos, p.rot))
    return out
