"""Exact mesh distances (libigl) and the grid SDF against analytic shapes, trimesh and
torch's ``grid_sample`` (the reference for the trilinear read and its gradient)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import trimesh

from dexnoma.errors import ConfigError, MeshError
from dexnoma.objects import mesh_sdf
from dexnoma.objects import sdf as sdf_mod
from dexnoma.objects.sdf import ObjectSDF, build_sdf_grid

BOX_EXTENTS = (0.08, 0.06, 0.04)
RADIUS = 0.05


def box_sdf(p: np.ndarray) -> np.ndarray:
    """Analytic signed distance of the centred box ``BOX_EXTENTS`` (positive outside)."""
    q = np.abs(p) - np.array(BOX_EXTENTS) / 2
    return np.linalg.norm(np.maximum(q, 0), axis=-1) + np.minimum(q.max(axis=-1), 0)


def brute_unsigned(mesh: trimesh.Trimesh, p: np.ndarray) -> np.ndarray:
    """Distance to every triangle (trimesh's exact point-triangle kernel), minimum."""
    tris = np.asarray(mesh.triangles)
    pairs = np.repeat(p, len(tris), axis=0)
    q = trimesh.triangles.closest_point(np.tile(tris, (len(p), 1, 1)), pairs)
    return np.linalg.norm(pairs - q, axis=1).reshape(len(p), len(tris)).min(axis=1)


@pytest.fixture(scope="module")
def box() -> trimesh.Trimesh:
    return trimesh.creation.box(BOX_EXTENTS)


@pytest.fixture(scope="module")
def sphere() -> trimesh.Trimesh:
    return trimesh.creation.icosphere(subdivisions=4, radius=RADIUS)


@pytest.fixture(scope="module")
def ring() -> trimesh.Trimesh:
    """Non-convex: a thick ring (hole through the middle)."""
    return trimesh.creation.annulus(r_min=0.02, r_max=0.05, height=0.03)


@pytest.fixture(scope="module")
def box_sdf_grid(box) -> ObjectSDF:
    return ObjectSDF.from_mesh(box, cache=False)


@pytest.fixture(scope="module")
def sphere_sdf_grid(sphere) -> ObjectSDF:
    return ObjectSDF.from_mesh(sphere, cache=False)


def random_points(bounds: np.ndarray, n: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).uniform(bounds[0], bounds[1], (n, 3))


@pytest.mark.parametrize("name", ["box", "sphere", "ring"])
def test_exact_distance_matches_brute_force_and_contains(name, request):
    """Unsigned distance as the minimum over every triangle, sign as trimesh's inside test."""
    mesh = request.getfixturevalue(name)
    p = random_points(mesh.bounds + [[-0.03] * 3, [0.03] * 3], 200, seed=1)
    s, _ = trimesh.sample.sample_surface(mesh, 100, seed=2)
    p = np.concatenate([p, s + 1e-4 * np.random.default_rng(3).standard_normal((100, 3))])
    sd = mesh_sdf.signed_distance(mesh, p)
    np.testing.assert_allclose(np.abs(sd), brute_unsigned(mesh, p), rtol=0, atol=1e-12)
    far = np.abs(sd) > 1e-6
    assert ((sd < 0) == mesh.contains(p))[far].all()
    far = np.abs(sd) > 1e-6
    assert ((sd < 0) == mesh.contains(p))[far].all()


def test_exact_distance_box_is_analytic(box):
    p = random_points(np.array([[-0.08] * 3, [0.08] * 3]), 2000, seed=4)
    np.testing.assert_allclose(mesh_sdf.signed_distance(box, p), box_sdf(p), atol=1e-12)


def test_grid_nodes_near_the_surface_are_exact(sphere, ring):
    """The coarse-to-fine build computes exact distances at every node within a few
    spacings of the surface (and everywhere on the stride-8 lattice)."""
    for mesh in (sphere, ring):
        grid, origin, h = build_sdf_grid(mesh, resolution=64)
        idx = np.argwhere(np.ones(grid.shape, bool))
        exact = mesh_sdf.signed_distance(mesh, origin + h * idx).reshape(grid.shape)
        near = np.abs(exact) < 2 * h
        np.testing.assert_allclose(grid[near], exact[near], atol=1e-7, rtol=0)
        coarse = grid[::8, ::8, ::8]
        np.testing.assert_allclose(coarse, exact[::8, ::8, ::8], atol=1e-7, rtol=0)
        assert np.abs(grid - exact).max() < 1.5 * h  # interpolated far from the surface


def test_grid_box_within_1mm(box_sdf_grid):
    sdf = box_sdf_grid
    p = random_points(sdf.bounds, 20000, seed=5)
    err = sdf.query(torch.from_numpy(p)).numpy() - box_sdf(p)
    assert np.abs(err).max() <= 1e-3
    assert sdf.grid.dtype == torch.float32 and max(sdf.shape) == 96


def test_grid_sphere_within_1mm_of_exact_and_analytic(sphere, sphere_sdf_grid):
    sdf = sphere_sdf_grid
    p = random_points(sdf.bounds, 10000, seed=6)
    grid = sdf.query(torch.from_numpy(p)).numpy()
    assert np.abs(grid - sdf.exact(p)).max() <= 1e-3
    # |p| - r, corrected for the polygon: the mesh lies between the in- and circumradius
    r_in = np.abs((sphere.triangles_center * sphere.face_normals).sum(1)).min()
    analytic = np.linalg.norm(p, axis=1) - RADIUS
    assert np.abs(grid - analytic).max() <= (RADIUS - r_in) + 1e-3


def test_grid_nonconvex_signs(ring):
    sdf = ObjectSDF.from_mesh(ring, resolution=64, cache=False)
    p = random_points(sdf.bounds, 5000, seed=7)
    exact = sdf.exact(p)
    grid = sdf.query(torch.from_numpy(p)).numpy()
    clear = np.abs(exact) > 2 * sdf.spacing
    assert ((grid < 0) == (exact < 0))[clear].all()
    assert grid[np.linalg.norm(p[:, :2], axis=1) < 0.015].min() > 0  # the hole is outside


def test_overlapping_parts_count_as_their_union():
    a = trimesh.creation.box((0.06, 0.06, 0.06))
    b = trimesh.creation.box((0.06, 0.06, 0.06))
    b.apply_translation([0.03, 0, 0])
    both = trimesh.util.concatenate([a, b])
    winding = mesh_sdf.igl.SIGNED_DISTANCE_TYPE_WINDING_NUMBER
    assert mesh_sdf.sign_type(both) == winding and mesh_sdf.sign_type(a) != winding
    p = np.array([[0.015, 0, 0], [0.015, 0.025, 0.02], [-0.02, 0, 0], [0.05, 0, 0], [0.1, 0, 0]])
    v, f = mesh_sdf.mesh_arrays(both)
    np.testing.assert_allclose(mesh_sdf.igl.winding_number(v, f, p), [2, 2, 1, 1, 0], atol=1e-9)
    assert (mesh_sdf.signed_distance(both, p) < 0).tolist() == [True, True, True, True, False]
    sdf = ObjectSDF.from_mesh(both, resolution=48, cache=False)
    assert (sdf.query(torch.from_numpy(p)).numpy() < 0).tolist() == [True] * 4 + [False]


def test_outside_grid_continuous_and_positive(box_sdf_grid):
    sdf = box_sdf_grid
    hi = sdf.bounds[1]
    inner = torch.tensor([[0.0, 0.0, hi[2] - 1e-9]], dtype=torch.float64)
    outer = torch.tensor([[0.0, 0.0, hi[2] + 1e-9]], dtype=torch.float64)
    assert abs(sdf.query(inner) - sdf.query(outer)).item() < 1e-8
    far = torch.tensor([[1.0, 0, 0], [0, -2.0, 0.5], [0.3, 0.3, -0.3]], dtype=torch.float64)
    v = sdf.query(far).numpy()
    exact = box_sdf(far.numpy())
    assert (v > 0).all() and (v >= exact - 1e-3).all() and (v <= exact + 0.05).all()
    _, grad = sdf.query_with_grad(far[:1])
    np.testing.assert_allclose(grad.numpy(), [[1.0, 0, 0]], atol=1e-6)


def test_gradcheck_float64_away_from_cell_boundaries(sphere_sdf_grid):
    sdf = sphere_sdf_grid
    rng = np.random.default_rng(8)
    cells = rng.integers(5, 90, (20, 3))
    frac = rng.uniform(0.2, 0.8, (20, 3))  # inside a cell, away from its faces
    p = torch.tensor(sdf.bounds[0] + sdf.spacing * (cells + frac), requires_grad=True)
    assert torch.autograd.gradcheck(sdf.query, (p,), eps=1e-7, atol=1e-6)
    out = torch.tensor([[0.3, 0.01, 0.02], [-0.2, -0.25, 0.1]], requires_grad=True)
    assert torch.autograd.gradcheck(sdf.query, (out.double().detach().requires_grad_(),))


def trilinear_reference(sdf: ObjectSDF, p: np.ndarray) -> np.ndarray:
    """Textbook trilinear interpolation of the grid (points inside the grid box)."""
    g = sdf.grid.double().numpy()
    u = (p - sdf.bounds[0]) / sdf.spacing
    i = np.minimum(np.floor(u).astype(int), np.array(g.shape) - 2)
    t = u - i
    out = np.zeros(len(p))
    for c in np.ndindex(2, 2, 2):
        w = np.prod(np.where(np.array(c) == 1, t, 1 - t), axis=1)
        out += w * g[i[:, 0] + c[0], i[:, 1] + c[1], i[:, 2] + c[2]]
    return out


def test_interpolation_matches_reference_and_gradients(sphere_sdf_grid):
    sdf = sphere_sdf_grid
    p_in = random_points(sdf.bounds, 5000, seed=12)
    np.testing.assert_allclose(
        sdf.query(torch.from_numpy(p_in)).numpy(), trilinear_reference(sdf, p_in), atol=1e-12
    )
    p = torch.tensor(random_points(sdf.bounds * 1.3, 5000, seed=9), requires_grad=True)
    sdf.query(p).sum().backward()
    value, grad = sdf.query_with_grad(p.detach())
    assert not value.requires_grad and not grad.requires_grad
    torch.testing.assert_close(value, sdf.query(p.detach()))
    torch.testing.assert_close(grad, p.grad)
    # finite differences of the textbook interpolation, away from cell faces
    rng = np.random.default_rng(13)
    p_in = sdf.bounds[0] + sdf.spacing * (
        rng.integers(0, 90, (2000, 3)) + rng.uniform(0.1, 0.9, (2000, 3))
    )
    h = 1e-7
    fd = np.stack(
        [
            (trilinear_reference(sdf, p_in + h * e) - trilinear_reference(sdf, p_in - h * e))
            / (2 * h)
            for e in np.eye(3)
        ],
        axis=1,
    )
    _, g_in = sdf.query_with_grad(torch.from_numpy(p_in))
    np.testing.assert_allclose(g_in.numpy(), fd, atol=1e-4)


def test_gradient_is_outward_normal_near_surface(sphere_sdf_grid):
    sdf = sphere_sdf_grid
    gen = torch.Generator().manual_seed(0)
    dirs = torch.randn(500, 3, dtype=torch.float64, generator=gen)
    dirs = torch.nn.functional.normalize(dirs, dim=1)
    for r in (RADIUS - 0.002, RADIUS + 0.002):
        n = sdf.normals(dirs * r)
        assert (n * dirs).sum(1).min() > 0.99
        _, g = sdf.query_with_grad(dirs * r)
        ones = torch.ones(500, dtype=torch.float64)
        torch.testing.assert_close(g.norm(dim=1), ones, atol=0.05, rtol=0)


def test_float32_and_to(sphere_sdf_grid):
    sdf = sphere_sdf_grid
    p = torch.tensor(random_points(sdf.bounds, 2000, seed=10))
    v64 = sdf.query(p)
    v32 = sdf.query(p.float())
    assert v32.dtype == torch.float32 and v64.dtype == torch.float64
    torch.testing.assert_close(v32.double(), v64, atol=1e-6, rtol=0)
    moved = sdf.to(dtype=torch.float64)
    assert moved.dtype == torch.float64
    torch.testing.assert_close(moved.query(p), v64)
    batched = sdf.query(p.reshape(10, 200, 3))
    assert batched.shape == (10, 200)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device")
def test_cuda_matches_cpu(sphere_sdf_grid):
    p = torch.tensor(random_points(sphere_sdf_grid.bounds, 1000, seed=11), dtype=torch.float32)
    gpu = sphere_sdf_grid.to("cuda")
    torch.testing.assert_close(gpu.query(p.cuda()).cpu(), sphere_sdf_grid.query(p))


def test_cache_roundtrip_env_and_corruption(box, tmp_path, monkeypatch):
    monkeypatch.setenv("DEXNOMA_CACHE_DIR", str(tmp_path / "env"))
    first = ObjectSDF.from_mesh(box, resolution=32)
    files = list((tmp_path / "env" / "sdf").glob("*.npz"))
    assert len(files) == 1 and not list((tmp_path / "env" / "sdf").glob("*.tmp"))

    def fail(*args, **kwargs):
        raise AssertionError("the grid should have come from the cache")

    monkeypatch.setattr(sdf_mod, "build_sdf_grid", fail)
    second = ObjectSDF.from_mesh(box, resolution=32)
    torch.testing.assert_close(second.grid, first.grid)
    assert second.spacing == first.spacing and np.array_equal(second.bounds, first.bounds)
    monkeypatch.undo()
    files[0].write_bytes(b"not an npz")  # a corrupt entry is rebuilt, not an error
    third = ObjectSDF.from_mesh(box, resolution=32, cache_dir=files[0].parent)
    torch.testing.assert_close(third.grid, first.grid)
    assert ObjectSDF.load(files[0]).shape == first.shape
    other = ObjectSDF.from_mesh(box, resolution=33, cache_dir=tmp_path / "explicit")
    assert other.shape != first.shape and len(list((tmp_path / "explicit").glob("*.npz"))) == 1


def test_bad_input(box, box_sdf_grid):
    with pytest.raises(ConfigError, match="resolution"):
        build_sdf_grid(box, resolution=4)
    with pytest.raises(ConfigError, match="padding"):
        build_sdf_grid(box, padding=-1.0)
    with pytest.raises(MeshError):
        build_sdf_grid(trimesh.Trimesh(vertices=np.zeros((3, 3)), faces=np.zeros((0, 3), int)))
    with pytest.raises(ConfigError, match=r"\(\.\.\., 3\)"):
        box_sdf_grid.query(torch.zeros(5, 2))
    with pytest.raises(ConfigError, match="from_mesh"):
        ObjectSDF(box_sdf_grid.grid, box_sdf_grid.bounds[0], box_sdf_grid.spacing).exact(
            np.zeros((1, 3))
        )
    assert torch.isnan(box_sdf_grid.query(torch.tensor([[np.nan, 0.0, 0.0]]))).all()


def test_read_matches_grid_sample_value_and_autograd(sphere_sdf_grid):
    """The one-operation read equals torch's grid_sample (plus the outside-box distance)
    in value and in the gradient autograd takes through it, inside and outside the box."""
    sdf = sphere_sdf_grid
    lo, hi = (torch.tensor(b) for b in sdf.bounds)
    vol = sdf.grid.double().permute(2, 1, 0)[None, None]
    p = torch.tensor(random_points(sdf.bounds * 1.3, 4000, seed=14), requires_grad=True)
    pc = torch.clamp(p, lo, hi)
    u = (2 * (pc - lo) / (hi - lo) - 1).reshape(1, -1, 1, 1, 3)
    inner = torch.nn.functional.grid_sample(vol, u, align_corners=True).reshape(-1)
    ref = inner + torch.linalg.vector_norm(p - pc, dim=-1)
    (g_ref,) = torch.autograd.grad(ref.sum(), p)
    value = sdf.query(p)
    (g,) = torch.autograd.grad(value.sum(), p)
    torch.testing.assert_close(value, ref.detach(), atol=1e-12, rtol=0)
    torch.testing.assert_close(g, g_ref, atol=1e-9, rtol=0)
    weights = torch.rand(4000, dtype=torch.float64, generator=torch.Generator().manual_seed(0))
    (g_w,) = torch.autograd.grad((sdf.query(p) * weights).sum(), p)
    torch.testing.assert_close(g_w, g_ref * weights[:, None], atol=1e-9, rtol=0)


def test_large_grid_read_without_corner_table(sphere_sdf_grid, monkeypatch):
    p = torch.tensor(random_points(sphere_sdf_grid.bounds * 1.2, 3000, seed=15))
    value, grad = sphere_sdf_grid.query_with_grad(p)
    monkeypatch.setattr(sdf_mod, "CORNER_TABLE_MAX_CELLS", 0)
    flat = sphere_sdf_grid.to(dtype=torch.float64)  # a fresh copy reads the flat grid
    v2, g2 = flat.query_with_grad(p)
    assert flat._tensors(p.device, p.dtype).offsets is not None
    torch.testing.assert_close(v2, value, atol=1e-12, rtol=0)
    torch.testing.assert_close(g2, grad, atol=1e-9, rtol=0)
