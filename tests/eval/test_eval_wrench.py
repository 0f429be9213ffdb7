"""Q1 / epsilon quality against hand-derived values and known properties."""

from __future__ import annotations

import time

import numpy as np
import pytest
import torch
from eval_fixtures import fingers_down, pinch
from scipy.spatial.transform import Rotation

from dexnoma.errors import ConfigError
from dexnoma.metrics.contacts import ContactConfig, link_contacts
from dexnoma.metrics.wrench import (
    Q1Config,
    contact_wrenches,
    friction_cone_edges,
    hand_q1,
    q1_from_wrenches,
    q1_quality,
)

AXES = np.vstack([np.eye(3), -np.eye(3)])
TETRA = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]]) / np.sqrt(3)


def cube_grasp(half: float, offset: float, faces=(1, -1)):
    """Frictionless contacts on the faces of a cube of half-size ``half``, two per face at
    ±``offset`` along the next axis (x faces offset along y, y along z, z along x)."""
    pts, nrm = [], []
    for i in range(3):
        for s in faces:
            for sign in (1, -1):
                n = s * np.eye(3)[i]
                pts.append(half * n + sign * offset * np.eye(3)[(i + 1) % 3])
                nrm.append(n)
    return np.array(pts), np.array(nrm)


@pytest.mark.parametrize("a", [0.25, 0.5, 1.0, 2.0])
def test_frictionless_cube_grasp_hand_computed(a):
    """Wrenches (ρ = L): x faces give (±e_x, ±a e_τz), y faces (±e_y, ±a e_τx), z faces
    (±e_z, ±a e_τy): three rectangles [-1, 1] × [-a, a] in orthogonal planes. The support
    function of their hull is max_i h_i(u_i) >= min(1, a) max_i |u_i|, with equality when
    every u_i points along a rectangle's short axis and |u_i| = 1/√3, so Q1 = min(1, a)/√3."""
    half = 0.03
    p, n = cube_grasp(half, a * half)
    assert q1_quality(p, n, mu=0.0, length=half) == pytest.approx(min(1, a) / np.sqrt(3), 1e-9)


def test_q1_is_invariant_to_rigid_motion_and_scale():
    p, n = cube_grasp(0.03, 0.015)
    ref = q1_quality(p, n, mu=0.0, length=0.03)
    rot = Rotation.random(random_state=3).as_matrix()
    shift = np.array([0.1, -0.2, 0.05])
    moved = q1_quality(p @ rot.T + shift, n @ rot.T, mu=0.0, center=shift, length=0.03)
    assert moved == pytest.approx(ref, rel=1e-9)
    for s in (0.01, 10.0):  # torques / ρ do not change when lengths scale together
        assert q1_quality(s * p, n, mu=0.0, length=0.03 * s) == pytest.approx(ref, rel=1e-9)
        assert q1_quality(s * TETRA, TETRA, 0.5) == pytest.approx(q1_quality(TETRA, TETRA, 0.5))


def test_one_sided_grasps_have_zero_quality():
    # frictional contacts on the +x, +y, +z faces only: every force has f·(1,1,1) <= -1 +
    # mu √2 < 0, so the hull (6-D, 48 wrenches) misses the origin
    p, n = cube_grasp(0.03, 0.015, faces=(1,))
    assert np.linalg.matrix_rank(contact_wrenches(p, n, 0.3)) == 6
    assert q1_quality(p, n, mu=0.3) == 0.0
    # contacts within 30° of a sphere's north pole, mu < cot 30°: no force with f_z > 0
    rng = np.random.default_rng(0)
    polar, azim = rng.uniform(0, np.pi / 6, 10), rng.uniform(0, 2 * np.pi, 10)
    cap = np.stack([np.sin(polar) * np.cos(azim), np.sin(polar) * np.sin(azim), np.cos(polar)], 1)
    assert q1_quality(cap, cap, mu=1.0) == 0.0
    # frictionless contacts on a sphere: no torque about the centre, whatever the contacts
    many = rng.normal(size=(30, 3))
    many /= np.linalg.norm(many, axis=1, keepdims=True)
    assert q1_quality(0.05 * many, many, mu=0.0) == 0.0
    assert q1_quality(0.05 * many, many, mu=0.5) > 0.0


@pytest.mark.parametrize("k", [8, 12])
def test_six_contact_sphere_grasp(k):
    """Six contacts at ±e_i on a sphere (ρ = radius). Torques come from friction alone:
    |τ| <= mu and τ ⊥ e_i at contact i, so in the pure-torque direction (1, 1, 1)/√3 the
    support is at most mu √(2/3): Q1 <= mu √(2/3), for any cone linearisation. The circular
    cone reaches the bound; a k-edge cone contains the circular cone of mu cos(π/k)."""
    for seed in range(3):
        rot = Rotation.random(random_state=seed).as_matrix()
        for mu in (0.2, 0.5):
            q = q1_quality(0.04 * AXES @ rot.T, AXES @ rot.T, mu, num_edges=k)
            bound = mu * np.sqrt(2 / 3)
            assert np.cos(np.pi / k) * bound - 1e-9 <= q <= bound + 1e-9


