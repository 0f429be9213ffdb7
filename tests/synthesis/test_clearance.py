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


def test_open_fingers_clears_only_the_penetrating_finger(menagerie_root):
    from dexnoma.synthesis.clearance import (
        ClearanceConfig,
        finger_joint_masks,
        open_penetrating_fingers,
    )
    from dexnoma.synthesis.energy import ObjectGeometry

    hand = load_hand("allegro")
    bent = torch.tensor([0, 0.5, 0.6, 0.5] * 2 + [0.0] * 4 + [0.3, 0, 0, 0], dtype=torch.float64)
    pose = hand.identity_pose(1, bent)
    rot, pos = hand.forward_kinematics(pose)
    tip = pos[0, hand.tree.link_index("ff_tip")]
    c = tip + torch.tensor([0.02, 0.0, 0.0], dtype=torch.float64)  # in front of the index tip
    gen = torch.Generator().manual_seed(0)
    dirs = torch.nn.functional.normalize(torch.randn(500, 3, generator=gen, dtype=torch.float64))
    ball = ObjectGeometry(
        sdf=lambda p: (p - c).norm(dim=-1) - 0.025, surface_points=c + 0.025 * dirs, center=c
    )
    pts = hand.surface_points(2048, seed=1, with_corners=True)
    cfg = ClearanceConfig(open_fingers=True)
    opened = open_penetrating_fingers(hand, pose, ball, pts, cfg)
    _, joints = finger_joint_masks(hand)
    ff = joints[0]
    assert torch.equal(opened[:, :9], pose[:, :9])  # the wrist stays
    assert torch.equal(opened[0, 9:][~ff], pose[0, 9:][~ff])  # the other fingers stay
    lam = (opened[0, 9:][ff] - bent[ff]) / (hand.open_pose()[ff] - bent[ff] + 1e-30)
    moved = (hand.open_pose()[ff] - bent[ff]).abs() > 0
    assert torch.allclose(lam[moved], lam[moved][0]) and 0 < float(lam[moved][0]) < 1

    def depth(p):
        r, t = hand.forward_kinematics(p)
        return float((-ball.sdf(hand.points_to_frame(r, t, pts.link, pts.points))).max())

    assert depth(pose) > 0.005 and depth(opened) <= 0
    less = pose.clone()
    less[0, 9:] += 0.95 * (opened[0, 9:] - pose[0, 9:])
    assert depth(less) > 0  # the smallest opening that clears (to the bisection's step)
