"""The push with feedback: the wrist follows the tracked object towards the target.

    controller = controller_for(job, LoopConfig())     # the job's planning world as its model
    result = execute_closed(world, controller, plan, traj, u_world, ExecuteConfig(),
                            PoseTracker(TrackerConfig(), seed), plan_placement)
    job.rollouts(plans, placement, executor=feedback_executor(controller, tracker_fn, placement))

The plan's settle, approach and descent are replayed as planned (open loop). From the
push's start the controller runs at ``control_hz``. At each tick it reads the newest
tracker frame (``control/tracker.py``, the only way it sees the object) and the arm's measured
joints, and moves a commanded palm pose:

- **heading**: the push direction turns towards the line from the tracked centre to the
  target, at most ``max_steer_deg`` from the planned one and ``max_steer_rate_deg`` per
  second (frozen within ``freeze_distance`` of the target, where the line is noise);
- **sideways**: the palm moves across the push so that the object's centre sits where
  the plan put it relative to the palm (``lateral_gain``, at most ``max_lateral_speed``
  and ``max_offset`` from the planned line), shifted by ``yaw_lateral_gain`` towards the
  side the object turns to (pushing there turns it back);
- **along**: at the plan's push speed, the palm's velocity changing by at most
  ``max_accel``; the palm turns with the heading (a yaw about world z).

The arm's IK (``ArmIK.solve_path``: damped least squares, mink where those do not
converge) is re-solved at every tick from the measured joints, and the servo targets move
linearly to it over the tick. The push stops when the tracked centre is within
``stop_remaining`` of the target along the push (``reached``) or the palm has travelled
``extra_travel`` beyond the plan (``max_travel``); it aborts, and says so, when the
tracked tilt passes ``abort_tilt_deg`` (a topple is coming: ``tilt``), the object left
the palm's line by ``lost_lateral`` (``lost``), the object moved less than
``stall_distance`` in ``stall_time`` of pushing (``stalled``) or the IK failed (``ik``);
a MuJoCo warning ends the run (``numerical``).
Then the palm holds for the plan's hold time and retracts along the final heading and up.
The verdict (``judge_run``) reads the true world, as for an open-loop push.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field

import mujoco
import numpy as np

from dexnoma.control.stream import TrackedWorld, arm_controls
from dexnoma.control.tracker import PoseTracker, TrackerConfig, mean_pose
from dexnoma.errors import ConfigError
from dexnoma.planning.execute import (
    ExecuteConfig,
    ExecutionResult,
    judge_pose,
    judge_run,
    reset_arm_scene,
)
from dexnoma.planning.ik import ArmIK, IKConfig
from dexnoma.planning.plan import CandidatePlan
from dexnoma.planning.robot import ArmConfig
from dexnoma.planning.trajectory import JointTrajectory, TimingConfig, free_segment
from dexnoma.planning.world import ObjectPlacement, table_direction
from dexnoma.sim.rollouts import ACTUATORS, get_state
from dexnoma.sim.scene import Scene
from dexnoma.sim.trial import tilt_deg

STOPS = ("reached", "max_travel", "tilt", "lost", "stalled", "ik", "numerical")
ABORTS = frozenset({"tilt", "lost", "stalled", "ik", "numerical"})


@dataclass(frozen=True)
class LoopConfig:
    """The controller's rate (Hz), gains and limits (m, s, degrees); module docstring."""

    control_hz: float = 10.0
    lateral_gain: float = 2.0  # 1/s
    yaw_lateral_gain: float = 0.05  # m per rad of the object's turn
    max_steer_deg: float = 20.0
    max_steer_rate_deg: float = 30.0
    max_lateral_speed: float = 0.05
    max_offset: float = 0.04
    max_accel: float = 1.0  # m/s²
    freeze_distance: float = 0.03
    stop_remaining: float = 0.005
    extra_travel: float = 0.05
    abort_tilt_deg: float = 20.0
    lost_lateral: float = 0.05
    stall_time: float = 1.0
    stall_distance: float = 0.005
    rest_frames: int = 8  # frames averaged for the start (and the end) estimate
    retract_back: float = 0.05
    retract_up: float = 0.15
    tracker: TrackerConfig = field(default_factory=TrackerConfig)

    def validate(self) -> None:
        if not 1.0 <= self.control_hz <= 100.0:
            raise ConfigError(f"control rate must be in [1, 100] Hz, got {self.control_hz}")
        if self.rest_frames < 1:
            raise ConfigError("rest_frames must be >= 1")
        self.tracker.validate()

    def to_dict(self) -> dict:
        return asdict(self)


_IK = threading.local()


