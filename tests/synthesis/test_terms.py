"""Each energy term: shape, an analytic value on simple geometry, float64 gradients."""

import math

import pytest
import torch

from dexnoma.synthesis import terms

f64 = torch.float64


def _sphere_contacts(r: float = 0.05):
    x = torch.tensor([[r, 0, 0], [-r, 0, 0], [0, r, 0], [0, -r, 0]], dtype=f64)[None]
    return x, x / r


def test_force_closure_symmetric_grasp_on_sphere_is_zero():
    x, n = _sphere_contacts()
    e = terms.force_closure(x, n, torch.zeros(3, dtype=f64))
    assert e.shape == (1,)
    assert e.item() == pytest.approx(0.0, abs=1e-15)


def test_force_closure_one_sided_contacts():
    x = torch.tensor([[[-0.05, 0.01, 0.0], [-0.05, -0.01, 0.0]]], dtype=f64)
    n = torch.tensor([[[-1.0, 0, 0], [-1.0, 0, 0]]], dtype=f64)
    # forces add up to (-2, 0, 0); torques (0.01 ẑ and -0.01 ẑ) cancel
    assert terms.force_closure(x, n, torch.zeros(3, dtype=f64)).item() == pytest.approx(4.0)
    # about a shifted centre the torques still cancel (same normal, offsets in y sum to 0)
    c = torch.tensor([0.0, 0.0, 0.02], dtype=f64)
    torque = torch.cross(x[0] - c, n[0], dim=-1).sum(0)
    expected = 4.0 + float(torque.square().sum())
    assert terms.force_closure(x, n, c).item() == pytest.approx(expected)


def test_force_closure_gradient():
    x = torch.randn(3, 4, 3, dtype=f64, requires_grad=True)
    n = torch.nn.functional.normalize(torch.randn(3, 4, 3, dtype=f64), dim=-1).requires_grad_()
    c = torch.randn(3, dtype=f64)
    assert torch.autograd.gradcheck(lambda a, b: terms.force_closure(a, b, c), (x, n))


def _lever_jacobian(levers: list[float]) -> torch.Tensor:
    """``(1, n, 3, n)``: contact i moves along its own x at ``levers[i]`` m/rad (joint i)."""
    n = len(levers)
    jac = torch.zeros(1, n, 3, n, dtype=f64)
    for i, lever in enumerate(levers):
        jac[0, i, 0, i] = lever
    return jac


def test_squeeze_force_closure_equal_levers_is_force_closure():
    x, n = _sphere_contacts()
    n = n + torch.tensor([0.0, 0.3, 0.1], dtype=f64)  # not closed, so the value is not 0
    n = torch.nn.functional.normalize(n, dim=-1)
    c = torch.zeros(3, dtype=f64)
    jac = torch.zeros(1, 4, 3, 4, dtype=f64)
    jac[0, torch.arange(4), :, torch.arange(4)] = 0.05 * n[0]  # every ‖a_i‖ = 0.05
    got = terms.squeeze_force_closure(x, n, c, jac)
    assert got.item() == pytest.approx(terms.force_closure(x, n, c).item(), rel=1e-12)


def test_squeeze_force_closure_unequal_levers():
    """Two opposed contacts: unit forces cancel, squeeze forces 1/l² do not."""
    x = torch.tensor([[[0.05, 0, 0], [-0.05, 0, 0]]], dtype=f64)
    n = torch.tensor([[[1.0, 0, 0], [-1.0, 0, 0]]], dtype=f64)
    c = torch.zeros(3, dtype=f64)
    assert terms.force_closure(x, n, c).item() == pytest.approx(0.0, abs=1e-15)
    jac = _lever_jacobian([0.04, 0.08])
    lam = torch.tensor([1 / 0.04**2, 1 / 0.08**2], dtype=f64)
    lam = lam / lam.mean()  # 1.6 and 0.4: a net force of 1.2 along +x
    expected = float((lam[0] - lam[1]) ** 2)
    assert terms.squeeze_force_closure(x, n, c, jac).item() == pytest.approx(expected)
    assert expected == pytest.approx(1.44)
    # a contact whose normal no joint moves along gets the floor, not an infinity
    jac[0, 1, 0, 1] = 0.0
    assert torch.isfinite(terms.squeeze_force_closure(x, n, c, jac)).all()


def test_squeeze_force_closure_gradient():
    x = torch.randn(2, 4, 3, dtype=f64, requires_grad=True)
    n = torch.nn.functional.normalize(torch.randn(2, 4, 3, dtype=f64), dim=-1).requires_grad_()
    jac = (0.05 * torch.randn(2, 4, 3, 16, dtype=f64)).requires_grad_()
    c = torch.randn(3, dtype=f64)
    assert torch.autograd.gradcheck(
        lambda a, b, j: terms.squeeze_force_closure(a, b, c, j), (x, n, jac)
    )


