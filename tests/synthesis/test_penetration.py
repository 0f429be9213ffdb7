"""The culled penetration terms equal the dense sums, in value and gradient."""

import dataclasses

import numpy as np
import pytest
import torch
import trimesh

from dexnoma.hand import load_hand
from dexnoma.synthesis import penetration, terms
from dexnoma.synthesis.energy import Energy, EnergyConfig
from dexnoma.synthesis.init import push_init
from dexnoma.synthesis.run import object_geometry

f64 = torch.float64


@pytest.fixture(scope="module")
def bottle():
    """A capsule-ended cylinder standing on the table, its grid SDF and surface points."""
    mesh = trimesh.creation.capsule(height=0.08, radius=0.03, count=[24, 24])
    mesh.apply_translation([0, 0, 0.07])
    return object_geometry(mesh, f64, "cpu", resolution=48, num_points=600)


def _penetrating_batch(hand, geometry, n=6, seed=0):
    """Push poses moved 1–3 cm into the object along u: several points on both sides
    are inside the other body."""
    u = torch.tensor([1.0, 0, 0], dtype=f64)
    gen = torch.Generator().manual_seed(seed)
    pose = push_init(hand, geometry.surface_points, u, n, gen)
    pose[:, 0] += torch.linspace(0.01, 0.03, n, dtype=f64)
    return pose.requires_grad_(True)


@pytest.mark.parametrize("name", ["allegro", "shadow"])
def test_object_in_hand_equals_dense(name, bottle, menagerie_root):
    hand = load_hand(name)
    pose = _penetrating_batch(hand, bottle)
    pts = bottle.surface_points
    rot, pos = hand.forward_kinematics(pose)
    spheres = penetration.LinkSpheres.from_geoms(hand.geom_set)
    culled = penetration.object_in_hand(hand.geom_set, spheres, rot, pos, pts)
    dense = terms.object_in_hand(hand.signed_distance(pose, pts, rot, pos))
    assert (dense > 0).sum() >= 3  # the batch does penetrate
    torch.testing.assert_close(culled, dense, atol=1e-12, rtol=0)
    w = torch.linspace(0.5, 1.5, len(pose), dtype=f64)
    (g_culled,) = torch.autograd.grad((culled * w).sum(), pose, retain_graph=True)
    (g_dense,) = torch.autograd.grad((dense * w).sum(), pose)
    torch.testing.assert_close(g_culled, g_dense, atol=1e-10, rtol=0)


def test_link_spheres_contain_every_geom_surface(menagerie_root):
    """Points sampled on each collision geom lie inside its link's sphere."""
    for name in ("allegro", "shadow"):
        hand = load_hand(name)
        spheres = penetration.LinkSpheres.from_geoms(hand.geom_set)
        surf = hand.surface_points(2000, seed=1, with_corners=True)
        row = {int(k): i for i, k in enumerate(spheres.link.tolist())}
        i = torch.tensor([row[int(k)] for k in surf.link.tolist()])
        dist = (surf.points - spheres.center[i]).norm(dim=-1)
        assert torch.all(dist <= spheres.radius[i] + 1e-12)


def test_hand_in_object_culling_equals_dense(bottle, menagerie_root):
    hand = load_hand("allegro")
    pose = _penetrating_batch(hand, bottle)
    surf = hand.surface_points(512, seed=0, with_corners=True)
    rot, pos = hand.forward_kinematics(pose)
    hp = hand.points_to_frame(rot, pos, surf.link, surf.points)
    dense = terms.hand_in_object(bottle.sdf(hp))
    assert (dense > 0).sum() >= 3
    inside = (hp > bottle.inside_box[0]) & (hp < bottle.inside_box[1])
    assert inside.all(-1).double().mean() < 0.5  # most points are culled
    by_links = penetration.LinkPoints.from_points(surf.link, surf.points)
    fast = by_links.hand_in_object(bottle.sdf, rot, pos, bottle.inside_box)
    torch.testing.assert_close(fast, dense, atol=1e-12, rtol=0)
    (g_fast,) = torch.autograd.grad(fast.sum(), pose, retain_graph=True)
    (g_dense,) = torch.autograd.grad(dense.sum(), pose)
    torch.testing.assert_close(g_fast, g_dense, atol=1e-10, rtol=0)


