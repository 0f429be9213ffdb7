"""The hand's collision primitives: extraction from the MjModel and analytic signed
distance (positive outside, negative inside, metres); surface sampling is
``hand/geom_sampling.py``.

Supported MuJoCo geom types: box, capsule, sphere, cylinder, mesh. Mesh surfaces are
sampled on their triangles; for signed distance a mesh geom is approximated by its local
axis-aligned bounding box (the only mesh collision geoms in the supported hands are the
small LEAP/Shadow fingertips).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

BOX, CAPSULE, SPHERE, CYLINDER, MESH = "box", "capsule", "sphere", "cylinder", "mesh"


@dataclass(frozen=True)
class CollisionGeom:
    """One collision primitive in its link's frame.

    ``size``: MuJoCo semantics (box half-extents; capsule/cylinder ``(radius, half-length,
    ·)``; sphere ``(radius, ·, ·)``; for a mesh, the half-extents of its local bounding box).
    ``pos``/``rot``: the geom frame in the link frame. ``vertices``/``faces``: mesh data in
    the geom frame (``None`` for primitives).
    """

    name: str
    link: int
    kind: str
    size: np.ndarray
    pos: np.ndarray
    rot: np.ndarray
    vertices: np.ndarray | None = None
    faces: np.ndarray | None = None
    center: np.ndarray | None = None  # mesh bounding-box centre in the geom frame

    def area(self) -> float:
        s = self.size
        if self.kind == BOX:
            return float(8 * (s[0] * s[1] + s[1] * s[2] + s[0] * s[2]))
        if self.kind == CAPSULE:
            return float(4 * np.pi * s[0] ** 2 + 2 * np.pi * s[0] * 2 * s[1])
        if self.kind == SPHERE:
            return float(4 * np.pi * s[0] ** 2)
        if self.kind == CYLINDER:
            return float(2 * np.pi * s[0] ** 2 + 2 * np.pi * s[0] * 2 * s[1])
        tri = self.vertices[self.faces]
        return float(
            0.5
            * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1).sum()
        )


def mujoco_geom_kinds() -> dict[int, int]:
    """MuJoCo geom types → our primitive kinds (BOX, CAPSULE, SPHERE, CYLINDER, MESH)."""
    import mujoco

    return {
        mujoco.mjtGeom.mjGEOM_BOX: BOX,
        mujoco.mjtGeom.mjGEOM_CAPSULE: CAPSULE,
        mujoco.mjtGeom.mjGEOM_SPHERE: SPHERE,
        mujoco.mjtGeom.mjGEOM_CYLINDER: CYLINDER,
        mujoco.mjtGeom.mjGEOM_MESH: MESH,
    }


def collision_geoms_from_mjmodel(model, body_ids: list[int]) -> list[CollisionGeom]:
    """Collision geoms (``contype`` or ``conaffinity`` set) of the given bodies, in order.

    ``body_ids[i]`` is the MuJoCo body id of link ``i``.
    """
    from dexnoma.geometry.rotations import quat_to_matrix

    kinds = mujoco_geom_kinds()
    link_of = {b: i for i, b in enumerate(body_ids)}
    geoms = []
    for g in range(model.ngeom):
        b = int(model.geom_bodyid[g])
        if b not in link_of or not (model.geom_contype[g] or model.geom_conaffinity[g]):
            continue
        kind = kinds.get(int(model.geom_type[g]))
        if kind is None:
            continue
        rot = quat_to_matrix(torch.as_tensor(model.geom_quat[g], dtype=torch.float64)).numpy()
        size = np.array(model.geom_size[g], dtype=np.float64)
        vertices = faces = center = None
        if kind == MESH:
            mid = int(model.geom_dataid[g])
            va, vn = model.mesh_vertadr[mid], model.mesh_vertnum[mid]
            fa, fn = model.mesh_faceadr[mid], model.mesh_facenum[mid]
            vertices = np.array(model.mesh_vert[va : va + vn], dtype=np.float64)
            faces = np.array(model.mesh_face[fa : fa + fn], dtype=np.int64)
            lo, hi = vertices.min(0), vertices.max(0)
            size, center = (hi - lo) / 2, (hi + lo) / 2
        geoms.append(
            CollisionGeom(
                model.geom(g).name or f"geom{g}",
                link_of[b],
                kind,
                size,
                np.array(model.geom_pos[g], dtype=np.float64),
                rot,
                vertices,
                faces,
                center,
            )
        )
    return geoms


# ---------------------------------------------------------------- signed distance (torch)


@dataclass(frozen=True)
class GeomSet:
    """All collision geoms stacked for batched signed distance, ``G`` geoms.

    ``kind_code (G,)``: 0 box (incl. mesh bounding boxes), 1 capsule, 2 sphere, 3 cylinder.
    ``link (G,)``, ``size (G, 3)``, ``pos (G, 3)`` and ``rot (G, 3, 3)`` in link frames.
    """

    kind_code: Tensor
    link: Tensor
    size: Tensor
    pos: Tensor
    rot: Tensor

    @classmethod
    def from_geoms(cls, geoms: list[CollisionGeom]) -> GeomSet:
        code = {BOX: 0, MESH: 0, CAPSULE: 1, SPHERE: 2, CYLINDER: 3}
        pos = [g.pos + (g.rot @ g.center if g.center is not None else 0.0) for g in geoms]
        return cls(
            kind_code=torch.tensor([code[g.kind] for g in geoms]),
            link=torch.tensor([g.link for g in geoms]),
            size=torch.as_tensor(np.stack([g.size for g in geoms])),
            pos=torch.as_tensor(np.stack(pos)),
            rot=torch.as_tensor(np.stack([g.rot for g in geoms])),
        )

    @property
    def bounding_half_extents(self) -> Tensor:
        """``(G, 3)`` half-extents of each geom's local axis-aligned bounding box."""
        r, h = self.size[:, 0], self.size[:, 1]
        by_kind = torch.stack(
            [
                self.size,  # box
                torch.stack([r, r, h + r], -1),  # capsule
                torch.stack([r, r, r], -1),  # sphere
                torch.stack([r, r, h], -1),  # cylinder
            ]
        )
        return by_kind[self.kind_code, torch.arange(len(self.kind_code))]

    @property
    def bounding_radius(self) -> Tensor:
        """``(G,)`` radius of a sphere about each geom's centre that contains it (its
        bounding box's half-diagonal), with a small margin for float32 culling."""
        return self.bounding_half_extents.norm(dim=-1) * (1 + 1e-4) + 1e-5

    def to(self, dtype=None, device=None) -> GeomSet:
        return GeomSet(
            self.kind_code.to(device),
            self.link.to(device),
            self.size.to(dtype=dtype, device=device),
            self.pos.to(dtype=dtype, device=device),
            self.rot.to(dtype=dtype, device=device),
        )


