"""The tracker: frames at its rate, delivered after its latency, seeded noise, a bias."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dexnoma.control.tracker import PoseTracker, TrackerConfig, mean_pose
from dexnoma.errors import ConfigError
from dexnoma.sim.trial import quat_angle_deg, tilt_deg

UPRIGHT = np.array([0.1, -0.2, 0.0, 1.0, 0.0, 0.0, 0.0])


def _stream(config: TrackerConfig, seed: int, seconds: float = 2.0) -> PoseTracker:
    tracker = PoseTracker(config, seed)
    times = np.arange(1, int(seconds / 0.004) + 1) * 0.004
    poses = np.repeat(UPRIGHT[None], len(times), axis=0)
    poses[:, 0] += 0.1 * times  # moving at 0.1 m/s along x
    tracker.capture(UPRIGHT)  # the frame at t = 0
    tracker.capture_until(times, poses)
    return tracker


def test_frames_come_at_the_rate_and_after_the_latency():
    c = TrackerConfig(rate_hz=30.0, latency_s=0.05, position_noise=0.0, yaw_noise_deg=0.0,
                      tilt_noise_deg=0.0)  # fmt: skip
    tracker = _stream(c, seed=0)
    assert len(tracker._frames) == 61  # t = 0, 1/30, ..., 2 s
    assert tracker.latest(0.049) is None  # nothing delivered before the latency
    frame = tracker.latest(1.0)
    assert frame.time == pytest.approx(math.floor((1.0 - 0.05) * 30) / 30)
    # a noise-free frame is the true pose at its capture time (the last state before it)
    assert frame.pose[0] == pytest.approx(0.1 + 0.1 * frame.time, abs=0.1 * 0.004 + 1e-12)


def test_noise_has_its_size_and_is_a_function_of_the_seed_and_the_frame():
    c = TrackerConfig(position_noise=0.003, yaw_noise_deg=2.0, tilt_noise_deg=1.0)
    a, b, other = _stream(c, 5, 30.0), _stream(c, 5, 30.0), _stream(c, 6, 30.0)
    pa = np.array([f.pose for f in a._frames])
    assert np.array_equal(pa, np.array([f.pose for f in b._frames]))
    assert not np.array_equal(pa, np.array([f.pose for f in other._frames]))
    truth = np.array([UPRIGHT[1] for _ in pa])
    assert np.std(pa[:, 1] - truth) == pytest.approx(0.003, rel=0.1)
    tilts = np.array([tilt_deg(p[3:]) for p in pa])
    assert np.sqrt(np.mean(tilts**2)) == pytest.approx(1.0, rel=0.15)
    turns = np.array([quat_angle_deg(UPRIGHT[3:], p[3:]) for p in pa])
    assert np.sqrt(np.mean(turns**2)) == pytest.approx(math.hypot(2.0, 1.0), rel=0.15)
    # the frames a short stream has are the same as the long one's (paired over methods)
    short = _stream(c, 5, 2.0)
    assert np.array_equal(np.array([f.pose for f in short._frames]), pa[: len(short._frames)])


def test_a_bias_moves_every_frame_and_averaging_at_rest_removes_the_noise():
    c = TrackerConfig(bias_xy=(0.01, -0.02))
    tracker = PoseTracker(c, 3)
    for _ in range(400):
        tracker.capture(UPRIGHT)
    mean = mean_pose(tracker._frames)
    assert mean[:2] == pytest.approx(UPRIGHT[:2] + [0.01, -0.02], abs=5e-4)
    assert quat_angle_deg(mean[3:], UPRIGHT[3:]) < 0.3


def test_bad_tracker_settings_are_config_errors():
    with pytest.raises(ConfigError, match="rate"):
        PoseTracker(TrackerConfig(rate_hz=0.0), 0)
    with pytest.raises(ConfigError, match="latency"):
        PoseTracker(TrackerConfig(latency_s=-1.0), 0)
    with pytest.raises(ConfigError, match="no tracker frames"):
        mean_pose([])
