"""Dataset generation: resume, corrupt shards, Ray, splits, schema, bad objects."""

import json
import shutil

import numpy as np
import pytest
import torch
import trimesh

from dexnoma.data.pipeline import GenerateConfig
from dexnoma.data.runner import generate
from dexnoma.data.shards import Shard, read_shard, shard_path, write_shard
from dexnoma.data.store import assign_splits, read_table
from dexnoma.data.torch_dataset import PoseDataset, retrieval_index
from dexnoma.errors import ConfigError

CONFIG = GenerateConfig(directions=2, poses_per_unit=4, iterations=15, seed=3)


def _tables(path):
    return read_table(path, "units"), read_table(path, "poses")


def _assert_same_dataset(a, b):
    for ta, tb in zip(_tables(a), _tables(b), strict=True):
        assert ta.keys() == tb.keys()
        for k in ta:
            if k in ("seconds", "wall_time"):  # timings differ run to run
                continue
            assert np.array_equal(ta[k], tb[k], equal_nan=ta[k].dtype.kind == "f"), k


@pytest.fixture(scope="module")
def objects_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("objects")
    trimesh.creation.box(extents=[0.06, 0.08, 0.1]).export(d / "box.obj")
    trimesh.creation.cylinder(radius=0.03, height=0.12).export(d / "cylinder.obj")
    (d / "broken.obj").write_text("this is not a mesh\n")
    return d


