"""Clearance moves poses out of the table and the object."""

import torch
from synthesis_fixtures import sphere_object

from dexnoma.hand import load_hand
from dexnoma.synthesis.clearance import clear_penetration
from dexnoma.synthesis.init import push_init


def test_clearance_removes_table_and_object_penetration(menagerie_root):
    hand = load_hand("allegro")
    sphere = sphere_object()
    u = torch.tensor([1.0, 0, 0], dtype=torch.float64)
    pose = push_init(hand, sphere.surface_points, u, 16, torch.Generator().manual_seed(0))
    pose[:8, 2] -= 0.05  # into the table
    pose[8:, 0] += 0.03  # into the sphere
    cleared, shift = clear_penetration(hand, pose, sphere)
    assert torch.all(shift[:8] > 0.02)
    pts = hand.surface_points(2048, seed=1, with_corners=True)
    rot, pos = hand.forward_kinematics(cleared)
    world = hand.points_to_frame(rot, pos, pts.link, pts.points)
    assert world[..., 2].min() > -1e-6
    assert sphere.sdf(world).min() > -2e-4
    assert hand.penetration_depth(cleared, sphere.surface_points, rot, pos).max() < 2e-4
    assert torch.equal(cleared[:, 3:], pose[:, 3:])  # translation only
