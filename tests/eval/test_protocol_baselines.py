"""The nn and grasp baselines of the protocol: retrieval from a real (tiny) dataset store,
the grasp set sorted by energy."""

from dataclasses import asdict

import numpy as np
import pytest
import trimesh

from dexnoma.baselines.methods import METHODS, MethodContext, get_method
from dexnoma.baselines.nearest import attach_dataset, canonical_bps, load_index
from dexnoma.errors import ConfigError
from dexnoma.generative.sampling import poses_to_object_frame

U_OBJ = np.array([0.0, 1.0, 0.0])  # a 90° push: canonical poses are rotated back by +90°


def _shard(object_id, index, angle, bps, poses, success):
    from dexnoma.data.shards import Shard
    from dexnoma.data.units import UnitSpec

    unit = UnitSpec(object_id, f"{object_id}.obj", 1.0, index, angle)
    arrays = {"pose": poses.astype(np.float32), "success": success, "bps": bps.astype(np.float32)}
    return unit, Shard(arrays, {"unit": asdict(unit), "unit_id": unit.unit_id})


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    """Three training units: ``near`` has exactly the query's BPS (box, 90° push), ``far`` a
    distant one, ``empty`` is close but has no successful pose."""
    from dexnoma.data.store import consolidate

    mesh = trimesh.creation.box((0.06, 0.08, 0.1))
    mesh.apply_translation([0.0, 0.0, 0.05])
    ctx = MethodContext(mesh)
    query = canonical_bps(ctx.cloud(), U_OBJ)
    rng = np.random.default_rng(0)
    near_poses = rng.normal(size=(5, 25))
    units, shards = zip(
        _shard("near", 0, 0.0, query, near_poses, np.ones(5, bool)),
        _shard("far", 0, 0.0, query + 0.5, rng.normal(size=(4, 25)), np.ones(4, bool)),
        _shard("far", 1, np.pi, query + 1e-3, rng.normal(size=(3, 25)), np.zeros(3, bool)),
        strict=True,
    )
    folder = tmp_path_factory.mktemp("nn") / "ds"
    folder.mkdir()
    consolidate(folder, units, shards, {"split_fractions": [1.0, 0.0, 0.0], "seed": 0}, "1")
    return folder, mesh, near_poses


def test_registry_has_the_methods_and_ranking_rows():
    assert set(METHODS) == {
        "dexnoma", "dexnoma-eq3", "dexnoma-robust", "dexnoma-raw", "noranking", "fixed", "nn",
        "grasp", "grasp-model", "dexnoma-closed", "noranking-closed", "dexnoma-prob",
        "dexnoma-prob-closed",
    }  # fmt: skip
    assert get_method("dexnoma-prob").prob and not get_method("dexnoma-prob").closed
    assert get_method("dexnoma-prob-closed").prob and get_method("dexnoma-prob-closed").closed
    assert get_method("dexnoma-closed").closed and not get_method("dexnoma").closed
    assert get_method("noranking-closed").rank_mode == "random"
    assert get_method("nn").rank_mode == "random" and get_method("grasp").rank_mode == "first"
    assert get_method("grasp-model").rank_mode == "first"
    assert get_method("dexnoma-eq3").score == "eq3" and get_method("dexnoma").score is None
    assert get_method("dexnoma-robust").worlds and not get_method("dexnoma").worlds
    same = {get_method(m).candidates
            for m in ("dexnoma", "dexnoma-eq3", "dexnoma-robust", "dexnoma-closed",
                      "dexnoma-prob", "dexnoma-prob-closed")}  # fmt: skip
    assert same == {get_method("noranking").candidates}  # shared samples: paired rows
    assert get_method("dexnoma-raw").candidates not in same  # the samples before clearance


def test_nn_retrieves_the_unit_with_the_query_bps(store):
    folder, mesh, near_poses = store
    index = load_index(folder)
    assert sorted(index.object_id.tolist()) == ["far", "near"]  # the empty unit is left out
    ctx = MethodContext(mesh)
    attach_dataset(ctx, index)
    poses = get_method("nn").candidates(ctx, U_OBJ, 200, 0)
    found = ctx.cache["nn_last"]
    assert found.object_id == "near" and found.distance < 1e-5
    expected = poses_to_object_frame(near_poses, np.pi / 2)
    # the budget (200) is filled from the next closest unit: 5 of near, then 4 of far
    assert poses.shape == (9, 25) and found.units == 2
    assert np.allclose(poses[:5], expected, atol=1e-5)
    # the translation is rotated into the object frame: canonical +x is the push (+y here)
    assert np.allclose(poses[:5, 1], near_poses[:, 0], atol=1e-5)
    # at most n poses, a seeded subset
    exactly = get_method("nn").candidates(ctx, U_OBJ, 5, 0)
    assert np.allclose(exactly, expected, atol=1e-5) and ctx.cache["nn_last"].units == 1
    mixed = get_method("nn").candidates(ctx, U_OBJ, 7, 0)
    assert mixed.shape == (7, 25) and np.allclose(mixed[:5], expected, atol=1e-5)
    few = get_method("nn").candidates(ctx, U_OBJ, 3, 1)
    assert few.shape == (3, 25) and all(any(np.allclose(p, q) for q in expected) for p in few)
    assert np.array_equal(few, get_method("nn").candidates(ctx, U_OBJ, 3, 1))


