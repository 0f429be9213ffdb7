"""The camera pipeline: rendered depth against known geometry, the noise model, the
table and object segmentation, the reconstruction, and bad input."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from dexnoma.errors import ConfigError
from dexnoma.perception.camera import Intrinsics, backproject, look_at, parse_intrinsics, parse_pose
from dexnoma.perception.depth_io import load_depth, load_mask, save_depth_png
from dexnoma.perception.noise import DepthNoise, add_depth_noise, depth_edges
from dexnoma.perception.pipeline import CameraPerception, perceive_points, simulated_views
from dexnoma.perception.reconstruct import reconstruct
from dexnoma.perception.render import CameraRig
from dexnoma.perception.segment import PerceptionError, SegmentConfig, segment_object
from dexnoma.planning.world import ObjectPlacement


@pytest.fixture(scope="module")
def box():
    """A 7 × 5 × 10 cm box standing on the table (object frame)."""
    mesh = trimesh.creation.box((0.07, 0.05, 0.10))
    mesh.apply_translation((0.0, 0.0, 0.05))
    return mesh


PLACEMENT = ObjectPlacement(0.03, -0.02, 0.4)


def _world(mesh, placement=PLACEMENT):
    out = mesh.copy()
    out.apply_transform(placement.T_world_obj())
    return out


@pytest.fixture(scope="module")
def clean_view(box):
    return simulated_views(box, PLACEMENT, CameraRig(), noise=None)


def test_backprojection_inverts_the_pinhole_projection():
    K = Intrinsics(500.0, 480.0, 320.5, 239.0, 640, 480)
    T = look_at((0.5, -0.3, 0.6), (0.0, 0.0, 0.0))
    rng = np.random.default_rng(0)
    v, u = rng.integers(0, 480, 50), rng.integers(0, 640, 50)
    depth = np.zeros((480, 640))
    depth[v, u] = rng.uniform(0.3, 1.5, 50)
    p_world = backproject(depth, K, T)
    p_cam = (p_world - T[:3, 3]) @ T[:3, :3]  # back into the camera
    proj = p_cam[:, :2] / p_cam[:, 2:] * [K.fx, K.fy] + [K.cx, K.cy]
    order = np.lexsort((u, v))  # backproject returns pixels row-major
    np.testing.assert_allclose(proj, np.column_stack([u, v])[order], atol=1e-9)
    np.testing.assert_allclose(p_cam[:, 2], depth[v, u][order], atol=1e-12)


def test_rendered_depth_of_a_known_box_lies_on_its_surface(box, clean_view):
    (depth,) = clean_view.depths
    assert depth.shape == (480, 640) and (depth > 0).mean() > 0.5
    points = backproject(depth, clean_view.K, clean_view.poses[0])
    on_table = points[:, 2] < 1e-3
    assert np.abs(points[on_table, 2]).max() < 1e-3  # the table top is z = 0
    obj = points[~on_table]
    _, dist, _ = trimesh.proximity.closest_point(_world(box), obj[::7])
    assert len(obj) > 2000 and dist.max() < 1e-3
    # the camera sees the top and the faces turned to it, not the far side
    top = obj[obj[:, 2] > 0.099]
    assert len(top) > 300


def test_depth_noise_grows_with_the_square_of_the_distance():
    K = Intrinsics.from_fovy(200, 150, 58.0)
    rng = np.random.default_rng(1)
    noise = DepthNoise(edge_dropout=0.0, dropout=0.0, quantum=0.0)
    for z in (0.6, 1.2):
        flat = np.full((150, 200), z)  # a wall facing the camera: θ = 0 at the centre
        noisy = add_depth_noise(flat, K, noise, rng)[40:110, 60:140]
        expected = noise.a + noise.b * (z - noise.z0) ** 2
        assert abs(noisy.std() / expected - 1.0) < 0.05
        assert abs(noisy.mean() - z) < 1e-4


def test_depth_noise_drops_pixels_at_depth_edges(clean_view):
    (depth,) = clean_view.depths
    edges = depth_edges(depth, 0.01, 1)
    noisy = add_depth_noise(depth, clean_view.K, DepthNoise(), np.random.default_rng(0))
    assert edges.sum() > 100
    assert (noisy[edges] == 0).mean() > 0.8 and (noisy[~edges & (depth > 0)] == 0).mean() < 0.1
    kept = noisy > 0
    mm = noisy[kept] * 1000.0
    np.testing.assert_allclose(mm, np.round(mm), atol=1e-6)  # 1 mm depth unit


def _tilted_scene(tilt_deg: float, rng):
    """A 40 × 40 cm table tilted about x, noisy, with a 6 cm cube on it and a 1 cm
    crumb; returns the points and which of them are the cube."""
    R = trimesh.transformations.rotation_matrix(np.radians(tilt_deg), (1, 0, 0))[:3, :3]
    table = np.column_stack([rng.uniform(-0.2, 0.2, (20000, 2)), np.zeros(20000)])
    cube = trimesh.creation.box((0.06, 0.06, 0.06))
    cube.apply_translation((0.05, 0.02, 0.03 + 1e-3))
    cube_pts, _ = trimesh.sample.sample_surface(cube, 3000, seed=2)
    cube_pts = cube_pts[cube_pts[:, 2] > 0.002]  # the underside is not seen
    crumb = rng.normal((-0.1, -0.1, 0.004), 0.002, (40, 3))
    points = np.vstack([table, cube_pts, crumb]) @ R.T + (0.0, 0.0, 0.01)
    points += rng.normal(0.0, 0.001, points.shape)
    label = np.r_[np.zeros(len(table)), np.ones(len(cube_pts)), np.zeros(len(crumb))] > 0
    return points, label, R


def test_segmentation_finds_the_object_on_a_tilted_table():
    rng = np.random.default_rng(3)
    points, label, R = _tilted_scene(12.0, rng)
    seg = segment_object(points, SegmentConfig(), seed=0)
    assert abs(seg.tilt_deg - 12.0) < 0.5
    np.testing.assert_allclose(seg.normal, R[:, 2], atol=0.01)
    truth = {tuple(p) for p in points[label]}
    found = [tuple(p) for p in seg.points]
    precision = np.mean([p in truth for p in found])
    assert precision > 0.99 and len(found) > 0.9 * label.sum()
    # the table frame's z is the plane normal, its origin on the plane below the cube
    assert abs(seg.heights(seg.T_world_table[:3, 3][None])[0]) < 1e-9


@pytest.mark.parametrize("method", ["hull", "columns"])
def test_reconstruction_contains_the_seen_points_and_stands_on_the_table(box, method):
    views = simulated_views(box, PLACEMENT, CameraRig(), DepthNoise(), seed=4)
    from dexnoma.perception.pipeline import perceive_depth

    seen = perceive_depth(views.depths, views.K, views.poses, None, CameraPerception(
        reconstruction=method))  # fmt: skip
    mesh = seen.mesh
    assert mesh.is_watertight and mesh.volume > 0
    lo, hi = mesh.bounds
    assert abs(lo[2]) < 1e-6  # stands on the table
    np.testing.assert_allclose((lo[:2] + hi[:2]) / 2, 0.0, atol=1e-9)  # object frame
    sd = trimesh.proximity.signed_distance(mesh, seen.cloud_obj[::5])  # > 0 inside
    assert (sd > -1e-3).mean() > 0.99
    # the box's height and the placement of its frame, from the seen points
    assert abs(hi[2] - 0.10) < 0.005
    true_centre = PLACEMENT.T_world_obj()[:2, 3]
    assert np.linalg.norm([seen.placement.x, seen.placement.y] - true_centre) < 0.015
    assert abs(seen.table_height) < 1e-3 and seen.tilt_deg < 0.5
    # conservative: the reconstruction covers most of the true box
    true_obj = box.copy()
    true_obj.apply_transform(PLACEMENT.T_world_obj())
    true_obj.apply_transform(np.linalg.inv(seen.T_world_obj))
    inside = mesh.contains(trimesh.sample.volume_mesh(true_obj, 3000))
    assert inside.mean() > 0.9


def test_reconstruct_rejects_an_unknown_method():
    with pytest.raises(ConfigError, match="hull"):
        reconstruct(np.random.default_rng(0).random((100, 3)), "poisson")


def test_segmentation_errors_say_what_to_fix():
    rng = np.random.default_rng(5)
    table = np.column_stack([rng.uniform(-0.2, 0.2, (5000, 2)), rng.normal(0, 5e-4, 5000)])
    with pytest.raises(PerceptionError, match="no object above the table"):
        segment_object(table)
    with pytest.raises(PerceptionError, match="millimetres"):
        segment_object(table * 1000)
    with pytest.raises(PerceptionError, match="no table plane"):
        segment_object(rng.normal(0, 0.1, (5000, 3)))
    speck = np.vstack([table, rng.normal((0, 0, 0.012), 0.001, (200, 3))])
    with pytest.raises(PerceptionError, match="too small"):
        segment_object(speck)
    with pytest.raises(PerceptionError, match="too few"):
        segment_object(table[:50])


def test_depth_and_mask_files(tmp_path, clean_view):
    (depth,) = clean_view.depths
    save_depth_png(tmp_path / "d.png", depth)
    back = load_depth(tmp_path / "d.png")
    np.testing.assert_allclose(back, np.round(depth * 1000) / 1000, atol=1e-12)
    np.save(tmp_path / "mm.npy", depth * 1000)
    with pytest.raises(ConfigError, match="millimetres"):
        load_depth(tmp_path / "mm.npy")
    import imageio.v3 as iio

    iio.imwrite(tmp_path / "rgb.png", np.zeros((20, 30, 3), np.uint8))
    with pytest.raises(ConfigError, match="one channel"):
        load_depth(tmp_path / "rgb.png")
    iio.imwrite(tmp_path / "eight.png", np.ones((20, 30), np.uint8))
    with pytest.raises(ConfigError, match="16-bit"):
        load_depth(tmp_path / "eight.png")
    iio.imwrite(tmp_path / "m.png", np.ones((20, 30), np.uint8))
    with pytest.raises(ConfigError, match="give the mask of this depth image"):
        load_mask(tmp_path / "m.png", depth.shape)


def test_intrinsics_and_pose_parsing(tmp_path):
    import json

    K = parse_intrinsics("600,610,320,240", (480, 640))
    assert (K.fx, K.fy, K.cx, K.cy, K.width, K.height) == (600, 610, 320, 240, 640, 480)
    (tmp_path / "k.json").write_text(json.dumps({"fx": 1, "fy": 1, "ppx": 2, "ppy": 3,
                                                 "width": 64, "height": 48}))  # fmt: skip
    assert parse_intrinsics(str(tmp_path / "k.json")).cx == 2
    with pytest.raises(ConfigError, match="fx,fy,cx,cy"):
        parse_intrinsics("600,610")
    T = parse_pose("0.1,0.2,0.3,1,0,0,0")
    np.testing.assert_allclose(T[:3, 3], [0.1, 0.2, 0.3])
    with pytest.raises(ConfigError, match="not a rotation"):
        parse_pose(",".join(["1"] * 16))


def test_the_object_frame_is_where_the_reconstruction_stands(box):
    """Seen from above, the whole footprint is visible: the frame is the box's own."""
    rig = CameraRig(elevation_deg=90.0, distance=0.5)
    views = simulated_views(box, ObjectPlacement(0.02, 0.01, 0.0), rig, noise=None)
    points = backproject(views.depths[0], views.K, views.poses[0])
    seen = perceive_points(points)
    np.testing.assert_allclose([seen.placement.x, seen.placement.y], [0.02, 0.01], atol=2e-3)
    np.testing.assert_allclose(seen.mesh.extents, [0.07, 0.05, 0.10], atol=4e-3)