def thread_ik(arm: ArmConfig, config: IKConfig) -> ArmIK:
    """This thread's ``ArmIK`` for ``(arm, config)`` (building one costs about 60 ms)."""
    cache = getattr(_IK, "cache", None)
    if cache is None:
        cache = _IK.cache = {}
    key = (arm, config)
    if key not in cache:
        cache[key] = ArmIK(arm, config)
    return cache[key]


def wrap_angle(angle: float) -> float:
    """``angle`` (rad) wrapped into [-π, π)."""
    return (angle + math.pi) % (2 * math.pi) - math.pi


def _yaw(pose: np.ndarray) -> float:
    """The yaw (rad) of a free-joint pose ``(7,)``, as its planar placement has it."""
    return ObjectPlacement.from_qpos(pose).yaw


@dataclass(frozen=True)
class PushController:
    """What the controller knows: its object model (the planning world's scene, whose
    centre of mass it assumes), its gains, the arm and IK settings, the timing."""

    model_scene: Scene
    loop: LoopConfig = field(default_factory=LoopConfig)
    arm: ArmConfig = field(default_factory=ArmConfig)
    ik: IKConfig = field(default_factory=IKConfig)
    timing: TimingConfig = field(default_factory=TimingConfig)

    def centre(self, pose: np.ndarray) -> np.ndarray:
        """``(3,)`` the object's centre at a tracked pose, by the controller's model."""
        return self.model_scene.object_center_at(pose)