def test_nn_index_exports_compactly_and_reads_back(store, tmp_path):
    from dexnoma.baselines.nearest import export_index, read_index_file

    folder, mesh, near_poses = store
    index = load_index(folder)
    path = tmp_path / "nn_index.npz"
    export_index(index, path)
    back = read_index_file(path)
    assert back.object_id.tolist() == index.object_id.tolist()
    np.testing.assert_allclose(back.bps, index.bps, rtol=1e-3, atol=1e-3)  # float16
    for a, b in zip(back.poses, index.poses, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-3, atol=2e-3)
    ctx = MethodContext(mesh)
    attach_dataset(ctx, path)  # an exported index works as --data
    get_method("nn").candidates(ctx, U_OBJ, 200, 0)
    assert ctx.cache["nn_last"].object_id == "near"
    (tmp_path / "bad.npz").write_bytes(b"no")
    with pytest.raises(ConfigError, match="not a dexnoma nn index"):
        read_index_file(tmp_path / "bad.npz")


def test_nn_without_a_dataset_names_data(store, monkeypatch):
    from dexnoma.baselines import nearest

    monkeypatch.setattr(nearest, "shipped_index", lambda: None)  # as if none were shipped
    _, mesh, _ = store
    with pytest.raises(ConfigError, match="--data"):
        get_method("nn").candidates(MethodContext(mesh), U_OBJ, 10, 0)


def test_grasp_set_puts_predicted_holds_first_then_energy_and_is_made_once(
    menagerie_root, monkeypatch
):
    from dexnoma.baselines import grasp

    real, seen = grasp.squeeze_scores, {}

    def alternating(ctx, poses):  # 5 steps give no holding grasp: predict every other one
        scores = real(ctx, poses)
        scores["predicted_hold"] = np.arange(len(poses)) % 2 == 1
        seen["poses"], seen["hold"] = poses.copy(), scores["predicted_hold"]
        return scores

    monkeypatch.setattr(grasp, "squeeze_scores", alternating)
    mesh = trimesh.creation.box((0.06, 0.06, 0.06))
    mesh.apply_translation([0.0, 0.0, 0.03])
    ctx = MethodContext(mesh)
    config = grasp.GraspBaselineConfig(batch=6, iterations=5, sdf_resolution=32)
    poses, energy = grasp.grasp_set(ctx, config)
    assert poses.shape == (6, 25)
    hold = np.array([any((p == q).all() for q in seen["poses"][seen["hold"]]) for p in poses])
    assert hold.tolist() == [True] * 3 + [False] * 3  # every predicted hold first
    for group in (hold, ~hold):
        assert np.all(np.diff(energy[group]) >= 0)
    again, _ = grasp.grasp_set(ctx, config)
    assert again is poses  # cached: the same set for every direction


def test_grasp_quality_order_puts_a_pinch_first_and_a_penetrating_copy_last(allegro, sphere_sdf):
    from eval_fixtures import pinch

    from dexnoma.baselines.grasp import grasp_quality_order

    good = pinch(allegro)[0].numpy()
    away = good.copy()
    away[0] -= 0.05  # 5 cm off the sphere: no contact, Q1 = 0
    inside = good.copy()
    inside[0] += 0.03  # the hand pushed 3 cm into the sphere
    poses = np.stack([inside, away, good])
    order = grasp_quality_order(allegro, poses, sphere_sdf)
    assert order.tolist() == [2, 1, 0]
    # the squeeze scores come before Q1, never before the penetration bound
    far = good.copy()
    far[2] += 0.3  # 30 cm above: no penetration, no contact
    poses = np.stack([inside, far, good])
    hold = np.array([True, True, False])
    force = np.array([80.0, 40.0, 0.0])
    squeeze = {"predicted_hold": hold, "squeeze_force": force}
    assert grasp_quality_order(allegro, poses, sphere_sdf, squeeze=squeeze).tolist() == [1, 2, 0]
    squeeze = {"predicted_hold": np.zeros(3, bool), "squeeze_force": np.array([0, 5.0, 1.0])}
    assert grasp_quality_order(allegro, poses, sphere_sdf, squeeze=squeeze).tolist() == [1, 2, 0]
    squeeze = {"predicted_hold": np.zeros(3, bool), "squeeze_force": np.zeros(3)}
    assert grasp_quality_order(allegro, poses, sphere_sdf, squeeze=squeeze).tolist() == [2, 1, 0]


def test_learned_grasp_samples_a_grasp_model_and_a_missing_one_is_an_error(tmp_path):
    from dexnoma.generative.errors import CheckpointError

    mesh = trimesh.creation.box((0.06, 0.06, 0.06))
    ctx = MethodContext(mesh, grasp_model_path=str(tmp_path / "none"))
    with pytest.raises(CheckpointError, match="no model there"):
        get_method("grasp-model").candidates(ctx, U_OBJ, 4, 0)