def _box_sdf(p: Tensor, size: Tensor) -> Tensor:
    d = p.abs() - size
    return d.clamp_min(0).norm(dim=-1) + d.max(dim=-1).values.clamp_max(0)


def _capsule_sdf(p: Tensor, size: Tensor) -> Tensor:
    """Segment along z of half-length ``size[1]``, radius ``size[0]``."""
    half = size[..., 1]
    z = p[..., 2] - torch.minimum(torch.maximum(p[..., 2], -half), half)
    return torch.stack([p[..., 0], p[..., 1], z], -1).norm(dim=-1) - size[..., 0]


def _sphere_sdf(p: Tensor, size: Tensor) -> Tensor:
    return p.norm(dim=-1) - size[..., 0]


def _cylinder_sdf(p: Tensor, size: Tensor) -> Tensor:
    dd = torch.stack([p[..., :2].norm(dim=-1) - size[..., 0], p[..., 2].abs() - size[..., 1]], -1)
    return dd.clamp_min(0).norm(dim=-1) + dd.max(dim=-1).values.clamp_max(0)


_KIND_SDF = (_box_sdf, _capsule_sdf, _sphere_sdf, _cylinder_sdf)


def primitive_sdf(p: Tensor, kind_code: Tensor, size: Tensor) -> Tensor:
    """Signed distance of points ``p (..., G, 3)`` in each geom's frame → ``(..., G)``.

    ``kind_code (G,)`` and ``size (G, 3)`` as in :class:`GeomSet`. Each kind is evaluated
    only on its own geoms.
    """
    out = p.new_empty(p.shape[:-1])
    for code in torch.unique(kind_code).tolist():
        g = torch.nonzero(kind_code == code).flatten()
        out = out.index_copy(-1, g, _KIND_SDF[code](p.index_select(-2, g), size[g]))
    return out


def pair_sdf(p: Tensor, kind_code: Tensor, size: Tensor) -> Tensor:
    """Signed distance for ``N`` (point, geom) pairs: ``p (N, 3)`` in the geom frame,
    ``kind_code (N,)``, ``size (N, 3)`` → ``(N,)``."""
    out = p.new_empty(p.shape[0])
    for code in torch.unique(kind_code).tolist():
        i = torch.nonzero(kind_code == code).flatten()
        out = out.index_copy(0, i, _KIND_SDF[code](p[i], size[i]))
    return out


def geom_frames(geoms: GeomSet, link_rot: Tensor, link_pos: Tensor) -> tuple[Tensor, Tensor]:
    """Geom frames in the pose frame: ``rot (B, G, 3, 3)``, ``pos (B, G, 3)``."""
    rot_link = link_rot.index_select(1, geoms.link)
    rot = rot_link @ geoms.rot
    pos = link_pos.index_select(1, geoms.link) + (rot_link @ geoms.pos[..., None]).squeeze(-1)
    return rot, pos


