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
        ["validate", str(leap), "--object", str(mesh_path), "--out", out, "--hand", "allegro"],
        capsys,
    )
    assert "joint order" in _run_bad(  # LEAP by name, Allegro joints inside
        ["validate", str(leap), "--object", str(mesh_path), "--out", out], capsys
    )
    assert "is a grasp test" in _run_bad(
        ["validate", str(poses_path), "--object", str(mesh_path), "--out", out]
        + ["--protocol", "dexgraspbench"],
        capsys,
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


def test_validate_reads_the_hand_from_the_pose_file(box_files, tmp_path, capsys):
    """Issue 17: a LEAP pose file validates without ``--hand leap``."""
    from dexnoma.hand import load_hand

    root, mesh_path, _, pf = box_files
    leap = load_hand("leap")
    pose = np.zeros(leap.pose_dim, dtype=np.float32)
    pose[:3] = (-0.3, 0.0, 0.1)  # far behind the box: a valid pose that pushes nothing
    pose[3], pose[7] = 1.0, 1.0  # identity rotation
    pose[9:] = leap.open_pose().numpy()
    path = save_poses(
        tmp_path / "leap.npz",
        PoseFile(
            poses=pose[None], frame="object", task="push", direction=(1.0, 0.0), hand="leap",
            joint_names=leap.joint_names,
        ),
    )  # fmt: skip
    out = tmp_path / "leap_out.npz"
    argv = ["validate", str(path), "--object", str(mesh_path), "--out", str(out), "--json"]
    assert main(argv) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["num_poses"] == 1 and summary["failure_reasons"] == {"not_moved": 1}
    labelled = load_poses(out)
    assert labelled.hand == "leap" and labelled.config["validate"]["hand"] == "leap"


def test_validate_grasp_with_the_dexgraspbench_protocol(tmp_path, capsys, menagerie_root):
    from grasp_fixtures import pinch_box

    from dexnoma.hand import load_hand
    from dexnoma.sim.scene import build_scene

    box = box_mesh()
    pinch, pose = pinch_box(build_scene(box, [box]))
    mesh_path = tmp_path / "pinch_box.obj"
    pinch.export(mesh_path)
    hand = load_hand("allegro")
    open_pose = pose.copy()
    open_pose[9:] = hand.open_pose().numpy()
    path = save_poses(
        tmp_path / "grasps.npz",
        PoseFile(
            poses=np.stack([pose, open_pose]).astype(np.float32), frame="object", task="grasp",
            direction=None, hand="allegro", joint_names=hand.joint_names,
        ),
    )  # fmt: skip
    out = tmp_path / "labelled.npz"
    argv = ["validate", str(path), "--object", str(mesh_path), "--out", str(out), "--json"]
    assert main(argv + ["--protocol", "dexgraspbench", "--workers", "1"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["protocol"] == "dexgraspbench" and summary["task"] == "grasp"
    assert summary["pregrasp_rule"] == "dexnoma"  # every grasp summary names its rule
    assert summary["success_rate"] == 0.5 and summary["failure_reasons"] == {"slipped": 1}
    assert summary["mean_q1_success"] > 0 and summary["mean_penetration"] < 1e-3
    labels = load_poses(out).labels
    assert labels["success"].tolist() == [True, False]
    assert labels["dgb_contact_num"].tolist()[0] == 3 and labels["dgb_q1"][1] == 0.0
    assert load_poses(out).config["validate"]["grasp_protocol"] == "dexgraspbench"
    # DexGraspBench's baseline-branch rule, named in the summary and saved with the labels
    assert main(argv + ["--protocol", "dexgraspbench", "--pregrasp-rule", "baseline"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["pregrasp_rule"] == "baseline"
    saved = load_poses(out).config["validate"]["dexgraspbench"]
    assert saved["pregrasp_rule"] == "baseline"