def execute_closed(
    scene: Scene,
    controller: PushController,
    plan: CandidatePlan,
    traj: JointTrajectory,
    u_world,
    config: ExecuteConfig,
    tracker: PoseTracker,
    plan_placement: ObjectPlacement,
    placement: ObjectPlacement | None = None,
    data: mujoco.MjData | None = None,
    target_xy: np.ndarray | None = None,
    recorder=None,
) -> ExecutionResult:
    """Run ``plan`` (timed as ``traj``) in ``scene`` with the feedback push.

    ``plan_placement``: where the plan assumed the object (the planned contact geometry);
    ``placement``: reset the world with the object there (default ``plan_placement``),
    or continue ``data``'s state; ``target_xy (2,)``: the goal of the object's centre
    (default the tracked start + the push distance along ``u_world``); the verdict is
    judged against the true start + the push distance, as for an open-loop push. The
    result's ``loop`` says how the push ended (``STOPS``) and what the tracker saw.
    """
    wall0 = time.perf_counter()
    c, cfg = controller.loop, config
    c.validate()
    u = table_direction(u_world)
    model = scene.model
    dt = model.opt.timestep
    if data is None:
        data = mujoco.MjData(model)
        start = placement or plan_placement
        reset_arm_scene(scene, data, traj.arm[0], traj.hand[0], start.qpos())
    else:
        lo, hi = scene.ctrl_range[:, 0], scene.ctrl_range[:, 1]
        data.ctrl[scene.finger_ctrl] = np.clip(traj.hand[0], lo, hi)
    stream = TrackedWorld(scene, data, tracker)
    t_begin = stream.t_begin
    start_pose = stream.object_pose()
    c0, q0 = data.xipos[scene.object_body].copy(), start_pose[3:].copy()
    truth_target = c0 + cfg.push_distance * u
    base = get_state(model, data, ACTUATORS)

    # 1. the plan up to the push, open loop
    push = traj.phase("push")
    if push is None:
        raise ConfigError("the trajectory has no push phase")
    t_push0 = float(traj.times[push[0]])
    n_pre = int(round(t_push0 / dt))
    pre = np.repeat(base[None], n_pre, axis=0)
    pre[:, scene.arm_ctrl] = traj.arm_targets((np.arange(n_pre) + 1) * dt)
    ok = stream.step(pre)
    q_cmd = traj.arm[push[0]].copy()
    info: dict = {"stop": "" if ok else "numerical", "ticks": 0}
    if tracker.latest(stream.now) is None:
        raise ConfigError("the tracker delivered no frame before the push; slow its latency")
    seen_start = tracker.at_rest(stream.now, c.rest_frames)
    c_start = controller.centre(seen_start)[:2]
    yaw_start = _yaw(seen_start)
    goal = c_start + cfg.push_distance * u[:2] if target_xy is None else np.asarray(target_xy)
    goal = np.asarray(goal, dtype=np.float64)[:2]

    # 2. the push with feedback
    T_pre = plan.T_world_palm
    p_cmd = T_pre[:3, 3].copy()
    theta_u = math.atan2(u[1], u[0])
    n_u = np.array([-u[1], u[0]])
    c_plan = controller.centre(plan_placement.qpos())[:2]
    l0 = float(n_u @ (c_plan - p_cmd[:2]))  # the planned object-centre offset across the push
    ik = thread_ik(controller.arm, controller.ik)
    n_tick = max(1, int(round(1.0 / (c.control_hz * dt))))
    dt_c = n_tick * dt
    v_push = controller.timing.push_speed
    steer = 0.0
    v_cmd = np.zeros(2)
    travel, offset, lost_for = 0.0, 0.0, 0.0
    history: list[tuple[float, np.ndarray]] = []  # (travel, tracked centre) per tick
    max_steer = max_lateral = 0.0
    t_push_start = stream.now - t_begin
    max_ticks = int(math.ceil((cfg.push_distance + c.extra_travel) / (v_push * dt_c))) + 20
    while ok and info["ticks"] < max_ticks:
        frame = tracker.latest(stream.now)
        seen_c = controller.centre(frame.pose)[:2]
        if tilt_deg(frame.pose[3:]) > c.abort_tilt_deg:
            info["stop"] = "tilt"
            break
        w = np.array([math.cos(theta_u + steer), math.sin(theta_u + steer)])
        q_meas = data.qpos[scene.arm_qpos].copy()  # proprioception
        lag = max(0.0, float(w @ (p_cmd[:2] - ik.palm_pose(q_meas)[:2, 3])))
        ahead = float(v_cmd @ w) * (stream.now - frame.time) + lag  # still to come
        if float(w @ (goal - seen_c)) - ahead <= c.stop_remaining:
            info["stop"] = "reached"
            break
        if travel >= cfg.push_distance + c.extra_travel:
            info["stop"] = "max_travel"
            break
        history.append((travel, seen_c))
        back = [h for h in history if h[0] <= travel - v_push * c.stall_time]
        if back and np.linalg.norm(seen_c - back[-1][1]) < c.stall_distance:
            info["stop"] = "stalled"
            break
        to_goal = goal - seen_c
        if np.linalg.norm(to_goal) > c.freeze_distance:
            want = wrap_angle(math.atan2(to_goal[1], to_goal[0]) - theta_u)
            lim = math.radians(c.max_steer_deg)
            want = float(np.clip(want, -lim, lim))
            rate = math.radians(c.max_steer_rate_deg) * dt_c
            steer += float(np.clip(want - steer, -rate, rate))
        w = np.array([math.cos(theta_u + steer), math.sin(theta_u + steer)])
        n_w = np.array([-w[1], w[0]])
        turn = wrap_angle(_yaw(frame.pose) - yaw_start)
        err = float(n_w @ (seen_c - p_cmd[:2])) - l0 + c.yaw_lateral_gain * turn
        lost_for = lost_for + dt_c if abs(err) > c.lost_lateral else 0.0
        if lost_for >= 3 * dt_c:
            info["stop"] = "lost"
            break
        v_lat = float(np.clip(c.lateral_gain * err, -c.max_lateral_speed, c.max_lateral_speed))
        if abs(offset + v_lat * dt_c) > c.max_offset:
            v_lat = 0.0
        v_want = v_push * w + v_lat * n_w
        dv = v_want - v_cmd
        norm = float(np.linalg.norm(dv))
        if norm > c.max_accel * dt_c:
            dv *= c.max_accel * dt_c / norm
        v_cmd = v_cmd + dv
        p_cmd[:2] += v_cmd * dt_c
        travel += float(v_cmd @ w) * dt_c
        offset += float(v_cmd @ n_w) * dt_c
        max_steer, max_lateral = max(max_steer, abs(steer)), max(max_lateral, abs(offset))
        T_cmd = np.eye(4)
        T_cmd[:3, :3] = ObjectPlacement(yaw=steer).rotation() @ T_pre[:3, :3]
        T_cmd[:3, 3] = p_cmd
        q_new, solved = ik.solve_path(T_cmd[None], q_meas)
        if not solved:
            info["stop"] = "ik"
            break
        ok = stream.step(arm_controls(base, scene, q_cmd, q_new[-1], n_tick))
        q_cmd = q_new[-1]
        info["ticks"] += 1
    if not info["stop"]:
        info["stop"] = "max_travel"
    t_push_end = stream.now - t_begin

    # 3. hold, then retract along the final heading and up
    n_hold = int(round(controller.timing.hold_time / dt))
    if ok:
        ok = stream.step(arm_controls(base, scene, q_cmd, q_cmd, n_hold))
    t_hold_end = stream.now - t_begin - dt / 2
    rest = tracker.frames_between(stream.now - controller.timing.hold_time / 2, stream.now)
    seen_end = mean_pose(rest) if rest else tracker.latest(stream.now).pose
    seen_end_c = controller.centre(seen_end)[:2]
    settled = cfg.stop_early and (
        info["stop"] in ABORTS
        or judge_pose(scene, stream.object_pose(), c0, q0, truth_target, cfg)[0] != "ok"
    )  # a ranking roll-out that already lost skips the retract
    if ok and not settled:
        retract = _retract(ik, T_cmd if info["ticks"] else T_pre, steer, theta_u, q_cmd, c)
        if len(retract):
            arm = free_segment(np.vstack([q_cmd[None], retract]), controller.timing)
            t_arm = (np.arange(len(arm)) + 1) * controller.timing.dt
            n_ret = int(round(t_arm[-1] / dt))
            ctrl = np.repeat(base[None], n_ret, axis=0)
            t = (np.arange(n_ret) + 1) * dt
            ctrl[:, scene.arm_ctrl] = np.stack(
                [np.interp(t, np.r_[0.0, t_arm], np.r_[q_cmd[j], arm[:, j]]) for j in range(7)],
                axis=1,
            )
            stream.step(ctrl)
    info.update(
        travel=round(travel, 4),
        max_steer_deg=round(math.degrees(max_steer), 2),
        max_lateral=round(max_lateral, 4),
        target_xy=[round(float(v), 5) for v in goal],
        tracked_start_xy=[round(float(v), 5) for v in c_start],
        tracked_start_pose=[round(float(v), 6) for v in seen_start],
        tracked_final_xy=[round(float(v), 5) for v in seen_end_c],
        tracked_distance=round(float(np.linalg.norm(seen_end_c - goal)), 4),
        tracked_tilt_deg=round(tilt_deg(seen_end[3:]), 2),
        tracked_final_pose=[round(float(v), 6) for v in seen_end],
    )
    return judge_run(
        scene, data, stream.recorded(), ((t_push_start, t_push_end), t_hold_end),
        (start_pose, c0, q0, truth_target), cfg, recorder=recorder, t_begin=t_begin,
        wall_start=wall0, loop=info,
    )  # fmt: skip


