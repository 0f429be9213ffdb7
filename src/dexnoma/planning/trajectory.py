"""Timed joint trajectories and the plan file a robot stack can replay.

    traj = time_plan(candidate_plan, arm_config, TimingConfig())   # JointTrajectory
    save_plan("plan.json", traj, meta)                              # documented JSON
    traj, meta = load_plan("plan.json")

A ``JointTrajectory`` is sampled at a fixed rate ``dt``: ``times (T,)`` s, ``arm (T, 7)``
and ``hand (T, J)`` joint angles (rad), and ``phases``: ``[name, first, last]`` sample
ranges (``approach``, ``descend``, ``push``, ``hold``, ``retract``). Free-space segments
(approach, retract) are timed per waypoint with a quintic (minimum-jerk) profile at most
``max_joint_speed``; the descent and the push are Cartesian lines timed at constant palm
speed (``descend_speed``, ``push_speed``). Between samples a controller interpolates
linearly. The file format is in ``docs/deploy.md``.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from dexnoma.atomic import atomic_write_text
from dexnoma.errors import ConfigError

PLAN_FORMAT = "dexnoma-plan/1"


@dataclass(frozen=True)
class TimingConfig:
    """Speeds (rad/s, m/s), the sample period ``dt`` (s) and dwell times (s)."""

    dt: float = 0.02
    max_joint_speed: float = 1.0
    min_segment_time: float = 0.1
    descend_speed: float = 0.05
    push_speed: float = 0.1
    settle_time: float = 0.3
    hold_time: float = 0.5

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class JointTrajectory:
    """Arm ``(T, 7)`` and hand ``(T, J)`` joint targets at ``times (T,)``."""

    times: np.ndarray
    arm: np.ndarray
    hand: np.ndarray
    phases: list[tuple[str, int, int]] = field(default_factory=list)

    @property
    def duration(self) -> float:
        return float(self.times[-1]) if len(self.times) else 0.0

    def phase(self, name: str) -> tuple[int, int] | None:
        for n, a, b in self.phases:
            if n == name:
                return a, b
        return None

    def arm_targets(self, t: np.ndarray) -> np.ndarray:
        """Linear interpolation of the arm targets at times ``t (K,)``: ``(K, 7)``."""
        return np.stack(
            [np.interp(t, self.times, self.arm[:, j]) for j in range(self.arm.shape[1])], axis=1
        )

    def starting_at(self, name: str) -> JointTrajectory:
        """The part from phase ``name`` on, its times starting at 0 (roll-outs skip the
        approach, which the planner has checked kinematically)."""
        span = self.phase(name)
        if span is None:
            raise ConfigError(f"the trajectory has no phase {name!r}")
        a = span[0]
        phases = [(n, i - a, j - a) for n, i, j in self.phases if j >= a]
        phases = [(n, max(i, 0), j) for n, i, j in phases]
        return JointTrajectory(self.times[a:] - self.times[a], self.arm[a:], self.hand[a:], phases)


def _quintic(s: np.ndarray) -> np.ndarray:
    return s**3 * (10 - 15 * s + 6 * s**2)


def free_segment(path: np.ndarray, cfg: TimingConfig) -> np.ndarray:
    """Samples ``(N, 7)`` from waypoints ``path (K, 7)``, a quintic per waypoint pair."""
    out = []
    for a, b in zip(path[:-1], path[1:], strict=True):
        duration = max(cfg.min_segment_time, np.abs(b - a).max() / cfg.max_joint_speed * 1.875)
        n = max(1, int(np.ceil(duration / cfg.dt)))
        s = _quintic(np.arange(1, n + 1) / n)[:, None]
        out.append(a + s * (b - a))
    return np.vstack(out) if out else np.zeros((0, path.shape[1]))


def _line_segment(
    start: np.ndarray, path: np.ndarray, step_len: float, speed: float, dt: float
) -> np.ndarray:
    """Resample a Cartesian line's joint waypoints (one per ``step_len`` m) at ``dt``."""
    pts = np.vstack([start[None], path])
    t_way = np.arange(len(pts)) * (step_len / speed)
    n = max(1, int(np.ceil(t_way[-1] / dt)))
    t = np.arange(1, n + 1) * (t_way[-1] / n)
    return np.stack([np.interp(t, t_way, pts[:, j]) for j in range(pts.shape[1])], axis=1)


