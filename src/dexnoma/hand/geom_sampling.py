"""Points on the hand's collision primitives: uniform on a geom's surface, on a fingertip's
hemisphere, and over a set of geoms by area. Points and normals are in each geom's link
frame, ``(n, 3)`` float64; meshes are sampled on their triangles."""

from __future__ import annotations

import numpy as np

from dexnoma.hand.geoms import BOX, CAPSULE, CYLINDER, SPHERE, CollisionGeom


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _sample_box(half: np.ndarray, n: int, rng: np.random.Generator):
    areas = np.array(
        [
            half[1] * half[2],
            half[1] * half[2],
            half[0] * half[2],
            half[0] * half[2],
            half[0] * half[1],
            half[0] * half[1],
        ]
    )
    face = rng.choice(6, size=n, p=areas / areas.sum())
    axis, sign = face // 2, np.where(face % 2 == 0, 1.0, -1.0)
    pts = rng.uniform(-1, 1, size=(n, 3)) * half
    pts[np.arange(n), axis] = sign * half[axis]
    normals = np.zeros((n, 3))
    normals[np.arange(n), axis] = sign
    return pts, normals


def _sample_capsule(
    radius: float, half_len: float, n: int, rng: np.random.Generator, caps: bool = True
):
    """Capsule (``caps``) or cylinder surface, axis z."""
    side = 2 * np.pi * radius * 2 * half_len
    ends = (4 * np.pi if caps else 2 * np.pi) * radius**2
    on_side = rng.uniform(size=n) < side / (side + ends)
    pts, normals = np.zeros((n, 3)), np.zeros((n, 3))
    ns = int(on_side.sum())
    phi = rng.uniform(0, 2 * np.pi, size=ns)
    normals[on_side] = np.stack([np.cos(phi), np.sin(phi), np.zeros(ns)], -1)
    pts[on_side] = radius * normals[on_side]
    pts[on_side, 2] = rng.uniform(-half_len, half_len, size=ns)
    ne = n - ns
    if caps:
        d = _unit(rng.normal(size=(ne, 3)))
        pts[~on_side] = radius * d + np.sign(d[:, 2:3] + 1e-300) * np.array([0, 0, half_len])
        normals[~on_side] = d
    else:
        r = radius * np.sqrt(rng.uniform(size=ne))
        phi = rng.uniform(0, 2 * np.pi, size=ne)
        z = np.where(rng.uniform(size=ne) < 0.5, half_len, -half_len)
        pts[~on_side] = np.stack([r * np.cos(phi), r * np.sin(phi), z], -1)
        normals[~on_side] = np.stack([np.zeros(ne), np.zeros(ne), np.sign(z)], -1)
    return pts, normals


def _sample_mesh(vertices: np.ndarray, faces: np.ndarray, n: int, rng: np.random.Generator):
    tri = vertices[faces]
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    area = 0.5 * np.linalg.norm(cross, axis=1)
    f = rng.choice(len(faces), size=n, p=area / area.sum())
    u, v = rng.uniform(size=(2, n))
    flip = u + v > 1
    u[flip], v[flip] = 1 - u[flip], 1 - v[flip]
    t = tri[f]
    pts = t[:, 0] + u[:, None] * (t[:, 1] - t[:, 0]) + v[:, None] * (t[:, 2] - t[:, 0])
    return pts, _unit(cross[f])


def sample_geom_surface(geom: CollisionGeom, n: int, rng: np.random.Generator):
    """``n`` points area-uniform on a geom's surface with outward normals, in the link frame.

    Returns ``points (n, 3)``, ``normals (n, 3)``.
    """
    s = geom.size
    if geom.kind == BOX:
        p, nrm = _sample_box(s, n, rng)
    elif geom.kind == CAPSULE:
        p, nrm = _sample_capsule(s[0], s[1], n, rng, caps=True)
    elif geom.kind == CYLINDER:
        p, nrm = _sample_capsule(s[0], s[1], n, rng, caps=False)
    elif geom.kind == SPHERE:
        nrm = _unit(rng.normal(size=(n, 3)))
        p = s[0] * nrm
    else:
        p, nrm = _sample_mesh(geom.vertices, geom.faces, n, rng)
    return p @ geom.rot.T + geom.pos, nrm @ geom.rot.T


def sample_tip_hemisphere(geom: CollisionGeom, n: int, rng: np.random.Generator):
    """``n`` points uniform on the distal (+z) hemisphere cap of a capsule or sphere tip.

    Returns ``points (n, 3)``, ``normals (n, 3)`` in the link frame.
    """
    if geom.kind not in (CAPSULE, SPHERE):
        raise ValueError(f"tip hemisphere needs a capsule or sphere geom, got {geom.kind}")
    d = _unit(rng.normal(size=(n, 3)))
    d[:, 2] = np.abs(d[:, 2])
    cap_center = np.array([0.0, 0.0, geom.size[1] if geom.kind == CAPSULE else 0.0])
    p = cap_center + geom.size[0] * d
    return p @ geom.rot.T + geom.pos, d @ geom.rot.T


def sample_surface(geoms: list[CollisionGeom], n: int, rng: np.random.Generator):
    """``n`` points area-uniform over several geoms (one link or the whole hand).

    Returns ``points (n, 3)`` and ``normals (n, 3)`` in their links' frames, and
    ``geom_index (n,)`` into ``geoms``.
    """
    areas = np.array([g.area() for g in geoms])
    which = rng.choice(len(geoms), size=n, p=areas / areas.sum())
    pts, nrm = np.zeros((n, 3)), np.zeros((n, 3))
    for k, g in enumerate(geoms):
        sel = np.flatnonzero(which == k)
        if len(sel):
            pts[sel], nrm[sel] = sample_geom_surface(g, len(sel), rng)
    return pts, nrm, which
