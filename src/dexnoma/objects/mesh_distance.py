"""Exact distances from points to a triangle mesh, and inside tests by ray parity (numpy).

Sign convention (as in :mod:`dexnoma.objects.sdf`): positive outside, negative inside.

:class:`MeshDistance` finds exact closest points. Candidates come from a KD-tree over
triangle "proxies" — centroids of sub-triangles from longest-edge bisection, each within
``rho`` of every point of its sub-triangle — so a point whose distance is at most ``u`` has
its closest triangle among the owners of the proxies within ``u + rho``: the search is
exact, not approximate. The sign comes from the angle-weighted pseudonormal of the closest
feature (face, edge or vertex; Baerentzen & Aanaes 2005), exact for a closed, consistently
wound mesh. The arithmetic runs in float64 torch on one CPU thread.
"""

from __future__ import annotations

import contextlib

import numpy as np
import torch
import trimesh
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree
from torch import Tensor

from dexnoma.errors import MeshError

_CHUNK = 1 << 20  # point-triangle pairs per vectorised block


@contextlib.contextmanager
def torch_threads(n: int):
    """Run torch CPU ops on ``n`` threads, restoring the previous setting afterwards.

    The distance kernels work on ~1M-element tensors, where one thread is as fast as two
    on an idle machine and many times faster on a busy one (OpenMP threads contend)."""
    old = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(old)


def closest_point_on_triangles(p: Tensor, a: Tensor, ab: Tensor, ac: Tensor):
    """Closest points of points ``p`` on triangles ``(a, a + ab, a + ac)``, all ``(3, M)``
    float64 tensors (components first, for speed).

    Returns ``(q (3, M), region (M,) int8)`` with region 0 = face interior, 1/2/3 = vertex
    a/b/c, 4/5/6 = edge ab/bc/ca (Ericson, Real-Time Collision Detection, 5.1.5).
    """
    ap = p - a
    d1, d2 = (ab * ap).sum(0), (ac * ap).sum(0)
    abac = (ab * ac).sum(0)
    d3, d4 = d1 - (ab * ab).sum(0), d2 - abac
    d5, d6 = d1 - abac, d2 - (ac * ac).sum(0)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    den = va + vb + vc
    t_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
    t_ac, t_ab = d2 / (d2 - d6), d1 / (d1 - d3)
    zero, one = torch.zeros((), dtype=p.dtype), torch.ones((), dtype=p.dtype)
    # (mask, region, v, w) with q = a + v ab + w ac, in the reverse of Ericson's order of
    # tests (a, b, ab, c, ac, bc, face) so that the first matching test is applied last
    tests = [
        ((va <= 0) & (d4 >= d3) & (d5 >= d6), 5, 1 - t_bc, t_bc),
        ((vb <= 0) & (d2 >= 0) & (d6 <= 0), 6, zero, t_ac),
        ((d6 >= 0) & (d5 <= d6), 3, zero, one),
        ((vc <= 0) & (d1 >= 0) & (d3 <= 0), 4, t_ab, zero),
        ((d3 >= 0) & (d4 <= d3), 2, one, zero),
        (((d1 <= 0) & (d2 <= 0)) | ~(den.abs() > 0), 1, zero, zero),  # zero area: vertex a
    ]
    v, w = vb / den, vc / den
    region = torch.zeros(p.shape[1], dtype=torch.int8)
    for mask, code, vv, ww in tests:
        v, w = torch.where(mask, vv, v), torch.where(mask, ww, w)
        region = torch.where(mask, torch.tensor(code, dtype=torch.int8), region)
    return a + ab * v + ac * w, region


