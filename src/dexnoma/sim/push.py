"""The paper's push/pull test (§III-A): translate the wrist 20 cm along ``u_dir``.

    result = push_trial(scene, data, pose, u_dir, PushConfig())

Phases (the object frame is the world frame; the object starts at rest in its object-frame
pose, the hand at the pre-contact pose H, fingers held at H's joints throughout):

1. settle ``settle_time`` with the wrist held at H;
2. push: the wrist target moves ``distance`` along ``u_dir`` at ``speed``;
3. hold ``hold_time`` at the end, so the object comes to rest.

Success iff the object's centre of mass ends within ``success_distance`` (xy) of the
target (initial centre + distance · u_dir) and its orientation changed by at most
``max_rotation_deg``. A pose that starts more than ``max_initial_penetration`` inside the
object or the table fails without being simulated.

Stepped in C: each trial's wrist (mocap) path and finger targets are precomputed and the
trials run through ``mujoco.rollout`` (``sim/rollouts.py``, multithreaded); the judgment
reads the recorded states and the scene's contact sensors every ``check_every`` steps,
exactly where the former per-step loop checked ``data`` (``docs/sim.md``).

    results = push_trials(scene, poses, u_dir, PushConfig(), workers=2)
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass

import mujoco
import numpy as np

from dexnoma.errors import ConfigError
from dexnoma.sim.rollouts import (
    STATE_SPEC,
    WRIST_AND_FINGERS,
    Recording,
    RolloutRunner,
    get_state,
    state_slices,
)
from dexnoma.sim.scene import Scene
from dexnoma.sim.trial import (
    NumericalGuard,
    TrialResult,
    penetration_failure,
    push_outcome,
    quat_angle_deg,
    recorded_trouble,
    tilt_deg,
)
from dexnoma.types import PushDirection


@dataclass(frozen=True)
class PushConfig:
    """Push test parameters (SI; angles in degrees).

    ``check_every``: steps between the numerical / contact checks, read from the recorded
    states and contact sensors (the contact metrics are sampled at that rate).
    """

    distance: float = 0.2
    speed: float = 0.1
    settle_time: float = 0.2
    hold_time: float = 0.5
    success_distance: float = 0.03
    max_rotation_deg: float = 45.0
    topple_tilt_deg: float = 45.0
    not_moved_distance: float = 0.02
    max_initial_penetration: float = 0.001
    max_velocity: float = 10.0
    max_angular_velocity: float = 1000.0
    check_every: int = 10

    def validate(self) -> None:
        if self.distance <= 0 or self.speed <= 0:
            raise ConfigError("push distance and speed must be positive")
        if self.settle_time < 0 or self.hold_time < 0 or self.check_every < 1:
            raise ConfigError("settle/hold times must be >= 0 and check_every >= 1")

    def to_dict(self) -> dict:
        return asdict(self)

    def num_steps(self, timestep: float) -> tuple[int, int, int]:
        """Steps in the settle, push and hold phases."""
        return (
            int(round(self.settle_time / timestep)),
            max(1, int(round(self.distance / self.speed / timestep))),
            int(round(self.hold_time / timestep)),
        )


def _as_direction(u_dir) -> np.ndarray:
    return PushDirection.of(u_dir).vector


def check_steps(total: int, every: int) -> np.ndarray:
    """The steps (1-based) after which a trial is checked: every ``every`` and the last."""
    return np.unique(np.minimum(np.arange(1, -(-total // every) + 1) * every, total))


@dataclass
class _Start:
    """A trial after its reset: the result so far and what its judgment needs."""

    res: TrialResult
    own_seconds: float  # Python time spent on this trial (reset, checks, judgment)
    c0: np.ndarray | None = None  # (3,) object centre at the start
    q0: np.ndarray | None = None  # (4,) object orientation at the start
    target: np.ndarray | None = None  # (3,) where the centre should end


def _prepare(scene, data, pose, u, cfg: PushConfig, guard: NumericalGuard):
    """Reset to ``pose`` and apply the early exits. Returns ``(start, state0, control)``;
    ``state0``/``control`` are ``None`` when the trial ends here (NaN pose, trouble or
    penetration at the start)."""
    t0 = time.perf_counter()
    res = TrialResult(success=False, reason="ok")
    pose = np.asarray(pose, dtype=np.float64)
    if not np.isfinite(pose).all():
        res.reason, res.detail = "numerical_nan", "the pose has NaN/inf values"
        return _Start(res, time.perf_counter() - t0), None, None
    scene.reset(data, pose)
    trouble = guard.check(data)
    if trouble is not None:
        res.reason, res.detail = trouble
        return _Start(res, time.perf_counter() - t0), None, None
    if penetration_failure(scene, data, cfg.max_initial_penetration, res):
        return _Start(res, time.perf_counter() - t0), None, None
    model = scene.model
    c0 = scene.object_center(data)
    start = _Start(res, 0.0, c0, scene.object_pose(data)[3:], c0 + cfg.distance * u)
    n_settle, n_push, n_hold = cfg.num_steps(model.opt.timestep)
    total = n_settle + n_push + n_hold
    # the wrist target before each step: still, then along u, then still at the end
    control = np.repeat(get_state(model, data, WRIST_AND_FINGERS)[None], total, axis=0)
    col = model.nu + 3 * scene.mocap
    travel = np.clip(np.arange(total) - n_settle + 1, 0, n_push) * (cfg.distance / n_push)
    control[:, col : col + 3] = data.mocap_pos[scene.mocap] + travel[:, None] * u
    start.own_seconds = time.perf_counter() - t0
    return start, get_state(model, data, STATE_SPEC), control


def _judge(scene, cfg: PushConfig, start: _Start, rec: Recording, guard: NumericalGuard):
    """Fill ``start.res`` from the recorded roll-out: the checks every ``check_every`` steps
    (numerical trouble, contact metrics), then the success criteria on the final state."""
    t0 = time.perf_counter()
    res = start.res
    model = scene.model
    if rec.error:
        res.reason, res.detail = "sim_error", rec.error
        return res
    n_settle, n_push, n_hold = cfg.num_steps(model.opt.timestep)
    ks = check_steps(n_settle + n_push + n_hold, cfg.check_every)
    at = rec.state[ks - 1]  # (K, nstate) at the checks
    qp, qv = state_slices(model)
    warned_from = int(np.searchsorted(ks, rec.steps))  # first check at/after the warning
    last, trouble = recorded_trouble(at[:, qp], at[:, qv], warned_from, rec.warnings, guard)
    seen = slice(0, min(last + 1, len(ks)))  # the checks the trial got through
    sens = rec.sensordata[ks[seen] - 1]
    n_ho = sens[:, scene.sensor_hand_object]  # "found": hand–object contacts
    during_push = (ks[seen] - 1 >= n_settle) & (ks[seen] - 1 < n_settle + n_push)
    res.steps = int(ks[seen][-1])
    res.sim_time = float(rec.state[res.steps - 1, 0])
    res.num_hand_object_contacts = int(n_ho.max())
    res.contact_fraction = float((n_ho[during_push] > 0).mean()) if during_push.any() else 0.0
    res.hand_table_contact = bool((sens[:, scene.sensor_hand_table] > 0).any())
    if trouble is not None:
        res.reason, res.detail = trouble
        start.own_seconds += time.perf_counter() - t0
        return res
    final = rec.state[-1, qp][scene.object_qpos : scene.object_qpos + 7].copy()
    c1 = scene.object_center_at(final)
    res.final_object_pose = final
    res.distance_to_target = float(np.linalg.norm((c1 - start.target)[:2]))
    res.displacement = float(np.linalg.norm((c1 - start.c0)[:2]))
    res.rotation_deg = quat_angle_deg(start.q0, final[3:])
    res.tilt_deg = tilt_deg(final[3:])
    res.toppled = res.tilt_deg > cfg.topple_tilt_deg
    res.reason = push_outcome(
        res.tilt_deg,
        res.rotation_deg,
        res.distance_to_target,
        res.displacement,
        topple_tilt_deg=cfg.topple_tilt_deg,
        max_rotation_deg=cfg.max_rotation_deg,
        success_distance=cfg.success_distance,
        not_moved_distance=cfg.not_moved_distance,
    )
    res.success = res.reason == "ok"
    start.own_seconds += time.perf_counter() - t0
    return res


def _check_scene(scene: Scene) -> None:
    if scene.sensor_hand_object < 0 or scene.sensor_hand_table < 0 or scene.mocap < 0:
        raise ConfigError(
            "the push test needs a floating-hand scene with contact sensors; "
            "build it with dexnoma.sim.scene.build_scene"
        )


def push_trials(
    scene: Scene,
    poses: Sequence[np.ndarray] | np.ndarray,
    u_dir,
    config: PushConfig | None = None,
    workers: int | None = None,
    progress: Callable[[int, int], None] | None = None,
    batch_size: int | None = None,
) -> list[TrialResult]:
    """Push every pose ``(N, 9 + J)`` along ``u_dir``, stepped in C on ``workers`` threads
    (default: the CPUs), ``batch_size`` trials per roll-out (default 16 per thread);
    never raises on bad physics. Results in order; they do not depend on ``workers``."""
    from dexnoma.sim.parallel import default_workers

    config = PushConfig() if config is None else config
    config.validate()
    _check_scene(scene)
    u = _as_direction(u_dir)
    workers = default_workers() if workers is None else max(1, int(workers))
    batch = max(1, batch_size or 16 * workers)
    guard = NumericalGuard(config.max_velocity, config.max_angular_velocity, scene.linear_dofs)
    data = scene.make_data()
    out: list[TrialResult] = []

    def prepare(chunk):
        prepared = [_prepare(scene, data, pose, u, config, guard) for pose in chunk]
        sims = [(s0, ctl) for _, s0, ctl in prepared if s0 is not None]
        return [p[0] for p in prepared], sims

    def roll(sims) -> tuple[list[Recording], float]:
        if not sims:
            return [], 0.0
        t0 = time.perf_counter()
        recs = runner.run(np.array([s for s, _ in sims]), np.array([c for _, c in sims]))
        return recs, time.perf_counter() - t0

    def finish(starts, recs, seconds) -> None:
        share = seconds * runner.workers / max(1, len(recs))  # thread-seconds per trial
        recs = iter(recs)
        for start in starts:
            if start.c0 is not None:
                _judge(scene, config, start, next(recs), guard)
                start.res.wall_time = start.own_seconds + share
            else:
                start.res.wall_time = start.own_seconds
            out.append(start.res)
            if progress is not None:
                progress(len(out), len(poses))

    # a pipeline: Python prepares batch b + 1 and judges batch b - 1 while batch b is
    # stepped in C (mujoco.rollout releases the GIL); one roll-out at a time
    with (
        RolloutRunner(scene.model, min(workers, batch), WRIST_AND_FINGERS) as runner,
        ThreadPoolExecutor(max_workers=1, thread_name_prefix="dexnoma-rollout") as stepper,
    ):
        pending = None
        for b in range(0, len(poses), batch):
            starts, sims = prepare(poses[b : b + batch])
            running = (starts, stepper.submit(roll, sims))
            if pending is not None:
                finish(pending[0], *pending[1].result())
            pending = running
        if pending is not None:
            finish(pending[0], *pending[1].result())
    return out


def push_trial(
    scene: Scene,
    data: mujoco.MjData,
    pose: np.ndarray,
    u_dir,
    config: PushConfig | None = None,
    recorder: Callable[[mujoco.MjData], None] | None = None,
) -> TrialResult:
    """One push of ``pose (9 + J,)`` along ``u_dir``, stepped in C in ``data``; never raises
    on bad physics. ``recorder(data)``, if given, is called at every check with ``data``
    set to the recorded state there (``mj_forward``; rendering)."""
    config = PushConfig() if config is None else config
    _check_scene(scene)
    u = _as_direction(u_dir)
    guard = NumericalGuard(config.max_velocity, config.max_angular_velocity, scene.linear_dofs)
    t0 = time.perf_counter()
    start, s0, control = _prepare(scene, data, pose, u, config, guard)
    if s0 is not None:
        with RolloutRunner(scene.model, 1, WRIST_AND_FINGERS, data=data) as runner:
            rec = runner.run(s0[None], control[None])[0]
        _judge(scene, config, start, rec, guard)
        if recorder is not None and not rec.error:
            model = scene.model
            ks = check_steps(len(control), config.check_every)
            for k in ks[ks <= start.res.steps]:
                mujoco.mj_setState(model, data, rec.state[k - 1], STATE_SPEC)
                mujoco.mj_setState(model, data, control[k - 1], WRIST_AND_FINGERS)
                mujoco.mj_forward(model, data)
                recorder(data)
    start.res.wall_time = time.perf_counter() - t0
    return start.res
