"""RRT* on the table and a multi-step push around an obstacle."""

from __future__ import annotations

import numpy as np
import pytest

from dexnoma.errors import ConfigError
from dexnoma.planning.multistep import MultiStepConfig, plan_table_path, run_multistep, split_path
from dexnoma.planning.world import ObjectPlacement


def test_split_path_caps_leg_length():
    path = np.array([[0.0, 0.0], [0.5, 0.0], [0.5, 0.1]])
    out = split_path(path, 0.2)
    assert np.linalg.norm(np.diff(out, axis=0), axis=1).max() <= 0.2 + 1e-12
    np.testing.assert_allclose(out[[0, -1]], path[[0, -1]])
    assert len(out) == 1 + 3 + 1


def test_table_path_avoids_the_obstacle(menagerie_root):
    cfg = MultiStepConfig(obstacle_radius=0.1, object_radius=0.05)
    obstacle = np.array([[0.0, 0.0]])
    path = plan_table_path(np.array([-0.25, 0.0]), np.array([0.25, 0.0]), obstacle, cfg, (0.3, 0.3))
    assert path is not None
    np.testing.assert_allclose(path[0], [-0.25, 0.0])
    np.testing.assert_allclose(path[-1], [0.25, 0.0])
    dense = np.concatenate(
        [np.linspace(a, b, 50) for a, b in zip(path[:-1], path[1:], strict=True)]
    )
    assert np.linalg.norm(dense - obstacle, axis=1).min() > 0.15 - 1e-3
    with pytest.raises(ConfigError, match="inside an obstacle"):
        plan_table_path(np.array([0.0, 0.05]), np.array([0.25, 0.0]), obstacle, cfg, (0.3, 0.3))


def test_multistep_push_around_an_obstacle_reaches_the_goal(allegro, cylinder_mesh):
    """One fixed pose per push, so nothing to fall back on: with ``object_radius`` 0.06 the
    second push's IK failed under MuJoCo 4.1 and not 4.2 (the first push left the cylinder
    5 mm apart); the default 0.05 (1 cm beyond the cylinder's radius) reaches the goal
    1.5 cm off under both."""
    from dexnoma.baselines.fixed import spatula_pose
    from dexnoma.planning.push import PushJob

    push_job = PushJob(cylinder_mesh, [cylinder_mesh])

    def candidates(placement, u_obj, step):
        return spatula_pose(allegro, np.asarray(cylinder_mesh.vertices), u_obj)[None]

    goal = np.array([0.2, -0.1])
    obstacle = np.array([[0.0, -0.2]])
    cfg = MultiStepConfig(obstacle_radius=0.1, object_radius=0.05)
    res = run_multistep(push_job, candidates, ObjectPlacement(-0.2, -0.1), goal, obstacle, cfg)
    assert res.reached, res.summary()
    assert len(res.pushes) >= 2
    # the object never entered the obstacle disc
    pos = np.array(res.positions)
    assert np.linalg.norm(pos - obstacle, axis=1).min() > 0.1
    assert res.final_distance <= cfg.goal_tolerance