def test_parts_cut_apart_join_the_object_and_a_neighbour_does_not():
    """A cube and a thin bar 2 cm from it (a handle the edge dropout cut off) are one
    object; a second cube 12 cm away is not."""
    rng = np.random.default_rng(6)
    table = np.column_stack([rng.uniform(-0.25, 0.25, (30000, 2)), np.zeros(30000)])

    def block(extents, centre, n):
        mesh = trimesh.creation.box(extents)
        mesh.apply_translation(centre)
        pts, _ = trimesh.sample.sample_surface(mesh, n, seed=int(rng.integers(100)))
        return pts[pts[:, 2] > 0.003]

    cube = block((0.05, 0.05, 0.05), (0.0, 0.0, 0.025), 3000)
    bar = block((0.06, 0.01, 0.01), (0.075, 0.0, 0.005), 600)  # 2 cm gap to the cube
    other = block((0.04, 0.04, 0.04), (-0.15, 0.0, 0.02), 2000)
    points = np.vstack([table, cube, bar, other])
    seg = segment_object(points)
    above = SegmentConfig().min_height  # what stands lower is table
    expected = (cube[:, 2] > above).sum() + (bar[:, 2] > above).sum()
    assert abs(len(seg.points) - expected) <= 3  # points at the threshold, the plane fitted
    assert seg.points[:, 0].max() > 0.1 and seg.points[:, 0].min() > -0.03