def test_table_penetration_by_links_equals_dense(bottle, menagerie_root):
    hand = load_hand("allegro")
    pose = _penetrating_batch(hand, bottle).detach()
    pose[:, 2] -= torch.linspace(0.0, 0.05, len(pose), dtype=f64)  # down into the table
    pose.requires_grad_(True)
    surf = hand.surface_points(512, seed=0, with_corners=True)
    rot, pos = hand.forward_kinematics(pose)
    dense = terms.table_penetration(hand.points_to_frame(rot, pos, surf.link, surf.points)[..., 2])
    fast = penetration.LinkPoints.from_points(surf.link, surf.points).table_penetration(rot, pos)
    assert (dense > 0).sum() >= 3 and (dense == 0).any()
    torch.testing.assert_close(fast, dense, atol=1e-12, rtol=0)
    (g_fast,) = torch.autograd.grad(fast.sum(), pose, retain_graph=True)
    (g_dense,) = torch.autograd.grad(dense.sum(), pose)
    torch.testing.assert_close(g_fast, g_dense, atol=1e-10, rtol=0)


def test_inside_box_bounds_the_negative_field(bottle):
    lo, hi = bottle.inside_box
    rng = np.random.default_rng(0)
    p = torch.tensor(rng.uniform(-0.1, 0.2, (20000, 3)), dtype=f64)
    outside = ~((p > lo) & (p < hi)).all(-1)
    assert outside.sum() > 1000 and (bottle.sdf(p[outside]) >= 0).all()


def test_energy_with_and_without_culling_agree(bottle, menagerie_root):
    hand = load_hand("allegro")
    pose = _penetrating_batch(hand, bottle, n=8, seed=3)
    u = torch.tensor([1.0, 0, 0], dtype=f64)
    cfg = EnergyConfig(num_object_points=600)
    fast = Energy(hand, bottle, u, cfg)
    dense = Energy(hand, dataclasses.replace(bottle, inside_box=None), u, cfg)
    idx = torch.randint(0, len(fast.candidates), (8, 4), generator=torch.Generator().manual_seed(1))
    e_fast, parts = fast(pose, idx)
    e_dense, _ = dense(pose, idx)
    assert (parts["pen_hand_in_object"] > 0).any() and (parts["pen_object_in_hand"] > 0).any()
    torch.testing.assert_close(e_fast, e_dense, atol=1e-10, rtol=0)
    (g_fast,) = torch.autograd.grad(e_fast.sum(), pose, retain_graph=True)
    (g_dense,) = torch.autograd.grad(e_dense.sum(), pose)
    torch.testing.assert_close(g_fast, g_dense, atol=1e-8, rtol=0)


@pytest.mark.parametrize("size", [1, 4, 1000])
@pytest.mark.parametrize("name", ["allegro", "shadow"])
def test_self_penetration_culled_by_clusters_equals_all_pairs(name, size, menagerie_root):
    hand = load_hand(name)
    gen = torch.Generator().manual_seed(2)
    pose = hand.identity_pose(16)
    span = hand.joint_upper - hand.joint_lower
    pose[:, 9:] = hand.joint_lower + span * torch.rand(
        16, hand.num_joints, generator=gen, dtype=f64
    )
    pose.requires_grad_(True)
    kp = hand.self_penetration_keypoints
    rot, pos = hand.forward_kinematics(pose)
    centers = hand.points_to_frame(rot, pos, kp.link, kp.centers)
    cp = penetration.KeypointPairs.from_keypoints(kp, cluster_size=size)
    culled = cp.penetration(rot, pos)
    i, j = kp.pairs[:, 0], kp.pairs[:, 1]
    gap = (centers[:, i] - centers[:, j]).norm(dim=-1)
    dense = (kp.radii[i] + kp.radii[j] - gap).clamp_min(0).sum(-1)
    assert (dense > 0).sum() >= 3  # random joints make fingers collide
    torch.testing.assert_close(culled, dense, atol=1e-12, rtol=0)
    torch.testing.assert_close(terms.self_penetration(centers, kp.radii, kp.pairs), dense)
    (g_culled,) = torch.autograd.grad(culled.sum(), pose, retain_graph=True)
    (g_dense,) = torch.autograd.grad(dense.sum(), pose)
    torch.testing.assert_close(g_culled, g_dense, atol=1e-10, rtol=0)


