"""Multi-step pushes around obstacles: an RRT* path on the table, then one push per leg.

    path = plan_table_path(start_xy, goal_xy, obstacles_xy, MultiStepConfig())   # (K, 2)
    result = run_multistep(job, candidates_fn, start, goal_xy, obstacles_xy, config)

The global path is planned with OMPL's RRT* in the plane (the workspace rectangle); a
point is free when it is farther than ``obstacle_radius + object_radius`` from every
obstacle centre (obstacles are discs, 20 cm radius in the paper). Legs longer than
``max_push`` are split. Each push re-reads the object's pose from the simulation, aims at
the next waypoint from where the object really is, asks ``candidates_fn(placement, u_obj,
step)`` for fresh hand poses in the object frame, and plans, ranks and executes them with
the ``PushJob`` (the approach starts where the arm is; the previous push ends lifted). An
object that has toppled (tilted past the topple bound) ends the run: no push stands it up.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field

import mujoco
import numpy as np

from dexnoma.errors import ConfigError
from dexnoma.planning.execute import reset_arm_scene
from dexnoma.planning.push import PushJob, PushOutcome
from dexnoma.planning.world import ObjectPlacement
from dexnoma.sim.trial import tilt_deg


@dataclass(frozen=True)
class MultiStepConfig:
    """Distances in m, times in s. The table path is a function of ``seed`` and the
    query: OMPL is seeded per query and stopped after ``rrt_checks`` validity checks."""

    obstacle_radius: float = 0.2
    object_radius: float = 0.05
    max_push: float = 0.2
    min_push: float = 0.04
    goal_tolerance: float = 0.05
    max_pushes: int = 8
    rrt_checks: int = 50000  # RRT*'s work budget: validity checks (it improves until spent)
    simplify_checks: int = 20000
    time_cap: float = 10.0  # safety net per stage (s), never the budget
    seed: int = 0

    def to_dict(self) -> dict:
        return asdict(self)


def _free(xy: np.ndarray, obstacles: np.ndarray, clearance: float) -> bool:
    if not len(obstacles):
        return True
    return bool((np.linalg.norm(obstacles - xy, axis=1) > clearance).all())


def plan_table_path(
    start: np.ndarray,
    goal: np.ndarray,
    obstacles: np.ndarray,
    config: MultiStepConfig,
    bounds: tuple[float, float],
) -> np.ndarray | None:
    """RRT* path ``(K, 2)`` from ``start`` to ``goal`` avoiding the discs, or ``None``.

    ``bounds``: half-extents (x, y) of the workspace rectangle centred at the origin.
    """
    return _table_path(start, goal, obstacles, config, bounds)[0]


def _table_path(start, goal, obstacles, config: MultiStepConfig, bounds):
    """``plan_table_path``'s path and whether its search hit the safety-net time cap."""
    from dexnoma.planning.ompl_query import query_seed, solve_query

    start, goal = np.asarray(start, float)[:2], np.asarray(goal, float)[:2]
    obstacles = np.asarray(obstacles, float).reshape(-1, 2)
    clearance = config.obstacle_radius + config.object_radius
    for name, p in (("start", start), ("goal", goal)):
        if not _free(p, obstacles, clearance):
            raise ConfigError(f"the {name} {p.tolist()} is inside an obstacle; move it")
        if (np.abs(p) > np.asarray(bounds)).any():
            raise ConfigError(f"the {name} {p.tolist()} is outside the workspace ±{bounds} m")
    half = np.asarray(bounds, float)
    result = solve_query(
        -half, half, start, goal, lambda xy: _free(xy, obstacles, clearance),
        query_seed(config.seed, start, goal, obstacles, clearance),
        planner="RRTstar", resolution=0.002, max_checks=config.rrt_checks,
        simplify_checks=config.simplify_checks, time_cap=config.time_cap,
    )  # fmt: skip
    if result.path is None:
        return None, result.time_capped
    return split_path(result.path, config.max_push), result.time_capped


def split_path(path: np.ndarray, max_len: float) -> np.ndarray:
    """Insert points so that no leg of ``path (K, 2)`` is longer than ``max_len``."""
    out = [path[0]]
    for a, b in zip(path[:-1], path[1:], strict=True):
        n = max(1, int(np.ceil(np.linalg.norm(b - a) / max_len - 1e-9)))
        out.extend(a + (b - a) * (k / n) for k in range(1, n + 1))
    return np.array(out)


@dataclass
class MultiStepResult:
    """The path, each push's outcome, and whether the object reached the goal."""

    path: np.ndarray
    pushes: list[PushOutcome] = field(default_factory=list)
    positions: list[np.ndarray] = field(default_factory=list)
    reached: bool = False
    reason: str = ""
    path_time_capped: bool = False  # the table path's search hit its safety-net time cap
    final_distance: float = float("nan")  # the true distance to the goal (m)
    observed_final_distance: float = float("nan")  # what the planner saw at the end (m)
    seconds: float = 0.0

    def summary(self) -> dict:
        return {
            "success": self.reached,
            "reason": self.reason,
            "num_pushes": len(self.pushes),
            "final_distance_to_goal": round(self.final_distance, 4),
            "observed_final_distance_to_goal": round(self.observed_final_distance, 4),
            "path": np.round(self.path, 4).tolist(),
            "path_time_capped": self.path_time_capped,
            "object_positions": [np.round(p, 4).tolist() for p in self.positions],
            "pushes": [p.summary() for p in self.pushes],
            "seconds": round(self.seconds, 3),
        }


