"""The reality gap: seeded, paired draws; the MjModel that executes really differs from
the one that ranks; low friction changes a push's outcome; the perceived mesh differs
from the true one."""

import numpy as np
import pytest
import trimesh

from dexnoma.errors import ConfigError
from dexnoma.eval.config import ProtocolConfig, rank_worlds, trial_placements, trial_worlds
from dexnoma.objects.perceive import PerceptionConfig, perceived_mesh, surface_deviation
from dexnoma.sim.reality import PhysicsDraw, PhysicsGap, RealityGap, perturbed_scene


@pytest.fixture(scope="module")
def box():
    mesh = trimesh.creation.box((0.08, 0.08, 0.12))
    mesh.apply_translation((0.0, 0.0, 0.06))
    return mesh


@pytest.fixture(scope="module")
def box_job(menagerie_root, box):
    from dexnoma.planning.push import PushJob

    return PushJob(box, [box])


def test_draws_are_seeded_paired_and_within_the_ranges():
    config = ProtocolConfig(trials=40)
    a = trial_worlds(config, "mug", 1)
    assert a == trial_worlds(config, "mug", 1)  # no method in the key: every method meets it
    assert a != trial_worlds(config, "mug", 2) and a != trial_worlds(config, "cup", 1)
    assert len(set(a)) == 40
    fo = np.array([w.friction_object for w in a])
    fh = np.array([w.friction_hand for w in a])
    mass = np.array([w.mass for w in a])
    com = np.array([w.com_shift for w in a])
    assert fo.min() >= 0.6 and fo.max() <= 1.4 and fo.max() - fo.min() > 0.5
    assert fh.min() >= 0.6 and fh.max() <= 1.4 and not np.allclose(fo, fh)
    assert mass.min() >= 0.5 and mass.max() <= 2.0 and mass.max() - mass.min() > 1.0
    assert np.abs(com).max() <= 0.015 and np.abs(com).max() > 0.01
    # the ranking's own worlds come from another stream than the evaluation's
    ranked = rank_worlds(ProtocolConfig(rank_worlds=4), "mug", 1)
    assert len(ranked) == 4 and all(w.physics not in a for w in ranked)
    assert ranked == rank_worlds(ProtocolConfig(rank_worlds=4), "mug", 1)
    # nominal: no physics draw; the placements are today's either way
    nominal = ProtocolConfig(trials=40, reality=RealityGap("nominal"))
    assert trial_worlds(nominal, "mug", 1) == [None] * 40
    assert trial_placements(nominal, "mug", 1) == trial_placements(config, "mug", 1)


def test_bad_gap_settings_are_config_errors():
    with pytest.raises(ConfigError, match="--reality"):
        RealityGap.from_mode("real")
    with pytest.raises(ConfigError, match="mass"):
        RealityGap(physics=PhysicsGap(mass=(2.0, 0.5))).validate()
    with pytest.raises(ConfigError, match="scale"):
        PerceptionConfig(scale=(0.2, 1.0)).validate()


def test_perturbed_scene_changes_a_copy_of_the_model(box_job):
    from dexnoma.sim.scene import ROLE_HAND, ROLE_OBJECT, ROLE_TABLE

    scene = box_job.scene
    before = scene.model.geom_friction.copy(), scene.model.body_mass.copy()
    draw = PhysicsDraw(friction_object=0.7, friction_hand=1.3, mass=1.8, com_shift=(0.01, -0.005))
    real = perturbed_scene(scene, draw)
    m0, m1, b = scene.model, real.model, scene.object_body
    role = scene.geom_role
    for r, f in ((ROLE_OBJECT, 0.7), (ROLE_TABLE, 0.7), (ROLE_HAND, 1.3)):
        np.testing.assert_allclose(m1.geom_friction[role == r], f * m0.geom_friction[role == r])
    assert m1.body_mass[b] == pytest.approx(1.8 * m0.body_mass[b])
    np.testing.assert_allclose(m1.body_inertia[b], 1.8 * m0.body_inertia[b])
    np.testing.assert_allclose(m1.body_ipos[b] - m0.body_ipos[b], [0.01, -0.005, 0.0])
    assert real.object_mass == pytest.approx(1.8 * scene.object_mass)
    # the planning scene is untouched
    np.testing.assert_array_equal(m0.geom_friction, before[0])
    np.testing.assert_array_equal(m0.body_mass, before[1])