def _retract(ik: ArmIK, T_end, steer: float, theta_u: float, q_end, c: LoopConfig):
    """Joint waypoints ``(K, 7)`` backing off along the final heading and lifting (empty
    when the IK cannot follow: the palm then holds where it ended)."""
    from dexnoma.planning.plan import palm_line

    w = np.array([math.cos(theta_u + steer), math.sin(theta_u + steer), 0.0])
    back = palm_line(T_end, -c.retract_back * w, 0.01)
    up = palm_line(back[-1], np.array([0.0, 0.0, c.retract_up]), 0.01)
    path, ok = ik.solve_path(np.concatenate([back, up]), q_end)
    return path if ok else np.zeros((0, 7))


def loop_requirements(loop: LoopConfig, timing: TimingConfig, execution: dict | None) -> dict:
    """What ``plan.json`` tells a robot stack that runs the same loop: the pose stream it
    needs, the controller's parameters, and which samples the controller replaces."""
    t = loop.tracker
    return {
        "controller": "dexnoma.planning.closed_loop (module docstring)",
        "replaces_phases": ["push", "hold", "retract"],
        "pose_stream": {
            "what": "the object's pose [x, y, z, qw, qx, qy, qz] (its object frame: "
            "origin at the bounding-box centre in x, y, on the table at z = 0)",
            "frame": "world (the table frame of this file; T_world_base places the robot)",
            "rate_hz": t.rate_hz,
            "latency_s": t.latency_s,
            "noise_assumed": {
                "position_m": t.position_noise,
                "yaw_deg": t.yaw_noise_deg,
                "tilt_deg": t.tilt_noise_deg,
            },
        },
        "proprioception": "the arm's measured joint angles at every control tick",
        "parameters": loop.to_dict(),
        "push_speed": timing.push_speed,
        "hold_time": timing.hold_time,
        "target_xy": None if not execution else (execution.get("loop") or {}).get("target_xy"),
    }


def controller_for(job, loop: LoopConfig) -> PushController:
    """The feedback push's controller for a ``PushJob``: its object model the job's
    (planning) scene, its arm, IK and timing the job's."""
    c = job.config
    return PushController(job.scene, loop, c.arm, c.plan.ik, c.timing)


def feedback_executor(
    controller: PushController,
    tracker_fn: Callable[[], PoseTracker],
    plan_placement: ObjectPlacement,
    target_xy: np.ndarray | None = None,
):
    """A ``planning.push.Executor`` that runs the feedback push: each run observes
    through ``tracker_fn()`` (a fresh stream of one seed for ranking roll-outs, so every
    candidate meets the same draw; the episode's own stream for an execution)."""

    def run(scene, plan, traj, placement, config, data=None, recorder=None):
        return execute_closed(
            scene, controller, plan, traj, plan.u_world, config, tracker_fn(), plan_placement,
            placement=placement, data=data, target_xy=target_xy, recorder=recorder,
        )  # fmt: skip

    return run