def test_contact_distance_standoff():
    r, standoff = 0.05, 0.002
    d = torch.tensor([[standoff, standoff + 0.01, standoff - 0.003]], dtype=f64)
    assert terms.contact_distance(d, standoff).item() == pytest.approx(0.013)
    dd = torch.randn(2, 4, dtype=f64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda a: terms.contact_distance(a, standoff), (dd,))
    _ = r


def test_joint_limits():
    lower = torch.tensor([-1.0, 0.0], dtype=f64)
    upper = torch.tensor([1.0, 0.5], dtype=f64)
    q = torch.tensor([[0.0, 0.2], [1.5, -0.25]], dtype=f64)
    assert torch.allclose(terms.joint_limits(q, lower, upper), torch.tensor([0.0, 0.75], dtype=f64))


def test_penetration_terms():
    sdf_vals = torch.tensor([[0.01, -0.002, -0.003]], dtype=f64)
    assert terms.hand_in_object(sdf_vals).item() == pytest.approx(0.005)
    assert terms.object_in_hand(sdf_vals).item() == pytest.approx(0.005)
    z = torch.tensor([[0.05, -0.01, -0.02, 0.0]], dtype=f64)
    assert terms.table_penetration(z).item() == pytest.approx(0.03)


def test_self_penetration_two_spheres():
    c = torch.tensor([[[0.0, 0, 0], [0.015, 0, 0], [0.5, 0, 0]]], dtype=f64, requires_grad=True)
    radii = torch.tensor([0.01, 0.01, 0.01], dtype=f64)
    pairs = torch.tensor([[0, 1], [0, 2]])
    assert terms.self_penetration(c, radii, pairs).item() == pytest.approx(0.005)
    assert torch.autograd.gradcheck(lambda a: terms.self_penetration(a, radii, pairs), (c,))


def test_direction_and_arm_eq2():
    u = torch.tensor([1.0, 0.0, 0.0], dtype=f64)
    v = torch.tensor([[1.0, 0, 0], [0, 1.0, 0], [-2.0, 0, 0], [1.0, 0, 1.0]], dtype=f64)
    assert torch.allclose(
        terms.direction(v, u), torch.tensor([-1.0, 0.0, 1.0, -1 / math.sqrt(2)], dtype=f64)
    )
    assert torch.allclose(terms.arm(v), torch.tensor([0.0, 0.0, 0.0, 1.0], dtype=f64))
    vv = torch.randn(4, 3, dtype=f64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda a: terms.direction(a, u), (vv,))


def test_contact_spread_and_palm_distance():
    x = torch.tensor([[[0.0, 0, 0], [0.01, 0, 0], [0.1, 0, 0]]], dtype=f64)
    # only the first pair is closer than 2 cm: 0.02 - 0.01
    assert terms.contact_spread(x, 0.02).item() == pytest.approx(0.01)
    palm = torch.zeros(1, 3, dtype=f64)
    assert terms.palm_to_contact(x, palm).item() == pytest.approx(0.11 / 3)


def test_unbounded_contact_spread_is_minus_the_pairwise_distances():
    x = torch.tensor([[[0.0, 0, 0], [0.03, 0, 0], [0.0, 0.04, 0]]], dtype=f64, requires_grad=True)
    e = terms.contact_spread_unbounded(x)
    assert e.item() == pytest.approx(-(0.03 + 0.04 + 0.05))
    # it never stops pushing apart: the gradient moves every point away from the others
    (g,) = torch.autograd.grad(e.sum(), x)
    assert g[0, 1, 0] < 0 and g[0, 2, 1] < 0
    far = x.detach() * 10
    assert terms.contact_spread_unbounded(far).item() < e.item()
    assert terms.contact_spread(far, 0.02).item() == 0.0


def test_self_penetration_equals_dense_sum():
    """The culled sum equals Σ over every listed pair, in value and gradient."""
    gen = torch.Generator().manual_seed(0)
    c = (0.05 * torch.rand(6, 40, 3, generator=gen, dtype=f64)).requires_grad_(True)
    radii = 0.004 + 0.01 * torch.rand(40, generator=gen, dtype=f64)
    pairs = torch.triu_indices(40, 40, offset=1).T[::3]
    i, j = pairs[:, 0], pairs[:, 1]
    dense = (radii[i] + radii[j] - (c[:, i] - c[:, j]).norm(dim=-1)).clamp_min(0).sum(-1)
    culled = terms.self_penetration(c, radii, pairs)
    assert (dense > 0).all() and dense.min() < dense.max()
    torch.testing.assert_close(culled, dense, atol=1e-14, rtol=0)
    w = torch.linspace(1, 2, 6, dtype=f64)
    (g_dense,) = torch.autograd.grad((dense * w).sum(), c, retain_graph=True)
    (g_culled,) = torch.autograd.grad((culled * w).sum(), c)
    torch.testing.assert_close(g_culled, g_dense, atol=1e-12, rtol=0)
