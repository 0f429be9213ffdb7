"""Halton augmentation bounds and thread-count determinism."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dexnoma.sim.augment import AugmentConfig, perturb_pose
from dexnoma.sim.parallel import run_trials
from dexnoma.sim.push import push_trial
from dexnoma.sim.trial import quat_angle_deg


def _quat(pose):
    from dexnoma.sim.scene import pose_to_pos_quat

    return pose_to_pos_quat(pose)[1]


def test_augmentation_makes_ten_perturbations_within_bounds(flat_push_pose):
    lo, hi = np.full(16, -3.0), np.full(16, 3.0)
    cfg = AugmentConfig(seed=3)
    out = perturb_pose(flat_push_pose, lo, hi, cfg, stream=7)
    assert out.shape == (10, 25)
    shift = np.linalg.norm(out[:, :3] - flat_push_pose[:3], axis=1)
    assert (shift <= 0.005 + 1e-12).all() and shift.max() > 0.001
    angles = [quat_angle_deg(_quat(flat_push_pose), _quat(p)) for p in out]
    assert max(angles) <= 2.5 + 1e-9 and max(angles) > 0.5
    dq = np.abs(out[:, 9:] - flat_push_pose[9:])
    assert dq.max() <= 0.05 + 1e-12 and dq.max() > 0.02
    # rot6d columns stay orthonormal
    c0, c1 = out[:, 3:6], out[:, 6:9]
    np.testing.assert_allclose(np.linalg.norm(c0, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose((c0 * c1).sum(1), 0.0, atol=1e-12)
    # deterministic per (seed, stream); another stream differs; all 10 distinct
    np.testing.assert_array_equal(out, perturb_pose(flat_push_pose, lo, hi, cfg, stream=7))
    assert not np.allclose(out, perturb_pose(flat_push_pose, lo, hi, cfg, stream=8))
    assert len({tuple(np.round(p, 12)) for p in out}) == 10


def test_augmented_joints_are_clipped_to_limits(flat_push_pose):
    q = flat_push_pose[9:]
    out = perturb_pose(flat_push_pose, q - 0.01, q + 0.01, AugmentConfig(max_joint=0.05))
    assert (np.abs(out[:, 9:] - q) <= 0.01 + 1e-12).all()


def test_labels_agree_across_thread_counts(box_scene, flat_push_pose):
    lo, hi = np.full(16, -3.0), np.full(16, 3.0)
    back = flat_push_pose.copy()
    back[0] -= 0.006  # so that a 5 mm perturbation cannot reach into the box
    poses = list(perturb_pose(back, lo, hi, AugmentConfig(num_per_pose=4)))
    inside = flat_push_pose.copy()
    inside[0] += 0.02
    poses.append(inside)

    def trial(scene, data, pose):
        return push_trial(scene, data, pose, (1.0, 0.0))

    one = run_trials(box_scene, trial, poses, workers=1)
    two = run_trials(box_scene, trial, poses, workers=2)
    assert [r.reason for r in one] == [r.reason for r in two]
    assert one[-1].reason == "penetration_object" and sum(r.success for r in one) >= 3
    for a, b in zip(one, two, strict=True):
        np.testing.assert_array_equal(a.final_object_pose, b.final_object_pose)


def test_invalid_augment_config():
    from dexnoma.errors import ConfigError

    with pytest.raises(ConfigError):
        AugmentConfig(num_per_pose=0).validate()
    assert AugmentConfig().max_rotation == pytest.approx(math.radians(2.5))
