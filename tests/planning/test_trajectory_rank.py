"""Timing, the plan file, execution and the Eq. 3 ranking."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from dexnoma.errors import ConfigError
from dexnoma.planning.trajectory import load_plan, save_plan
from dexnoma.planning.world import ObjectPlacement
from dexnoma.ranking.score import RankConfig, palm_direction_term, select


@pytest.fixture(scope="module")
def box_plan(push_job, spatula):
    u = np.array([1.0, 0.0, 0.0])
    plan = push_job.planner.plan(spatula(u), u)
    assert plan.feasible
    return plan, push_job.timed(plan)


def test_trajectory_is_timed_within_speed_limits(push_job, box_plan):
    plan, traj = box_plan
    dt = push_job.config.timing.dt
    np.testing.assert_allclose(np.diff(traj.times), dt)
    names = [p[0] for p in traj.phases]
    assert names == ["settle", "approach", "descend", "push", "hold", "retract"]
    assert traj.phases[0][1] == 0 and traj.phases[-1][2] == len(traj.times) - 1
    speed = np.abs(np.diff(traj.arm, axis=0)).max(axis=1) / dt
    assert speed.max() <= push_job.config.timing.max_joint_speed * 1.01
    # the push phase lasts distance / speed
    a, b = traj.phase("push")
    assert traj.times[b] - traj.times[a - 1] == pytest.approx(0.2 / 0.1, abs=dt)
    np.testing.assert_allclose(traj.arm[b], plan.push[-1])


def test_plan_file_round_trips(tmp_path, box_plan):
    _, traj = box_plan
    meta = {"direction_world": [1.0, 0.0, 0.0], "note": "test"}
    path = save_plan(tmp_path / "plan.json", traj, meta)
    back, meta_back = load_plan(path)
    np.testing.assert_array_equal(back.times, traj.times)
    np.testing.assert_array_equal(back.arm, traj.arm)
    np.testing.assert_array_equal(back.hand, traj.hand)
    assert back.phases == traj.phases and meta_back == meta
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(ConfigError, match="not a plan file"):
        load_plan(tmp_path / "bad.json")


def test_execution_pushes_the_box_to_the_target(push_job, box_plan):
    from dexnoma.planning.execute import execute

    plan, traj = box_plan
    res = execute(push_job.scene, traj, ObjectPlacement(), plan.u_world)
    assert res.success and res.reason == "ok"
    assert res.distance_to_target < 0.03 and res.rotation_deg < 10
    assert 0.15 < res.displacement < 0.25
    assert not res.collision and res.hand_object_contact_fraction > 0.5


@pytest.mark.parametrize(
    "placement, part",
    [
        (ObjectPlacement(), None),  # the planned push: success
        (ObjectPlacement(), "descend"),  # what the ranking rolls out
        (ObjectPlacement(y=0.15), "descend"),  # the box is elsewhere: not moved
        (ObjectPlacement(x=-0.06), None),  # the hand comes down on the box: collisions
    ],
)
def test_execution_agrees_with_the_per_step_loop(push_job, box_plan, placement, part):
    """Stepped in C (mujoco.rollout + contact sensors) = the former per-step loop."""
    from execute_reference import reference_execute

    from dexnoma.planning.execute import execute

    plan, traj = box_plan
    traj = traj if part is None else traj.starting_at(part)
    ref = reference_execute(push_job.scene, traj, placement, plan.u_world)
    new = execute(push_job.scene, traj, placement, plan.u_world)
    assert (new.success, new.reason, new.collisions) == (ref.success, ref.reason, ref.collisions)
    np.testing.assert_array_equal(new.final_object_pose, ref.final_object_pose)
    assert new.hand_object_contact_fraction == ref.hand_object_contact_fraction
    assert new.tracking_error_max == ref.tracking_error_max
    assert new.sim_time == pytest.approx(ref.sim_time, abs=1e-12)
    # the centre now comes from the recorded state (the loop read xipos one step earlier)
    assert new.distance_to_target == pytest.approx(ref.distance_to_target, abs=1e-4)
    assert new.rotation_deg == pytest.approx(ref.rotation_deg, abs=1e-6)


def test_execution_continues_a_state_like_stepping_on(push_job, box_plan):
    """With ``data`` given, the roll-out goes on from it, warm start included."""
    from execute_reference import reference_execute

    from dexnoma.planning.execute import execute, reset_arm_scene

    plan, traj = box_plan
    first, rest = traj.starting_at("descend"), traj.starting_at("hold")
    out = []
    for run in (reference_execute, execute):
        data = mujoco.MjData(push_job.scene.model)
        reset_arm_scene(push_job.scene, data, first.arm[0], first.hand[0], ObjectPlacement().qpos())
        run(push_job.scene, first, ObjectPlacement(), plan.u_world, data=data)
        out.append(run(push_job.scene, rest, ObjectPlacement(), plan.u_world, data=data))
        out.append(data.qpos.copy())
    np.testing.assert_array_equal(out[0].final_object_pose, out[2].final_object_pose)
    np.testing.assert_array_equal(out[1], out[3])


def test_score_is_eq3():
    cfg = RankConfig(alpha=10.0, beta=1.0, gamma=0.5, delta=0.0)
    terms = {"l_goal": 0.02, "l_coll": 1.0, "l_dir": -0.8, "l_fail": 1.0}
    assert cfg.score(terms) == pytest.approx(10 * 0.02 + 1.0 - 0.4)
    assert palm_direction_term(np.eye(4), np.array([1.0, 0, 0])) == pytest.approx(-1.0)
    assert palm_direction_term(np.eye(4), np.array([0.0, 1, 0])) == pytest.approx(0.0)
    assert select(np.array([0.5, -1.0, 0.2]), np.array([True, False, True])) == 2
    assert select(np.array([0.5]), np.array([False])) is None
    # a roll-out that blew up (NaN or infinite score) is never chosen
    assert select(np.array([np.nan, 0.5, -np.inf, 0.7]), np.ones(4, bool)) == 1
    assert select(np.array([np.nan, np.inf]), np.ones(2, bool)) is None


def test_l_fail_reads_the_push_verdict_under_a_safety_stop():
    """A stopped push that also toppled still fails Eq. 3's L_fail; one that would have
    succeeded does not (its collision is L_coll's)."""
    from types import SimpleNamespace

    from dexnoma.ranking.score import score_terms

    def result(reason, push_reason):
        return SimpleNamespace(
            distance_to_target=0.01, collision=True, reason=reason, push_reason=push_reason
        )

    u = np.array([1.0, 0.0, 0.0])
    toppled = score_terms(result("collision", "toppled"), np.eye(4), u)
    fine = score_terms(result("collision", "ok"), np.eye(4), u)
    assert toppled["l_fail"] == 1.0 and fine["l_fail"] == 0.0
    assert toppled["l_coll"] == fine["l_coll"] == 1.0


def test_ranking_orders_a_good_push_above_a_bad_one(push_job, spatula):
    u = np.array([1.0, 0.0, 0.0])
    good = spatula(u)
    bad = good.copy()
    bad[1] += 0.2  # the same hand 20 cm to the side: it sweeps past the box
    outcome = push_job.run(np.stack([bad, good]), u, ObjectPlacement())
    assert outcome.feasible.all()
    assert outcome.scores[1] < outcome.scores[0]
    assert outcome.chosen == 1 and outcome.execution.success
    assert outcome.terms[0]["l_goal"] > 0.15  # the box stayed where it was


def test_execution_video_records_frames_with_markers(tmp_path, push_job, box_plan):
    iio = pytest.importorskip("imageio.v3")
    from dexnoma.errors import ConfigError
    from dexnoma.planning.execute import execute
    from dexnoma.planning.trajectory import JointTrajectory
    from dexnoma.viz.arm_render import ExecutionVideo

    _, traj = box_plan
    short = JointTrajectory(traj.times[:16], traj.arm[:16], traj.hand[:16], [("settle", 0, 15)])
    try:
        video = ExecutionVideo(
            push_job.scene,
            np.zeros(3),
            np.array([1.0, 0, 0]),
            fps=20,
            discs=[(np.array([0.1, 0.0]), 0.05, (1, 0, 0, 0.5))],
        )
    except ConfigError as exc:  # no OpenGL context on this machine
        pytest.skip(str(exc))
    execute(push_job.scene, short, ObjectPlacement(), np.array([1.0, 0, 0]), recorder=video)
    path = video.save(tmp_path / "clip.mp4")
    frames = iio.imread(path)
    assert frames.shape[1:] == (480, 640, 3)
    assert 5 <= len(frames) <= 8  # 0.3 s at 20 fps
    # the red disc is drawn on the table: some clearly red pixels
    f = frames[0].astype(int)
    assert ((f[..., 0] > 120) & (f[..., 1] < 90) & (f[..., 2] < 90)).sum() > 50


def test_an_arm_driven_into_the_table_is_stopped_as_a_collision(push_job, box_plan):
    """The safety-stop rule: the same push with the shoulder pitched down, so that the
    hand drags on the table, fails with reason ``collision`` and keeps its own verdict in
    ``push_reason``; without the rule it is judged as before."""
    from dataclasses import replace

    from dexnoma.planning.execute import SAFETY_COLLISIONS, ExecuteConfig, execute

    plan, traj = box_plan
    clean = execute(push_job.scene, traj, ObjectPlacement(), plan.u_world)
    assert clean.success and clean.reason == clean.push_reason == "ok"
    a, b = traj.phase("push")
    arm = traj.arm.copy()
    arm[a:, 1] += np.linspace(0.0, 0.25, len(arm) - a)  # joint 2 pitches the hand down
    dragged = replace(traj, arm=arm)
    hit = execute(push_job.scene, dragged, ObjectPlacement(), plan.u_world)
    assert set(hit.collisions) & SAFETY_COLLISIONS
    assert hit.reason == "collision" and not hit.success
    blind = execute(
        push_job.scene, dragged, ObjectPlacement(), plan.u_world, ExecuteConfig(safety_stop=False)
    )
    assert blind.reason == blind.push_reason == hit.push_reason != "collision"
    assert blind.collisions == hit.collisions
