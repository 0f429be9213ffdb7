"""The fast energy means what the exact one means: on a fixed batch, the energy and its
gradient with the grid SDF (float32, as synthesis runs) agree with a float64 reference
that reads exact distances from libigl; and the same seed gives the same poses."""

import dataclasses

import igl
import numpy as np
import pytest
import torch
import trimesh

from dexnoma.hand import load_hand
from dexnoma.objects import mesh_sdf
from dexnoma.objects.sdf import ObjectSDF
from dexnoma.synthesis.energy import TERM_NAMES, Energy
from dexnoma.synthesis.init import push_init
from dexnoma.synthesis.optimizer import OptimizerConfig
from dexnoma.synthesis.run import SynthesisConfig, object_geometry, synthesize

f64 = torch.float64


class ExactSDF(torch.autograd.Function):
    """libigl's signed distance, float64, with its exact gradient ``±(p − closest) / d``."""

    @staticmethod
    def forward(ctx, points, mesh):
        v, f = mesh_sdf.mesh_arrays(mesh)
        p = points.detach().reshape(-1, 3).cpu().numpy()
        s, _, closest, _ = igl.signed_distance(p, v, f, mesh_sdf.sign_type(mesh))
        grad = np.sign(s)[:, None] * (p - closest) / np.abs(s)[:, None]
        ctx.save_for_backward(torch.from_numpy(grad).reshape(points.shape))
        return torch.from_numpy(s).reshape(points.shape[:-1])

    @staticmethod
    def backward(ctx, grad_out):
        (grad,) = ctx.saved_tensors
        return grad_out[..., None] * grad, None


@pytest.fixture(scope="module")
def bottle():
    mesh = trimesh.creation.capsule(height=0.08, radius=0.03, count=[32, 32])
    mesh.apply_translation([0, 0, 0.07])
    return mesh


def test_grid_energy_and_gradient_agree_with_exact_distances(bottle, menagerie_root):
    hand = load_hand("allegro", dtype=torch.float32)
    grid = object_geometry(bottle, torch.float32, "cpu", num_points=1000)
    exact = dataclasses.replace(
        object_geometry(bottle, f64, "cpu", num_points=1000),
        sdf=lambda p: ExactSDF.apply(p, bottle),
        inside_box=None,
    )
    u = torch.tensor([1.0, 0, 0])
    gen = torch.Generator().manual_seed(0)
    pose = push_init(hand, grid.surface_points, u, 16, gen)
    pose[:, 0] += torch.linspace(0.0, 0.03, 16)  # from clear of the object to 3 cm into it
    fast = Energy(hand, grid, u)
    ref = Energy(hand.to(f64), exact, u.double())
    # the 4 candidates nearest the surface: contacts inside the grid box, as at the end of
    # an optimisation (farther out the grid is an upper bound, as documented)
    rot, pos = ref.hand.forward_kinematics(pose.double())
    cand = ref.candidates
    d_all = ExactSDF.apply(ref.hand.points_to_frame(rot, pos, cand.link, cand.points), bottle)
    idx = d_all.abs().topk(4, dim=1, largest=False).indices
    p32 = pose.clone().requires_grad_(True)
    p64 = pose.double().requires_grad_(True)
    e32, t32 = fast(p32, idx)
    e64, t64 = ref(p64, idx)
    assert (t64["pen_hand_in_object"] > 0).sum() >= 4 and (t64["pen_object_in_hand"] > 0).any()
    h = ObjectSDF.from_mesh(bottle).spacing  # the grid's, m (cached)
    # contact distances: |Δd| per contact is the grid's error near the surface (< h / 4)
    assert (t32["dis"].double() - t64["dis"]).abs().max() < 4 * h / 4
    torch.testing.assert_close(t32["fc"].double(), t64["fc"], atol=0.05, rtol=0.05)
    # penetration sums over the points inside: each point's depth within h / 4
    for name in ("pen_hand_in_object", "pen_object_in_hand"):
        n_in = 800  # bound on the number of points inside
        assert (t32[name].double() - t64[name]).abs().max() < n_in * h / 4
    for name in set(TERM_NAMES) - {"dis", "pen_hand_in_object", "pen_object_in_hand", "fc"}:
        torch.testing.assert_close(t32[name].double(), t64[name], atol=1e-4, rtol=1e-4)
    rel = (e32.double() - e64).abs() / e64.abs().clamp_min(1.0)
    assert rel.max() < 0.1, rel  # measured: up to 6 %, from w_pen and w_dis times the above
    (g32,) = torch.autograd.grad(e32.sum(), p32)
    (g64,) = torch.autograd.grad(e64.sum(), p64)
    cos = torch.nn.functional.cosine_similarity(g32.double(), g64, dim=1)
    assert cos.min() > 0.98, cos
    assert ((g32.double() - g64).norm(dim=1) / g64.norm(dim=1)).median() < 0.05


def test_same_seed_same_poses(bottle, menagerie_root):
    cfg = SynthesisConfig(n=6, batch_size=6, seed=3, optimizer=OptimizerConfig(iterations=15))
    first = synthesize(bottle, cfg)
    second = synthesize(bottle, cfg)
    np.testing.assert_array_equal(first.poses, second.poses)
    np.testing.assert_array_equal(first.contact_idx, second.contact_idx)
    other = synthesize(bottle, dataclasses.replace(cfg, seed=4))
    assert not np.array_equal(first.poses, other.poses)
