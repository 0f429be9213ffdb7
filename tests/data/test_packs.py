"""Packs: manifest checksums and counts, corruption, resume from packs, recipes, unpack, CLI."""

import hashlib
import json
import shutil

import numpy as np
import pytest

from dexnoma.cli import main
from dexnoma.data.packs import (
    generate_packed,
    pack_units,
    packed_shards,
    packed_unit_ids,
    read_manifest,
    read_pack,
    unpack,
)
from dexnoma.data.pipeline import GenerateConfig
from dexnoma.data.runner import generate
from dexnoma.data.shards import Shard, read_shard, shard_path, write_shard
from dexnoma.data.store import open_store, read_table
from dexnoma.data.torch_dataset import PoseDataset
from dexnoma.errors import ConfigError

OBJECTS = "procedural:2"
CONFIG = GenerateConfig(directions=2, poses_per_unit=4, iterations=5, seed=1)
UNIT_IDS = [f"{o}__s1__d{d}" for o in ("box_000", "cylinder_001") for d in (0, 1)]


@pytest.fixture(scope="module")
def reference(menagerie_root, tmp_path_factory):
    out = tmp_path_factory.mktemp("packs") / "reference"
    summary = generate(OBJECTS, out, CONFIG, workers=1, show_progress=False)
    assert summary["num_units"] == 4
    return out, summary


def _partial(reference_dir, dst, unit_ids):
    """A dataset folder holding only the shards of ``unit_ids`` (an unfinished run)."""
    shutil.copytree(reference_dir / "objects", dst / "objects")
    shutil.copy(reference_dir / "config.json", dst / "config.json")
    (dst / "shards").mkdir()
    for uid in unit_ids:
        shutil.copy(shard_path(reference_dir / "shards", uid), dst / "shards")
    return dst


def _recipe(folder):
    recipe = json.loads((folder / "config.json").read_text())
    assert recipe.pop("versions")["mujoco"]  # the dataset names what made it
    recipe.pop("dexnoma_version")
    return recipe


def test_pack_manifest_checksums_counts_and_sizes(reference, tmp_path):
    ref, _ = reference
    ds = _partial(ref, tmp_path / "ds", UNIT_IDS[:2])
    error = {"unit_id": UNIT_IDS[2], "error": "mesh could not be loaded", "seed": 7}
    write_shard(shard_path(ds / "shards", UNIT_IDS[2]), Shard({}, {**error, "seconds": 0.5}))
    packs = tmp_path / "packs"
    new = pack_units(ds, packs, units_per_pack=2)
    assert [p.name for p in new] == ["pack_00000.npz", "pack_00001.npz"]
    manifest = read_manifest(packs)
    assert manifest["format_version"] == 1 and manifest["recipe"] == _recipe(ref)
    assert manifest["units_planned"] == 4
    assert [p["unit_ids"] for p in manifest["packs"]] == [UNIT_IDS[:2], [UNIT_IDS[2]]]
    shards = [read_shard(shard_path(ref / "shards", u)) for u in UNIT_IDS[:2]]
    first, second = manifest["packs"]
    assert first["num_poses"] == sum(len(s.arrays["pose"]) for s in shards)
    assert first["num_success"] == sum(int(s.arrays["success"].sum()) for s in shards)
    assert second["num_poses"] == second["num_success"] == 0
    for entry, path in zip(manifest["packs"], new, strict=True):
        assert entry["sha256"] == hashlib.sha256(path.read_bytes()).hexdigest()
        assert entry["bytes"] == path.stat().st_size < 12_000 * entry["num_units"] + 4_000
    assert manifest["totals"] == {
        "packs": 2,
        "units": 3,
        "poses": first["num_poses"],
        "successful_poses": first["num_success"],
        "bytes": first["bytes"] + second["bytes"],
    }
    assert packed_unit_ids(packs, _recipe(ref)) == set(UNIT_IDS[:3])
    z = read_pack(packs, first)
    assert all(a.dtype != object for a in z.values())
    assert z["pose"].dtype == np.float16 and z["bps"].shape == (2, 4096)
    assert z["reason"].dtype == np.uint8 and z["unit"].tolist() == sorted(z["unit"].tolist())
    # read back: float16-rounded poses, same labels, the error unit finished with no poses
    back = packed_shards(packs, _recipe(ref))
    for uid, shard in zip(UNIT_IDS, shards, strict=False):
        got = back[uid].arrays
        assert np.array_equal(
            got["pose"], shard.arrays["pose"].astype(np.float16).astype(np.float32)
        )
        for key in ("success", "augmented", "source_index", "reason"):
            assert np.array_equal(got[key], shard.arrays[key]), key
        assert np.isnan(got["distance_to_target"]).all() and not got["toppled"].any()
        assert back[uid].meta["seed"] == shard.meta["seed"]
    assert back[UNIT_IDS[2]].error == error["error"] and back[UNIT_IDS[2]].arrays == {}
    # nothing new: no pack; the rest of the run: one more pack, numbered on
    assert pack_units(ds, packs) == []
    assert [p.name for p in pack_units(ref, packs, max_units=1)] == ["pack_00002.npz"]
    assert read_manifest(packs)["packs"][2]["unit_ids"] == [UNIT_IDS[3]]


