"""A push episode with recovery: when a push ends short of the goal, look and push again.

    result = run_episode(job, LoopConfig(), candidates_fn, world, planned, actual, u, tracker)
    result.success, result.reason, len(result.pushes)

Before the first push the arm waits at home while the tracker looks; the first push is
planned (or a shared plan re-targeted) for the tracked placement along ``u_world``; its
goal is the tracked start plus the push distance. After
each push the arm has retracted and the object is at rest: the episode observes it
through the tracker only (``settle_frames`` frames averaged), and

- ends with success when the tracked centre is within ``accept_distance`` of the goal;
- ends when the tracked object has toppled (its tilt past the topple bound: no push
  stands it up) or turned past the rotation bound from its tracked start (pushing the
  centre cannot turn it back), or when a push hit something (the safety stop);
- otherwise re-poses the perceived mesh at the tracked pose, asks ``candidates_fn`` for
  fresh poses along the line to the goal, and samples, plans (from where the arm is),
  ranks and executes a new push, up to ``max_pushes`` pushes or until ``sim_time_budget``
  seconds of simulated time have passed (a budget in work, not in wall-clock seconds).

The verdict is the paper's, in the true world, against the object's true start: the
centre within the success distance of the true start plus the push distance, turned at
most the rotation bound, not toppled, no safety stop. ``reason`` names how it ended.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from functools import partial

import mujoco
import numpy as np

from dexnoma.control.feedback import LoopConfig, controller_for, feedback_executor, wrap_angle
from dexnoma.control.tracker import PoseTracker
from dexnoma.errors import ConfigError
from dexnoma.planning.execute import ExecutionResult, judge_pose, reset_arm_scene
from dexnoma.planning.push import PushJob, PushOutcome
from dexnoma.planning.world import ObjectPlacement, table_direction
from dexnoma.sim.scene import Scene
from dexnoma.sim.trial import quat_angle_deg, tilt_deg


@dataclass(frozen=True)
class EpisodeConfig:
    """Pushes per episode, when the goal counts as reached by the tracker (m), the
    shortest re-push (m) and the frames averaged at rest."""

    max_pushes: int = 3
    accept_distance: float = 0.025
    min_push: float = 0.04
    settle_frames: int = 8
    look_time: float = 0.3  # s the arm waits at home while the tracker looks, first
    retarget_xy: float = 0.002  # m: a shared first plan is re-planned beyond this offset
    retarget_yaw_deg: float = 1.0
    retarget_tries: int = 8  # candidates re-planned, best ranked first
    sim_time_budget: float | None = None  # s of simulated time after which no push starts

    def validate(self) -> None:
        if isinstance(self.max_pushes, bool) or not isinstance(self.max_pushes, int):
            raise ConfigError(f"--max-pushes must be an integer, got {self.max_pushes!r}")
        if self.max_pushes < 1:
            raise ConfigError(f"--max-pushes must be >= 1, got {self.max_pushes}")
        if self.sim_time_budget is not None and not self.sim_time_budget > 0:
            raise ConfigError(f"--time-budget must be > 0 s, got {self.sim_time_budget}")

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class EpisodeResult:
    """Each push's outcome, the verdict against the true start, what the tracker saw."""

    outcomes: list[PushOutcome] = field(default_factory=list)
    success: bool = False
    reason: str = ""
    end: str = ""  # why the episode stopped: reached, toppled, rotated, collision, ...
    distance_to_target: float = float("nan")
    rotation_deg: float = float("nan")
    tilt_deg: float = float("nan")
    tracked_distance: float = float("nan")
    goal_xy: np.ndarray = field(default_factory=lambda: np.full(2, np.nan))
    collisions: list[str] = field(default_factory=list)
    sim_time: float = 0.0
    seconds: float = 0.0

    @property
    def pushes(self) -> list[ExecutionResult]:
        return [o.execution for o in self.outcomes if o.execution is not None]

    def summary(self) -> dict:
        return {
            "success": self.success,
            "reason": self.reason,
            "end": self.end,
            "num_pushes": len(self.pushes),
            "distance_to_target": round(self.distance_to_target, 4),
            "tracked_distance_to_target": round(self.tracked_distance, 4),
            "rotation_deg": round(self.rotation_deg, 2),
            "tilt_deg": round(self.tilt_deg, 2),
            "collisions": self.collisions,
            "sim_time": round(self.sim_time, 3),
            "seconds": round(self.seconds, 3),
            "pushes": [
                {
                    "reason": r.reason,
                    "distance_to_target": round(r.distance_to_target, 4),
                    **(r.loop or {}),
                }  # fmt: skip
                for r in self.pushes
            ],
        }


