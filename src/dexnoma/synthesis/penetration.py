"""The penetration terms of the energy, evaluated only where they can be non-zero.

Each term is a sum of ``max(0, −d)`` (or of sphere overlaps); a point whose distance is
surely positive adds nothing to the value or the gradient, so candidates are found
without gradients first and only they are transformed and evaluated differentiably. The
results equal the dense sums (``terms.*`` on every point or pair; tested).

- Hand in object (:class:`LinkPoints`): hand links whose bounding sphere reaches the box
  where the object's SDF can be negative (``ObjectGeometry.inside_box``), then their
  points inside that box; only those are read from the SDF. Table penetration likewise,
  against the plane ``z = 0``.
- Object in hand (:func:`object_in_hand`): object points in a hand link's bounding sphere
  (around the spheres of its collision geoms' boxes), then in a geom's sphere; only those
  (pose, point, geom) triples are evaluated with the hand's analytic primitive SDF
  (``dexnoma.hand.geoms.pair_sdf``).
- Self penetration (:class:`KeypointPairs`): keypoint pairs of link pairs whose keypoint
  spheres overlap.

Shapes: ``B`` poses, ``P`` points, ``L`` links, ``G`` geoms.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from dexnoma.hand.geoms import GeomSet, pair_sdf


@dataclass(frozen=True)
class LinkPoints:
    """Hand surface points grouped by link, with one bounding sphere per link.

    ``points (P, 3)`` in link frames sorted by link; per link row: ``link (K,)``,
    ``start (K,)``, ``count (K,)`` (its points are ``points[start : start + count]``),
    ``center (K, 3)`` and ``radius (K,)`` of a sphere around them.
    """

    points: Tensor
    link: Tensor
    start: Tensor
    count: Tensor
    center: Tensor
    radius: Tensor

    @classmethod
    def from_points(cls, link_index: Tensor, points: Tensor) -> LinkPoints:
        order = torch.argsort(link_index, stable=True)
        pts, idx = points[order], link_index[order]
        links, count = torch.unique_consecutive(idx, return_counts=True)
        start = torch.cumsum(count, 0) - count
        centers, radii = [], []
        for s, n in zip(start.tolist(), count.tolist(), strict=True):
            block = pts[s : s + n]
            c = (block.min(0).values + block.max(0).values) / 2
            centers.append(c)
            radii.append((block - c).norm(dim=-1).max())
        return cls(pts, links, start, count, torch.stack(centers), torch.stack(radii))

    def sphere_centers(self, link_rot: Tensor, link_pos: Tensor) -> Tensor:
        """``(B, K, 3)`` the link spheres' centres in the pose frame."""
        rot = link_rot.index_select(1, self.link)
        return (rot @ self.center[..., None]).squeeze(-1) + link_pos.index_select(1, self.link)

    def _candidates(self, pose: Tensor, row: Tensor):
        """The points of link rows ``row (M,)`` of poses ``pose (M,)``: their pose index,
        link and link-frame coordinates, ``(N,)``, ``(N,)``, ``(N, 3)``."""
        n = self.count[row]
        first = torch.cumsum(n, 0) - n
        offset = torch.arange(int(n.sum()), device=n.device) - first.repeat_interleave(n)
        row_n = row.repeat_interleave(n)
        return pose.repeat_interleave(n), self.link[row_n], self.points[self.start[row_n] + offset]

    @staticmethod
    def _transform(link_rot, link_pos, pose_n, link_n, local) -> Tensor:
        return (link_rot[pose_n, link_n] @ local[..., None]).squeeze(-1) + link_pos[pose_n, link_n]

    def select(self, link_rot, link_pos, near_link, near_point):
        """Pose-frame points ``x (N, 3)`` and their pose index ``(N,)`` for which
        ``near_point(x)`` holds, among the links where ``near_link(centers (B, K, 3))``
        holds; found without gradients, then transformed again differentiably."""
        with torch.no_grad():
            c = self.sphere_centers(link_rot, link_pos)
            pose, row = torch.nonzero(near_link(c), as_tuple=True)
            pose_n, link_n, local = self._candidates(pose, row)
            x = self._transform(link_rot, link_pos, pose_n, link_n, local)
            keep = near_point(x).nonzero().flatten()
            pose_n, link_n, local = pose_n[keep], link_n[keep], local[keep]
        return self._transform(link_rot, link_pos, pose_n, link_n, local), pose_n

    def hand_in_object(self, sdf, link_rot, link_pos, inside_box: Tensor) -> Tensor:
        """E_pen,ho = Σ_p max(0, −sdf(p)) ``(B,)`` over these points, reading only the
        points inside ``inside_box (2, 3)`` (outside it ``sdf`` is non-negative), found
        among the links whose sphere reaches it."""
        lo, hi = inside_box

        def near_link(c):
            gap = (lo - c).clamp_min(0) + (c - hi).clamp_min(0)
            return gap.square().sum(-1) < self.radius.square()

        x, pose = self.select(
            link_rot, link_pos, near_link, lambda x: ((x > lo) & (x < hi)).all(-1)
        )
        depth = (-sdf(x)).clamp_min(0)
        return link_pos.new_zeros(link_rot.shape[0]).index_add(0, pose, depth)

    def table_penetration(self, link_rot, link_pos, table_z: float = 0.0) -> Tensor:
        """E_tpen = Σ_p max(0, table_z − z_p) ``(B,)``, over the points below the table
        (equal to ``terms.table_penetration`` on every point)."""
        x, pose = self.select(
            link_rot,
            link_pos,
            lambda c: c[..., 2] - self.radius < table_z,
            lambda x: x[:, 2] < table_z,
        )
        depth = (table_z - x[:, 2]).clamp_min(0)
        return link_pos.new_zeros(link_rot.shape[0]).index_add(0, pose, depth)


