"""Penetration depth and inter-penetration volume against known overlaps."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from eval_fixtures import fingers_down, tip_poles

from dexnoma.errors import ConfigError
from dexnoma.hand.contacts import geom_corners
from dexnoma.hand.geom_sampling import sample_geom_surface
from dexnoma.hand.geoms import BOX, CollisionGeom, primitive_sdf
from dexnoma.metrics.penetration import (
    PenetrationConfig,
    depth_stats,
    hand_bounds,
    interpenetration_volume,
    penetration_depth,
    voxel_overlap_volume,
)

# A hand-like box primitive (4 cm cube) whose -x face is 1 cm inside the 10 cm cube object.
HALF = 0.02
CENTER = np.array([0.05 + HALF - 0.01, 0.0, 0.0])
OVERLAP = 0.01


def _hand_box() -> CollisionGeom:
    return CollisionGeom("hand_box", 0, BOX, np.full(3, HALF), CENTER, np.eye(3))


def _hand_box_sdf(p: torch.Tensor) -> torch.Tensor:
    size = torch.full((1, 3), HALF, dtype=p.dtype)
    return primitive_sdf((p - torch.as_tensor(CENTER))[:, None], torch.tensor([0]), size)[:, 0]


def test_depth_stats_of_given_distances():
    s = depth_stats(np.array([[-0.003, -0.001, 0.002, 0.0], [0.01, 0.02, 0.03, 0.04]]))
    np.testing.assert_allclose(s.max_depth, [0.003, 0.0])
    np.testing.assert_allclose(s.mean_depth, [0.002, 0.0])
    np.testing.assert_array_equal(s.num_inside, [2, 0])
    with pytest.raises(ConfigError):
        depth_stats(np.array([[np.nan, 0.0]]))


def test_box_primitive_into_box_object_depth(cube_sdf):
    geom = _hand_box()
    pts, _ = sample_geom_surface(geom, 6000, np.random.default_rng(0))
    corners = geom_corners(geom)[0]
    d = cube_sdf.query(torch.as_tensor(np.concatenate([pts, corners])))
    s = depth_stats(d.numpy())
    assert s.max_depth[0] == pytest.approx(OVERLAP, abs=1e-5)
    # inside: the -x face (area 16 cm², depth 1 cm) and 1 cm strips of the four side faces
    # (16 cm² in all, depth uniform in [0, 1 cm]): area-weighted mean 7.5 mm
    d_samples = depth_stats(cube_sdf.query(torch.as_tensor(pts)).numpy())
    assert d_samples.mean_depth[0] == pytest.approx(0.0075, abs=3e-4)
    assert d_samples.num_inside[0] / len(pts) == pytest.approx(1 / 3, abs=0.03)


def test_box_primitive_into_box_object_volume(cube_sdf):
    bounds = np.stack([CENTER - HALF, CENTER + HALF])
    expected = OVERLAP * (2 * HALF) ** 2  # 1.6e-5 m³
    # the overlap is a whole number of 1 mm and 2.5 mm lattice voxels: exact count
    for voxel, rel in ((1e-3, 1e-9), (2.5e-3, 1e-9), (0.7e-3, 0.03)):
        vol = voxel_overlap_volume(cube_sdf.query, _hand_box_sdf, bounds, voxel)
        assert vol == pytest.approx(expected, rel=rel)
    # same volume when the solids are swapped and the box is larger than the overlap
    big = np.array([[-0.1, -0.1, -0.1], [0.1, 0.1, 0.1]])
    swapped = voxel_overlap_volume(_hand_box_sdf, cube_sdf.query, big, 1e-3)
    assert swapped == pytest.approx(expected, rel=0.02)
    assert voxel_overlap_volume(cube_sdf.query, _hand_box_sdf, bounds + 0.2, 1e-3) == 0.0


def test_allegro_fingertip_into_slab(allegro, slab_sdf):
    """Fingers straight down into the top face of a slab by δ: only the middle fingertip's
    spherical cap (radius r) is inside, so depth = δ and volume = π δ² (3r − δ) / 3."""
    poses = torch.cat([fingers_down(allegro, 0.05, -d) for d in (0.001, 0.002)])
    poles = tip_poles(allegro, poses[1:])
    others = sorted(p[2] for name, p in poles.items() if name != "mf_tip")
    assert others[0] - poles["mf_tip"][2] > 0.002  # the cap is alone inside
    mf_link = allegro.link_names.index("mf_tip")
    r = next(g.size[0] for g in allegro.geoms if g.link == mf_link)
    depth = penetration_depth(allegro, poses, slab_sdf)
    np.testing.assert_allclose(depth.max_depth, [0.001, 0.002], atol=2e-5)
    assert (depth.mean_depth <= depth.max_depth).all() and (depth.num_inside > 0).all()
    vol = interpenetration_volume(allegro, poses, slab_sdf, PenetrationConfig(voxel_size=5e-4))
    cap = np.array([np.pi * d**2 * (3 * r - d) / 3 for d in (0.001, 0.002)])
    np.testing.assert_allclose(vol, cap, rtol=0.03)


def test_allegro_clear_of_the_object(allegro, slab_sdf):
    above = fingers_down(allegro, 0.05, 0.004)
    far = above.clone()
    far[0, 0] = 1.0  # boxes do not intersect
    poses = torch.cat([above, far])
    depth = penetration_depth(allegro, poses, slab_sdf)
    np.testing.assert_array_equal(depth.max_depth, [0.0, 0.0])
    np.testing.assert_array_equal(interpenetration_volume(allegro, poses, slab_sdf), [0.0, 0.0])


def test_hand_bounds_enclose_surface_points(allegro):
    pose = allegro.identity_pose(2)
    pose[1, 3:9] = torch.tensor([0.0, 1.0, 0.0, -1.0, 0.0, 0.0])  # 90° about z
    box = hand_bounds(allegro, pose)
    sp = allegro.surface_points(4000, seed=1, with_corners=True)
    rot, pos = allegro.forward_kinematics(pose)
    x = allegro.points_to_frame(rot, pos, sp.link, sp.points).numpy()
    assert (x >= box[:, None, 0] - 1e-12).all() and (x <= box[:, None, 1] + 1e-12).all()
    # tight for the straight hand: the slack is below a few mm on every side
    slack = np.concatenate([x.min(1) - box[:, 0], box[:, 1] - x.max(1)], axis=1)
    assert slack.max() < 0.005


def test_bad_input_is_a_config_error(allegro, slab_sdf):
    with pytest.raises(ConfigError, match="voxel_size"):
        PenetrationConfig(voxel_size=0.0)
    with pytest.raises(ConfigError, match="num_surface_points"):
        PenetrationConfig(num_surface_points=0)
    with pytest.raises(ConfigError, match=r"\(B, 25\)"):
        penetration_depth(allegro, torch.zeros(2, 24), slab_sdf)
    with pytest.raises(ConfigError, match="bounds"):
        voxel_overlap_volume(slab_sdf.query, slab_sdf.query, np.zeros((3, 3)), 1e-3)
