"""Watertight primitive builders used by the procedural families (metres, z up).

Every builder returns a closed, consistently wound ``Trimesh`` with positive volume.
"""

from __future__ import annotations

import numpy as np
import trimesh

from dexnoma.errors import MeshError


def box(extents: tuple[float, float, float]) -> trimesh.Trimesh:
    """An axis-aligned box centred at the origin."""
    return trimesh.creation.box(extents=np.asarray(extents, dtype=float))


def revolve_profile(radius: np.ndarray, z: np.ndarray, sections: int = 48) -> trimesh.Trimesh:
    """Solid of revolution about z of the profile ``(radius (N,), z (N,))``.

    The profile runs from the bottom to the top with radii > 0 and increasing z; it is
    closed with flat discs at both ends (on the axis), so the solid is watertight.
    """
    r = np.asarray(radius, dtype=float)
    zz = np.asarray(z, dtype=float)
    if r.shape != zz.shape or r.ndim != 1 or len(r) < 2 or np.any(r <= 0):
        raise MeshError("a revolution profile needs >= 2 points with positive radii")
    line = np.column_stack([np.r_[0.0, r, 0.0], np.r_[zz[0], zz, zz[-1]]])
    mesh = trimesh.creation.revolve(line, sections=sections)
    mesh.merge_vertices()
    mesh.update_faces(mesh.nondegenerate_faces())
    mesh.remove_unreferenced_vertices()
    trimesh.repair.fix_normals(mesh)
    return mesh


def superellipsoid(
    axes: tuple[float, float, float], e1: float, e2: float, subdivisions: int = 4
) -> trimesh.Trimesh:
    """A superellipsoid ``(|x/a|^(2/e2) + |y/b|^(2/e2))^(e2/e1) + |z/c|^(2/e1) = 1``.

    Built by moving the vertices of an icosphere radially onto the surface (the body is
    star-shaped about its centre, so the topology, and watertightness, is kept).
    ``e1`` shapes the vertical profile, ``e2`` the horizontal section (1: round, < 1: boxy).
    """
    a, b, c = (float(x) for x in axes)
    sphere = trimesh.creation.icosphere(subdivisions=subdivisions, radius=1.0)
    d = np.asarray(sphere.vertices, dtype=float)
    ax, ay, az = np.abs(d[:, 0] / a), np.abs(d[:, 1] / b), np.abs(d[:, 2] / c)
    horizontal = (ax ** (2.0 / e2) + ay ** (2.0 / e2)) ** (e2 / e1)
    f = horizontal + az ** (2.0 / e1)  # homogeneous of degree 2 / e1 in the radius
    r = f ** (-e1 / 2.0)
    mesh = trimesh.Trimesh(d * r[:, None], sphere.faces, process=True)
    trimesh.repair.fix_normals(mesh)
    return mesh


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    """A uniformly random rotation ``(4, 4)`` drawn from ``rng``."""
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    return trimesh.transformations.quaternion_matrix(q)


def union(meshes: list[trimesh.Trimesh]) -> trimesh.Trimesh:
    """Boolean union of watertight meshes (manifold3d); raises if it is not one body."""
    out = trimesh.boolean.union(meshes, engine="manifold")
    out.merge_vertices()
    trimesh.repair.fix_normals(out)
    if not out.is_watertight or out.body_count != 1:
        raise MeshError("the union of the primitives is not one closed body")
    return out