@dataclass(frozen=True)
class LinkSpheres:
    """One bounding sphere per link that has collision geoms.

    ``link (K,)`` link indices, ``center (K, 3)`` in link frames, ``radius (K,)``;
    ``geoms (K, M)`` the geoms of each link, padded with ``-1``; ``geom_half (G, 3)``
    the half-extents of each geom's local box and ``geom_radius (G,)`` the radius of the
    sphere around it (centred on the geom).
    """

    link: Tensor
    center: Tensor
    radius: Tensor
    geoms: Tensor
    geom_half: Tensor
    geom_radius: Tensor

    @classmethod
    def from_geoms(cls, geoms: GeomSet) -> LinkSpheres:
        """Spheres around each geom's local bounding box, then one sphere per link around
        those (centred on the middle of their extent)."""
        g_half = geoms.bounding_half_extents
        g_radius = g_half.norm(dim=-1)  # (G,)
        links = torch.unique(geoms.link)
        members = [torch.nonzero(geoms.link == k).flatten() for k in links.tolist()]
        centers, radii = [], []
        for m in members:
            lo = (geoms.pos[m] - g_radius[m, None]).min(0).values
            hi = (geoms.pos[m] + g_radius[m, None]).max(0).values
            c = (lo + hi) / 2
            centers.append(c)
            radii.append(((geoms.pos[m] - c).norm(dim=-1) + g_radius[m]).max())
        width = max(len(m) for m in members)
        table = torch.full((len(members), width), -1, dtype=torch.long, device=links.device)
        for i, m in enumerate(members):
            table[i, : len(m)] = m
        return cls(links, torch.stack(centers), torch.stack(radii), table, g_half, g_radius)


