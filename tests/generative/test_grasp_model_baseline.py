"""The learned grasp baseline samples a grasp model through the shared diffusion code."""

from __future__ import annotations

import numpy as np
import trimesh

from dexnoma.baselines.grasp import grasp_quality_order, squeeze_scores
from dexnoma.baselines.methods import MethodContext, get_method


def test_grasp_samples_ignore_the_push_and_come_best_first(tiny_run, menagerie_root):
    mesh = trimesh.creation.box((0.06, 0.06, 0.06))
    mesh.apply_translation([0.0, 0.0, 0.03])
    ctx = MethodContext(mesh, grasp_model_path=str(tiny_run), steps=2)
    grasp = get_method("grasp-model")
    a = grasp.candidates(ctx, np.array([1.0, 0.0, 0.0]), 6, 0)
    b = grasp.candidates(ctx, np.array([0.0, 1.0, 0.0]), 6, 0)
    assert a.shape == (6, 25) and np.isfinite(a).all()
    assert np.array_equal(a, b)  # a grasp does not depend on the push direction
    assert not np.array_equal(a, grasp.candidates(ctx, np.array([1.0, 0.0, 0.0]), 6, 1))
    squeeze = squeeze_scores(ctx, a)
    order = grasp_quality_order(ctx.hand(), a, ctx.cache["grasp_sdf"], squeeze=squeeze)
    assert order.tolist() == list(range(6))  # already in the analytic order
