"""Surface sampling, farthest-point sampling and point-cloud loading."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from dexnoma.errors import ConfigError, MeshError
from dexnoma.objects.pointcloud import (
    farthest_point_sampling,
    load_geometry,
    load_point_cloud,
    sample_surface,
    to_point_cloud,
    validate_point_cloud,
)


def cloud(n: int = 500, seed: int = 0) -> np.ndarray:
    """A 10 cm cloud resting on the table."""
    return np.random.default_rng(seed).uniform([-0.05, -0.05, 0], [0.05, 0.05, 0.1], (n, 3))


def fps_reference(points: np.ndarray, n: int, start: int) -> list[int]:
    chosen = [start]
    for _ in range(n - 1):
        d = np.min(np.linalg.norm(points[:, None] - points[chosen][None], axis=2), axis=1)
        chosen.append(int(np.argmax(d)))
    return chosen


def test_sample_surface_on_sphere_with_outward_normals():
    mesh = trimesh.creation.icosphere(subdivisions=4, radius=0.05)
    pts, normals = sample_surface(mesh, 3000, seed=1)
    assert pts.shape == normals.shape == (3000, 3)
    r = np.linalg.norm(pts, axis=1)
    assert r.max() <= 0.05 + 1e-9 and r.min() > 0.0495
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-12)
    assert ((normals * pts).sum(1) / r).min() > 0.99


def test_sample_surface_is_seeded_and_area_weighted():
    mesh = trimesh.creation.box((0.2, 0.1, 0.02))
    a, _ = sample_surface(mesh, 20000, seed=3)
    b, _ = sample_surface(mesh, 20000, seed=np.random.default_rng(3))
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, sample_surface(mesh, 20000, seed=4)[0])
    # share of points on the two large (z) faces equals their share of the area
    top = np.isclose(np.abs(a[:, 2]), 0.01).mean()
    area = 2 * 0.2 * 0.1 / mesh.area
    assert abs(top - area) < 0.02


def test_sample_surface_fps_spreads_points():
    mesh = trimesh.creation.icosphere(subdivisions=3, radius=0.05)
    plain, _ = sample_surface(mesh, 256, seed=5)
    even, normals = sample_surface(mesh, 256, seed=5, fps_factor=8)

    def min_gap(p):
        d = np.linalg.norm(p[:, None] - p[None], axis=2)
        return d[~np.eye(len(p), dtype=bool)].min()

    assert min_gap(even) > 2 * min_gap(plain)
    assert ((normals * even).sum(1) > 0).all()


def fps_numpy(points: np.ndarray, n: int, start: int) -> np.ndarray:
    """The greedy loop this module used before fpsample (float64 numpy, first argmax)."""
    idx, best = np.empty(n, dtype=np.int64), np.full(len(points), np.inf)
    idx[0] = start
    for i in range(1, n):
        d = points - points[idx[i - 1]]
        best = np.minimum(best, np.einsum("ij,ij->i", d, d))
        idx[i] = best.argmax()
    return idx


def test_fps_matches_reference_and_former_numpy_loop():
    pts = cloud(300, seed=6)
    idx = farthest_point_sampling(pts, 40, start=7)
    assert idx.dtype == np.int64 and idx.tolist() == fps_reference(pts, 40, 7)
    assert len(set(idx.tolist())) == 40
    mesh = trimesh.creation.annulus(r_min=0.02, r_max=0.05, height=0.03)
    surface, _ = sample_surface(mesh, 4000, seed=3)
    for seed, p in enumerate([cloud(3000, seed=s) for s in range(5)] + [surface]):
        start = 17 * seed
        np.testing.assert_array_equal(
            farthest_point_sampling(p, 500, start), fps_numpy(p, 500, start)
        )
    with pytest.raises(ConfigError):
        farthest_point_sampling(pts, 301)
    with pytest.raises(ConfigError):
        farthest_point_sampling(pts[None], 3)


def test_load_point_cloud_formats(tmp_path):
    pts = cloud()
    np.save(tmp_path / "c.npy", pts)
    np.savez(tmp_path / "c.npz", points=pts, colors=np.zeros_like(pts))
    np.savez(tmp_path / "single.npz", xyz=pts)
    trimesh.PointCloud(pts).export(tmp_path / "c.ply")
    np.savetxt(tmp_path / "c.xyz", np.hstack([pts, np.ones_like(pts)]))  # with normals
    np.savetxt(tmp_path / "c.txt", pts, delimiter=",", header="x,y,z")
    for name in ("c.npy", "c.npz", "single.npz", "c.ply", "c.xyz", "c.txt"):
        got = load_point_cloud(tmp_path / name)
        assert got.dtype == np.float64
        np.testing.assert_allclose(got, pts, rtol=1e-6, atol=1e-9, err_msg=name)
    np.save(tmp_path / "mm.npy", pts * 1000)
    np.testing.assert_allclose(load_point_cloud(tmp_path / "mm.npy", scale=0.001), pts)


@pytest.mark.parametrize(
    ("data", "match"),
    [
        (np.full((100, 3), np.nan), "NaN"),
        (np.zeros((100, 2)), r"\(N, 3\)"),
        (cloud(10), "at least"),
        (cloud() * 1000, "--scale 0.001"),
        (cloud() * 0.01, "--scale"),
    ],
)
def test_bad_clouds_raise_mesh_error(tmp_path, data, match):
    np.save(tmp_path / "bad.npy", data)
    with pytest.raises(MeshError, match=match):
        load_point_cloud(tmp_path / "bad.npy")


def test_bad_files(tmp_path):
    with pytest.raises(MeshError, match="no such file"):
        load_point_cloud(tmp_path / "missing.npy")
    (tmp_path / "c.pcd").write_text("x")
    with pytest.raises(MeshError, match="format"):
        load_point_cloud(tmp_path / "c.pcd")
    np.savez(tmp_path / "two.npz", a=cloud(), b=cloud())
    with pytest.raises(MeshError, match="'points'"):
        load_point_cloud(tmp_path / "two.npz")
    (tmp_path / "junk.npy").write_bytes(b"junk")
    with pytest.raises(MeshError, match="could not be read"):
        load_point_cloud(tmp_path / "junk.npy")
    with pytest.raises(ConfigError, match="scale"):
        load_point_cloud(tmp_path / "two.npz", scale=0)


def test_load_geometry_returns_mesh_or_cloud(tmp_path):
    box = trimesh.creation.box((0.1, 0.05, 0.04))
    box.export(tmp_path / "box.obj")
    box.export(tmp_path / "box.ply")
    trimesh.PointCloud(cloud()).export(tmp_path / "cloud.ply")
    np.save(tmp_path / "cloud.npy", cloud())
    for name in ("box.obj", "box.ply"):
        mesh = load_geometry(tmp_path / name)
        assert isinstance(mesh, trimesh.Trimesh) and len(mesh.faces) == 12
    for name in ("cloud.ply", "cloud.npy"):
        pts = load_geometry(tmp_path / name)
        assert isinstance(pts, np.ndarray) and pts.shape == (500, 3)
    scaled = load_geometry(tmp_path / "box.obj", scale=0.5)
    np.testing.assert_allclose(scaled.extents, [0.05, 0.025, 0.02])


def test_to_point_cloud_sizes():
    mesh = trimesh.creation.icosphere(radius=0.05)
    assert to_point_cloud(mesh, 1000, seed=0).shape == (1000, 3)
    big, small = cloud(5000), cloud(100)
    down = to_point_cloud(big, 1000, seed=0)
    assert down.shape == (1000, 3) and np.isin(down, big).all()
    up = to_point_cloud(small, 1000, seed=0)
    assert up.shape == (1000, 3) and np.array_equal(up[:100], small)
    np.testing.assert_array_equal(to_point_cloud(big, 1000, seed=0), down)
    with pytest.raises(MeshError):
        validate_point_cloud(np.zeros((5, 4)))
