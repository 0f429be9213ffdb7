"""Execute a timed plan in MuJoCo with the full arm and hand, and judge the push.

    result = execute(scene, traj, placement, u_world, ExecuteConfig(), recorder=None)

The arm's position servos (Menagerie gains, gravity compensated) track the trajectory's
joint targets, interpolated linearly at every physics step; the fingers hold the pose's
joints. The targets are precomputed as one control sequence and stepped in C
(``mujoco.rollout``); the checks every ``check_every`` steps read the recorded states and
the scene's contact sensors (``sim/scene_index.py``) where the former per-step loop read
``data``. The object starts at rest at ``placement``. Success follows the paper (§III-A):
after the push and hold, the object's centre (of mass) is within ``success_distance`` of
the target (start + ``push_distance`` · u_dir, in the table plane) and it turned by at most
``max_rotation_deg``. Contacts of the arm with anything, and of the hand with the table,
deeper than ``collision_depth`` are collisions (Eq. 3's L_coll on the executed motion) and,
with ``safety_stop`` (default), fail the trial with reason ``collision``, as a real arm's
collision detection would stop it; ``push_reason`` keeps the push's own verdict. A MuJoCo
warning stops the roll-out and fails it (``numerical_nan`` / ``numerical_warning``).

``stop_early`` (the ranking's roll-outs, never a trial): the roll-out is stepped in chunks
of ``stop_check_steps`` and ends as soon as its push verdict is settled: the object tilted
past ``settled_tilt_deg`` before the hold's end (well beyond the topple bound: it is
falling over), or the object is farther from the target than the palm's remaining push
travel plus the tolerance and ``settled_miss`` (the hand missed it, or lost it), or the
hold ended with a failed push (the retract then only adds collisions to a candidate that
already lost). The result is judged from the state where
it stopped (``stopped_early``); the collisions are those of the simulated part. Chunks
continue the state and warm start exactly, so a roll-out that runs to its end equals the
unchunked one.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field

import mujoco
import numpy as np
from mujoco import rollout as mj_rollout

from dexnoma.errors import ConfigError
from dexnoma.planning.trajectory import JointTrajectory
from dexnoma.planning.world import ObjectPlacement, table_direction
from dexnoma.sim.rollouts import ACTUATORS, STATE_SPEC, get_state, state_slices, warning_names
from dexnoma.sim.scene import Scene
from dexnoma.sim.trial import push_outcome, quat_angle_deg, tilt_deg, warning_trouble


@dataclass(frozen=True)
class ExecuteConfig:
    """Success criteria (m, degrees) and the contact-check period (physics steps)."""

    push_distance: float = 0.2
    success_distance: float = 0.03
    max_rotation_deg: float = 45.0
    topple_tilt_deg: float = 45.0
    check_every: int = 5
    collision_depth: float = 2e-3
    safety_stop: bool = True  # an arm contact or a hand–table contact fails the trial
    stop_early: bool = False  # end the roll-out once its verdict is settled (ranking only)
    settled_tilt_deg: float = 80.0
    settled_miss: float = 0.05  # m beyond the palm's remaining travel and the tolerance
    stop_check_steps: int = 100

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class ExecutionResult:
    """What happened (distances m, angles degrees, times s)."""

    success: bool
    reason: str
    distance_to_target: float
    displacement: float
    rotation_deg: float
    tilt_deg: float
    collision: bool
    collisions: list[str] = field(default_factory=list)
    push_reason: str = ""  # the push's verdict before the safety stop (== reason without one)
    hand_object_contact_fraction: float = 0.0
    tracking_error_max: float = 0.0
    initial_object_pose: np.ndarray = field(default_factory=lambda: np.zeros(7))
    final_object_pose: np.ndarray = field(default_factory=lambda: np.zeros(7))
    sim_time: float = 0.0
    wall_time: float = 0.0
    stopped_early: bool = False  # a ranking roll-out ended once its verdict was settled
    loop: dict | None = None  # closed loop: how the push ended (``control/feedback.py``)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["initial_object_pose"] = np.asarray(self.initial_object_pose).tolist()
        d["final_object_pose"] = np.asarray(self.final_object_pose).tolist()
        return d


SAFETY_COLLISIONS = frozenset({"arm", "hand-table"})  # what a robot's safety stop halts on


def reset_arm_scene(scene: Scene, data: mujoco.MjData, q_arm, q_hand, object_qpos) -> None:
    """Arm and fingers at ``q_arm (7,)``, ``q_hand (J,)`` (also their servo targets), the
    object at ``object_qpos (7,)``; at rest; ``mj_forward``."""
    mujoco.mj_resetData(scene.model, data)
    data.qpos[scene.arm_qpos] = q_arm
    data.qpos[scene.finger_qpos] = q_hand
    data.qpos[scene.object_qpos : scene.object_qpos + 7] = object_qpos
    data.ctrl[scene.arm_ctrl] = q_arm
    lo, hi = scene.ctrl_range[:, 0], scene.ctrl_range[:, 1]
    data.ctrl[scene.finger_ctrl] = np.clip(q_hand, lo, hi)
    mujoco.mj_forward(scene.model, data)


def _collision_names(scene: Scene, sens: np.ndarray, depth: float, before: np.ndarray) -> set:
    """Eq. 3's collisions from the contact sensors at the checks ``sens (K, nsensordata)``:
    any arm contact, a hand–table contact, or a hand–object contact before the push
    (``before (K,)``), deeper than ``depth``."""

    def deep(adr) -> np.ndarray:  # (K,) a contact of that sensor deeper than `depth`
        return (sens[:, adr] > 0) & (sens[:, adr + 1] < -depth)

    out = set()
    if any(deep(a).any() for a in scene.sensor_arm):
        out.add("arm")
    if deep(scene.sensor_hand_table).any():
        out.add("hand-table")
    if (deep(scene.sensor_hand_object) & before).any():
        out.add("hand-object-before-push")
    return out


def execute(
    scene: Scene,
    traj: JointTrajectory,
    placement: ObjectPlacement,
    u_world,
    config: ExecuteConfig | None = None,
    recorder: Callable[[mujoco.MjData, str], None] | None = None,
    data: mujoco.MjData | None = None,
) -> ExecutionResult:
    """Run ``traj`` in ``scene`` (an arm scene) and judge the push along ``u_world``.

    ``recorder(data, phase)`` is called every ``check_every`` steps (video frames).
    ``data``: continue this state (multi-step; the arm should be at ``traj.arm[0]``)
    instead of resetting to ``placement``; the fingers switch to the plan's joints.
    """
    cfg = ExecuteConfig() if config is None else config
    u = table_direction(u_world)
    t_start = time.perf_counter()
    model = scene.model
    if data is None:
        data = mujoco.MjData(model)
        reset_arm_scene(scene, data, traj.arm[0], traj.hand[0], placement.qpos())
    else:
        lo, hi = scene.ctrl_range[:, 0], scene.ctrl_range[:, 1]
        data.ctrl[scene.finger_ctrl] = np.clip(traj.hand[0], lo, hi)
    if scene.sensor_hand_object < 0 or scene.sensor_hand_table < 0:
        raise ConfigError("execute needs the scene's contact sensors; build it with build_scene")
    t_begin = float(data.time)
    oq = slice(scene.object_qpos, scene.object_qpos + 7)
    start_pose = data.qpos[oq].copy()
    c0 = data.xipos[scene.object_body].copy()
    q0 = start_pose[3:].copy()
    target = c0 + cfg.push_distance * u
    push = traj.phase("push")
    t_push = (traj.times[push[0]], traj.times[push[1]]) if push else (np.inf, np.inf)
    hold = traj.phase("hold")
    t_hold_end = traj.times[hold[1]] if hold else traj.duration
    n_steps = int(np.ceil(traj.duration / model.opt.timestep))
    step_times = (np.arange(n_steps) + 1) * model.opt.timestep  # trajectory time
    targets = traj.arm_targets(step_times)  # (n_steps, 7), interpolated once
    control = np.repeat(get_state(model, data, ACTUATORS)[None], n_steps, axis=0)
    control[:, scene.arm_ctrl] = targets
    # the verdict reads the first checked state at or after the hold's end: stop after it
    grid = np.arange(0, n_steps, cfg.check_every)
    after = grid[step_times[grid] >= t_hold_end]
    hold_end_step = int(after[0]) + 1 if len(after) else n_steps
    push_steps = np.ceil(np.asarray(t_push) / model.opt.timestep)  # (2,) inf without a push

    def judge(pose: np.ndarray) -> tuple[str, float, float, float, float]:
        return judge_pose(scene, pose, c0, q0, target, cfg)

    state, sens, trouble, stopped = _simulate(
        scene, data, control, cfg, hold_end_step, push_steps, judge
    )
    run = Recorded(state, sens, control[: len(state)], step_times[: len(state)], trouble)
    return judge_run(
        scene, data, run, (t_push, t_hold_end), (start_pose, c0, q0, target), cfg,
        stopped=stopped, recorder=recorder, t_begin=t_begin, wall_start=t_start,
    )  # fmt: skip


@dataclass
class Recorded:
    """A simulated stretch: states ``(n, nstate)``, sensor data ``(n, nsensordata)`` and
    the controls ``(n, nu)`` after each step, the steps' times ``(n,)`` (s, from the
    start) and the warning trouble (or ``None``)."""

    state: np.ndarray
    sens: np.ndarray
    control: np.ndarray
    times: np.ndarray
    trouble: tuple | None = None


def judge_run(
    scene: Scene,
    data: mujoco.MjData,
    run: Recorded,
    spans: tuple[tuple[float, float], float],
    start: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    cfg: ExecuteConfig,
    stopped: bool = False,
    recorder: Callable[[mujoco.MjData, str], None] | None = None,
    t_begin: float = 0.0,
    wall_start: float | None = None,
    loop: dict | None = None,
) -> ExecutionResult:
    """The ``ExecutionResult`` of a simulated run (open or closed loop): the push verdict
    at the first checked state at or after the hold's end, the collisions of the checked
    states, the safety stop. ``spans``: ``((push start, push end), hold end)`` in the
    run's times; ``start``: the object's start pose ``(7,)``, centre ``(3,)``,
    orientation ``(4,)`` and the target ``(3,)``; ``data`` holds the last state."""
    model = scene.model
    (t_push, t_hold_end) = spans
    start_pose, c0, q0, target = start
    state, sens = run.state, run.sens
    n_steps = len(state)
    oq = slice(scene.object_qpos, scene.object_qpos + 7)
    checks = np.arange(0, n_steps, cfg.check_every)  # 0-based steps checked
    t = run.times[checks]
    in_push = (t_push[0] <= t) & (t <= t_push[1])
    before = t < t_push[0]
    qp, _ = state_slices(model)
    at = state[checks, qp]  # (K, nq)
    collisions = _collision_names(scene, sens[checks], cfg.collision_depth, before)
    targets = run.control[checks][:, scene.arm_ctrl]
    track_err = float(np.abs(at[:, scene.arm_qpos] - targets).max()) if len(t) else 0.0
    hits = sens[checks[in_push], scene.sensor_hand_object] > 0
    ended = np.flatnonzero(t >= t_hold_end)
    end_pose = at[ended[0], oq] if len(ended) else state[-1, qp][oq]
    if recorder is not None:
        replay = mujoco.MjData(model)  # `data` keeps the final state (multi-step goes on)
        phases = np.where(in_push, "push", np.where(before, "before", "after"))
        for k, phase in zip(checks, phases, strict=True):
            mujoco.mj_setState(model, replay, state[k], STATE_SPEC)
            mujoco.mj_setState(model, replay, run.control[k], ACTUATORS)
            mujoco.mj_forward(model, replay)
            recorder(replay, str(phase))
    final = data.qpos[oq].copy()
    reason, dist, rot, tilt, moved = judge_pose(scene, end_pose, c0, q0, target, cfg)
    if run.trouble is not None:
        reason = run.trouble[0]
    elif not np.isfinite(final).all():
        reason = "numerical_nan"
    push_reason = reason
    if cfg.safety_stop and collisions & SAFETY_COLLISIONS and not reason.startswith("numerical"):
        reason = "collision"  # a numerical failure stays one: the state itself is not to trust
    return ExecutionResult(
        success=reason == "ok",
        reason=reason,
        push_reason=push_reason,
        distance_to_target=dist,
        displacement=moved,
        rotation_deg=rot,
        tilt_deg=tilt,
        collision=bool(collisions),
        collisions=sorted(collisions),
        hand_object_contact_fraction=float(hits.mean()) if len(hits) else 0.0,
        tracking_error_max=track_err,
        initial_object_pose=start_pose,
        final_object_pose=final,
        sim_time=float(data.time) - t_begin,
        wall_time=0.0 if wall_start is None else time.perf_counter() - wall_start,
        stopped_early=stopped,
        loop=loop,
    )


def judge_pose(scene: Scene, pose, c0, q0, target, cfg: ExecuteConfig):
    """The push verdict with the object at ``pose (7,)``, having started with its centre at
    ``c0 (3,)`` and orientation ``q0 (4,)``: ``(reason, distance to target, rotation deg,
    tilt deg, displacement)``, distances in the table plane (m)."""
    c = scene.object_center_at(pose)
    dist = float(np.linalg.norm((c - target)[:2]))
    rot = quat_angle_deg(q0, pose[3:])
    tilt = tilt_deg(pose[3:])  # the object starts upright, so this is yaw-invariant
    moved = float(np.linalg.norm((c - c0)[:2]))
    reason = push_outcome(
        tilt,
        rot,
        dist,
        moved,
        topple_tilt_deg=cfg.topple_tilt_deg,
        max_rotation_deg=cfg.max_rotation_deg,
        success_distance=cfg.success_distance,
    )
    return reason, dist, rot, tilt, moved


def roll(model: mujoco.MjModel, data: mujoco.MjData, control: np.ndarray):
    """Step ``control (n, nu)`` from ``data``'s state in C (``mujoco.rollout``): states
    ``(n, nstate)``, sensor data ``(n, nsensordata)`` and the warning trouble (or
    ``None``); ``data`` ends at the last step, its warm start continued exactly."""
    st, se = mj_rollout.rollout(
        model,
        data,
        get_state(model, data)[None],
        control[None],
        control_spec=ACTUATORS,
        initial_warmstart=data.qacc_warmstart.copy()[None],
    )
    return st[0], se[0], warning_trouble(warning_names(data))


def _simulate(
    scene: Scene,
    data: mujoco.MjData,
    control: np.ndarray,
    cfg: ExecuteConfig,
    hold_end_step: int,
    push_steps: np.ndarray,
    judge: Callable[[np.ndarray], tuple[str, float, float, float, float]],
):
    """Step ``control (n, nu)`` from ``data``'s state in C: states ``(k, nstate)``, sensor
    data ``(k, nsensordata)``, the warning trouble (or ``None``) and whether it stopped
    early (then ``k < n``); ``data`` ends at the last state. ``push_steps``: the push's
    first and last step (the palm's remaining travel at a step is read from them);
    ``judge(object pose)``: ``judge_pose`` of this execution."""
    model = scene.model

    n = len(control)
    if not cfg.stop_early:
        state, sens, trouble = roll(model, data, control)
        return state, sens, trouble, False
    qp, _ = state_slices(model)
    oq = slice(scene.object_qpos, scene.object_qpos + 7)
    ends = sorted({*range(cfg.stop_check_steps, n, cfg.stop_check_steps), hold_end_step, n})
    states, sensors, k = [], [], 0
    for end in ends:
        if end <= k:
            continue
        st, se, trouble = roll(model, data, control[k:end])
        states.append(st)
        sensors.append(se)
        k = end
        if trouble is not None or k == n:
            break
        verdict, miss, _, tilt, _ = judge(st[-1, qp][oq])
        if k < hold_end_step and tilt > cfg.settled_tilt_deg:
            break  # falling over before the verdict is read
        s0, s1 = push_steps
        if k < hold_end_step and np.isfinite(s1) and s1 > s0:
            travel = cfg.push_distance * float(np.clip((s1 - k) / (s1 - s0), 0.0, 1.0))
            if miss > travel + cfg.success_distance + cfg.settled_miss:
                break  # farther from the target than the rest of the push can bring it
        if k == hold_end_step and verdict != "ok":
            break
    return np.concatenate(states), np.concatenate(sensors), trouble, k < n
