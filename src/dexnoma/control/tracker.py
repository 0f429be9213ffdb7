"""What a closed-loop controller may see of the object: a pose tracker's stream.

    tracker = PoseTracker(TrackerConfig(), seed=7)
    tracker.capture(true_pose)               # the next frame sees the true object
    frame = tracker.latest(now)              # TrackedPose seen by ``now``, or None

The tracker models a camera-based 6-D pose tracker of the FoundationPose class: frames at
``rate_hz``, each delivered ``latency_s`` after it was captured, each with independent
Gaussian noise on the position (``position_noise`` m per axis), on the yaw about the world
z axis (``yaw_noise_deg``) and a tilt about a random horizontal axis (``tilt_noise_deg``),
plus a constant ``bias_xy`` (a camera–robot calibration error). Where the numbers come
from is in ``docs/closed_loop.md``.

The noise of frame ``k`` is a function of ``(seed, k)`` alone, drawn in blocks, so two
methods that track the same trial (the same seed) meet the same noise at the same frame
whatever else they do (paired). Nothing of the simulator reaches a controller except
through :meth:`latest`.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import mujoco
import numpy as np

from dexnoma.errors import ConfigError

_BLOCK = 256  # frames of noise drawn at once from (seed, block)


@dataclass(frozen=True)
class TrackerConfig:
    """A pose stream: rate (Hz), latency (s), noise (m, degrees, 1 σ) and a bias (m)."""

    rate_hz: float = 30.0
    latency_s: float = 0.05
    position_noise: float = 0.003
    yaw_noise_deg: float = 2.0
    tilt_noise_deg: float = 1.0
    bias_xy: tuple[float, float] = (0.0, 0.0)

    def validate(self) -> None:
        if not 1.0 <= self.rate_hz <= 1000.0:
            raise ConfigError(f"tracker rate must be in [1, 1000] Hz, got {self.rate_hz}")
        if not 0.0 <= self.latency_s <= 1.0:
            raise ConfigError(f"tracker latency must be in [0, 1] s, got {self.latency_s}")
        for name in ("position_noise", "yaw_noise_deg", "tilt_noise_deg"):
            if getattr(self, name) < 0:
                raise ConfigError(f"tracker {name} must be >= 0")

    def to_dict(self) -> dict:
        d = asdict(self)
        d["bias_xy"] = list(self.bias_xy)
        return d


@dataclass(frozen=True)
class TrackedPose:
    """One delivered frame: capture time (s) and the measured pose ``(7,)`` [pos, wxyz]."""

    time: float
    pose: np.ndarray


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    out = np.empty(4)
    mujoco.mju_mulQuat(out, a, b)
    return out


def _axis_quat(axis: np.ndarray, angle: float) -> np.ndarray:
    out = np.empty(4)
    mujoco.mju_axisAngle2Quat(out, axis, angle)
    return out


class PoseTracker:
    """A seeded pose stream over one episode (frames at ``k / rate_hz``, k = 0, 1, ...)."""

    def __init__(self, config: TrackerConfig, seed: int):
        config.validate()
        self.config = config
        self.seed = int(seed)
        self.period = 1.0 / config.rate_hz
        self._frames: list[TrackedPose] = []
        self._noise: dict[int, np.ndarray] = {}

    def next_capture_time(self) -> float:
        """When the next frame is captured (s)."""
        return len(self._frames) * self.period

    def _frame_noise(self, k: int) -> np.ndarray:
        """``(6,)`` standard normals of frame ``k``: position (3), yaw, tilt, tilt axis."""
        block = k // _BLOCK
        if block not in self._noise:
            rng = np.random.default_rng([self.seed, block])
            self._noise[block] = rng.standard_normal((_BLOCK, 6))
        return self._noise[block][k % _BLOCK]

    def capture(self, true_pose: np.ndarray) -> None:
        """Capture the next frame of the object at its true pose ``(7,)``."""
        c = self.config
        k = len(self._frames)
        z = self._frame_noise(k)
        pose = np.asarray(true_pose, dtype=np.float64).copy()
        pose[:3] += c.position_noise * z[:3]
        pose[:2] += np.asarray(c.bias_xy, dtype=np.float64)
        quat = pose[3:] / np.linalg.norm(pose[3:])
        yaw = _axis_quat(np.array([0.0, 0.0, 1.0]), math.radians(c.yaw_noise_deg) * z[3])
        phi = math.pi * math.tanh(z[5])  # a horizontal axis, any direction
        axis = np.array([math.cos(phi), math.sin(phi), 0.0])
        tilt = _axis_quat(axis, math.radians(c.tilt_noise_deg) * z[4])
        pose[3:] = _quat_mul(_quat_mul(tilt, yaw), quat)  # world-frame perturbations
        self._frames.append(TrackedPose(k * self.period, pose))

    def capture_until(self, times: np.ndarray, poses: np.ndarray) -> None:
        """Capture every frame due by ``times[-1]`` from a recorded stretch: ``times (S,)``
        (s, increasing) and the true poses ``(S, 7)`` there; a frame sees the last state
        at or before its capture time."""
        if not len(times):
            return
        while self.next_capture_time() <= times[-1] + 1e-9:
            i = int(np.searchsorted(times, self.next_capture_time() + 1e-9, side="right")) - 1
            self.capture(poses[max(i, 0)])

    def latest(self, now: float) -> TrackedPose | None:
        """The newest frame delivered by ``now`` (captured at or before ``now −
        latency_s``), or ``None`` before the first."""
        due = now - self.config.latency_s + 1e-9
        k = min(len(self._frames), int(math.floor(due / self.period)) + 1) - 1
        return self._frames[k] if k >= 0 else None

    def at_rest(self, now: float, frames: int) -> np.ndarray:
        """``(7,)`` the mean (``mean_pose``) of the last ``frames`` frames delivered by
        ``now``: the tracked pose of an object at rest."""
        return mean_pose(self.frames_between(-np.inf, now)[-frames:])

    def frames_between(self, t0: float, t1: float) -> list[TrackedPose]:
        """The delivered frames captured in ``[t0, t1 − latency_s]`` (averaging at rest)."""
        due = t1 - self.config.latency_s + 1e-9
        return [f for f in self._frames if t0 - 1e-9 <= f.time <= due]


def mean_pose(frames: list[TrackedPose]) -> np.ndarray:
    """``(7,)`` the average of frames of an object at rest: the mean position and the
    normalised mean quaternion (signs aligned to the first)."""
    if not frames:
        raise ConfigError("no tracker frames to average")
    poses = np.array([f.pose for f in frames])
    quats = poses[:, 3:] * np.sign(poses[:, 3:] @ poses[0, 3:])[:, None]
    q = quats.mean(axis=0)
    return np.concatenate([poses[:, :3].mean(axis=0), q / np.linalg.norm(q)])
