"""The feedback push: it corrects a drift the open-loop push cannot, sees the object only
through its tracker, aborts when the tracked object tilts, and is deterministic."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from dexnoma.control.feedback import LoopConfig, PushController, execute_closed
from dexnoma.control.tracker import PoseTracker, TrackerConfig
from dexnoma.planning.execute import ExecuteConfig, execute
from dexnoma.planning.world import ObjectPlacement

U = np.array([1.0, 0.0, 0.0])
EXACT = TrackerConfig(position_noise=0.0, yaw_noise_deg=0.0, tilt_noise_deg=0.0)


@pytest.fixture(scope="module")
def box_plan(push_job, spatula):
    plan = push_job.plan_all(spatula(U[:2])[None], U, ObjectPlacement())[0]
    assert plan.feasible, plan.reason
    return plan, push_job.timed(plan)


def _closed(job, plan, traj, tracker, actual, loop=None, **kw):
    controller = PushController(job.scene, loop or LoopConfig())
    return execute_closed(job.scene, controller, plan, traj, U, ExecuteConfig(), tracker,
                          ObjectPlacement(), placement=actual, **kw)  # fmt: skip


def test_feedback_keeps_the_box_on_its_line_where_the_open_loop_push_drifts(push_job, box_plan):
    plan, traj = box_plan
    actual = ObjectPlacement(0.01, -0.02, math.radians(10.0))  # 2 cm across, turned 10°
    blind = execute(push_job.scene, traj, actual, U, ExecuteConfig())
    assert not blind.success and blind.distance_to_target > 0.04  # it pushes off a corner
    seen = _closed(push_job, plan, traj, PoseTracker(TrackerConfig(), 1), actual)
    assert seen.success, seen.reason
    assert seen.distance_to_target < 0.015 and seen.rotation_deg < 15.0
    assert seen.loop["stop"] == "reached" and seen.loop["max_lateral"] > 0.01
    assert seen.loop["tracked_distance"] < 0.015


def test_the_loop_sees_the_object_only_through_its_tracker(push_job, box_plan):
    plan, traj = box_plan
    goal = np.array([0.2, 0.0])
    finals = {}
    for bias in ((0.0, 0.0), (0.015, 0.0), (0.0, 0.01)):
        tracker = PoseTracker(replace(EXACT, bias_xy=bias), 0)
        r = _closed(push_job, plan, traj, tracker, ObjectPlacement(), target_xy=goal)
        finals[bias] = push_job.scene.object_center_at(r.final_object_pose)[:2]
        assert r.loop["tracked_distance"] < 0.006  # it believes it reached the goal
    base = finals[(0.0, 0.0)]
    assert np.linalg.norm(base - goal) < 0.006
    # a biased tracker moves the true end by minus that bias
    assert finals[(0.015, 0.0)] - base == pytest.approx([-0.015, 0.0], abs=0.005)
    assert finals[(0.0, 0.01)] - base == pytest.approx([0.0, -0.01], abs=0.005)


def test_a_tracked_tilt_aborts_the_push_and_says_so(push_job, box_plan):
    plan, traj = box_plan
    noisy_tilt = replace(EXACT, tilt_noise_deg=3.0)
    r = _closed(push_job, plan, traj, PoseTracker(noisy_tilt, 2), ObjectPlacement(),
                loop=LoopConfig(abort_tilt_deg=1.0))  # fmt: skip
    assert r.loop["stop"] == "tilt"
    assert r.loop["travel"] < 0.05 and not r.success


def test_the_same_tracker_seed_gives_the_same_push(push_job, box_plan):
    plan, traj = box_plan
    actual = ObjectPlacement(0.005, 0.01, math.radians(-5.0))
    a, b = (
        _closed(push_job, plan, traj, PoseTracker(TrackerConfig(), 4), actual) for _ in range(2)
    )
    assert np.array_equal(a.final_object_pose, b.final_object_pose)
    assert a.loop == b.loop
    c = _closed(push_job, plan, traj, PoseTracker(TrackerConfig(), 5), actual)
    assert c.loop["tracked_final_pose"] != a.loop["tracked_final_pose"]