CandidatesFn = Callable[[ObjectPlacement, np.ndarray, int], np.ndarray]


Observe = Callable[[mujoco.MjData], np.ndarray]
ExecutorFor = Callable[[ObjectPlacement, np.ndarray], tuple]


def true_pose(scene) -> Observe:
    """The object's pose ``(7,)`` read from the simulation (the planning world's own)."""
    o = scene.object_qpos
    return lambda data: data.qpos[o : o + 7].copy()


def run_multistep(
    job: PushJob,
    candidates_fn: CandidatesFn,
    start: ObjectPlacement,
    goal: np.ndarray,
    obstacles: np.ndarray,
    config: MultiStepConfig | None = None,
    recorder=None,
    world=None,
    observe: Observe | None = None,
    executors: ExecutorFor | None = None,
    data: mujoco.MjData | None = None,
) -> MultiStepResult:
    """Push the object from ``start`` to ``goal (2,)`` around ``obstacles (M, 2)``.

    ``world``: the executing scene (default the job's); ``observe(data)``: the object's
    pose as the planner sees it (default the simulation's, ``true_pose``);
    ``executors(placement, leg_target_xy)``: ``(ranking, execution)`` executors of a leg
    (default the open-loop replay); ``data``: a state of ``world`` to start from (the
    arm at home), instead of a reset. ``dexnoma.control.multistep`` passes a tracker and
    the feedback push."""
    config = MultiStepConfig() if config is None else config
    t0 = time.perf_counter()
    goal = np.asarray(goal, float)[:2]
    path, capped = _table_path(
        np.array([start.x, start.y]), goal, obstacles, config, job.config.arm.workspace
    )
    result = MultiStepResult(path=np.zeros((0, 2)) if path is None else path)
    result.path_time_capped = capped
    if path is None:
        result.reason = "no_path"
        return result
    scene = job.scene if world is None else world
    observe = true_pose(scene) if observe is None else observe
    if data is None:
        data = mujoco.MjData(scene.model)
        q_arm = np.asarray(job.config.arm.home, float)
        q_hand = np.clip(np.zeros(len(scene.finger_qpos)), *scene.ctrl_range.T)
        reset_arm_scene(scene, data, q_arm, q_hand, start.qpos())
    base_job_config = job.config
    waypoint = 1
    for step in range(config.max_pushes):
        obj = observe(data)
        xy = obj[:2]
        result.positions.append(xy.copy())
        if np.linalg.norm(goal - xy) <= config.goal_tolerance:
            break
        while waypoint < len(path) - 1 and np.linalg.norm(path[waypoint] - xy) < config.min_push:
            waypoint += 1
        delta = path[waypoint] - xy
        dist = float(np.clip(np.linalg.norm(delta), config.min_push, config.max_push))
        u = np.array([*(delta / max(np.linalg.norm(delta), 1e-9)), 0.0])
        placement = ObjectPlacement.from_qpos(obj)
        job.set_config(base_job_config.with_push_distance(dist))
        candidates = candidates_fn(placement, placement.direction_to_object(u), step)
        q_now = data.qpos[scene.arm_qpos].copy()
        ranking, execution = (
            (None, None) if executors is None else executors(placement, path[waypoint])
        )
        outcome = job.decide(candidates, u, placement, q_start=q_now, executor=ranking)
        outcome = job.execute_chosen(
            outcome, placement, data=data, recorder=recorder, scene=scene, executor=execution
        )
        result.pushes.append(outcome)
        if outcome.chosen is None:
            result.reason = "no_feasible_pose"
            break
        if outcome.execution is not None and outcome.execution.reason == "collision":
            result.reason = "collision"  # the robot's safety stop ends the run
            break
        seen = observe(data)
        if tilt_deg(seen[3:]) > job.config.execute.topple_tilt_deg:
            result.reason = "toppled"  # no push stands it up again
            break
        now = seen[:2]
        if waypoint < len(path) - 1 and np.linalg.norm(path[waypoint] - now) < config.min_push:
            waypoint += 1
    job.set_config(base_job_config)
    xy = observe(data)[:2]
    if not result.positions or np.any(result.positions[-1] != xy):
        result.positions.append(xy)
    true_xy = data.qpos[scene.object_qpos : scene.object_qpos + 2].copy()
    result.final_distance = float(np.linalg.norm(goal - true_xy))  # the verdict: the truth
    result.observed_final_distance = float(np.linalg.norm(goal - xy))
    stopped = result.reason in ("collision", "toppled")
    result.reached = result.final_distance <= config.goal_tolerance and not stopped
    if result.reached:
        result.reason = "ok"
    elif not result.reason:
        result.reason = "max_pushes"
    result.seconds = time.perf_counter() - t0
    return result