def test_q1_grows_with_friction_and_contacts():
    values = [q1_quality(TETRA, TETRA, mu) for mu in (0.1, 0.3, 0.6, 1.0)]
    assert values[0] > 0 and np.all(np.diff(values) > 0)
    more = q1_quality(np.vstack([TETRA, AXES]), np.vstack([TETRA, AXES]), 0.3)
    assert more >= values[1]


def test_q1_is_the_minimum_of_the_support_function():
    rng = np.random.default_rng(1)
    p = rng.normal(size=(20, 3))
    p /= np.linalg.norm(p, axis=1, keepdims=True)
    w = contact_wrenches(p, p, 0.5)
    start = time.perf_counter()
    q = q1_from_wrenches(w)
    assert time.perf_counter() - start < 2.0  # 20 contacts x 8 edges: ~0.1 s
    u = rng.normal(size=(20000, 6))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    support = (u @ w.T).max(axis=1)  # the ball of radius q fits: every support >= q
    assert q > 0 and support.min() >= q - 1e-12
    assert support.min() < 2.0 * q  # and random directions come close to it


def test_friction_cone_edges():
    n = np.array([[0.0, 0.0, 2.0], [1.0, 1.0, 0.0]])
    e = friction_cone_edges(n, 0.4, 6)
    unit = n / np.linalg.norm(n, axis=1, keepdims=True)
    normal_part = np.einsum("ckj,cj->ck", e, unit)
    np.testing.assert_allclose(normal_part, -1.0, atol=1e-12)  # pushes into the object
    tangential = e - normal_part[..., None] * unit[:, None]
    np.testing.assert_allclose(np.linalg.norm(tangential, axis=-1), 0.4, atol=1e-12)
    np.testing.assert_allclose(tangential.sum(axis=1), 0.0, atol=1e-12)  # evenly spread


def test_contacts_from_the_grid_sdf_match_the_analytic_sphere(sphere_sdf):
    x = torch.as_tensor(0.035 * np.vstack([AXES, TETRA]))
    normals = sphere_sdf.normals(x).numpy()
    ref = q1_quality(x.numpy(), np.vstack([AXES, TETRA]), 0.5, length=0.035)
    assert q1_quality(x.numpy(), normals, 0.5, length=0.035) == pytest.approx(ref, rel=0.05)


def test_hand_q1_on_a_pinch_and_on_a_flat_face(allegro, sphere_sdf, slab_sdf):
    pose = pinch(allegro)
    cfg = Q1Config(mu=0.5, contact=ContactConfig(0.004))
    (contacts,) = link_contacts(allegro, pose, sphere_sdf, cfg.contact)
    assert {"mf_tip", "th_tip"} <= set(contacts.links) and len(contacts) == 4
    q = hand_q1(allegro, pose, sphere_sdf, cfg)
    assert q.shape == (1,) and q[0] > 0.01
    direct = q1_quality(contacts.points, contacts.normals, 0.5, center=np.zeros(3), length=0.035)
    assert q[0] == pytest.approx(direct, rel=1e-3)  # centre of mass 0, ρ = the radius
    by_mu = [hand_q1(allegro, pose, sphere_sdf, Q1Config(mu, 8, cfg.contact))[0] for mu in (0.3, 1)]
    assert by_mu[0] < q[0] < by_mu[1]
    # three fingertips on the slab's top face: all pushing down, no force closure
    flat = fingers_down(allegro, 0.05, 0.001)
    assert hand_q1(allegro, flat, slab_sdf, cfg).tolist() == [0.0]


def test_degenerate_and_bad_input():
    assert q1_quality(np.zeros((0, 3)), np.zeros((0, 3))) == 0.0
    assert q1_from_wrenches(np.eye(6)) == 0.0  # 6 wrenches: no interior
    with pytest.raises(ConfigError, match="one normal per point"):
        q1_quality(TETRA, TETRA[:3])
    with pytest.raises(ConfigError, match="zero vector"):
        q1_quality(TETRA, np.vstack([TETRA[:3], np.zeros(3)]))
    with pytest.raises(ConfigError, match="mu"):
        Q1Config(mu=-0.1)
    with pytest.raises(ConfigError, match="num_edges"):
        Q1Config(num_edges=2)
    with pytest.raises(ConfigError, match="length"):
        q1_quality(TETRA, TETRA, length=0.0)