def test_low_friction_changes_a_borderline_push(box_job, box):
    from dexnoma.baselines.fixed import spatula_pose
    from dexnoma.hand.model import load_hand
    from dexnoma.planning.execute import execute
    from dexnoma.planning.world import ObjectPlacement

    u = np.array([1.0, 0.0, 0.0])
    pose = spatula_pose(load_hand("allegro"), np.asarray(box.vertices), u)
    (plan,) = box_job.plan_all(pose[None], u, ObjectPlacement())
    traj = box_job.timed(plan)
    nominal = execute(box_job.scene, traj, ObjectPlacement(), u)
    slippery = perturbed_scene(box_job.scene, PhysicsDraw(friction_object=0.1))
    low = execute(slippery, traj, ObjectPlacement(), u)
    assert nominal.success and not low.success and low.reason != "ok"
    # the same world twice: the same outcome (the perturbation is deterministic)
    again = execute(slippery, traj, ObjectPlacement(), u)
    assert again.reason == low.reason and again.distance_to_target == low.distance_to_target


def test_perceived_mesh_differs_from_the_true_one(box):
    seen = perceived_mesh(box, PerceptionConfig(), seed=3)
    assert seen.is_watertight and seen.volume > 0
    assert np.array_equal(seen.vertices, perceived_mesh(box, PerceptionConfig(), seed=3).vertices)
    assert not np.allclose(seen.extents, perceived_mesh(box, seed=4).extents)
    rms = surface_deviation(seen, box)
    assert 0.0005 < rms < 0.01  # a few mm: size error and 1.5 mm of normal noise
    ratio = seen.extents / box.extents
    assert np.all(np.abs(ratio - 1) < 0.15) and np.abs(ratio - 1).max() > 0.005
    # still in the object-frame convention: on the table, centred in x and y
    lo, hi = seen.bounds
    assert lo[2] == pytest.approx(0.0, abs=1e-9)
    np.testing.assert_allclose((lo + hi)[:2] / 2, 0.0, atol=1e-9)
    # no noise, no scale error: the same surface
    exact = perceived_mesh(box, PerceptionConfig(scale=(1.0, 1.0), normal_noise=0.0), seed=3)
    assert surface_deviation(exact, box) < 1e-6


def test_execution_runs_in_the_perturbed_world_and_ranking_in_the_planning_one(
    menagerie_root, tmp_path, monkeypatch
):
    """A tiny gap run: every MjModel that executes a trial differs from every MjModel the
    ranking (roll-out of the chosen plan) simulated in, by friction, mass and CoM."""
    import dexnoma.planning.execute as ex_mod
    import dexnoma.planning.push as push_mod
    from dexnoma.eval.protocol import run_protocol

    seen = {"rank": [], "trial": []}
    real_execute = ex_mod.execute

    def spy(kind):
        def call(scene, *args, **kwargs):
            m, b = scene.model, scene.object_body
            seen[kind].append(
                (m.geom_friction[scene.geom_role == 2][:, 0].max(), m.body_mass[b],
                 tuple(m.body_ipos[b]))
            )  # fmt: skip
            return real_execute(scene, *args, **kwargs)

        return call

    monkeypatch.setattr(push_mod, "execute", spy("rank"))
    monkeypatch.setattr(ex_mod, "execute", spy("trial"))
    config = ProtocolConfig(
        methods=("fixed",), directions=1, trials=3, frames=False, metrics=False, workers=1
    )
    (record,) = run_protocol("procedural:1:100", tmp_path, config).records
    assert record["reality"] == "gap" and record["feasible"]
    assert len(seen["trial"]) == 3 and len(seen["rank"]) == 1
    worlds = [t["world"] for t in record["trials"]]
    assert len({w["mass"] for w in worlds}) == 3
    for trial, w in zip(seen["trial"], worlds, strict=True):
        for rank in seen["rank"]:
            assert trial[0] != rank[0] and trial[1] != rank[1] and trial[2] != rank[2]
        assert trial[0] == pytest.approx(0.5 * w["friction_object"], abs=1e-4)
    assert record["perception_rms_mm"] > 0.3
    assert record["predicted"]["rollouts"] == 1
