"""Fitted covering primitives (``hand/fitting.py``) against the geometry they replace and
against MuJoCo's own distances and contacts with the real (mesh) geoms."""

import numpy as np
import pytest
import torch

from dexnoma.hand.contacts import geom_corners
from dexnoma.hand.fitting import cover_points, fit_hand_geoms, fit_primitive
from dexnoma.hand.geom_sampling import sample_surface
from dexnoma.hand.geoms import BOX, CAPSULE, MESH, CollisionGeom, primitive_sdf
from dexnoma.hand.model import load_hand

CODE = {"box": 0, "capsule": 1, "sphere": 2, "cylinder": 3}


def _sdf_to(prim, points: np.ndarray) -> np.ndarray:
    """Signed distance of link-frame points to one primitive (``Primitive`` or geom)."""
    local = torch.as_tensor((points - prim.pos) @ prim.rot)[:, None]
    code = torch.tensor([CODE[prim.kind]])
    return primitive_sdf(local, code, torch.as_tensor(prim.size)[None])[:, 0].numpy()


def test_fit_of_a_box_is_the_box_and_covers_random_clouds():
    rot = np.linalg.qr(np.random.default_rng(0).normal(size=(3, 3)))[0]
    rot *= np.sign(np.linalg.det(rot))
    box = CollisionGeom("b", 0, BOX, np.array([0.03, 0.01, 0.005]), np.array([0.1, 0, 0]), rot)
    fit = fit_primitive(cover_points(box))
    assert fit.kind == BOX
    assert fit.volume == pytest.approx(8 * 0.03 * 0.01 * 0.005, rel=1e-9)
    np.testing.assert_allclose(np.sort(fit.size), np.sort(box.size), atol=1e-12)
    rng = np.random.default_rng(1)
    for scale in ([0.05, 0.01, 0.01], [0.02, 0.02, 0.02], [0.04, 0.03, 0.002]):
        pts = rng.normal(size=(300, 3)) * scale @ rot.T
        fit = fit_primitive(pts)
        assert _sdf_to(fit, pts).max() < 1e-12  # every point inside or on it
        assert fit.volume <= 8 * np.prod(pts.max(0) - pts.min(0)) / 8 + 1e-15


