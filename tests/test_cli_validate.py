"""``dexnoma validate``: labels, JSON summary, augmentation, bad input → exit 2."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent / "sim"))
from sim_fixtures import box_mesh, flat_pose  # noqa: E402

from dexnoma.cli import main  # noqa: E402
from dexnoma.posefile import PoseFile, load_poses, save_poses  # noqa: E402


@pytest.fixture(scope="module")
def box_files(tmp_path_factory, menagerie_root):
    from dexnoma.hand import load_hand
    from dexnoma.sim.scene import build_scene

    root = tmp_path_factory.mktemp("validate")
    mesh = box_mesh()
    mesh_path = root / "box.obj"
    mesh.export(mesh_path)
    hand = load_hand("allegro")
    good = flat_pose(build_scene(mesh, [mesh]), hand.open_pose().numpy())
    inside = good.copy()
    inside[0] += 0.02
    pf = PoseFile(
        poses=np.stack([good, inside]).astype(np.float32),
        frame="object",
        task="push",
        direction=(1.0, 0.0),
        hand="allegro",
        joint_names=hand.joint_names,
        labels={"energy": np.array([1.0, 2.0])},
    )
    poses_path = save_poses(root / "poses.npz", pf)
    return root, mesh_path, poses_path, pf


def test_validate_labels_and_json(box_files, capsys):
    root, mesh_path, poses_path, _ = box_files
    out = root / "labelled.npz"
    argv = ["validate", str(poses_path), "--object", str(mesh_path), "--out", str(out)]
    assert main(argv + ["--json", "--workers", "2", "--augment"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == 1
    summary = json.loads(lines[0])
    assert summary["success_rate"] == 0.5
    assert summary["failure_reasons"] == {"penetration_object": 1}
    assert summary["num_augment_trials"] == 10 and summary["trials_per_second"] > 0
    pf = load_poses(out)
    n_kept = summary["num_augmented_kept"]
    assert len(pf) == 2 + n_kept and n_kept >= 1
    assert pf.labels["success"].tolist()[:2] == [True, False]
    assert pf.labels["reason"].tolist()[:2] == ["ok", "penetration_object"]
    assert pf.labels["success"][2:].all() and (pf.labels["source_index"][2:] == 0).all()
    assert pf.labels["augmented"].tolist() == [False, False] + [True] * n_kept
    assert (pf.labels["energy"][2:] == 1.0).all()  # inherited from the source pose
    assert pf.labels["final_object_pose"].shape == (len(pf), 7)
    assert pf.config["validate"]["push"]["distance"] == 0.2
    assert json.loads(Path(str(out) + ".json").read_text())["summary"]["num_poses"] == 2


def _run_bad(argv, capsys) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("dexnoma: error:")
    return err[0]


def test_bad_input_exits_2(box_files, tmp_path, capsys):
    root, mesh_path, poses_path, pf = box_files
    out = str(tmp_path / "o.npz")
    msg = _run_bad(
        ["validate", str(tmp_path / "nope.npz"), "--object", str(mesh_path), "--out", out], capsys
    )
    assert "does not exist" in msg
    junk = tmp_path / "junk.npz"
    junk.write_text("not a pose file")
    assert "not a readable pose file" in _run_bad(
        ["validate", str(junk), "--object", str(mesh_path), "--out", out], capsys
    )
    leap = save_poses(tmp_path / "leap.npz", PoseFile(**{**pf.__dict__, "hand": "leap"}))
    assert "--hand leap" in _run_bad(
        ["validate", str(leap), "--object", str(mesh_path), "--out", out], capsys
    )
    assert "mesh file not found" in _run_bad(
        ["validate", str(poses_path), "--object", str(tmp_path / "no.obj"), "--out", out], capsys
    )
    assert not Path(out).exists()


def test_validate_grasp_task_runs_the_grasp_tests(box_files, tmp_path, capsys):
    root, mesh_path, _, pf = box_files
    away = pf.poses[:1].copy()
    away[0, 0] -= 0.05  # nothing holds the box: the force test fails
    grasp = save_poses(
        tmp_path / "grasp.npz",
        PoseFile(**{**pf.__dict__, "poses": away, "task": "grasp", "labels": {}}),
    )
    out = tmp_path / "g.npz"
    argv = ["validate", str(grasp), "--object", str(mesh_path), "--out", str(out), "--json"]
    assert main(argv) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["task"] == "grasp" and summary["failure_reasons"] == {"slipped": 1}
