"""``dexnoma synthesize`` end to end on a procedural object, and its bad inputs."""

import json

import numpy as np
import pytest
import trimesh

from dexnoma.cli import main
from dexnoma.posefile import load_poses


@pytest.fixture(scope="module")
def box_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("obj") / "box.obj"
    trimesh.creation.box(extents=[0.06, 0.08, 0.1]).export(path)
    return path


def test_synthesize_writes_a_pose_file(menagerie_root, box_path, tmp_path, capsys):
    out = tmp_path / "poses.npz"
    rc = main(
        [
            "synthesize",
            str(box_path),
            "--task",
            "push",
            "--direction",
            "0,1",
            "--n",
            "6",
            "--iters",
            "30",
            "--seed",
            "0",
            "--out",
            str(out),
            "--json",
        ]
    )
    assert rc == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["num_poses"] == 6 and summary["task"] == "push"
    assert summary["energy_mean"] < summary["energy_initial_mean"]
    assert summary["pose_iterations_per_second"] > 0
    parts = summary["setup_seconds_decomposition"] + summary["setup_seconds_sdf_and_sampling"]
    assert summary["setup_seconds"] == pytest.approx(parts, abs=2e-3) and parts > 0
    pf = load_poses(out)
    assert pf.poses.shape == (6, 25) and pf.frame == "object"
    assert pf.direction == (0.0, 1.0) and pf.task == "push"
    assert pf.labels["contact_idx"].shape == (6, 4)
    assert np.allclose(pf.labels["energy"].shape, (6,))
    assert pf.config["optimizer"]["iterations"] == 30
    assert (tmp_path / "poses.npz.json").is_file()


def test_grasps_carry_the_squeeze_filter_scores_and_the_filter_keeps_the_predicted(
    menagerie_root, box_path, tmp_path, capsys, monkeypatch
):
    from dexnoma.synthesis import grasp_filter

    real = grasp_filter.grasp_scores

    def alternating(*a, **k):  # 40 steps give no holding grasp: predict every other one
        scores = real(*a, **k)
        scores["predicted_hold"] = np.arange(len(scores["predicted_hold"])) % 2 == 0
        return scores

    monkeypatch.setattr(grasp_filter, "grasp_scores", alternating)
    args = ["synthesize", str(box_path), "--task", "grasp", "--n", "6", "--iters", "40"]
    rc = main([*args, "--out", str(tmp_path / "all.npz"), "--json"])
    assert rc == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    labels = load_poses(tmp_path / "all.npz").labels
    assert summary["num_poses"] == summary["num_optimised"] == 6
    assert labels["squeeze_force"].shape == (6,) and (labels["squeeze_force"] >= 0).all()
    assert labels["predicted_hold"].dtype == bool
    assert summary["num_predicted_hold"] == int(labels["predicted_hold"].sum())
    rc = main([*args, "--grasp-filter", "--out", str(tmp_path / "kept.npz"), "--json"])
    assert rc == 0
    kept = load_poses(tmp_path / "kept.npz")
    want = labels["predicted_hold"]
    assert want.any() and not want.all()
    assert len(kept.poses) == int(want.sum())  # same seed: the same grasps, filtered
    assert np.allclose(kept.labels["squeeze_force"], labels["squeeze_force"][want])
    assert kept.labels["predicted_hold"].all()


@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        (["--direction", "1,0,1"], "table plane"),
        (["--direction", "0,0"], "non-zero"),
        (["--task", "throw"], "unknown task"),
        (["--hand", "robotiq"], "unknown hand"),
        (["--grasp-filter"], "--task grasp"),
    ],
)
def test_bad_options_exit_2(menagerie_root, box_path, tmp_path, capsys, extra, needle):
    rc = main(
        [
            "synthesize",
            str(box_path),
            "--n",
            "2",
            "--iters",
            "1",
            "--out",
            str(tmp_path / "x.npz"),
            *extra,
        ]
    )
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert needle in err and len(err.splitlines()) == 1


def test_missing_mesh_exit_2(tmp_path, capsys):
    rc = main(["synthesize", str(tmp_path / "nope.obj"), "--out", str(tmp_path / "x.npz")])
    assert rc == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