def test_long_cloud_fits_a_capsule_along_its_axis():
    rng = np.random.default_rng(2)
    d = rng.normal(size=(2000, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    pts = 0.01 * d + np.array([0, 0, 1.0]) * np.sign(d[:, 2:3]) * 0.03  # a capsule's shell
    fit = fit_primitive(pts)
    assert fit.kind == CAPSULE
    assert fit.size[0] == pytest.approx(0.01, rel=1e-3)
    assert fit.size[1] == pytest.approx(0.03, rel=1e-2)
    assert abs(abs(fit.rot[2, 2]) - 1) < 1e-9


@pytest.mark.parametrize("name", ["leap", "shadow"])
def test_energy_geoms_replace_only_the_meshes(menagerie_root, name):
    hand = load_hand(name)
    real, fitted = hand.geoms, hand.energy_geoms
    assert any(g.kind == MESH for g in real) and not any(g.kind == MESH for g in fitted)
    assert len(fitted) == len(real)
    for r, f in zip(real, fitted, strict=True):
        assert f.link == r.link
        if r.kind == MESH:  # covers the mesh: every vertex inside the fitted primitive
            assert _sdf_to(f, cover_points(r)).max() < 1e-9
        else:
            assert f.kind == r.kind
            np.testing.assert_array_equal(f.size, r.size)
    for a, b in zip(fit_hand_geoms(real), fitted, strict=True):  # deterministic
        assert a.kind == b.kind and np.array_equal(a.size, b.size)
        assert np.array_equal(a.pos, b.pos) and np.array_equal(a.rot, b.rot)


def test_allegro_energy_geoms_are_its_geoms(menagerie_root):
    hand = load_hand("allegro")
    assert hand.energy_geoms is hand.geoms


def _probe_points(hand, pose, n_near: int, n_box: int, rng):
    """Pose-frame probe centres: near the fitted surfaces (±2 cm along the normal) and
    uniform in the hand's bounding box."""
    rot, pos = hand.forward_kinematics(pose[None])
    p, nrm, which = sample_surface(hand.energy_geoms, n_near, rng)
    link = torch.as_tensor([hand.energy_geoms[k].link for k in which])
    p = p + nrm * rng.uniform(-0.005, 0.02, size=(n_near, 1))
    near = hand.points_to_frame(rot, pos, link, torch.as_tensor(p))[0].numpy()
    corners = np.concatenate([geom_corners(g)[0] for g in hand.energy_geoms])
    c_link = torch.as_tensor(np.concatenate([geom_corners(g)[2] for g in hand.energy_geoms]))
    cw = hand.points_to_frame(rot, pos, c_link, torch.as_tensor(corners))[0].numpy()
    lo, hi = cw.min(0) - 0.02, cw.max(0) + 0.02
    return np.concatenate([near, rng.uniform(lo, hi, size=(n_box, 3))])


@pytest.mark.parametrize(
    ("name", "min_agreement", "max_p95_error"),
    # Measured: LEAP 0.998 / 3.5 mm (tips), Shadow 0.958 / 6.8 mm (the forearm cylinder
    # around its mesh sticks out up to 7.5 mm; fingertip boxes up to 5.3 mm).
    [("leap", 0.99, 4.5e-3), ("shadow", 0.95, 7.5e-3)],
)
def test_fitted_primitives_agree_with_mujoco_distances(
    menagerie_root, name, min_agreement, max_p95_error
):
    """A 1 cm sphere probe at random places around randomly posed hands: the contact
    verdict (signed distance < 0) of the primitives against MuJoCo's ``mj_geomDistance``
    to the real geoms (meshes as MuJoCo collides them), and the distance error."""
    from mujoco_probe import MujocoProbe

    hand = load_hand(name)
    radius = 0.01
    probe = MujocoProbe(hand, radius)
    rng = np.random.default_rng(0)
    gen = torch.Generator().manual_seed(0)
    d_mj, d_fit = [], []
    for _ in range(6):
        q = hand.joint_lower + torch.rand(hand.num_joints, generator=gen, dtype=torch.float64) * (
            hand.joint_upper - hand.joint_lower
        )
        pose = hand.identity_pose(1, q=q)[0]
        centers = _probe_points(hand, pose, 300, 100, rng)
        probe.set_pose(pose)
        d_mj.append(probe.distances(centers, distmax=0.05).min(1))
        d_fit.append(hand.signed_distance(pose[None], torch.as_tensor(centers))[0].numpy() - radius)
    d_mj, d_fit = np.concatenate(d_mj), np.concatenate(d_fit)
    far = d_mj >= 0.05 - 1e-9  # beyond mj_geomDistance's cap
    touch_mj, touch_fit = d_mj < 0, d_fit < 0
    agree = float((touch_mj == touch_fit).mean())
    recall = float(touch_fit[touch_mj].mean())
    outside = (d_mj > 0) & ~far
    err = d_mj[outside] - d_fit[outside]  # ≥ 0: the cover is never farther than the real hand
    print(
        f"{name}: {len(d_mj)} probes, {int(touch_mj.sum())} MuJoCo contacts, agreement "
        f"{agree:.3f}, recall {recall:.3f}, distance error (real − fitted) median "
        f"{1e3 * np.median(err):.2f} mm, p95 {1e3 * np.percentile(err, 95):.2f} mm, "
        f"min {1e3 * err.min():.2f} mm"
    )
    assert touch_mj.sum() > 100
    assert recall >= 0.995  # the primitives cover the real geoms
    assert agree >= min_agreement
    assert err.min() > -1e-3  # never more than 1 mm farther than MuJoCo's distance
    assert np.percentile(err, 95) < max_p95_error


@pytest.mark.parametrize("name", ["allegro", "leap", "shadow"])
def test_self_penetration_against_mujoco_self_contacts(menagerie_root, name):
    """Random joint configurations: where E_spen > 1 mm, MuJoCo (real geoms, its own
    parent/child and exclude filters) reports a penetrating hand-hand contact; the share
    of MuJoCo's self-collisions that E_spen sees is printed (spheres lie inside the
    geoms, so shallow contacts can go unseen)."""
    import mujoco

    from dexnoma.hand.keypoints import self_penetration
    from dexnoma.hand.model import load_hand_mjmodel

    hand = load_hand(name)
    model = load_hand_mjmodel(hand.spec, floating_base=True)
    data = mujoco.MjData(model)
    kp = hand.self_penetration_keypoints
    gen = torch.Generator().manual_seed(0)
    n = 400
    u = torch.rand(n, hand.num_joints, generator=gen, dtype=torch.float64)
    q = hand.joint_lower + u * (hand.joint_upper - hand.joint_lower)
    rot, pos = hand.forward_kinematics(hand.identity_pose(n, q=q))
    pen = self_penetration(kp, hand.points_to_frame(rot, pos, kp.link, kp.centers)).numpy()
    depth = np.zeros(n)
    for b in range(n):
        data.qpos[:] = 0
        data.qpos[3] = 1.0
        data.qpos[7:] = q[b].numpy()
        mujoco.mj_forward(model, data)
        depth[b] = max([-c.dist for c in data.contact[: data.ncon]], default=0.0)
    ours, theirs = pen > 1e-3, depth > 1e-3
    precision, recall = (depth[ours] > 0).mean(), ours[theirs].mean()
    print(
        f"{name}: {int(ours.sum())} of {n} configurations with E_spen > 1 mm, "
        f"{int(theirs.sum())} with a MuJoCo self-contact deeper than 1 mm; precision "
        f"{precision:.3f}, recall {recall:.3f}"
    )
    assert ours.sum() >= 5, "random configurations should produce some finger collisions"
    # Measured: precision 1.000 / 1.000 / 0.996 (a Shadow fingertip box sphere outside the
    # tip mesh), recall 0.83 / 0.76 / 0.96 (Allegro / LEAP / Shadow).
    assert precision >= 0.99
    assert recall >= 0.7


@pytest.mark.parametrize("name", ["allegro", "leap", "shadow"])
def test_dropped_keypoint_pairs_never_overlap_on_fresh_configurations(menagerie_root, name):
    """The reachability test (2,048 configurations, seed 0) drops only pairs that stay
    apart: on 1,000 other random configurations E_spen over the kept pairs equals E_spen
    over every candidate pair of the same spheres."""
    from dexnoma.hand import model as hand_model
    from dexnoma.hand.keypoints import build_keypoints, self_penetration

    hand = load_hand(name)
    pose0 = hand.identity_pose(1)
    rot0, pos0 = hand.forward_kinematics(pose0)

    def at_open(c, links):
        return hand.points_to_frame(rot0, pos0, torch.as_tensor(links), torch.as_tensor(c))[0]

    full = build_keypoints(
        hand.energy_geoms,
        hand.tree.parent,
        hand.excluded_pairs,
        lambda c, links: at_open(c, links).numpy(),
        min_radius=hand_model.KEYPOINT_MIN_RADIUS,
    )
    kept = hand.self_penetration_keypoints
    assert len(kept.pairs) < len(full.pairs)
    gen = torch.Generator().manual_seed(123)
    n = 1000
    u = torch.rand(n, hand.num_joints, generator=gen, dtype=torch.float64)
    q = hand.joint_lower + u * (hand.joint_upper - hand.joint_lower)
    rot, pos = hand.forward_kinematics(hand.identity_pose(n, q=q))
    e_full = self_penetration(full, hand.points_to_frame(rot, pos, full.link, full.centers))
    e_kept = self_penetration(kept, hand.points_to_frame(rot, pos, kept.link, kept.centers))
    assert (e_full > 0).sum() > 20
    torch.testing.assert_close(e_kept, e_full, rtol=0, atol=1e-12)
