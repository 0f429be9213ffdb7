"""The model's samples pass through the synthesis clearance step (generative/clearance.py)."""

import numpy as np
import torch
import trimesh

from dexnoma.generative.clearance import clear_samples, clearance_geometry, within_joint_limits
from dexnoma.hand import load_hand
from dexnoma.synthesis.init import push_init


def _box_on_table() -> trimesh.Trimesh:
    box = trimesh.creation.box(extents=[0.06, 0.08, 0.10])
    box.apply_translation([0.0, 0.0, 0.05])
    return box


def _hand_points(hand, poses: np.ndarray) -> torch.Tensor:
    pts = hand.surface_points(2048, seed=1, with_corners=True)
    rot, pos = hand.forward_kinematics(torch.as_tensor(poses))
    return hand.points_to_frame(rot, pos, pts.link, pts.points)


def test_clear_samples_moves_penetrating_poses_out_and_keeps_clear_ones(menagerie_root):
    hand = load_hand("allegro").to(torch.float64, "cpu")
    box = _box_on_table()
    geometry = clearance_geometry(box)
    u = torch.tensor([1.0, 0.0, 0.0], dtype=torch.float64)
    poses = push_init(hand, geometry.surface_points, u, 12, torch.Generator().manual_seed(0))
    poses = poses.numpy().copy()
    poses[:4, 2] -= 0.04  # 4 cm into the table
    poses[4:8, 0] += 0.05  # 1 to 4 cm into the box, along the push
    poses[8:, 0] -= 0.30  # 30 cm behind it, far from everything
    cleared, shift = clear_samples(poses, geometry, hand)
    assert cleared.shape == (12, 25) and shift.shape == (12,)
    assert np.all(shift[:8] > 0.01)
    np.testing.assert_array_equal(shift[8:], 0.0)
    np.testing.assert_array_equal(cleared[8:], poses[8:])
    np.testing.assert_array_equal(cleared[:, 3:], poses[:, 3:])  # translation only
    world = _hand_points(hand, cleared)
    assert world[..., 2].min() > -1e-6  # out of the table
    assert geometry.sdf(world).min() > -5e-4  # out of the box (grid SDF, 96³)


def test_joints_beyond_the_limits_are_clipped_first(menagerie_root):
    hand = load_hand("allegro").to(torch.float64, "cpu")
    geometry = clearance_geometry(_box_on_table())
    poses = hand.identity_pose(2).numpy()
    poses[:, 0] -= 0.4  # far from the box, above the table
    poses[:, 2] += 0.2
    lo, hi = hand.joint_lower.numpy(), hand.joint_upper.numpy()
    poses[0, 9:] = lo - 0.3
    poses[1, 9:] = hi + 0.3
    cleared, shift = clear_samples(poses, geometry, hand)
    np.testing.assert_allclose(cleared[0, 9:], lo)
    np.testing.assert_allclose(cleared[1, 9:], hi)
    np.testing.assert_array_equal(within_joint_limits(poses, hand), cleared)
    np.testing.assert_array_equal(cleared[:, :9], poses[:, :9])


def test_clear_samples_of_no_poses_is_empty(menagerie_root):
    cleared, shift = clear_samples(np.zeros((0, 25)), clearance_geometry(_box_on_table()))
    assert cleared.shape == (0, 25) and shift.shape == (0,)


def test_model_candidates_are_cleared_unless_switched_off(menagerie_root, tiny_run):
    from dexnoma.baselines.methods import MethodContext, get_method

    method = get_method("dexnoma")
    u = np.array([1.0, 0.0, 0.0])
    raw = method.candidates(
        MethodContext(_box_on_table(), str(tiny_run), 4, clearance=False), u, 6, 3
    )
    ctx = MethodContext(_box_on_table(), str(tiny_run), 4)
    cleared = method.candidates(ctx, u, 6, 3)
    np.testing.assert_allclose(cleared[:, 3:9], raw[:, 3:9], atol=1e-6)
    np.testing.assert_allclose(cleared[:, 9:], within_joint_limits(raw, ctx.hand())[:, 9:])
    expected, _ = clear_samples(raw, ctx.clearance_geometry())
    np.testing.assert_allclose(cleared, expected, atol=1e-9)


def test_grasp_samples_open_their_penetrating_fingers_first(menagerie_root):
    hand = load_hand("allegro").to(torch.float64, "cpu")
    geometry = clearance_geometry(_box_on_table())
    u = torch.tensor([1.0, 0.0, 0.0], dtype=torch.float64)
    poses = push_init(hand, geometry.surface_points, u, 6, torch.Generator().manual_seed(1))
    poses = poses.numpy().copy()
    poses[:, 0] += 0.05  # fingers and palm into the box
    as_push, _ = clear_samples(poses, geometry, hand)
    as_grasp, _ = clear_samples(poses, geometry, hand, task="grasp")
    np.testing.assert_array_equal(as_push[:, 9:], poses[:, 9:])  # a push keeps its joints
    assert np.abs(as_grasp[:, 9:] - poses[:, 9:]).max() > 0.01  # a grasp opens fingers
    world = _hand_points(hand, as_grasp)
    assert geometry.sdf(world).min() > -5e-4 and world[..., 2].min() > -1e-6
