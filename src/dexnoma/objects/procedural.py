"""Procedural object families, deterministic by seed.

Each family draws its shape parameters from a ``numpy.random.Generator`` passed in (never
the global RNG), builds a watertight solid, places it in the object frame (resting on its
base, or in its most probable stable pose for round bodies) and scales it so that its
largest extent is a log-uniform draw in ``[min_extent, max_extent]`` (default 3-30 cm).

Families and the kinds (``category``) they cover:

============== ============================================== ======================
family         shape                                          kinds
============== ============================================== ======================
box            cuboid on a face, height/width 0.12-3          flat, volumetric, tall
cylinder       disc to rod, standing on a cap                 flat, volumetric, tall
sphere         icosphere resting on a facet                   volumetric
capsule        lying on its side                              flat, volumetric
cone           cone or frustum on its base                    flat, volumetric, tall
superellipsoid boxy to pinched blobs, stable pose             flat, volumetric
bottle         revolved body-shoulder-neck profile            tall
vase           revolved random smooth profile                 volumetric, tall
l_shape        two bars joined at a corner, lying             flat, volumetric
t_shape        bar with a stem from its middle, lying         flat, volumetric
convex_hull    hull of 8-40 random points, stable pose        flat, volumetric
composite      union of 2-4 overlapping rotated primitives    any
============== ============================================== ======================
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np
import trimesh

from dexnoma.errors import ConfigError
from dexnoma.objects import shapes
from dexnoma.objects.families import FAMILY_NAMES
from dexnoma.objects.normalize import normalize_mesh

Builder = Callable[[np.random.Generator], trimesh.Trimesh]


@dataclass(frozen=True)
class Family:
    """A procedural family: its builder and how the result is placed on the table."""

    name: str
    build: Builder
    rest: Literal["keep", "stable"]


def _log_uniform(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(np.exp(rng.uniform(np.log(lo), np.log(hi))))


def _box(rng: np.random.Generator) -> trimesh.Trimesh:
    depth = rng.uniform(0.3, 1.0)
    height = _log_uniform(rng, 0.12, 3.0)
    return shapes.box((1.0, depth, height))


def _cylinder(rng: np.random.Generator) -> trimesh.Trimesh:
    height = _log_uniform(rng, 0.1, 3.2)
    return trimesh.creation.cylinder(radius=0.5, height=height, sections=48)


def _sphere(rng: np.random.Generator) -> trimesh.Trimesh:
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=0.5)
    # resting on a facet (a stable pose) without the cost of enumerating all 1280
    down = trimesh.geometry.align_vectors(sphere.face_normals[0], [0.0, 0.0, -1.0])
    sphere.apply_transform(down)
    return sphere


def _capsule(rng: np.random.Generator) -> trimesh.Trimesh:
    radius = rng.uniform(0.12, 0.3)
    return trimesh.creation.capsule(height=1.0 - 2 * radius, radius=radius, count=[24, 24])


def _cone(rng: np.random.Generator) -> trimesh.Trimesh:
    height = _log_uniform(rng, 0.3, 2.5)
    top = 0.0 if rng.random() < 0.5 else rng.uniform(0.2, 0.7)
    if top == 0.0:
        return trimesh.creation.cone(radius=0.5, height=height, sections=48)
    return shapes.revolve_profile(np.array([0.5, 0.5 * top]), np.array([0.0, height]))


def _superellipsoid(rng: np.random.Generator) -> trimesh.Trimesh:
    axes = (0.5, 0.5 * rng.uniform(0.4, 1.0), 0.5 * _log_uniform(rng, 0.3, 1.5))
    return shapes.superellipsoid(
        axes, e1=rng.uniform(0.3, 1.5), e2=rng.uniform(0.3, 1.5), subdivisions=3
    )


def _bottle(rng: np.random.Generator) -> trimesh.Trimesh:
    body_r = rng.uniform(0.14, 0.3)
    neck_r = body_r * rng.uniform(0.25, 0.45)
    body_h = rng.uniform(0.45, 0.65)
    shoulder_h = rng.uniform(0.1, 0.2)
    bevel = 0.15 * body_r
    s = np.linspace(0.0, 1.0, 9)[1:]
    shoulder = neck_r + (body_r - neck_r) * 0.5 * (1 + np.cos(np.pi * s))
    r = np.r_[body_r - bevel, body_r, body_r, shoulder, neck_r, neck_r * 1.15, neck_r * 1.15]
    z = np.r_[0.0, bevel, body_h, body_h + shoulder_h * s, 0.93, 0.95, 1.0]
    return shapes.revolve_profile(r, z, sections=48)


def _vase(rng: np.random.Generator) -> trimesh.Trimesh:
    base = rng.uniform(0.15, 0.4)
    z = np.linspace(0.0, 1.0, 25)
    wave = np.zeros_like(z)
    for k in (1, 2, 3):
        wave += rng.uniform(-0.3, 0.3) / k * np.sin(k * np.pi * z + rng.uniform(0, 2 * np.pi))
    r = base * np.clip(1.0 + wave, 0.4, None)
    r[0] = max(r[0], 0.6 * r.max())  # a foot wide enough to stand on
    return shapes.revolve_profile(r, z, sections=48)


def _l_shape(rng: np.random.Generator) -> trimesh.Trimesh:
    width = rng.uniform(0.2, 0.45)
    arm = rng.uniform(0.5, 1.0)
    thick = _log_uniform(rng, 0.1, 0.6)
    a = shapes.box((1.0, width, thick))
    a.apply_translation([0.5, width / 2, 0.0])
    b = shapes.box((width, arm, thick))
    b.apply_translation([width / 2, arm / 2, 0.0])
    return shapes.union([a, b])


def _t_shape(rng: np.random.Generator) -> trimesh.Trimesh:
    width = rng.uniform(0.2, 0.4)
    stem = rng.uniform(0.5, 1.0)
    thick = _log_uniform(rng, 0.1, 0.6)
    bar = shapes.box((1.0, width, thick))
    post = shapes.box((width, stem, thick))
    post.apply_translation([0.0, -stem / 2, 0.0])  # top half-overlaps the bar
    return shapes.union([bar, post])


def _convex_hull(rng: np.random.Generator) -> trimesh.Trimesh:
    n = int(rng.integers(8, 41))
    axes = np.array([1.0, rng.uniform(0.4, 1.0), _log_uniform(rng, 0.2, 1.2)])
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    pts = d * rng.uniform(0.6, 1.0, size=(n, 1)) ** (1 / 3) * axes
    return trimesh.convex.convex_hull(pts)


def _primitive(rng: np.random.Generator) -> trimesh.Trimesh:
    kind = rng.integers(3)
    size = rng.uniform(0.3, 0.7, size=3)
    if kind == 0:
        return shapes.box((size[0], size[1], size[2]))
    if kind == 1:
        return trimesh.creation.cylinder(radius=size[0] / 2, height=size[2], sections=32)
    return trimesh.creation.icosphere(subdivisions=2, radius=size[0] / 2)


def _composite(rng: np.random.Generator) -> trimesh.Trimesh:
    parts: list[trimesh.Trimesh] = []
    centre = np.zeros(3)
    for _ in range(int(rng.integers(2, 5))):
        part = _primitive(rng)
        part.apply_transform(shapes.random_rotation(rng))
        if parts:
            # inside the previous primitive (half its inscribed size), so the union is connected
            reach = 0.25 * float(np.min(parts[-1].extents))
            centre = centre + rng.uniform(-reach, reach, size=3)
        part.apply_translation(centre)
        parts.append(part)
    return shapes.union(parts)


FAMILIES: dict[str, Family] = {
    f.name: f
    for f in (
        Family("box", _box, "keep"),
        Family("cylinder", _cylinder, "keep"),
        Family("sphere", _sphere, "keep"),
        Family("capsule", _capsule, "stable"),
        Family("cone", _cone, "keep"),
        Family("superellipsoid", _superellipsoid, "stable"),
        Family("bottle", _bottle, "keep"),
        Family("vase", _vase, "keep"),
        Family("l_shape", _l_shape, "keep"),
        Family("t_shape", _t_shape, "keep"),
        Family("convex_hull", _convex_hull, "stable"),
        Family("composite", _composite, "stable"),
    )
}
if tuple(FAMILIES) != FAMILY_NAMES:  # pragma: no cover - a programming error
    raise RuntimeError("procedural.FAMILIES and families.FAMILY_NAMES disagree")


def make_object(
    family: str,
    rng: np.random.Generator,
    min_extent: float = 0.03,
    max_extent: float = 0.30,
) -> trimesh.Trimesh:
    """One watertight object of ``family`` in the object frame, drawn from ``rng``.

    Its largest extent is log-uniform in ``[min_extent, max_extent]`` metres.
    """
    if family not in FAMILIES:
        raise ConfigError(
            f"unknown object family {family!r}; choose from {', '.join(FAMILY_NAMES)}"
        )
    if not 0 < min_extent <= max_extent:
        raise ConfigError(f"need 0 < min_extent <= max_extent, got {min_extent}, {max_extent}")
    spec = FAMILIES[family]
    size = _log_uniform(rng, min_extent, max_extent) if min_extent < max_extent else min_extent
    mesh = normalize_mesh(spec.build(rng), pose=spec.rest).mesh
    mesh.apply_scale(size / float(np.max(mesh.extents)))
    return mesh