def time_plan(
    plan,
    step_lengths: dict[str, float],
    config: TimingConfig | None = None,
) -> JointTrajectory:
    """Sample a feasible ``CandidatePlan`` into a ``JointTrajectory``.

    ``step_lengths``: palm distance (m) between waypoints of the ``descend`` and ``push``
    lines (``PlanConfig.descend_step`` / ``push_step``).
    """
    cfg = TimingConfig() if config is None else config
    if not plan.feasible:
        raise ConfigError(f"cannot time an infeasible plan ({plan.reason})")
    chunks: list[tuple[str, np.ndarray]] = []
    q = plan.approach[0]
    chunks.append(("settle", np.repeat(q[None], max(1, round(cfg.settle_time / cfg.dt)), 0)))
    chunks.append(("approach", free_segment(plan.approach, cfg)))
    q = plan.approach[-1]
    chunks.append(
        (
            "descend",
            _line_segment(q, plan.descend, step_lengths["descend"], cfg.descend_speed, cfg.dt),
        )
    )
    q = plan.descend[-1]
    chunks.append(
        ("push", _line_segment(q, plan.push, step_lengths["push"], cfg.push_speed, cfg.dt))
    )
    q = plan.push[-1]
    chunks.append(("hold", np.repeat(q[None], max(1, round(cfg.hold_time / cfg.dt)), 0)))
    if len(plan.retract):
        chunks.append(("retract", free_segment(np.vstack([q[None], plan.retract]), cfg)))
    arm, phases, k = [], [], 0
    for name, samples in chunks:
        arm.append(samples)
        phases.append((name, k, k + len(samples) - 1))
        k += len(samples)
    arm = np.vstack(arm)
    hand = np.repeat(np.asarray(plan.q_hand, float)[None], len(arm), 0)
    return JointTrajectory(np.arange(len(arm)) * cfg.dt, arm, hand, phases)


def save_plan(path: str | Path, traj: JointTrajectory, meta: dict) -> Path:
    """Write ``plan.json`` (atomically): the trajectory plus ``meta`` (frames, config)."""
    doc = {
        "format": PLAN_FORMAT,
        "dt": float(traj.times[1] - traj.times[0]) if len(traj.times) > 1 else 0.0,
        "times": traj.times.tolist(),  # floats written exactly (repr round-trips)
        "arm": traj.arm.tolist(),
        "hand": traj.hand.tolist(),
        "phases": [list(p) for p in traj.phases],
        "meta": meta,
    }
    path = Path(path)
    atomic_write_text(path, json.dumps(doc, indent=1))
    return path


def load_plan(path: str | Path) -> tuple[JointTrajectory, dict]:
    """Read a plan file written by ``save_plan``; a bad file raises ``ConfigError``."""
    path = Path(path)
    try:
        doc = json.loads(path.read_text())
    except FileNotFoundError:
        raise ConfigError(f"no plan file at {path}; run dexnoma push first") from None
    except (OSError, ValueError) as exc:
        raise ConfigError(f"{path} is not a plan file ({exc}); re-run dexnoma push") from None
    if not isinstance(doc, dict) or doc.get("format") != PLAN_FORMAT:
        raise ConfigError(f"{path} is not a {PLAN_FORMAT} file; re-run dexnoma push")
    traj = JointTrajectory(
        np.asarray(doc["times"], dtype=np.float64),
        np.asarray(doc["arm"], dtype=np.float64),
        np.asarray(doc["hand"], dtype=np.float64),
        [(str(n), int(a), int(b)) for n, a, b in doc["phases"]],
    )
    return traj, doc.get("meta", {})
