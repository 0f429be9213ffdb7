"""``dexnoma train`` and ``dexnoma sample`` end to end, and their bad inputs (exit 2)."""

import importlib.util
import json

import numpy as np
import pytest
import trimesh

from dexnoma.cli import main
from dexnoma.generative.checkpoint import CHECKPOINT_FILE, MODEL_FILE
from dexnoma.hand import load_hand
from dexnoma.posefile import load_poses

FAST = ["--epochs", "2", "--batch-size", "32", "--device", "cpu", "--no-tensorboard"]


def _summary(capsys):
    return json.loads(capsys.readouterr().out.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def box_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("obj") / "box.obj"
    trimesh.creation.box(extents=[0.06, 0.08, 0.1]).export(path)
    return path


def test_train_cli_writes_a_run_and_resumes(tiny_npz, tmp_path, capsys, monkeypatch):
    # the small preset's network on 120 poses, 2 epochs: a few seconds on CPU
    out = tmp_path / "run"
    rc = main(
        [
            "train",
            "--data",
            str(tiny_npz),
            "--preset",
            "small",
            "--out",
            str(out),
            *FAST[:-1],
            "--json",
        ]
    )
    assert rc == 0
    err = capsys.readouterr()
    s = json.loads(err.out.strip().splitlines()[-1])
    assert s["epochs_done"] == 2 and s["preset"] == "small" and not s["resumed"]
    assert s["num_train"] + s["num_val"] == 120 and s["num_val"] > 0
    assert s["model_mb"] <= 25.0
    assert (out / MODEL_FILE).is_file() and (out / CHECKPOINT_FILE).is_file()
    if importlib.util.find_spec("tensorboard") is not None:
        assert list((out / "tb").glob("events.out.tfevents.*"))  # TensorBoard logs
    else:  # the optional extra is missing: one line says so, the run goes on
        assert "tensorboard is not installed" in err.err and not (out / "tb").exists()
    # the same command again: a finished run, nothing to do
    rc = main(["train", "--data", str(tiny_npz), "--out", str(out), "--json"])
    s2 = _summary(capsys)
    assert rc == 0 and s2["resumed"] and s2["steps"] == s["steps"]


@pytest.mark.parametrize(
    ("make", "extra", "needle"),
    [
        ("missing", [], "no such training data"),
        ("badkeys", [], "needs arrays"),
        ("notnpz", [], "not a readable"),
        ("shape", [], "poses must be"),
        ("ok", ["--preset", "huge"], "unknown preset"),
        ("ok", ["--epochs", "0"], "epochs must be"),
        ("ok", ["--device", "tpu"], "unknown device"),
    ],
)
def test_train_cli_bad_input_exits_2(tmp_path, tiny_npz, capsys, make, extra, needle):
    data = tmp_path / "data.npz"
    if make == "badkeys":
        np.savez(data, x=np.zeros(3))
    elif make == "notnpz":
        data.write_text("hello")
    elif make == "shape":
        np.savez(data, poses=np.zeros((4, 24)), bps=np.zeros((4, 4096)))
    elif make == "ok":
        data = tiny_npz
    rc = main(["train", "--data", str(data), "--out", str(tmp_path / "run"), *FAST, *extra])
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert needle in err and len(err.splitlines()) == 1, err


def test_train_cli_resume_with_other_options_exits_2(tiny_run, tiny_npz, capsys):
    rc = main(["train", "--data", str(tiny_npz), "--out", str(tiny_run), "--epochs", "9"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "epochs=4" in err and len(err.splitlines()) == 1


def test_sample_cli_writes_an_object_frame_pose_file(
    menagerie_root, tiny_run, box_path, tmp_path, capsys
):
    out = tmp_path / "poses.npz"
    rc = main(
        [
            "sample",
            str(box_path),
            "--direction",
            "0,1",
            "--n",
            "12",
            "--model",
            str(tiny_run),
            "--steps",
            "4",
            "--device",
            "cpu",
            "--out",
            str(out),
            "--json",
        ]
    )
    assert rc == 0
    s = _summary(capsys)
    assert s["num_poses"] == 12 and s["scheduler"] == "ddim"
    pf = load_poses(out)
    assert pf.poses.shape == (12, 25) and pf.frame == "object" and pf.direction == (0.0, 1.0)
    assert len(pf.joint_names) == 16 and pf.object["sha256"]
    assert pf.config["mesh_scale"] == 1.0  # the key dexnoma validate reads
    canon = pf.labels["pose_canonical"]
    # canonical +x is the object's +y: t_obj = Rz(90°) t_canonical
    np.testing.assert_allclose(pf.poses[:, 0], -canon[:, 1], atol=1e-6)
    np.testing.assert_allclose(pf.poses[:, 1], canon[:, 0], atol=1e-6)
    np.testing.assert_array_equal(pf.poses[:, 9:], canon[:, 9:])
    assert pf.config["clearance"] is True and pf.labels["clearance_shift"].shape == (12,)
    assert np.all(pf.labels["clearance_shift"] >= 0)
    # --no-clearance: the same samples as sampled; they differ in translation and in the
    # joints clipped to the limits
    raw_out = tmp_path / "raw.npz"
    args = ["sample", str(box_path), "--direction", "0,1", "--n", "12", "--model"]
    args += [str(tiny_run), "--steps", "4", "--device", "cpu", "--out", str(raw_out)]
    assert main([*args, "--no-clearance"]) == 0
    raw = load_poses(raw_out)
    assert raw.config["clearance"] is False
    np.testing.assert_array_equal(raw.labels["clearance_shift"], 0.0)
    np.testing.assert_allclose(raw.poses[:, 3:9], pf.poses[:, 3:9], atol=1e-6)
    hand = load_hand("allegro")
    lo, hi = hand.joint_lower.numpy(), hand.joint_upper.numpy()
    np.testing.assert_allclose(pf.poses[:, 9:], np.clip(raw.poses[:, 9:], lo, hi), atol=1e-6)
    moved = np.linalg.norm(pf.poses[:, :3] - raw.poses[:, :3], axis=1)
    np.testing.assert_allclose(moved, pf.labels["clearance_shift"], atol=1e-5)


def test_sample_cli_accepts_a_point_cloud(menagerie_root, tiny_run, tmp_path, capsys):
    cloud = tmp_path / "cloud.npy"
    rng = np.random.default_rng(0)
    np.save(cloud, rng.uniform(-0.04, 0.04, size=(800, 3)) + [0, 0, 0.04])
    out = tmp_path / "poses.npz"
    rc = main(
        [
            "sample",
            str(cloud),
            "--n",
            "3",
            "--model",
            str(tiny_run),
            "--scheduler",
            "ddpm",
            "--steps",
            "5",
            "--device",
            "cpu",
            "--out",
            str(out),
            "--json",
        ]
    )
    assert rc == 0 and _summary(capsys)["num_poses"] == 3
    assert load_poses(out).object["path"].endswith("cloud.npy")


@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        (["--direction", "1,0,1"], "table plane"),
        (["--scheduler", "euler"], "unknown --scheduler"),
        (["--n", "0"], "--n must be"),
        (["--steps", "1000"], "steps must be"),
    ],
)
def test_sample_cli_bad_options_exit_2(
    menagerie_root, tiny_run, box_path, tmp_path, capsys, extra, needle
):
    rc = main(
        [
            "sample",
            str(box_path),
            "--model",
            str(tiny_run),
            "--device",
            "cpu",
            "--out",
            str(tmp_path / "x.npz"),
            *extra,
        ]
    )
    err = capsys.readouterr().err.strip()
    assert rc == 2 and needle in err and len(err.splitlines()) == 1, err


def test_sample_cli_missing_or_corrupt_model_exits_2(box_path, tmp_path, capsys):
    from dexnoma.generative.checkpoint import shipped_model_path

    if not (shipped_model_path() / MODEL_FILE).is_file():
        rc = main(["sample", str(box_path), "--out", str(tmp_path / "x.npz")])
        err = capsys.readouterr().err.strip()
        assert rc == 2 and "no shipped model" in err and "dexnoma train" in err
        assert len(err.splitlines()) == 1
    bad = tmp_path / "bad.safetensors"
    bad.write_bytes(b"not a checkpoint at all")
    rc = main(["sample", str(box_path), "--model", str(bad), "--out", str(tmp_path / "y.npz")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "not a readable safetensors" in err and len(err.splitlines()) == 1
    rc = main(["sample", str(tmp_path / "nope.obj"), "--out", str(tmp_path / "z.npz")])
    assert rc == 2 and len(capsys.readouterr().err.strip().splitlines()) == 1


def test_train_without_tensorboard_says_so_and_goes_on(tiny_npz, tmp_path, capsys, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "torch.utils.tensorboard", None)  # as if not installed
    out = tmp_path / "run"
    argv = ["train", "--data", str(tiny_npz), "--preset", "small", "--out", str(out)]
    rc = main([*argv, *FAST[:-1], "--epochs", "1", "--json"])
    captured = capsys.readouterr()
    assert rc == 0 and json.loads(captured.out.strip().splitlines()[-1])["epochs_done"] == 1
    assert "tensorboard is not installed" in captured.err and not (out / "tb").exists()
    assert (out / MODEL_FILE).is_file()
