"""Fitted collision primitives: a covering box, capsule or cylinder for each mesh collision
geom, for the differentiable energy (DexGraspNet's approach for its hands).

MuJoCo collides a mesh geom as its convex hull, so a primitive that contains the mesh's
vertices contains what MuJoCo collides. Each mesh geom is replaced by the smallest-volume
box, capsule or cylinder (a sphere when the vertices are round) containing its vertices,
over the link frame's axes and the vertices' principal axes; box, capsule, sphere and
cylinder geoms are kept as they are. Deterministic, milliseconds per hand. The MuJoCo scene
keeps the real geoms; only the torch energy uses these (``docs/hand.md``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dexnoma.hand.geoms import BOX, CAPSULE, CYLINDER, MESH, SPHERE, CollisionGeom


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


def cover_points(geom: CollisionGeom) -> np.ndarray:
    """Points whose convex hull is the geom, ``(k, 3)`` in the link frame: a box's 8
    corners or a mesh's vertices."""
    if geom.kind == BOX:
        local = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
        local = local * geom.size
    elif geom.kind == MESH:
        local = geom.vertices
    else:
        raise ValueError(f"cover points of a {geom.kind} geom are not its extreme points")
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


def fit_hand_geoms(geoms: list[CollisionGeom]) -> list[CollisionGeom]:
    """``geoms`` with every mesh geom replaced by its fitted primitive (same name and
    link, ``vertices=None``); other geoms are returned as they are, order kept."""
    out = []
    for g in geoms:
        if g.kind != MESH:
            out.append(g)
            continue
        p = fit_primitive(cover_points(g))
        out.append(CollisionGeom(g.name, g.link, p.kind, p.size, p.pos, p.rot))
    return out