CandidatesFn = Callable[[ObjectPlacement, np.ndarray, int], np.ndarray]


def run_episode(
    job: PushJob,
    loop: LoopConfig,
    candidates_fn: CandidatesFn,
    world: Scene,
    planned: ObjectPlacement,
    actual: ObjectPlacement,
    u_world,
    tracker: PoseTracker,
    config: EpisodeConfig | None = None,
    first: PushOutcome | None = None,
    candidates: np.ndarray | None = None,
    recorder=None,
) -> EpisodeResult:
    """Push the object standing at ``actual`` in ``world`` (the executing scene) along
    ``u_world`` by the job's push distance, with recovery pushes.

    Every push, and every ranking roll-out, runs the feedback push with ``loop``'s
    controller (``control/feedback.py``); a ranking's roll-outs share one tracker draw
    (the seed of that push's job config), the executions the episode's ``tracker``. The
    arm first waits
    at home for ``look_time`` while the tracker looks. ``first``: the first push's plans
    and choice, made already for the object at ``planned`` (the evaluation shares them
    between methods, ``candidates`` being their poses): they are re-targeted to the
    tracked placement (``_retarget``); else ``candidates`` (or ``candidates_fn(placement,
    u_obj, 0)``) are planned and ranked for the tracked placement. The job's config is
    restored afterwards.
    """
    cfg = EpisodeConfig() if config is None else config
    cfg.validate()
    loop.validate()
    controller = controller_for(job, loop)
    t0 = time.perf_counter()
    u = table_direction(u_world)
    base = job.config
    ex = base.execute
    data = mujoco.MjData(world.model)
    o = world.object_qpos
    q_home = np.asarray(base.arm.home, dtype=np.float64)
    hand = np.zeros(len(world.finger_qpos))
    if first is not None and first.chosen is not None:
        hand = first.plans[first.chosen].q_hand
    reset_arm_scene(world, data, q_home, hand, actual.qpos())
    true_start = data.qpos[o : o + 7].copy()
    c0 = data.xipos[world.object_body].copy()
    truth_target = c0 + ex.push_distance * u
    result = EpisodeResult()
    goal = seen_start = None
    try:
        look(world, data, tracker, cfg.look_time)  # the arm waits at home: look first
        for k in range(cfg.max_pushes):
            if k and cfg.sim_time_budget is not None and data.time >= cfg.sim_time_budget:
                result.end = "time_budget"
                break
            seen = tracker.at_rest(float(data.time), cfg.settle_frames)
            placement = ObjectPlacement.from_qpos(seen)
            if k == 0:
                u_k, distance = u, ex.push_distance
            else:
                to_goal = goal - job.scene.object_center_at(seen)[:2]
                distance = max(float(np.linalg.norm(to_goal)), cfg.min_push)
                u_k = np.array([*(to_goal / max(np.linalg.norm(to_goal), 1e-9)), 0.0])
            q_arm = data.qpos[world.arm_qpos].copy()
            job.set_config(replace(base.with_push_distance(distance), seed=base.seed + 7919 * k))
            if k == 0 and first is not None:
                outcome = _retarget(job, first, candidates, planned, placement, u, q_arm, cfg)
            else:
                cands = candidates if k == 0 else None
                if cands is None:
                    cands = candidates_fn(placement, placement.direction_to_object(u_k), k)
                ranking = feedback_executor(
                    controller, partial(PoseTracker, loop.tracker, job.config.seed), placement
                )
                outcome = job.decide(cands, u_k, placement, q_start=q_arm, executor=ranking)
            executor = feedback_executor(
                controller, lambda: tracker, job.planner.placement, target_xy=goal
            )
            outcome = job.execute_chosen(
                outcome, placement, data=data, recorder=recorder, scene=world, executor=executor
            )
            result.outcomes.append(outcome)
            r = outcome.execution
            if r is None:
                result.end = "no_feasible_pose"
                break
            if goal is None:
                goal = np.asarray(r.loop["target_xy"], dtype=np.float64)
                seen_start = np.asarray(r.loop["tracked_start_pose"], dtype=np.float64)
            if r.reason == "collision" or r.reason.startswith("numerical"):
                result.end = r.reason  # the safety stop ends the episode
                break
            seen = tracker.at_rest(float(data.time), cfg.settle_frames)
            seen_c = job.scene.object_center_at(seen)[:2]
            result.tracked_distance = float(np.linalg.norm(seen_c - goal))
            if tilt_deg(seen[3:]) > ex.topple_tilt_deg:
                result.end = "toppled"
                break
            if quat_angle_deg(seen_start[3:], seen[3:]) > ex.max_rotation_deg:
                result.end = "rotated"
                break
            if result.tracked_distance <= cfg.accept_distance:
                result.end = "reached"
                break
        else:
            result.end = "max_pushes"
    finally:
        job.set_config(base)
    final = data.qpos[o : o + 7].copy()
    reason, dist, rot, tilt, _ = judge_pose(world, final, c0, true_start[3:], truth_target, ex)
    collisions = sorted({c for r in result.pushes for c in r.collisions})
    if not result.pushes:
        reason = "infeasible"
    elif result.end == "collision" or result.end.startswith("numerical"):
        reason = result.end
    elif not math.isfinite(dist):
        reason = "numerical_nan"
    result.success = reason == "ok"
    result.reason = reason
    result.distance_to_target, result.rotation_deg, result.tilt_deg = dist, rot, tilt
    result.goal_xy = np.full(2, np.nan) if goal is None else goal
    result.collisions = collisions
    result.sim_time = float(data.time)
    result.seconds = time.perf_counter() - t0
    return result