def test_grasp_labels_travel_in_packs(reference, tmp_path):
    ref, _ = reference
    ds = _partial(ref, tmp_path / "ds", UNIT_IDS[:2])
    want = {}
    for k, uid in enumerate(UNIT_IDS[:2]):
        path = shard_path(ds / "shards", uid)
        shard = read_shard(path)
        n = len(shard.arrays["pose"])
        labels = {
            "squeeze_force": np.linspace(0.0, 61.7, n).astype(np.float32) + k,
            "predicted_hold": np.arange(n) % 3 == k,
        }
        write_shard(path, Shard({**shard.arrays, **labels}, shard.meta))
        want[uid] = labels
    packs = tmp_path / "packs"
    pack_units(ds, packs)
    z = read_pack(packs, read_manifest(packs)["packs"][0])
    assert z["label_squeeze_force"].dtype == np.float16 and z["label_predicted_hold"].dtype == bool
    assert not any(c.startswith(("squeeze_force:", "predicted_hold:")) for c in z["metric_columns"])
    back = packed_shards(packs, _recipe(ref))
    for uid, labels in want.items():
        got = back[uid].arrays
        assert np.array_equal(got["predicted_hold"], labels["predicted_hold"])
        assert np.array_equal(
            got["squeeze_force"], labels["squeeze_force"].astype(np.float16).astype(np.float32)
        )


def test_corrupted_pack_is_refused(reference, tmp_path):
    ref, _ = reference
    packs = tmp_path / "packs"
    (path,) = pack_units(ref, packs)
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))
    with pytest.raises(ConfigError, match=r"pack_00000\.npz does not match .*delete"):
        packed_shards(packs)
    path.unlink()
    with pytest.raises(ConfigError, match="missing"):
        unpack(packs, tmp_path / "out")


def test_resume_from_packs_equals_uninterrupted(reference, tmp_path):
    ref, summary_ref = reference
    packs = tmp_path / "packs"
    pack_units(_partial(ref, tmp_path / "session1", UNIT_IDS[:2]), packs)
    out = tmp_path / "session2"  # another machine: no shards, only the packs
    summary = generate_packed(OBJECTS, out, CONFIG, packs, workers=1, show_progress=False)
    assert summary["num_units_run"] == 2 and summary["packs"]["units"] == 4
    assert summary["packs"]["new"] == ["pack_00001.npz"]
    assert summary["num_poses"] == summary_ref["num_poses"]
    assert sorted(p.name for p in (out / "shards").iterdir()) == sorted(
        f"{u}.npz" for u in UNIT_IDS[2:]
    )
    units_a, units_b = read_table(ref, "units"), read_table(out, "units")
    poses_a, poses_b = read_table(ref, "poses"), read_table(out, "poses")
    assert units_a.keys() == units_b.keys() and poses_a.keys() == poses_b.keys()
    packed_rows = np.isin(units_a["unit_id"], UNIT_IDS[:2])
    half = packed_rows[poses_a["unit"]]  # poses of the packed units
    for k in units_a.keys() - {"seconds", "path"}:
        a = units_a[k]
        if k == "bps":
            a = np.where(packed_rows[:, None], a.astype(np.float16).astype(np.float32), a)
        assert np.array_equal(a, units_b[k]), k
    for k in poses_a.keys() - {"wall_time"}:
        a, b = poses_a[k], poses_b[k]
        if k in ("pose", "energy"):
            a = a.copy()
            a[half] = a[half].astype(np.float16).astype(np.float32)
        elif k not in ("unit", "success", "augmented", "source_index", "reason"):
            assert np.array_equal(a[~half], b[~half], equal_nan=True), k
            fill = np.nan if a.dtype.kind == "f" else (False if a.dtype.kind == "b" else -1)
            assert np.array_equal(b[half], np.full(half.sum(), fill, a.dtype), equal_nan=True), k
            continue
        assert np.array_equal(a, b), k
    assert open_store(out).attrs["splits"] == open_store(ref).attrs["splits"]
    # a third session resumes with everything finished: nothing runs, nothing is packed
    again = generate_packed(OBJECTS, tmp_path / "s3", CONFIG, packs, workers=1, show_progress=False)
    assert again["num_units_run"] == 0 and again["packs"]["new"] == []
    assert again["num_poses"] == summary_ref["num_poses"]