def _points_ingeom_frames(rot: Tensor, pos: Tensor, points: Tensor) -> Tensor:
    """``Rᵀ(p − t)`` for every point and geom: ``points (B, P, 3)`` → ``(B, P, G, 3)``.

    One batched matmul against all geom rotations side by side (no ``(B, G, P, 3)``
    broadcast of the points).
    """
    b, g = rot.shape[:2]
    rot_all = rot.permute(0, 2, 1, 3).reshape(b, 3, g * 3)  # [R_1 … R_G] as columns
    bias = -(pos[:, :, None, :] @ rot).reshape(b, 1, g * 3)  # −tᵀR per geom
    return torch.baddbmm(bias, points, rot_all).view(b, points.shape[1], g, 3)


def hand_signed_distance(
    geoms: GeomSet, link_rot: Tensor, link_pos: Tensor, points: Tensor
) -> Tensor:
    """Signed distance from points to the hand's collision geometry (min over geoms).

    Args:
        geoms: the hand's :class:`GeomSet` (same dtype/device).
        link_rot ``(B, L, 3, 3)``, link_pos ``(B, L, 3)``: from forward kinematics.
        points ``(B, P, 3)`` or ``(P, 3)``: query points in the same frame.

    Returns:
        ``(B, P)``; negative inside the hand.
    """
    rot, pos = geom_frames(geoms, link_rot, link_pos)
    if points.ndim == 2:
        points = points.expand(link_rot.shape[0], -1, -1)
    local = _points_ingeom_frames(rot, pos, points)
    return primitive_sdf(local, geoms.kind_code, geoms.size).min(dim=-1).values


def hand_penetration_depth(
    geoms: GeomSet, link_rot: Tensor, link_pos: Tensor, points: Tensor
) -> Tensor:
    """Per point, the deepest penetration into any hand geom, ``max(0, −min_g d_g)``.

    Same inputs as :func:`hand_signed_distance`; returns ``(B, P)``. Without gradients,
    points are culled first against each geom's bounding sphere (one batched matmul),
    then against its bounding box; only the (few) remaining pairs are evaluated exactly
    and differentiably, which makes this many times cheaper than the dense SDF when used
    as an energy term.
    """
    b_size = link_rot.shape[0]
    if points.ndim == 2:
        points = points.expand(b_size, -1, -1)
    b, p, g = _candidate_pairs(geoms, link_rot, link_pos, points)
    depth = points.new_zeros(b_size * points.shape[1])
    if b.numel() == 0:
        return depth.view(b_size, -1) + 0 * link_pos.sum()  # keep the graph connected
    d = pair_sdf(
        _pair_local(geoms, link_rot, link_pos, points, b, p, g), geoms.kind_code[g], geoms.size[g]
    )
    flat = b * points.shape[1] + p
    depth = depth.scatter_reduce(0, flat, (-d).clamp_min(0), reduce="amax", include_self=True)
    return depth.view(b_size, -1)


def _pair_local(geoms: GeomSet, link_rot, link_pos, points, b, p, g) -> Tensor:
    """``points[b, p]`` in the frame of geom ``g`` of pose ``b``, ``(N, 3)``."""
    link = geoms.link[g]
    rot_l = link_rot[b, link]
    rot_g = rot_l @ geoms.rot[g]  # (N, 3, 3)
    pos_g = link_pos[b, link] + (rot_l @ geoms.pos[g][..., None]).squeeze(-1)
    return ((points[b, p] - pos_g)[:, None, :] @ rot_g).squeeze(1)


@torch.no_grad()
def _candidate_pairs(geoms: GeomSet, link_rot, link_pos, points):
    """``(b, p, g)`` index triples of points inside geom ``g``'s local bounding box: every
    point against each geom's bounding sphere first ``(B, P, G)``, then the survivors
    against the box."""
    rot, pos = geom_frames(geoms, link_rot, link_pos)
    # ‖x − c‖² = ‖x‖² + ‖c‖² − 2 x·c as one batched matmul; the radii carry a margin far
    # above this form's rounding error.
    sq = points.square().sum(-1)[..., None] + pos.square().sum(-1)[:, None, :]
    d2 = torch.baddbmm(sq, points, pos.transpose(1, 2), alpha=-2.0)
    b, p, g = torch.nonzero(d2 < geoms.bounding_radius.square(), as_tuple=True)
    local = ((points[b, p] - pos[b, g])[:, None, :] @ rot[b, g]).squeeze(1)
    inside = (local.abs() < geoms.bounding_half_extents[g]).all(-1)
    return b[inside], p[inside], g[inside]