class MeshDistance:
    """Exact (unsigned and signed) distance queries against a triangle mesh, numpy only.

    Args:
        mesh: a watertight, consistently wound ``trimesh.Trimesh`` in metres.
    """

    def __init__(self, mesh: trimesh.Trimesh):
        v = np.asarray(mesh.vertices, dtype=np.float64)
        f = np.asarray(mesh.faces, dtype=np.int64)
        if f.ndim != 2 or f.shape[1] != 3 or len(f) == 0 or not np.isfinite(v).all():
            raise MeshError("mesh has no triangles or non-finite vertices; repair it first")
        self.vertices, self.faces = v, f
        self.tris = v[f]  # (F, 3, 3)
        tt = torch.from_numpy(self.tris)
        self._a, self._ab, self._ac = tt[:, 0], tt[:, 1] - tt[:, 0], tt[:, 2] - tt[:, 0]
        self._pseudonormals()
        self._build_proxies()

    def _pseudonormals(self) -> None:
        v, f, t = self.vertices, self.faces, self.tris
        n = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
        area2 = np.linalg.norm(n, axis=1)
        n = np.divide(n, area2[:, None], out=np.zeros_like(n), where=area2[:, None] > 0)
        self.face_normals = n
        edges = np.sort(f[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
        _, inverse = np.unique(edges, axis=0, return_inverse=True)
        self.face_edges = inverse.reshape(-1, 3)  # edge ids of (ab, bc, ca)
        self.edge_normals = np.zeros((self.face_edges.max() + 1, 3))
        np.add.at(self.edge_normals, self.face_edges.ravel(), np.repeat(n, 3, axis=0))
        ang = np.zeros((len(f), 3))
        for k in range(3):
            e1 = t[:, (k + 1) % 3] - t[:, k]
            e2 = t[:, (k + 2) % 3] - t[:, k]
            cos = np.einsum("ij,ij->i", e1, e2) / np.maximum(
                np.linalg.norm(e1, axis=1) * np.linalg.norm(e2, axis=1), 1e-300
            )
            ang[:, k] = np.arccos(np.clip(cos, -1.0, 1.0))
        self.vertex_normals = np.zeros_like(v)
        np.add.at(self.vertex_normals, f.ravel(), np.repeat(n, 3, axis=0) * ang.reshape(-1, 1))
        # adjacency for the closest-feature walk: faces around each vertex (-1 padded) and
        # the face across each edge of each face (itself where the edge is a border)
        order = np.argsort(f.ravel(), kind="stable")
        vids = f.ravel()[order]
        start = np.searchsorted(vids, np.arange(len(v)))
        rank = np.arange(len(vids)) - start[vids]
        self.vertex_faces = np.full((len(v), rank.max() + 1), -1, dtype=np.int64)
        self.vertex_faces[vids, rank] = order // 3
        fe = self.face_edges.ravel()
        owner = np.repeat(np.arange(len(f)), 3)
        first = np.full(self.face_edges.max() + 1, -1, dtype=np.int64)
        first[fe[::-1]] = owner[::-1]
        last = np.full_like(first, -1)
        last[fe] = owner
        other = np.where(first[fe] == owner, last[fe], first[fe])
        self.edge_across = other.reshape(-1, 3)

    def _build_proxies(self) -> None:
        # Proxies: centroids of sub-triangles from longest-edge bisection until every
        # sub-triangle lies within rho of its centroid (about max(2 F, 2^15) proxies).
        t = self.tris
        area = 0.5 * np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1)
        span = float(np.ptp(self.vertices, axis=0).max())
        target = max(2 * len(t), 1 << 15)
        self.rho = max(1.5 * float(np.sqrt(area.sum() / target)), 1e-6 * span, 1e-12)
        pts, owner = [], []
        sub, own = t, np.arange(len(t))
        for _ in range(64):
            cen = sub.mean(axis=1)
            small = np.linalg.norm(sub - cen[:, None], axis=2).max(axis=1) <= self.rho
            pts.append(cen[small])
            owner.append(own[small])
            sub, own = sub[~small], own[~small]
            if not len(sub):
                break
            edge = np.linalg.norm(sub - np.roll(sub, -1, axis=1), axis=2)  # ab, bc, ca
            roll = np.argmax(edge, axis=1)  # make the longest edge a-b
            sub = np.take_along_axis(sub, (np.arange(3)[None] + roll[:, None])[:, :, None] % 3, 1)
            mid = 0.5 * (sub[:, 0] + sub[:, 1])
            left = np.stack([sub[:, 0], mid, sub[:, 2]], axis=1)
            right = np.stack([mid, sub[:, 1], sub[:, 2]], axis=1)
            sub, own = np.concatenate([left, right]), np.concatenate([own, own])
        self.proxy_owner = np.concatenate(owner + [own])
        self.proxy_tree = cKDTree(np.concatenate(pts + [sub.mean(axis=1)]))

    def best_of(self, points: np.ndarray, faces: np.ndarray):
        """Best of the candidate ``faces (M, K)`` (-1 = none) for each point:
        ``(d (M,), face (M,), region (M,), q (M, 3))``; ``d`` is inf where none."""
        with torch_threads(1):
            return self._best_of_impl(points, faces)

    def _best_of_impl(self, points: np.ndarray, faces: np.ndarray):
        m, k = faces.shape
        fc_all = torch.from_numpy(np.ascontiguousarray(faces, dtype=np.int64))
        if k > 1:  # proxies of one triangle repeat it: test each triangle once per point
            fc_all = fc_all.sort(dim=1).values
            fc_all[:, 1:][fc_all[:, 1:] == fc_all[:, :-1]] = -1
        pts = torch.from_numpy(np.ascontiguousarray(points, dtype=np.float64))
        best_d = torch.full((m,), torch.inf, dtype=torch.float64)
        best_f = torch.zeros(m, dtype=torch.int64)
        best_r = torch.zeros(m, dtype=torch.int8)
        best_q = torch.zeros((m, 3), dtype=torch.float64)
        step = max(1, _CHUNK // max(k, 1))
        for s in range(0, m, step):
            fc = fc_all[s : s + step]
            rows, cols = torch.nonzero(fc >= 0, as_tuple=True)
            fi = fc[rows, cols]
            p = pts[s + rows].T
            q, reg = closest_point_on_triangles(p, self._a[fi].T, self._ab[fi].T, self._ac[fi].T)
            dd = torch.full(fc.shape, torch.inf, dtype=torch.float64)
            dd[rows, cols] = ((p - q) ** 2).sum(0).sqrt()
            pair = torch.zeros(fc.shape, dtype=torch.int64)
            pair[rows, cols] = torch.arange(len(rows))
            dmin, j = dd.min(dim=1)
            ok = torch.isfinite(dmin)
            r = torch.arange(len(fc))[ok]
            sel = pair[r, j[ok]]
            best_d[s + r], best_f[s + r], best_r[s + r] = dmin[ok], fi[sel], reg[sel]
            best_q[s + r] = q[:, sel].T
        return best_d.numpy(), best_f.numpy(), best_r.numpy(), best_q.numpy()

    def descend(self, points: np.ndarray, best: tuple, max_steps: int = 64):
        """Closest-feature walk: from ``best = (d, face, region, q)`` move to the face
        across the closest edge or around the closest vertex while that is closer. Ends on
        a local minimum of the distance over the surface; returns the improved ``best``."""
        d, face, region, q = (np.array(x) for x in best)
        active = np.arange(len(points))
        for _ in range(max_steps):
            if not len(active):
                break
            f, r = face[active], region[active]
            cand = np.full((len(active), self.vertex_faces.shape[1] + 1), -1, dtype=np.int64)
            cand[:, 0] = f
            vert = (r >= 1) & (r <= 3)
            cand[vert, 1:] = self.vertex_faces[self.faces[f[vert], r[vert] - 1]]
            edge = r >= 4
            cand[edge, 1] = self.edge_across[f[edge], r[edge] - 4]
            cand[(r == 0)] = -1
            keep = r != 0
            active, cand = active[keep], cand[keep]
            nd, nf, nr, nq = self.best_of(points[active], cand)
            better = nd < d[active] * (1 - 1e-12) - 1e-15
            active = active[better]
            d[active], face[active] = nd[better], nf[better]
            region[active], q[active] = nr[better], nq[better]
        return d, face, region, q

    def nearest_upper(self, points: np.ndarray, k: int = 4):
        """Distance to the best triangle among those of the ``k`` nearest proxies: an upper
        bound of the true distance, usually equal to it. Returns ``(d, face, region, q)``."""
        k = min(k, self.proxy_tree.n)
        _, idx = self.proxy_tree.query(points, k=k, workers=-1)
        best = self.best_of(points, self.proxy_owner[idx.reshape(len(points), k)])
        return self.descend(points, best)

    def closest(self, points: np.ndarray, upper: np.ndarray | None = None):
        """Exact closest triangle features of ``(M, 3)`` points: ``(d, face, region, q)``.

        ``upper`` is an optional ``(M,)`` upper bound of the distance (from
        :meth:`nearest_upper`); every triangle with a proxy within ``upper + rho`` is tested.
        """
        points = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
        if upper is None:
            upper = self.nearest_upper(points)[0]
        n = self.proxy_tree.n
        bound = upper * (1 + 1e-9) + self.rho + 1e-12
        # The proxies within each point's bound are its `count` nearest ones, so a k-NN
        # query with k >= count returns all of them (points grouped by count).
        count = self.proxy_tree.query_ball_point(points, bound, return_length=True, workers=-1)
        group = np.ceil(np.log(np.maximum(count, 1)) / np.log(1.5)).astype(np.int64)
        out = [np.empty(len(points)), np.empty(len(points), np.int64)]
        out += [np.empty(len(points), np.int8), np.empty((len(points), 3))]
        for g in np.unique(group):
            sel = np.flatnonzero(group == g)
            k = int(min(max(count[sel].max(), 1), n))
            _, idx = self.proxy_tree.query(
                points[sel], k=k, distance_upper_bound=float(bound[sel].max()), workers=-1
            )
            idx = idx.reshape(len(sel), k)
            faces = np.where(idx < n, self.proxy_owner[np.minimum(idx, n - 1)], -1)
            for o, res in zip(out, self.best_of(points[sel], faces), strict=True):
                o[sel] = res
        return tuple(out)

    def sign(self, points: np.ndarray, face: np.ndarray, region: np.ndarray, q: np.ndarray):
        """``+1`` outside / ``-1`` inside from the pseudonormal of the closest feature."""
        n = self.face_normals[face].copy()
        vert = (region >= 1) & (region <= 3)
        n[vert] = self.vertex_normals[self.faces[face[vert], region[vert] - 1]]
        edge = region >= 4
        n[edge] = self.edge_normals[self.face_edges[face[edge], region[edge] - 4]]
        return np.where(np.einsum("ij,ij->i", points - q, n) < 0, -1.0, 1.0)

    @property
    def single_component(self) -> bool:
        """Whether the faces form one edge-connected surface (then the pseudonormal sign is
        exact; several touching or overlapping parts need the winding number)."""
        if not hasattr(self, "_single"):
            f = len(self.faces)
            rows = np.repeat(np.arange(f), 3)
            adj = coo_matrix((np.ones(3 * f), (rows, self.edge_across.ravel())), shape=(f, f))
            self._single = connected_components(adj, directed=False)[0] == 1
        return self._single

    def winding_number(self, points: np.ndarray) -> np.ndarray:
        """Generalised winding number ``(M,)`` of points ``(M, 3)`` (Jacobson et al. 2013):
        1 inside a closed outward-wound surface, 0 outside, summed over parts. O(M F)."""
        pts = torch.from_numpy(np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3))
        tris = torch.from_numpy(self.tris)
        out = torch.empty(len(pts), dtype=torch.float64)
        step = max(1, _CHUNK // len(tris))
        with torch_threads(1):
            for s in range(0, len(pts), step):
                r = tris[None] - pts[s : s + step, None, None]  # (m, F, 3 corners, 3)
                a, b, c = r.unbind(2)
                la, lb, lc = (x.norm(dim=-1) for x in (a, b, c))
                det = (a * torch.cross(b, c, dim=-1)).sum(-1)
                den = la * lb * lc + (a * b).sum(-1) * lc + (b * c).sum(-1) * la
                den = den + (c * a).sum(-1) * lb
                out[s : s + step] = torch.atan2(det, den).sum(1) / (2 * np.pi)
        return out.numpy()

    def signed_distance(self, points: np.ndarray) -> np.ndarray:
        """Exact signed distance ``(...)`` of points ``(..., 3)`` (positive outside). The
        sign is the closest feature's pseudonormal for a one-piece mesh, else (several
        parts) the winding number, so overlapping parts count as their union."""
        pts = np.asarray(points, dtype=np.float64)
        flat = pts.reshape(-1, 3)
        d, face, region, q = self.closest(flat)
        if self.single_component:
            sign = self.sign(flat, face, region, q)
        else:
            sign = np.where(self.winding_number(flat) > 0.5, -1.0, 1.0)
        return (d * sign).reshape(pts.shape[:-1])


def signed_distance_exact(mesh: trimesh.Trimesh, points: np.ndarray) -> np.ndarray:
    """Exact signed distance ``(...)`` from points ``(..., 3)`` to ``mesh`` (positive outside)."""
    return MeshDistance(mesh).signed_distance(points)


def inside_by_rays(tris: np.ndarray, origin: np.ndarray, spacing: float, shape, axis: int):
    """Inside flags ``shape`` of grid nodes from the winding number along rays parallel to
    ``axis``: the signed count of surface crossings below each node (+1 where the surface
    faces down), inside where positive. Equal to crossing parity for one closed surface,
    and the union for overlapping or touching closed parts (where parity would fail).

    The rays are offset by a tiny irrational fraction of the spacing so that they miss
    mesh vertices and edges lying exactly on grid lines.
    """
    a, b = [i for i in range(3) if i != axis]
    na, nb, nc = shape[a], shape[b], shape[axis]
    off = spacing * np.array([1.2345678e-5, 7.654321e-6])
    p2 = tris[:, :, [a, b]] - (origin[[a, b]] + off)  # (F, 3, 2) in ray coordinates
    lo = np.clip(np.ceil(p2.min(axis=1) / spacing), 0, [na, nb]).astype(np.int64)
    hi = np.clip(np.floor(p2.max(axis=1) / spacing), -1, [na - 1, nb - 1]).astype(np.int64)
    wa, wb = np.maximum(hi - lo + 1, 0).T
    counts = wa * wb
    tri = np.repeat(np.arange(len(tris)), counts)
    k = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
    ia = lo[tri, 0] + k // wb[tri]
    ib = lo[tri, 1] + k % wb[tri]
    pa, pb = ia * spacing, ib * spacing
    t = p2[tri]
    w = []
    for i in range(3):  # signed areas opposite each vertex
        e0, e1 = t[:, (i + 1) % 3], t[:, (i + 2) % 3]
        w.append((e0[:, 0] - pa) * (e1[:, 1] - pb) - (e0[:, 1] - pb) * (e1[:, 0] - pa))
    w = np.stack(w, axis=1)
    hit = ((w >= 0).all(axis=1) | (w <= 0).all(axis=1)) & (np.abs(w.sum(axis=1)) > 0)
    w, tri, col = w[hit], tri[hit], (ia * nb + ib)[hit]
    zc = (w * tris[tri, :, axis]).sum(axis=1) / w.sum(axis=1)
    kz = np.searchsorted(origin[axis] + spacing * np.arange(nc), zc, side="right")
    t3 = tris[tri]
    facing_down = np.cross(t3[:, 1] - t3[:, 0], t3[:, 2] - t3[:, 0])[:, axis] < 0
    crossings = np.bincount(
        col * (nc + 1) + kz, weights=np.where(facing_down, 1.0, -1.0), minlength=na * nb * (nc + 1)
    )
    winding = np.cumsum(crossings.reshape(na, nb, nc + 1)[:, :, :nc], axis=2)
    return np.transpose(winding > 0.5, np.argsort([a, b, axis]))