def test_other_recipe_is_refused(reference, tmp_path):
    ref, _ = reference
    packs = tmp_path / "packs"
    pack_units(ref, packs, max_units=1)
    other = GenerateConfig(directions=2, poses_per_unit=4, iterations=6, seed=1)
    with pytest.raises(ConfigError, match=r"another recipe \(differs in iterations\)"):
        generate_packed(OBJECTS, tmp_path / "d", other, packs, workers=1, show_progress=False)
    assert not (tmp_path / "d").exists()
    with pytest.raises(ConfigError, match="another recipe"):
        packed_unit_ids(packs, {**_recipe(ref), "seed": 2})


def test_unpack_gives_a_training_dataset(reference, tmp_path):
    ref, summary_ref = reference
    partial = tmp_path / "partial"
    pack_units(ref, partial, max_units=2)
    with pytest.raises(ConfigError, match="2 of the recipe's 4 units.*--partial"):
        unpack(partial, tmp_path / "x")
    assert unpack(partial, tmp_path / "x", partial=True)["num_units"] == 2
    # a partial unpack keeps every object in its final split (drawn over the recipe's)
    assert open_store(tmp_path / "x").attrs["splits"] == open_store(ref).attrs["splits"]
    # ... and the manifest lists those splits before the campaign ends
    listed = json.loads((partial / "manifest.json").read_text())["splits"]
    assert listed == open_store(ref).attrs["splits"]
    packs = tmp_path / "packs"
    pack_units(ref, packs)
    out = tmp_path / "unpacked"
    summary = unpack(packs, out)
    assert summary["num_units"] == 4 and summary["num_poses"] == summary_ref["num_poses"]
    assert _recipe(out) == _recipe(ref) and not (out / "shards").exists()
    total = sum(len(PoseDataset(out, split)) for split in ("train", "val", "test"))
    assert total == summary_ref["num_poses"]
    ds = PoseDataset(out, "train")
    if len(ds):
        item = ds[0]
        assert item["pose"].shape == (25,) and item["bps"].shape == (4096,)
    assert open_store(out).attrs["counts"] == open_store(ref).attrs["counts"]


def test_cli_pack_unpack_and_bad_input(reference, tmp_path, capsys):
    ref, summary_ref = reference
    packs = tmp_path / "packs"
    assert main(["dataset", "pack", str(ref), "--into", str(packs), "--json"]) == 0
    line = json.loads(capsys.readouterr().out)
    assert line["units"] == 4 and line["new"] == ["pack_00000.npz"]
    out = tmp_path / "out"
    assert main(["dataset", "unpack", str(packs), "--out", str(out), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["num_poses"] == summary_ref["num_poses"]
    for argv in (
        ["dataset", "pack", str(tmp_path / "nothing"), "--into", str(packs)],
        ["dataset", "unpack", str(tmp_path / "nothing"), "--out", str(out)],
        [
            "generate",
            "--objects",
            OBJECTS,
            "--out",
            str(out),
            "--iters",
            "3",
            "--packs",
            str(packs),
        ],
    ):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert err.startswith("dexnoma: error: ") and err.count("\n") == 1, err
