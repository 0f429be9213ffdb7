"""Each energy term: shape, an analytic value on simple geometry, float64 gradients."""

import math

import numpy as np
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


def test_force_closure_torque_in_object_radii():
    x = torch.tensor([[[-0.05, 0.01, 0.0], [0.05, 0.03, 0.0]]], dtype=f64)
    n = torch.tensor([[[-1.0, 0, 0], [1.0, 0, 0]]], dtype=f64)  # forces cancel, torques not
    c = torch.zeros(3, dtype=f64)
    metres = terms.force_closure(x, n, c).item()
    radii = terms.force_closure(x, n, c, length=0.05).item()
    assert metres == pytest.approx(0.02**2) and radii == pytest.approx((0.02 / 0.05) ** 2)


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


def test_force_closure_with_friction_analytic_values():
    zero = torch.zeros(3, dtype=f64)
    x, n = _sphere_contacts()
    assert terms.force_closure(x, n, zero, length=0.05).item() < 1e-12
    # one contact: friction cannot cancel its unit normal force (t ⟂ n): E = 1
    one = terms.force_closure(x[:, :1], n[:, :1], zero, length=0.05)
    assert one.item() == pytest.approx(1.0, abs=1e-9)
    # two contacts at the same point with normals 90° apart: the residual force along
    # their bisector is √2 − μ√2 (each friction cancels at most μ of it)
    n2 = torch.tensor([[[1.0, 0, 0], [0, 1.0, 0]]], dtype=f64)
    x2 = torch.zeros(1, 2, 3, dtype=f64)
    for mu in (0.2, 0.5):
        e = terms.force_closure(x2, n2, zero, friction=mu, iterations=300)
        assert e.item() == pytest.approx(2 * (1 - mu) ** 2, rel=1e-6)
    assert terms.force_closure(x2, n2, zero, friction=1.0).item() < 1e-9
    # μ → 0 is DexGraspNet's E_fc
    xr = torch.randn(2, 4, 3, dtype=f64) * 0.05
    nr = torch.nn.functional.normalize(torch.randn(2, 4, 3, dtype=f64), dim=-1)
    assert torch.allclose(
        terms.force_closure(xr, nr, zero, friction=1e-9),
        terms.force_closure(xr, nr, zero),
    )


def test_force_closure_with_friction_matches_a_general_solver():
    scipy_optimize = pytest.importorskip("scipy.optimize")
    gen = torch.Generator().manual_seed(0)
    x = torch.randn(3, 4, 3, dtype=f64, generator=gen) * 0.05
    n = torch.nn.functional.normalize(torch.randn(3, 4, 3, dtype=f64, generator=gen), dim=-1)
    c, mu, length = torch.zeros(3, dtype=f64), 0.5, 0.05
    ours = terms.force_closure(x, n, c, friction=mu, length=length, iterations=400)
    for b in range(3):
        u, v = (t.numpy() for t in terms.tangent_basis(n[b]))
        r, nb = (x[b] / length).numpy(), n[b].numpy()

        def objective(ab, u=u, v=v, r=r, nb=nb):
            ab = ab.reshape(4, 2)
            f = nb + mu * (ab[:, :1] * u + ab[:, 1:] * v)
            return float((f.sum(0) ** 2).sum() + (np.cross(r, f).sum(0) ** 2).sum())

        cons = [
            {"type": "ineq", "fun": (lambda ab, i=i: 1.0 - ab[2 * i] ** 2 - ab[2 * i + 1] ** 2)}
            for i in range(4)
        ]
        best = scipy_optimize.minimize(objective, [0.0] * 8, constraints=cons, method="SLSQP")
        assert ours[b].item() == pytest.approx(best.fun, rel=1e-4, abs=1e-8)


def test_force_closure_with_friction_converges_at_the_default_iterations():
    """With torque arms in object radii (how E_fc uses friction) 60 steps suffice."""
    gen = torch.Generator().manual_seed(0)
    x = torch.randn(20, 4, 3, dtype=f64, generator=gen) * 0.05
    n = torch.nn.functional.normalize(torch.randn(20, 4, 3, dtype=f64, generator=gen), dim=-1)
    c = torch.zeros(3, dtype=f64)
    converged = terms.force_closure(x, n, c, length=0.05, friction=0.5, iterations=5000)
    default = terms.force_closure(x, n, c, length=0.05, friction=0.5)
    assert torch.allclose(default, converged, rtol=1e-4)


def test_force_closure_with_friction_gradient_is_the_envelope():
    """The gradient at the inner optimum equals finite differences of the re-solved E."""
    gen = torch.Generator().manual_seed(1)
    x = (torch.randn(2, 4, 3, dtype=f64, generator=gen) * 0.05).requires_grad_()
    n = torch.nn.functional.normalize(torch.randn(2, 4, 3, dtype=f64, generator=gen), dim=-1)
    n = n.requires_grad_()
    c = torch.zeros(3, dtype=f64)

    def energy(a, b):
        return terms.force_closure(a, b, c, length=0.05, iterations=2000).sum()

    gx, gn = torch.autograd.grad(energy(x, n), (x, n))
    eps = 1e-6
    for tensor, grad in ((x, gx), (n, gn)):
        d = torch.randn(tensor.shape, dtype=f64, generator=gen)
        with torch.no_grad():
            if tensor is x:
                fd = (energy(x + eps * d, n) - energy(x - eps * d, n)) / (2 * eps)
            else:
                fd = (energy(x, n + eps * d) - energy(x, n - eps * d)) / (2 * eps)
        assert (grad * d).sum().item() == pytest.approx(fd.item(), rel=1e-4, abs=1e-7)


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
