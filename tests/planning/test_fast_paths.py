"""The planner's fast paths give what the slow ones would: the checker's filtered model
gives the full model's verdicts, the straight approach is taken only when it is free,
damped-least-squares path tracking meets mink's tolerances, and an early-stopped ranking
roll-out is judged as the full one."""

from __future__ import annotations

from dataclasses import replace

import mujoco
import numpy as np

from dexnoma.planning.collision import CollisionChecker
from dexnoma.planning.world import ObjectPlacement


class _FullModelChecker(CollisionChecker):
    """The checker as it was: every contact of the physics model, filtered afterwards."""

    def __init__(self, scene, object_pose, tolerance=1e-3):
        super().__init__(scene, object_pose, tolerance)
        self.model = scene.model
        data = mujoco.MjData(scene.model)
        data.qpos[:] = self.data.qpos
        self.data = data


def test_the_filtered_checker_gives_the_full_models_verdicts(push_job):
    scene, ik = push_job.scene, push_job.planner.ik
    pose = ObjectPlacement().qpos()
    fast, full = CollisionChecker(scene, pose), _FullModelChecker(scene, pose)
    rng = np.random.default_rng(0)
    verdicts = []
    for k in range(300):
        q_hand = rng.uniform(0.0, 0.6, 16) if k % 2 else np.zeros(16)
        fast.set_hand(q_hand)
        full.set_hand(q_hand)
        q = ik.home + rng.normal(0.0, 0.6, 7)  # near home and down into the table
        q = np.clip(q, ik.lower, ik.upper)
        for limit in (None, 5e-3, np.inf):
            v = fast.collides(q, hand_object=limit)
            assert v == full.collides(q, hand_object=limit), (k, limit)
            verdicts.append(v)
    # the draws cover free and colliding configurations of several kinds
    kinds = {v for v in verdicts}
    assert None in kinds and len(kinds - {None}) >= 2
    # the object rests on the table: the full model always has contacts, the filtered not
    fast.collides(ik.home)
    full.collides(ik.home)
    assert fast.data.ncon == 0 < full.data.ncon


def test_a_free_straight_approach_skips_the_search_and_a_blocked_one_searches(push_job):
    from dexnoma.planning.motion import MotionConfig, plan_joint_motion
    from dexnoma.planning.ompl_query import straight_line_checks

    checker, ik = push_job.planner.checker, push_job.planner.ik
    checker.set_hand(np.zeros(16))
    goal = ik.home.copy()
    goal[0] += 0.8
    free = plan_joint_motion(checker, ik.home, goal, ik.lower, ik.upper, seed=1)
    line = straight_line_checks(ik.lower, ik.upper, ik.home, goal, MotionConfig().resolution)
    assert free.path is not None and len(free.path) == 2
    assert free.search_checks == len(line) and free.simplify_checks == 0
    np.testing.assert_allclose(line[-1], goal)
    # the palm 18 cm above the table, from behind the 12 cm box to in front of it: the
    # straight segment sweeps the fingers through the box, so OMPL searches around it
    T = ik.palm_pose(ik.home)
    ends = []
    for x in (-0.2, 0.2):
        T[:3, 3] = [x, 0.0, 0.18]
        q, ok = ik.solve(T)
        assert ok and checker.collides(q) is None
        ends.append(q)
    line = straight_line_checks(ik.lower, ik.upper, *ends, MotionConfig().resolution)
    assert "hand-object" in {checker.collides(q) for q in line}
    searched = plan_joint_motion(checker, *ends, ik.lower, ik.upper, seed=1)
    assert searched.path is not None and searched.search_checks > len(line)
    dense = np.vstack([
        straight_line_checks(ik.lower, ik.upper, p, q, MotionConfig().resolution)
        for p, q in zip(searched.path[:-1], searched.path[1:], strict=True)
    ])  # fmt: skip
    assert all(checker.collides(q) is None for q in dense)


def test_dls_path_tracking_meets_the_tolerances_and_agrees_with_mink(menagerie_root):
    from dexnoma.planning.ik import ArmIK, IKConfig
    from dexnoma.planning.plan import palm_line

    fast, slow = ArmIK(), ArmIK(config=IKConfig(dls_iters=0))
    T0 = fast.palm_pose(fast.home)
    T0[:3, 3] += [-0.1, 0.0, -0.3]
    q0, ok = slow.solve(T0)
    assert ok
    targets = palm_line(T0, np.array([0.2, 0.0, 0.0]), 0.01)
    path_fast, ok_fast = fast.solve_path(targets, q0)
    path_slow, ok_slow = slow.solve_path(targets, q0)
    assert ok_fast and ok_slow
    c = fast.config
    for q, T in zip(path_fast, targets, strict=True):
        P = fast.palm_pose(q)
        assert np.linalg.norm(P[:3, 3] - T[:3, 3]) < c.pos_tol
        cos = (np.trace(P[:3, :3].T @ T[:3, :3]) - 1.0) / 2.0
        assert np.arccos(np.clip(cos, -1.0, 1.0)) < c.rot_tol
        assert np.all(q >= fast.lower) and np.all(q <= fast.upper)
    # a continuous path close to mink's (both from the same start, minimal joint motion)
    assert np.abs(np.diff(np.vstack([q0, path_fast]), axis=0)).max() < 0.1
    assert np.abs(path_fast - path_slow).max() < 0.05


def _plans(push_job, spatula, directions):
    out = []
    for u in directions:
        u = np.array([*u, 0.0])
        plan = push_job.planner.plan(spatula(u[:2]), u)
        assert plan.feasible
        out.append(plan)
    return out


def test_an_early_stopped_rollout_is_judged_as_the_full_one(push_job, spatula):
    from dexnoma.planning.execute import execute

    place = ObjectPlacement()
    plans = _plans(push_job, spatula, [(1.0, 0.0), (0.0, 1.0)])
    cfg = push_job.config.execute
    for plan in plans:
        traj = push_job.timed(plan).starting_at("descend")
        full = execute(push_job.scene, traj, place, plan.u_world, cfg)
        early = execute(push_job.scene, traj, place, plan.u_world, replace(cfg, stop_early=True))
        assert early.push_reason == full.push_reason
        if early.stopped_early:
            assert full.push_reason != "ok" and early.sim_time < full.sim_time
        else:  # ran to its end in chunks: the very same roll-out
            a, b = full.to_dict(), early.to_dict()
            for key in ("wall_time", "stopped_early"):
                a.pop(key), b.pop(key)
            assert a == b
    # a push that cannot succeed (a 20 cm push asked to end 40 cm away): stopped at the hold
    far = replace(cfg, push_distance=0.4, stop_early=True)
    traj = push_job.timed(plans[0]).starting_at("descend")
    res = execute(push_job.scene, traj, place, plans[0].u_world, far)
    assert res.stopped_early and not res.success
    full = execute(push_job.scene, traj, place, plans[0].u_world, replace(far, stop_early=False))
    assert full.push_reason == res.push_reason and res.sim_time < full.sim_time