def object_in_hand(
    geoms: GeomSet, spheres: LinkSpheres, link_rot: Tensor, link_pos: Tensor, points: Tensor
) -> Tensor:
    """Σ_p max(0, −d_hand(p)) over object points ``(P, 3)`` → ``(B,)``, where ``d_hand``
    is the hand's signed distance (min over geoms; per point the deepest geom counts).

    ``link_rot (B, L, 3, 3)``, ``link_pos (B, L, 3)`` from forward kinematics. Without
    gradients: links whose sphere reaches the points' bounding box, their geoms whose
    sphere does, the points inside those geoms' local boxes (all points moved into each
    such geom's frame by one matmul; a sphere around a long geom, Shadow's forearm, holds
    several times its volume), and of those the (pose, point, geom) triples with the
    point inside the geom; only those are evaluated again with gradients.
    """
    n_b, n_p = link_rot.shape[0], points.shape[0]
    lo, hi = points.min(0).values, points.max(0).values

    def reaches_box(c: Tensor, r: Tensor) -> Tensor:
        gap = (lo - c).clamp_min(0) + (c - hi).clamp_min(0)
        return gap.square().sum(-1) < r.square()

    with torch.no_grad():
        rot_l = link_rot.index_select(1, spheres.link)  # (B, K, 3, 3)
        c = (rot_l @ spheres.center[..., None]).squeeze(-1) + link_pos.index_select(1, spheres.link)
        b, k = torch.nonzero(reaches_box(c, spheres.radius), as_tuple=True)
        g = spheres.geoms[k]  # (M, width) the geoms of those links
        slot = torch.nonzero(g >= 0, as_tuple=True)
        b, g = b[slot[0]], g[slot]
        rot, pos = _geom_frames(geoms, link_rot, link_pos, b, g)
        near = reaches_box(pos, spheres.geom_radius[g])
        b, g, rot, pos = b[near], g[near], rot[near], pos[near]
        local = torch.matmul(points, rot) - (pos[:, None, :] @ rot)  # (N, P, 3) geom frames
        half = spheres.geom_half[g] + 1e-6
        n, p = torch.nonzero((local.abs() < half[:, None]).all(-1), as_tuple=True)
        d = pair_sdf(local[n, p], geoms.kind_code[g[n]], geoms.size[g[n]])
        keep = d < 1e-6  # the slack absorbs rounding between this and the pass below
        n, p = n[keep], p[keep]
    if n.numel() == 0:
        return link_pos.sum((1, 2)) * 0  # keep the graph connected
    rot, pos = _geom_frames(geoms, link_rot, link_pos, b, g)  # differentiable, per (b, g)
    x = points[p] - pos.index_select(0, n)
    local = (x[:, None, :] @ rot.index_select(0, n)).squeeze(1)
    g = g[n]
    depth = (-pair_sdf(local, geoms.kind_code[g], geoms.size[g])).clamp_min(0)
    deepest = points.new_zeros(n_b * n_p).scatter_reduce(
        0, b[n] * n_p + p, depth, reduce="amax", include_self=True
    )
    return deepest.view(n_b, n_p).sum(-1)


def _geom_frames(geoms: GeomSet, link_rot, link_pos, b: Tensor, g: Tensor):
    """Frames ``(rot (N, 3, 3), pos (N, 3))`` of geoms ``g`` of poses ``b``."""
    flat = b * link_rot.shape[1] + geoms.link[g]  # index_select: a cheap backward
    rot_link = link_rot.flatten(0, 1).index_select(0, flat)
    pos = link_pos.flatten(0, 1).index_select(0, flat)
    pos = pos + (rot_link @ geoms.pos[g][..., None]).squeeze(-1)
    return rot_link @ geoms.rot[g], pos


def _bisect(centers: Tensor, index: Tensor, size: int) -> list[Tensor]:
    """Split keypoints ``index (n,)`` (centres ``centers (K, 3)``) into groups of at most
    ``size`` by halving them at the median of their widest axis, recursively."""
    if len(index) <= size:
        return [index]
    c = centers[index]
    axis = int((c.max(0).values - c.min(0).values).argmax())
    order = index[torch.argsort(c[:, axis], stable=True)]
    half = len(order) // 2
    return _bisect(centers, order[:half], size) + _bisect(centers, order[half:], size)