@pytest.fixture(scope="module")
def reference(menagerie_root, objects_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("ds") / "reference"
    summary = generate(str(objects_dir), out, CONFIG, workers=1, show_progress=False)
    return out, summary


def test_uninterrupted_run_and_bad_object(reference):
    out, summary = reference
    assert summary["num_units"] == 6 and summary["failed_objects"] == ["broken"]
    units, poses = _tables(out)
    assert units["bps"].shape == (6, 4096)
    assert poses["pose"].shape[1] == 25
    assert poses["pose"].shape[0] == units["num_poses"].sum() >= 16
    assert summary["num_poses"] == int(poses["success"].sum())
    broken = units["object_id"] == "broken"
    assert np.all(units["error"][broken] != "") and np.all(units["num_poses"][broken] == 0)


def test_resume_after_interruption_equals_uninterrupted(reference, tmp_path):
    out, _ = reference
    resumed = tmp_path / "resumed"
    shutil.copytree(out / "shards", resumed / "shards")
    shutil.copy(out / "config.json", resumed / "config.json")
    shards = sorted((resumed / "shards").glob("*.npz"))
    shards[0].unlink()  # lost with the interruption
    data = shards[1].read_bytes()
    shards[1].write_bytes(data[: len(data) // 2])  # a truncated shard
    assert read_shard(shards[1]) is None
    summary = generate(_objects_arg(out), resumed, CONFIG, workers=1, show_progress=False)
    assert summary["num_units_run"] == 2
    _assert_same_dataset(out, resumed)


def _objects_arg(out):
    import json

    return json.loads((out / "config.json").read_text())["objects"]


def test_ray_backend_gives_the_same_dataset(reference, tmp_path):
    pytest.importorskip("ray")
    out, _ = reference
    summary = generate(
        _objects_arg(out), tmp_path / "ray", CONFIG, backend="ray", workers=2, show_progress=False
    )
    assert summary["backend"] == "ray" and summary["num_units_run"] == 6
    _assert_same_dataset(out, tmp_path / "ray")


def test_other_recipe_in_same_folder_is_refused(reference):
    out, _ = reference
    with pytest.raises(ConfigError, match="another recipe"):
        generate(
            _objects_arg(out), out, GenerateConfig(directions=3), workers=1, show_progress=False
        )


def test_splits_never_share_an_object(reference):
    out, _ = reference
    units, _ = _tables(out)
    for obj in set(units["object_id"].tolist()):
        assert len(set(units["split"][units["object_id"] == obj].tolist())) == 1
    ids = [f"obj{i}" for i in range(50)]
    splits = assign_splits(ids, (0.8, 0.1, 0.1), seed=0)
    sets = [set(v) for v in splits.values()]
    assert sum(len(s) for s in sets) == 50 and set().union(*sets) == set(ids)
    assert all(not (a & b) for i, a in enumerate(sets) for b in sets[i + 1 :])
    assert [len(splits[k]) for k in ("train", "val", "test")] == [40, 5, 5]
    assert splits == assign_splits(list(reversed(ids)), (0.8, 0.1, 0.1), seed=0)


def test_shard_round_trip_and_checksum(tmp_path):
    rng = np.random.default_rng(0)
    shard = Shard(
        {
            "pose": rng.normal(size=(7, 25)).astype(np.float32),
            "reason": np.array(["ok"] * 7),
            "bps": np.ones(4096, np.float32),
        },
        {"unit_id": "u", "num_success": 3},
    )
    path = write_shard(shard_path(tmp_path, "u"), shard)
    back = read_shard(path)
    assert back.meta["unit_id"] == "u" and back.meta["num_success"] == 3
    assert all(np.array_equal(back.arrays[k], v) for k, v in shard.arrays.items())
    assert list(tmp_path.iterdir()) == [path]
    path.write_bytes(b"")
    assert read_shard(path) is None


def test_torch_dataset_and_retrieval(reference):
    out, _ = reference
    units, poses = _tables(out)
    total = 0
    for split in ("train", "val", "test"):
        ds = PoseDataset(out, split)
        total += len(ds)
        if len(ds):
            item = ds[0]
            assert item["pose"].shape == (25,) and item["bps"].shape == (4096,)
            assert item["pose"].dtype == torch.float32
            assert units["split"][item["unit"]] == split
    assert total == int(poses["success"].sum())
    index = retrieval_index(out, "train")
    assert index.bps.shape[1] == 4096
    assert index.nearest(index.bps[0]) == 0
    with pytest.raises(ConfigError, match="unknown split"):
        PoseDataset(out, "holdout")


def test_recipe_options_reach_the_synthesis_and_bad_ones_are_refused():
    weights = {"dir": 200.0, "arm": 100.0}
    c = GenerateConfig(iterations=200, schedule="compressed", weights=weights, ff_form="spread")
    opt, energy = c.optimizer(), c.energy()
    assert opt.iterations == 200 and opt.annealing_period == 3 and opt.step_period == 5
    assert energy.weights.dir == 200.0 and energy.weights.arm == 100.0
    assert energy.weights.pen == 300.0 and energy.ff_form == "spread"
    # the defaults (docs/synthesis.md, "Settings by measurement"): 200 compressed steps, spread
    default = GenerateConfig()
    assert default.energy() is None and default.optimizer().annealing_period == 3
    assert default.iterations == 200 and default.ff_form == "spread"
    assert GenerateConfig(schedule="table4").optimizer().annealing_period == 30
    assert GenerateConfig(ff_form="hinge").energy().ff_form == "hinge"
    with pytest.raises(ConfigError, match="push and pull"):
        GenerateConfig(task="grasp", ff_form="hinge").energy()
    for bad in (
        GenerateConfig(schedule="fast"),
        GenerateConfig(ff_form="cone"),
        GenerateConfig(weights={"wdir": 1.0}),
    ):
        with pytest.raises(ConfigError):
            bad.validate_recipe()


def test_several_object_sources_and_duplicate_ids(objects_dir, tmp_path):
    from dexnoma.data.units import list_objects

    other = tmp_path / "other"
    other.mkdir()
    trimesh.creation.icosphere(radius=0.04).export(other / "ball.obj")
    entries = list_objects(f"{objects_dir},{other}", tmp_path)
    assert [e.object_id for e in entries] == ["box", "broken", "cylinder", "ball"]
    shutil.copy(objects_dir / "box.obj", other / "box.obj")
    with pytest.raises(ConfigError, match="two sources"):
        list_objects(f"{objects_dir},{other}", tmp_path)


def test_cli_grasp_dataset_and_bad_recipe_flags(menagerie_root, objects_dir, tmp_path, capsys):
    from dexnoma.cli import main

    box = tmp_path / "box"
    box.mkdir()
    shutil.copy(objects_dir / "box.obj", box / "box.obj")
    out = tmp_path / "grasps"
    argv = ["generate", "--objects", str(box), "--out", str(out), "--task", "grasp"]
    argv += ["--protocol", "dexgraspbench", "--directions", "1", "--poses", "3", "--iters", "5"]
    assert main([*argv, "--workers", "1", "--json"]) == 0
    capsys.readouterr()
    units, poses = _tables(out)
    assert len(units["unit_id"]) == 1 and len(poses["pose"]) >= 3
    assert np.array_equal(poses["reason"] == "ok", poses["success"])  # grasp test's labels
    # DexGraspBench's metrics travel with every grasp (penetration, contacts, Q1)
    assert {"dgb_ho_pene", "dgb_contact_num", "dgb_q1"} <= set(poses)
    assert len(poses["dgb_ho_pene"]) == len(poses["pose"])
    # and the squeeze filter's scores, the same as grasp_scores gives on the stored grasps
    from dexnoma.data.pipeline import canonical_object
    from dexnoma.synthesis.grasp_filter import grasp_scores

    mesh, parts = canonical_object(str(box / "box.obj"), 1.0, 0.0)
    again = grasp_scores(mesh, parts, np.asarray(poses["pose"], dtype=np.float64))
    assert np.allclose(poses["joint_violation"], again["joint_violation"], atol=1e-5)
    assert np.allclose(poses["squeeze_force"], again["squeeze_force"], rtol=1e-3, atol=1e-3)
    hold = (poses["squeeze_force"] >= 30.0) & (poses["joint_violation"] <= 0.01)
    assert np.array_equal(poses["predicted_hold"], hold)
    recipe = json.loads((out / "config.json").read_text())
    assert recipe["validate"] == {"grasp_protocol": "dexgraspbench"}
    assert recipe["generator_version"] == "2"  # grasp recipes since E_fc in object radii
    assert read_table(out, "units")["error"][0] == ""
    meta = read_shard(shard_path(out / "shards", str(units["unit_id"][0]))).meta
    stages = meta["seconds_stages"]  # the squeeze labels are a stage of their own
    assert set(stages) == {"load", "synthesis", "validation", "bps", "labels"}
    assert min(stages.values()) >= 0 and stages["labels"] > 0
    assert sum(stages.values()) == pytest.approx(meta["seconds"], abs=1e-6)
    for bad in (
        ["--task", "push", "--protocol", "dexgraspbench"],
        ["--weights", "dir200"],
        ["--weights", "wdir=1"],
    ):
        base = ["generate", "--objects", str(box), "--out", str(tmp_path / "x"), *bad]
        assert main(base) == 2
        err = capsys.readouterr().err
        assert err.startswith("dexnoma: error: ") and err.count("\n") == 1, err


def test_local_process_pool_gives_the_same_dataset(reference, tmp_path):
    out, _ = reference
    summary = generate(_objects_arg(out), tmp_path / "pool", CONFIG, workers=2, show_progress=False)
    assert summary["workers"] == 2 and summary["num_units_run"] == 6
    _assert_same_dataset(out, tmp_path / "pool")


def test_leaving_the_local_pool_early_terminates_its_workers(reference):
    import multiprocessing as mp

    from dexnoma.data.backends import run_local
    from dexnoma.data.units import list_objects, list_units

    out, _ = reference
    objects = list_objects(_objects_arg(out), out, seed=CONFIG.seed)
    units = list_units(objects, CONFIG.directions, CONFIG.scales)
    stream = run_local(units, CONFIG, workers=2)
    unit, shard = next(stream)
    assert unit in units and shard.meta.get("num_optimised", 0) >= 0
    assert len(mp.active_children()) == 2  # the pool is busy with the other units
    stream.close()  # what an interrupt does to the driver's loop
    assert mp.active_children() == []
