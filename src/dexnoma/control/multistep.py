"""Multi-step pushes around obstacles, closed loop: the planner's object pose between
pushes comes from the tracker, and every leg is a feedback push aimed at its waypoint.

    result = run_multistep_closed(job, LoopConfig(), candidates_fn, actual, goal_xy,
                                  obstacles_xy, MultiStepConfig(), tracker, world)

The arm first waits at home while the tracker looks; the table path starts where the
tracker sees the object. Each leg is then planned for the tracked pose (the mean of the
last frames at rest), ranked by closed-loop roll-outs in the planning world (one tracker
draw per leg, the job's seed) and executed in ``world`` with the feedback push towards the
leg's waypoint. Whether the goal was reached is judged from the true final position
(``MultiStepResult.final_distance``); what the planner believed is beside it.
"""

from __future__ import annotations

from functools import partial

import mujoco
import numpy as np

from dexnoma.control.episode import look
from dexnoma.control.feedback import LoopConfig, controller_for, feedback_executor
from dexnoma.control.tracker import PoseTracker
from dexnoma.planning.execute import reset_arm_scene
from dexnoma.planning.multistep import MultiStepConfig, MultiStepResult, run_multistep
from dexnoma.planning.push import PushJob
from dexnoma.planning.world import ObjectPlacement


def run_multistep_closed(
    job: PushJob,
    loop: LoopConfig,
    candidates_fn,
    actual: ObjectPlacement,
    goal: np.ndarray,
    obstacles: np.ndarray,
    config: MultiStepConfig,
    tracker: PoseTracker,
    world=None,
    recorder=None,
    settle_frames: int = 8,
) -> MultiStepResult:
    """``run_multistep`` with the tracker and the feedback push (module docstring);
    ``actual``: where the object really is in ``world`` (default the job's scene)."""
    loop.validate()
    world = job.scene if world is None else world
    data = mujoco.MjData(world.model)
    home = np.asarray(job.config.arm.home, dtype=np.float64)
    reset_arm_scene(world, data, home, np.zeros(len(world.finger_qpos)), actual.qpos())
    look(world, data, tracker, 0.3)
    controller = controller_for(job, loop)

    def observe(d: mujoco.MjData) -> np.ndarray:
        return tracker.at_rest(float(d.time), settle_frames)

    def executors(placement: ObjectPlacement, target_xy: np.ndarray):
        ranking = feedback_executor(
            controller, partial(PoseTracker, loop.tracker, job.config.seed), placement
        )
        execution = feedback_executor(controller, lambda: tracker, placement, target_xy)
        return ranking, execution

    start = ObjectPlacement.from_qpos(observe(data))
    return run_multistep(
        job, candidates_fn, start, goal, obstacles, config, recorder, world=world,
        observe=observe, executors=executors, data=data,
    )  # fmt: skip