def look(world: Scene, data: mujoco.MjData, tracker: PoseTracker, seconds: float) -> None:
    """Hold the arm and hand where they are for ``seconds`` while the tracker looks."""
    from dexnoma.control.stream import TrackedWorld
    from dexnoma.sim.rollouts import ACTUATORS, get_state

    n = max(1, int(round(seconds / world.model.opt.timestep)))
    hold = get_state(world.model, data, ACTUATORS)
    TrackedWorld(world, data, tracker).step(np.repeat(hold[None], n, axis=0))


def _retarget(job, first: PushOutcome, candidates, planned, seen, u, q_arm, cfg: EpisodeConfig):
    """The shared first choice, re-planned for where the tracker sees the object.

    Within ``retarget_xy`` / ``retarget_yaw_deg`` of ``planned`` the shared plans stand.
    Beyond, the chosen candidate is planned again at ``seen`` (its pose in the object
    frame moves with the object), then, if that fails, the other feasible ones in their
    ranked order (at most ``retarget_tries``); if none plans, the shared plan stands."""
    job.planner.set_placement(planned)
    near = (
        math.hypot(seen.x - planned.x, seen.y - planned.y) <= cfg.retarget_xy
        and abs(math.degrees(wrap_angle(seen.yaw - planned.yaw))) <= cfg.retarget_yaw_deg
    )
    if first.chosen is None or near or candidates is None:
        return first
    feasible = [i for i, p in enumerate(first.plans) if p.feasible and i != first.chosen]
    ranked = sorted(feasible, key=lambda i: (not np.isfinite(first.scores[i]), first.scores[i]))
    job.planner.set_placement(seen)
    for i in [first.chosen, *ranked][: cfg.retarget_tries]:
        plan = job.planner.plan(candidates[i], u, q_start=q_arm, seed=job.config.seed)
        if plan.feasible:
            plans = list(first.plans)
            plans[i] = plan
            return replace(first, plans=plans, chosen=i)
    job.planner.set_placement(planned)
    return first
