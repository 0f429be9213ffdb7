"""``dexnoma push --depth`` / ``--cloud``: a camera's view of a box to an executed push,
and bad camera input → exit 2 with one line."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh

from dexnoma.cli import main
from dexnoma.perception.depth_io import save_depth_png
from dexnoma.planning.robot import ArmConfig
from dexnoma.planning.world import ObjectPlacement

TRUE = ObjectPlacement(0.04, -0.03, 0.3)


@pytest.fixture(scope="module")
def camera_files(tmp_path_factory, menagerie_root):
    """A noisy depth PNG of an 8 × 6 × 11 cm box seen by the eval's camera, its
    intrinsics and ``T_base_cam``, and the same view as a base-frame cloud."""
    from dexnoma.perception.camera import backproject
    from dexnoma.perception.noise import DepthNoise
    from dexnoma.perception.pipeline import simulated_views

    box = trimesh.creation.box((0.08, 0.06, 0.11))
    box.apply_translation((0.0, 0.0, 0.055))
    views = simulated_views(box, TRUE, noise=DepthNoise(), seed=0)
    root = tmp_path_factory.mktemp("camera")
    save_depth_png(root / "depth.png", views.depths[0])
    (root / "K.json").write_text(json.dumps(views.K.to_dict()))
    T_base_cam = np.linalg.inv(ArmConfig().T_world_base()) @ views.poses[0]
    (root / "T_base_cam.json").write_text(json.dumps({"T": T_base_cam.tolist()}))
    cam_points = backproject(views.depths[0], views.K)  # camera frame
    np.savez(root / "cam_cloud.npz", points=cam_points)
    np.save(root / "mm_cloud.npy", cam_points * 1000.0)
    return root


def _push(args, tmp_path, capsys):
    rc = main(["push", *args, "--method", "fixed", "--open-loop", "--out", str(tmp_path / "r"),
               "--json"])  # fmt: skip
    return rc, capsys.readouterr()


def test_push_from_a_depth_image_plans_on_the_reconstruction(camera_files, tmp_path, capsys):
    c = camera_files
    rc, io = _push(["--depth", str(c / "depth.png"), "--intrinsics", str(c / "K.json"),
                    "--camera-pose", str(c / "T_base_cam.json")], tmp_path, capsys)  # fmt: skip
    assert rc == 0, io.err
    summary = json.loads(io.out.strip().splitlines()[-1])
    assert summary["num_candidates"] == 1
    config = json.loads((tmp_path / "r" / "config.json").read_text())
    seen = config["perception"]["perceived"]
    # the box's frame seen from one side: within a centimetre or two of the truth
    assert (
        abs(seen["placement"]["x"] - TRUE.x) < 0.02 and abs(seen["placement"]["y"] - TRUE.y) < 0.02
    )
    assert abs(seen["extents_m"][2] - 0.11) < 0.006 and abs(seen["table_height_m"]) < 2e-3
    assert config["placement"] == seen["placement"]
    mesh = trimesh.load(tmp_path / "r" / "reconstruction.obj")
    assert mesh.is_watertight
    with np.load(tmp_path / "r" / "seen_points.npz") as z:
        assert z["points"].shape[1] == 3 and len(z["points"]) > 1000


def test_push_from_a_camera_frame_cloud_matches_the_depth_image(camera_files, tmp_path, capsys):
    c = camera_files
    rc, io = _push(["--cloud", str(c / "cam_cloud.npz"), "--camera-pose",
                    str(c / "T_base_cam.json")], tmp_path, capsys)  # fmt: skip
    assert rc == 0, io.err
    seen = json.loads((tmp_path / "r" / "config.json").read_text())["perception"]["perceived"]
    assert abs(seen["placement"]["x"] - TRUE.x) < 0.02


@pytest.mark.parametrize(
    "make_args, message",
    [
        (
            lambda c: [
                "--cloud",
                str(c / "mm_cloud.npy"),
                "--camera-pose",
                str(c / "T_base_cam.json"),
            ],
            "--scale 0.001",
        ),  # fmt: skip
        (lambda c: ["--depth", str(c / "depth.png")], "--intrinsics"),
        (lambda c: ["--cloud", str(c / "cam_cloud.npz"), "--position", "0,0"], "from the camera"),
        (lambda c: ["--cloud", str(c / "cam_cloud.npz"), "--reality", "gap"], "true mesh"),
        (lambda c: [str(c / "K.json"), "--cloud", str(c / "cam_cloud.npz")], "one object"),
        (lambda c: ["--cloud", str(c / "cam_cloud.npz")], "no table plane"),  # camera frame
        (
            lambda c: [
                "--depth",
                str(c / "K.json"),
                "--intrinsics",
                "1,1,1,1",
                "--camera-pose",
                "0,0,0,1,0,0,0",
            ],
            "16-bit PNG or a .npy",
        ),  # fmt: skip
    ],
)
def test_bad_camera_input_exits_2(camera_files, tmp_path, capsys, make_args, message):
    rc, io = _push(make_args(camera_files), tmp_path, capsys)
    assert rc == 2
    err = io.err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err


@pytest.mark.parametrize("kind", ["ascii", "binary"])
def test_pcd_files_are_read(tmp_path, kind):
    from dexnoma.cli.perception_input import read_pcd

    rng = np.random.default_rng(0)
    xyz = rng.random((50, 3)).astype(np.float32)
    rgb = rng.integers(0, 2**24, 50).astype(np.uint32)
    head = ("# .PCD v0.7\nVERSION 0.7\nFIELDS x y z rgb\nSIZE 4 4 4 4\nTYPE F F F U\n"
            "COUNT 1 1 1 1\nWIDTH 50\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 50\n"
            f"DATA {kind}\n")  # fmt: skip
    if kind == "ascii":
        body = "\n".join(f"{a} {b} {c} {d}" for (a, b, c), d in zip(xyz, rgb, strict=True))
        (tmp_path / "c.pcd").write_text(head + body + "\n")
    else:
        rec = np.zeros(50, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("rgb", "<u4")])
        rec["x"], rec["y"], rec["z"], rec["rgb"] = xyz[:, 0], xyz[:, 1], xyz[:, 2], rgb
        (tmp_path / "c.pcd").write_bytes(head.encode() + rec.tobytes())
    np.testing.assert_allclose(read_pcd(str(tmp_path / "c.pcd")), xyz, rtol=1e-6)


def test_push_under_the_gap_with_a_simulated_camera(tmp_path, capsys, menagerie_root):
    """``MESH --reality gap --perception depth``: the camera looks at the true object where
    it truly stands; the plan is made on its reconstruction, executed on the true mesh."""
    box = trimesh.creation.box((0.08, 0.06, 0.11))
    box.apply_translation((0.0, 0.0, 0.055))
    box.export(tmp_path / "box.obj")
    rc, io = _push([str(tmp_path / "box.obj"), "--reality", "gap", "--perception", "depth"],
                   tmp_path, capsys)  # fmt: skip
    assert rc == 0, io.err
    config = json.loads((tmp_path / "r" / "config.json").read_text())
    true = config["reality_draw"]["placement"]
    seen = config["perception"]["perceived"]["placement"]
    assert config["placement"] == seen and seen != true
    assert abs(seen["x"] - true["x"]) < 0.02 and abs(seen["y"] - true["y"]) < 0.02
    assert (tmp_path / "r" / "reconstruction.obj").is_file()
    rc, io = _push([str(tmp_path / "box.obj"), "--perception", "depth"], tmp_path, capsys)
    assert rc == 2 and "part of the gap" in io.err
