"""Episodes with recovery: an off-target push is followed by one that reaches the goal, a
topple ends the episode, and the loop is deterministic."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
import trimesh

from dexnoma.control.episode import EpisodeConfig, run_episode
from dexnoma.control.feedback import LoopConfig
from dexnoma.control.tracker import PoseTracker, TrackerConfig
from dexnoma.planning.world import ObjectPlacement
from dexnoma.sim.reality import PhysicsDraw, perturbed_scene

U = np.array([1.0, 0.0, 0.0])
LOOP = LoopConfig()


def _job(box_dims):
    from dexnoma.planning.push import PushJob, PushJobConfig

    mesh = trimesh.creation.box(box_dims)
    mesh.apply_translation((0.0, 0.0, box_dims[2] / 2))
    return PushJob(mesh, [mesh], PushJobConfig(rank_mode="first")), mesh


@pytest.fixture(scope="module")
def wide_box(menagerie_root):
    return _job((0.06, 0.14, 0.08))


@pytest.fixture(scope="module")
def tall_box(menagerie_root):
    return _job((0.04, 0.04, 0.25))


def _spatula_fn(allegro, mesh):
    from dexnoma.baselines.fixed import spatula_pose

    vertices = np.asarray(mesh.vertices)
    return lambda placement, u_obj, k: spatula_pose(allegro, vertices, u_obj)[None]


def test_recovery_turns_an_off_target_push_into_a_success(wide_box, allegro):
    job, mesh = wide_box
    world = perturbed_scene(job.scene, PhysicsDraw(com_shift=(0.0, -0.015)))
    actual = ObjectPlacement(0.01, -0.02, math.radians(10.0))  # not where it was believed
    fn = _spatula_fn(allegro, mesh)
    cands = fn(None, U, 0)
    first = job.decide(cands, U, ObjectPlacement())  # planned for where it is believed
    blind = EpisodeConfig(retarget_xy=np.inf, retarget_yaw_deg=np.inf)  # keep that plan

    def episode(config):
        return run_episode(job, LOOP, fn, world, ObjectPlacement(), actual, U,
                           PoseTracker(TrackerConfig(), 3), config, first=first,
                           candidates=cands)  # fmt: skip

    once = episode(replace(blind, max_pushes=1))
    budget = episode(replace(blind, sim_time_budget=1.0))  # spent by the first push
    assert len(budget.pushes) == 1 and budget.end == "time_budget"
    assert not once.success and once.reason == "off_target" and once.end == "max_pushes"
    assert once.pushes[0].loop["stop"] == "lost"  # it slid off the palm, and the loop saw it
    result = episode(blind)
    assert result.success, result.summary()
    assert len(result.pushes) == 2 and result.end == "reached"
    assert result.distance_to_target < 0.03 and result.tracked_distance < 0.025
    # the second push was planned for where the tracker saw the object, aimed at the goal
    second = result.outcomes[1].plans[0]
    assert np.linalg.norm(second.u_world[:2] - U[:2]) > 0.05
    assert job.config.execute.push_distance == pytest.approx(0.2)  # the job is restored
    # looking before the first push re-targets the shared plan to the tracked placement
    seen = episode(EpisodeConfig())
    assert seen.success and len(seen.pushes) == 1
    assert not np.allclose(seen.outcomes[0].plans[0].T_world_palm, first.plans[0].T_world_palm)


def test_a_topple_ends_the_episode(tall_box, allegro):
    job, mesh = tall_box
    world = perturbed_scene(job.scene, PhysicsDraw(friction_object=2.0))
    result = run_episode(job, LOOP, _spatula_fn(allegro, mesh), world, ObjectPlacement(),
                         ObjectPlacement(), U, PoseTracker(TrackerConfig(), 3))  # fmt: skip
    assert result.end == "toppled" and result.reason == "toppled"
    assert len(result.pushes) == 1 and result.tilt_deg > 45.0


def test_an_episode_is_a_function_of_its_seeds(wide_box, allegro):
    job, mesh = wide_box
    world = perturbed_scene(job.scene, PhysicsDraw(com_shift=(0.0, -0.015)))
    actual = ObjectPlacement(0.01, -0.02, math.radians(10.0))
    runs = [
        run_episode(
            job,
            LOOP,
            _spatula_fn(allegro, mesh),
            world,
            ObjectPlacement(),
            actual,
            U,
            PoseTracker(TrackerConfig(), 3),
        )  # fmt: skip
        for _ in range(2)
    ]
    a, b = (r.summary() for r in runs)
    a.pop("seconds"), b.pop("seconds")
    assert a == b


def test_bad_episode_settings_are_config_errors():
    from dexnoma.errors import ConfigError

    with pytest.raises(ConfigError, match="max-pushes"):
        EpisodeConfig(max_pushes=0).validate()
    with pytest.raises(ConfigError, match="time-budget"):
        EpisodeConfig(sim_time_budget=0.0).validate()
    with pytest.raises(ConfigError, match="control rate"):
        LoopConfig(control_hz=0.0).validate()
