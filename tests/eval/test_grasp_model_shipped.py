"""The grasp model shipped beside the push model (``resources/model_grasp``): the default
``grasp-model`` baseline of ``dexnoma eval`` loads it with no ``--grasp-model``, and its
samples of an unseen box are hands at the box, in the analytic grasp order."""

from __future__ import annotations

import numpy as np
import trimesh

from dexnoma.baselines.grasp import GraspQualityConfig
from dexnoma.baselines.methods import MethodContext, get_method
from dexnoma.cli import build_parser
from dexnoma.eval.config import DEFAULT_METHODS
from dexnoma.generative.checkpoint import MODEL_FILE, load_model, shipped_grasp_model_path
from dexnoma.metrics.penetration import penetration_depth


def test_the_grasp_baseline_of_eval_is_the_learned_one():
    assert "grasp-model" in DEFAULT_METHODS and "grasp" not in DEFAULT_METHODS
    args = build_parser().parse_args(["eval", "--objects", "objs", "--out", "report"])
    assert args.methods == ",".join(DEFAULT_METHODS)  # the command line's default is the same


def test_shipped_grasp_model_is_the_compact_preset_under_10_mb():
    path = shipped_grasp_model_path() / MODEL_FILE
    assert path.is_file(), "train and copy it: docs/generative.md, 'A grasp model'"
    assert path.stat().st_size <= 10e6
    model = load_model(shipped_grasp_model_path())
    assert model.config.preset == "compact"
    assert model.config.model.input_dim == 25 and model.config.model.cond_dim == 4096


def test_shipped_grasp_model_samples_hands_at_an_unseen_box(menagerie_root):
    mesh = trimesh.creation.box((0.07, 0.05, 0.12))  # a 7 × 5 × 12 cm box on the table
    mesh.apply_translation([0.0, 0.0, 0.06])
    ctx = MethodContext(mesh, steps=4)  # no grasp_model_path: the shipped model
    poses = get_method("grasp-model").candidates(ctx, np.array([1.0, 0.0, 0.0]), 16, 0)
    assert poses.shape == (16, 25) and np.isfinite(poses).all()
    # the wrist is within a hand's length of the box, not somewhere in the room
    assert np.all(np.linalg.norm(poses[:, :3] - [0.0, 0.0, 0.06], axis=1) < 0.25)
    depth = penetration_depth(ctx.hand(), poses, ctx.cache["grasp_sdf"]).max_depth
    limit = GraspQualityConfig().max_penetration
    assert (depth <= limit).any()  # the clearance leaves some within the order's bound
    within = depth <= limit
    assert not np.any(within[1:] & ~within[:-1])  # those within the bound come first