@dataclass(frozen=True)
class KeypointPairs:
    """Self-penetration keypoint pairs grouped by cluster pair, for culling by spheres.

    A cluster is a few keypoints of one link (at most ``cluster_size``, split along the
    link's widest axis): ``link (K,)`` the link of each cluster, ``center (K, 3)`` (link
    frame) and ``radius (K,)`` of a sphere around its keypoint spheres;
    ``link_pairs (U, 2)`` cluster pairs that have keypoint pairs, ``reach2 (U,)`` the
    square of their radii summed (plus 1 µm). The keypoint pairs of cluster pair ``u``
    fill the ``W`` slots of row ``u`` of ``first``, ``second (U, W)`` (keypoint indices),
    with ``slot_reach2 (U, W)`` their squared radii sum (plus 1 µm), ``-1`` in unused slots
    (a fixed width: no per-call expansion). ``pairs (M, 2)``, ``radii (Kp,)``,
    ``keypoint_link (Kp,)`` and ``keypoint_centers (Kp, 3)`` (link frames) as in
    :class:`dexnoma.hand.keypoints.SelfPenetrationKeypoints`.
    """

    link: Tensor
    center: Tensor
    radius: Tensor
    link_pairs: Tensor
    reach2: Tensor
    first: Tensor
    second: Tensor
    slot_reach2: Tensor
    pairs: Tensor
    radii: Tensor
    keypoint_link: Tensor
    keypoint_centers: Tensor

    @classmethod
    def from_keypoints(cls, kp, cluster_size: int = 3) -> KeypointPairs:
        """From :class:`dexnoma.hand.keypoints.SelfPenetrationKeypoints`. Smaller clusters
        cull more pairs but have more cluster pairs to test (Shadow's palm: 30 keypoints
        in one sphere that always reaches the thumb and the proximal phalanges)."""
        groups = []
        for k in torch.unique(kp.link).tolist():
            groups += _bisect(kp.centers, torch.nonzero(kp.link == k).flatten(), cluster_size)
        cluster = torch.empty(len(kp.link), dtype=torch.long, device=kp.link.device)
        links, centers, radii = [], [], []
        for g, m in enumerate(groups):
            cluster[m] = g
            lo = (kp.centers[m] - kp.radii[m, None]).min(0).values
            hi = (kp.centers[m] + kp.radii[m, None]).max(0).values
            c = (lo + hi) / 2
            links.append(kp.link[m[0]])
            centers.append(c)
            radii.append(((kp.centers[m] - c).norm(dim=-1) + kp.radii[m]).max())
        link_pairs, which = torch.unique(cluster[kp.pairs], dim=0, return_inverse=True)
        order = torch.argsort(which, stable=True)
        count = torch.bincount(which, minlength=len(link_pairs))
        slot = (
            torch.arange(len(order), device=order.device)
            - (torch.cumsum(count, 0) - count)[which[order]]
        )
        shape = (len(link_pairs), int(count.max()))
        first = torch.zeros(shape, dtype=torch.long, device=order.device)
        second, slot_reach2 = torch.zeros_like(first), torch.full(shape, -1.0).to(kp.radii)
        first[which[order], slot], second[which[order], slot] = kp.pairs[order].unbind(-1)
        slot_reach2[which[order], slot] = (kp.radii[kp.pairs[order]].sum(-1) + 1e-6).square()
        radius = torch.stack(radii)
        return cls(
            torch.stack(links),
            torch.stack(centers),
            radius,
            link_pairs,
            (radius[link_pairs].sum(-1) + 1e-6).square(),
            first,
            second,
            slot_reach2,
            kp.pairs,
            kp.radii,
            kp.link,
            kp.centers,
        )

    def _centers(self, link_rot: Tensor, link_pos: Tensor, pose: Tensor, k: Tensor) -> Tensor:
        """Pose-frame centres ``(N, 3)`` of keypoints ``k (N,)`` of poses ``pose (N,)``."""
        flat = pose * link_rot.shape[1] + self.keypoint_link[k]  # index_select: cheap backward
        rot = link_rot.flatten(0, 1).index_select(0, flat)
        local = self.keypoint_centers[k][..., None]
        return (rot @ local).squeeze(-1) + link_pos.flatten(0, 1).index_select(0, flat)

    def penetration(self, link_rot: Tensor, link_pos: Tensor) -> Tensor:
        """E_spen ``(B,)`` from link frames; equal to ``terms.self_penetration`` on all the
        keypoints: a pair whose spheres overlap lies in a cluster pair whose spheres
        overlap; those pairs are tested without gradients and only the overlapping ones
        are transformed and evaluated differentiably."""
        with torch.no_grad():
            rot = link_rot.index_select(1, self.link)
            c = (rot @ self.center[..., None]).squeeze(-1) + link_pos.index_select(1, self.link)
            d = c.index_select(1, self.link_pairs[:, 0]) - c.index_select(1, self.link_pairs[:, 1])
            pose, u = torch.nonzero(d.square().sum(-1) <= self.reach2, as_tuple=True)  # (B, U)
            rot_k = link_rot.index_select(1, self.keypoint_link)  # all keypoints, (B, Kp, …)
            every = (rot_k @ self.keypoint_centers[..., None]).squeeze(-1)
            every = (every + link_pos.index_select(1, self.keypoint_link)).reshape(-1, 3)
            base = (pose * len(self.keypoint_link))[:, None]
            i, j = self.first[u], self.second[u]  # (N, W) every slot of those cluster pairs
            d = every.index_select(0, (base + i).flatten()) - every.index_select(
                0, (base + j).flatten()
            )
            keep = (d.square().sum(-1) <= self.slot_reach2[u].flatten()).nonzero().flatten()
            pose, i, j = pose[keep // i.shape[1]], i.flatten()[keep], j.flatten()[keep]
        if pose.numel() == 0:
            return link_pos.sum((1, 2)) * 0  # keep the graph connected
        ci = self._centers(link_rot, link_pos, pose, i)
        cj = self._centers(link_rot, link_pos, pose, j)
        depth = (self.radii[i] + self.radii[j] - (ci - cj).norm(dim=-1)).clamp_min(0)
        return link_pos.new_zeros(link_pos.shape[0]).index_add(0, pose, depth)
