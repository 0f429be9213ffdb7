"""The Q1 / epsilon grasp quality (Ferrari & Canny 1992; survey §2.1).

For contacts ``i`` at ``p_i`` with **outward** object normals ``n_i`` (unit; the SDF
gradient) and Coulomb friction ``mu``, the friction cone is linearised by ``k`` edges

    f_ij = −n_i + mu (cos θ_j t1_i + sin θ_j t2_i),   θ_j = 2π j / k,

``(t1_i, t2_i, n_i)`` a right-handed orthonormal frame; each edge has unit normal component
(the hand pushes *into* the object). Each edge gives a 6-D wrench

    w_ij = [f_ij, (p_i − c) × f_ij / ρ],

torque about the reference point ``c`` (the centre of mass) divided by a characteristic
length ``ρ`` (default: the largest ``|p_i − c|``; for objects, the largest distance from the
centre of mass to the surface), so force and torque parts are both dimensionless and Q1
does not depend on the units of length. The grasp wrench space is ``W = conv{w_ij}`` (the
L1 version: total normal force ≤ 1) and

    Q1 = max{r : B(0, r) ⊂ W} = min over facets of the facet's distance to the origin,

0 when the origin is not strictly inside ``W`` (no force closure) or ``W`` is not 6-D
(e.g. fewer than 7 wrenches, or frictionless contacts on a sphere). Q1 is dimensionless,
in units of the total normal contact force. The hull is ``scipy.spatial.ConvexHull``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from dexnoma.errors import ConfigError
from dexnoma.metrics._inputs import float_array, integer, positive
from dexnoma.metrics.contacts import ContactConfig, link_contacts


@dataclass(frozen=True)
class Q1Config:
    """``mu`` friction coefficient, ``num_edges`` cone edges ``k``, ``contact`` how contacts
    are found on a hand pose (:class:`~dexnoma.metrics.contacts.ContactConfig`)."""

    mu: float = 0.5
    num_edges: int = 8
    contact: ContactConfig = field(default_factory=ContactConfig)

    def __post_init__(self) -> None:
        positive(self.mu, "friction coefficient mu", allow_zero=True)
        integer(self.num_edges, "num_edges (friction cone edges)", 3)


def _tangent_frames(normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit ``t1, t2 (C, 3)`` with ``(t1, t2, n)`` right-handed orthonormal."""
    helper = np.where(np.abs(normals[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    t1 = np.cross(normals, helper)
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    return t1, np.cross(normals, t1)


def _unit_normals(normals) -> np.ndarray:
    n = float_array(normals, "normals", (3,))
    norm = np.linalg.norm(n, axis=1, keepdims=True)
    if (norm < 1e-9).any():
        raise ConfigError("normals contain a zero vector; pass unit outward surface normals")
    return n / norm


def friction_cone_edges(normals, mu: float, num_edges: int = 8) -> np.ndarray:
    """``(C, k, 3)`` cone edges ``−n + mu (cos θ_j t1 + sin θ_j t2)`` for normals ``(C, 3)``
    (outward, normalised here)."""
    n = _unit_normals(normals)
    mu = positive(mu, "friction coefficient mu", allow_zero=True)
    k = integer(num_edges, "num_edges (friction cone edges)", 3)
    t1, t2 = _tangent_frames(n)
    theta = 2 * np.pi * np.arange(k) / k
    cos, sin = np.cos(theta)[None, :, None], np.sin(theta)[None, :, None]
    tangential = cos * t1[:, None] + sin * t2[:, None]
    return -n[:, None, :] + mu * tangential


def contact_wrenches(
    points, normals, mu: float = 0.5, *, num_edges: int = 8, center=None, length=None
) -> np.ndarray:
    """``(C k, 6)`` edge wrenches ``[f, (p − c) × f / ρ]`` (module docstring).

    Args:
        points: ``(C, 3)`` contact points, m. normals: ``(C, 3)`` outward object normals.
        mu: friction coefficient (0: one frictionless wrench per contact).
        center: ``(3,)`` torque reference ``c``, m (default: the origin of the frame).
        length: ``ρ`` in m (default: the largest ``|p_i − c|``).
    """
    p = float_array(points, "points", (3,))
    n_normals = len(float_array(normals, "normals", (3,)))
    if len(p) != n_normals:
        raise ConfigError(f"pass one normal per point; got {len(p)} points, {n_normals} normals")
    c = np.zeros(3) if center is None else float_array([np.ravel(center)], "center", (3,))[0]
    arm = p - c
    if length is None:
        rho = float(np.linalg.norm(arm, axis=1).max()) if len(p) else 1.0
        rho = rho if rho > 0 else 1.0
    else:
        rho = positive(length, "characteristic length (m)")
    edges = friction_cone_edges(normals, mu, num_edges)
    if mu == 0:  # every edge is −n: keep one
        edges = edges[:, :1]
    torque = np.cross(arm[:, None, :], edges) / rho
    return np.concatenate([edges, torque], axis=-1).reshape(-1, 6)


def q1_from_wrenches(wrenches, tol: float = 1e-10) -> float:
    """Radius of the largest origin-centred ball in ``conv(wrenches (M, 6))``; 0 if the
    origin is not inside by more than ``tol`` or the hull is not 6-dimensional."""
    w = float_array(wrenches, "wrenches", (6,))
    if len(w) < 7:
        return 0.0
    spread = w - w.mean(axis=0)
    if np.linalg.matrix_rank(spread, tol=1e-9 * max(1.0, np.abs(w).max())) < 6:
        return 0.0  # a flat hull has no interior, so no ball fits
    try:
        hull = ConvexHull(w)
    except QhullError:  # precision trouble on nearly flat input: joggle
        hull = ConvexHull(w, qhull_options="QJ")
    # facets: a·x + b <= 0 inside, |a| = 1, so the origin's distance to a facet is −b
    q = float((-hull.equations[:, -1]).min())
    return q if q > tol else 0.0


def q1_quality(
    points, normals, mu: float = 0.5, *, num_edges: int = 8, center=None, length=None
) -> float:
    """Q1 of contacts ``points (C, 3)`` with outward ``normals (C, 3)`` (module docstring):
    :func:`contact_wrenches` then :func:`q1_from_wrenches`. Dimensionless, ≥ 0."""
    if len(np.asarray(points)) == 0:
        return 0.0
    w = contact_wrenches(points, normals, mu, num_edges=num_edges, center=center, length=length)
    return q1_from_wrenches(w)


def object_center_and_length(sdf) -> tuple[np.ndarray, float]:
    """Centre of mass and ``ρ`` = largest vertex distance from it, from the SDF's mesh."""
    if sdf.mesh is None:
        raise ConfigError("Q1 needs center= and length=, or an SDF built by ObjectSDF.from_mesh")
    center = np.asarray(sdf.mesh.center_mass, dtype=np.float64)
    rho = float(np.linalg.norm(np.asarray(sdf.mesh.vertices) - center, axis=1).max())
    return center, rho


def hand_q1(hand, pose, sdf, config: Q1Config = Q1Config(), *, center=None, length=None):
    """Q1 per pose ``(B,)`` from the contacts of :func:`~dexnoma.metrics.contacts.link_contacts`
    (one per link in contact), about ``center`` (default: the mesh's centre of mass) with
    ``ρ = length`` (default: the largest distance from it to a mesh vertex)."""
    if center is None or length is None:
        c, rho = object_center_and_length(sdf)
        center = c if center is None else center
        length = rho if length is None else length
    sets = link_contacts(hand, pose, sdf, config.contact)
    kw = {"num_edges": config.num_edges, "center": center, "length": length}
    return np.array([q1_quality(s.points, s.normals, config.mu, **kw) for s in sets])
