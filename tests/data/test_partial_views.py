"""Partial camera views for training: the frames of a view, and a dataset conditioned on
them."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
import trimesh

from dexnoma.data.partial_views import (
    PartialViews,
    PartialViewsConfig,
    object_views,
    poses_into_view,
    unit_view,
)
from dexnoma.data.torch_dataset import PartialViewDataset


@pytest.fixture(scope="module")
def box_views():
    box = trimesh.creation.box((0.08, 0.05, 0.10))
    box.apply_translation((0.0, 0.0, 0.05))
    return box, object_views(box, PartialViewsConfig(views=2), seed=3)


def test_a_views_points_lie_on_the_object_in_its_frame(box_views):
    box, views = box_views
    assert len(views) == 2 and all(v is not None for v in views)
    for cloud, T_obj_view in views:
        assert cloud.shape == (4096, 3)
        in_obj = cloud @ T_obj_view[:3, :3].T + T_obj_view[:3, 3]
        _, dist, _ = trimesh.proximity.closest_point(box, in_obj[::8])
        assert np.quantile(dist, 0.95) < 0.004  # depth noise, a few mm
        # the view's frame is its reconstruction's: centred on what was seen
        assert np.linalg.norm(T_obj_view[:2, 3]) < 0.03 and abs(T_obj_view[2, 3]) < 2e-3


def test_unit_view_and_poses_into_view_agree_with_the_object_frame(box_views):
    from dexnoma.generative.sampling import poses_to_object_frame

    _, views = box_views
    cloud, T_obj_view = views[0]
    angle = math.pi / 2
    bps, T_canon_view = unit_view(cloud, T_obj_view, angle)
    assert bps.shape == (4096,) and np.isfinite(bps).all()
    rng = np.random.default_rng(0)
    poses = rng.normal(size=(5, 25))
    in_view = poses_into_view(poses, np.repeat(T_canon_view[None], 5, axis=0))
    # the same pose, taken to the object frame either way, is the same pose
    via_view = poses_to_object_frame(in_view, angle).astype(np.float64)
    direct = poses_to_object_frame(poses, angle).astype(np.float64)
    R, p = T_obj_view[:3, :3], T_obj_view[:3, 3]
    np.testing.assert_allclose(via_view[:, :3] @ R.T + p, direct[:, :3], atol=1e-5)
    np.testing.assert_allclose(via_view[:, 3:9].reshape(-1, 3) @ R.T,
                               direct[:, 3:9].reshape(-1, 3), atol=1e-5)  # fmt: skip
    np.testing.assert_array_equal(in_view[:, 9:], poses[:, 9:])


class _Base:
    """The parts of a PoseDataset the wrapper reads: 6 poses of 3 units."""

    def __init__(self):
        self.poses = torch.arange(6 * 25, dtype=torch.float32).reshape(6, 25) / 100
        self.unit = torch.tensor([0, 0, 1, 1, 2, 2])
        self.bps = torch.arange(3, dtype=torch.float32)[:, None].repeat(1, 4096)
        self.object_ids = np.array(["a", "b", "c"])

    def __len__(self):
        return 6


def test_the_partial_view_dataset_swaps_condition_and_frame_for_its_share():
    T = np.tile(np.eye(4), (3, 2, 1, 1))
    T[:, :, :3, 3] = (0.01, -0.02, 0.0)
    views = PartialViews(
        bps=np.full((3, 2, 4096), 7.0, np.float32),
        T=T,
        valid=np.array([[1, 1], [1, 1], [0, 0]], bool),
    )
    base = _Base()
    none = PartialViewDataset(base, views, 0.0)
    assert none.num_partial == 0
    np.testing.assert_array_equal(none.get_batch([0, 3])["bps"][:, 0], [0.0, 1.0])
    full = PartialViewDataset(base, views, 1.0, seed=1)
    assert full.num_partial == 4  # unit 2 has no valid view: it keeps the full cloud
    batch = full.get_batch(list(range(6)))
    np.testing.assert_array_equal(batch["bps"][:, 0], [7, 7, 7, 7, 2, 2])
    moved = batch["pose"][:4, :3] - base.poses[:4, :3]
    np.testing.assert_allclose(moved, np.tile([-0.01, 0.02, 0.0], (4, 1)), atol=1e-6)
    np.testing.assert_array_equal(batch["pose"][4:], base.poses[4:])
    again = PartialViewDataset(base, views, 0.5, seed=3)
    assert torch.equal(again.view, PartialViewDataset(base, views, 0.5, seed=3).view)


@pytest.fixture(scope="module")
def tiny_store(menagerie_root, tmp_path_factory):
    from dexnoma.data.pipeline import GenerateConfig
    from dexnoma.data.runner import generate

    out = tmp_path_factory.mktemp("views") / "store"
    config = GenerateConfig(directions=2, poses_per_unit=4, iterations=5, seed=1)
    generate("procedural:2", out, config, workers=1, show_progress=False)
    return out


def _arrays(folder):
    out = {}
    for path in sorted(folder.glob("views_*.npz")):
        with np.load(path) as z:
            out[path.name] = {k: z[k] for k in z.files}
    return out


def test_views_resume_equals_uninterrupted_and_load(tiny_store, tmp_path):
    from dexnoma.data.partial_views import build_partial_views
    from dexnoma.data.store import read_table
    from dexnoma.errors import ConfigError

    config = PartialViewsConfig(views=2, splits=("train", "val", "test"), chunk=1)
    whole = build_partial_views(tiny_store, tmp_path / "a", config)
    assert whole["chunks"] == whole["chunks_total"] == 2 and whole["objects"] == 2
    first = build_partial_views(tiny_store, tmp_path / "b", config, max_chunks=1)
    assert first["chunks"] == 1
    rest = build_partial_views(tiny_store, tmp_path / "b", config)
    assert rest["new_chunks"] == 1 and rest["chunks"] == 2
    a, b = _arrays(tmp_path / "a"), _arrays(tmp_path / "b")
    assert a.keys() == b.keys()
    for name in a:
        for key in a[name]:
            np.testing.assert_array_equal(a[name][key], b[name][key])
    units = read_table(tiny_store, "units")
    views = PartialViews.load(tmp_path / "a", len(units["split"]))
    assert views.bps.shape == (len(units["split"]), 2, 4096) and views.valid.any()
    # each unit's views differ from its full-cloud BPS (the far side is missing)
    u, v = np.argwhere(views.valid)[0]
    assert np.abs(views.bps[u, v] - units["bps"][u]).mean() > 1e-3
    with pytest.raises(ConfigError, match="other settings"):
        build_partial_views(tiny_store, tmp_path / "a", PartialViewsConfig(views=1, chunk=1))


def test_train_on_partial_views_records_them_and_resumes_only_alike(tiny_store, tmp_path, capsys):
    import json

    from dexnoma.cli import main
    from dexnoma.data.partial_views import build_partial_views

    views = tmp_path / "views"
    build_partial_views(tiny_store, views, PartialViewsConfig(views=2, splits=("train",)))
    run = tmp_path / "run"
    args = ["train", "--data", str(tiny_store), "--preset", "compact", "--epochs", "1",
            "--partial-views", str(views), "--no-tensorboard",
            "--out", str(run), "--json"]  # fmt: skip
    assert main(args) == 0
    doc = json.loads((run / "config.json").read_text())
    assert doc["config"]["train"]["partial_fraction"] == 0.5
    assert doc["data"]["partial_views"]["views"] == 2
    assert doc["data"]["partial_views"]["poses_on_a_view"] > 0
    capsys.readouterr()
    assert main([*args[:-3], "--partial-fraction", "0.9", "--out", str(run)]) == 2
    assert "partial_fraction" in capsys.readouterr().err
    assert main(["train", "--data", str(tiny_store), "--partial-fraction", "0.3",
                 "--out", str(tmp_path / "x")]) == 2  # fmt: skip