def test_object_in_hand_box_culling_of_a_long_geom_equals_dense(menagerie_root):
    """Object points around Shadow's forearm cylinder (most in its local box, many in the
    box's corners outside the cylinder, where the geom sphere is far larger): the culled
    term equals the dense one in value and gradient."""
    hand = load_hand("shadow")
    gs = hand.geom_set
    forearm = int(penetration.LinkSpheres.from_geoms(gs).geom_half.prod(-1).argmax())
    assert gs.kind_code[forearm] == 3  # the fitted cylinder
    gen = torch.Generator().manual_seed(4)
    pose = hand.identity_pose(5)
    pose[:, :3] += 0.01 * torch.randn(5, 3, generator=gen, dtype=f64)
    pose.requires_grad_(True)
    rot, pos = hand.forward_kinematics(pose.detach()[:1])
    half = gs.bounding_half_extents[forearm]
    local = (2 * torch.rand(400, 3, generator=gen, dtype=f64) - 1) * 1.2 * half
    g_rot = rot[0, gs.link[forearm]] @ gs.rot[forearm]
    g_pos = pos[0, gs.link[forearm]] + rot[0, gs.link[forearm]] @ gs.pos[forearm]
    pts = local @ g_rot.T + g_pos
    rot, pos = hand.forward_kinematics(pose)
    d_forearm = (hand.signed_distance(pose, pts, rot, pos) < 0).double().mean()
    assert 0.2 < d_forearm < 0.9  # points inside and points outside the hand
    spheres = penetration.LinkSpheres.from_geoms(gs)
    culled = penetration.object_in_hand(gs, spheres, rot, pos, pts)
    dense = terms.object_in_hand(hand.signed_distance(pose, pts, rot, pos))
    torch.testing.assert_close(culled, dense, atol=1e-12, rtol=0)
    (g_culled,) = torch.autograd.grad(culled.sum(), pose, retain_graph=True)
    (g_dense,) = torch.autograd.grad(dense.sum(), pose)
    torch.testing.assert_close(g_culled, g_dense, atol=1e-10, rtol=0)


@pytest.mark.parametrize("size", [1, 3, 1000])
def test_keypoint_clusters_cover_their_keypoints_and_pairs(size, menagerie_root):
    """Clusters: one link each, at most ``size`` keypoints, spheres around their keypoint
    spheres; every keypoint pair listed exactly once, under the cluster pair of its two
    keypoints' clusters."""
    kp = load_hand("shadow").self_penetration_keypoints
    cp = penetration.KeypointPairs.from_keypoints(kp, cluster_size=size)
    inside = (kp.centers[:, None] - cp.center[None]).norm(dim=-1) + kp.radii[:, None]
    owner = torch.where(
        (inside <= cp.radius + 1e-12) & (kp.link[:, None] == cp.link), 1, 0
    )  # (Kp, K): clusters that could own each keypoint
    assert (owner.sum(1) >= 1).all()
    used = cp.slot_reach2 >= 0  # (U, W)
    listed = torch.stack([cp.first[used], cp.second[used]], -1)
    assert sorted(map(tuple, listed.tolist())) == sorted(map(tuple, kp.pairs.tolist()))
    torch.testing.assert_close(cp.slot_reach2[used], (kp.radii[listed].sum(-1) + 1e-6) ** 2)
    for u in range(len(cp.link_pairs)):
        ab = cp.link_pairs[u]
        for k in (cp.first[u, used[u]], cp.second[u, used[u]]):
            gap = (kp.centers[k] - cp.center[ab][:, None]).norm(dim=-1)
            assert (gap + kp.radii[k] <= cp.radius[ab][:, None] + 1e-12).any(0).all()
    if size == 1000:
        assert len(cp.link) == len(torch.unique(kp.link))  # one cluster per link
    else:
        assert len(cp.link) > len(torch.unique(kp.link))
