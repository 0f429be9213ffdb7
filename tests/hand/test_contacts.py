"""Contact candidates (Table II), surface points, hand signed distance, keypoints."""

import numpy as np
import pytest
import torch

from dexnoma.hand.contacts import REGION_LINK, REGION_PALM, REGION_TIP
from dexnoma.hand.geoms import primitive_sdf
from dexnoma.hand.keypoints import self_penetration
from dexnoma.hand.model import load_hand, load_hand_mjmodel

PAPER_FINGER_LINKS = {  # Table II, DexGraspNet numbering → Menagerie bodies
    1: "ff_proximal",
    2: "ff_medial",
    3: "ff_distal",
    5: "mf_proximal",
    6: "mf_medial",
    7: "mf_distal",
    9: "rf_proximal",
    10: "rf_medial",
    11: "rf_distal",
    14: "th_medial",
    15: "th_distal",
}


@pytest.fixture(scope="module")
def allegro(menagerie_root):
    return load_hand("allegro")


def _link_sdf(hand, link: int, points_link: torch.Tensor) -> torch.Tensor:
    """Signed distance of link-frame points to the collision geoms of one link."""
    gs = hand.geom_set
    sel = gs.link == link
    local = torch.einsum("pgi,gij->pgj", points_link[:, None] - gs.pos[sel][None], gs.rot[sel])
    return primitive_sdf(local, gs.kind_code[sel], gs.size[sel]).min(-1).values


def test_table_ii_counts(allegro):
    cand = allegro.contact_candidates()
    per_link = {k: v[0].shape[0] for k, v in cand.per_link().items()}
    for tip in ("ff_tip", "mf_tip", "rf_tip", "th_tip"):
        assert per_link.pop(tip) == 96
    assert per_link.pop("palm") == 128
    assert per_link == {name: 16 for name in PAPER_FINGER_LINKS.values()}
    assert len(cand) == 4 * 96 + 11 * 16 + 128
    assert int((cand.region == REGION_TIP).sum()) == 384
    assert int((cand.region == REGION_LINK).sum()) == 176
    assert int((cand.region == REGION_PALM).sum()) == 128


def test_candidates_lie_on_link_surfaces_with_outward_normals(allegro):
    cand = allegro.contact_candidates()
    assert torch.allclose(cand.normals.norm(dim=-1), torch.ones(len(cand), dtype=torch.float64))
    eps = 1e-4
    for link in torch.unique(cand.link).tolist():
        sel = cand.link == link
        p, n = cand.points[sel], cand.normals[sel]
        assert _link_sdf(allegro, link, p).abs().max() < 1e-9
        assert torch.allclose(
            _link_sdf(allegro, link, p + eps * n),
            torch.full((len(p),), eps, dtype=torch.float64),
            atol=1e-9,
        )
        assert torch.all(_link_sdf(allegro, link, p - eps * n) < 0)


def test_tip_candidates_uniform_on_distal_hemisphere(allegro):
    cand = allegro.contact_candidates()
    for tip in ("ff_tip", "th_tip"):
        link = allegro.link_names.index(tip)
        (geom,) = [g for g in allegro.geoms if g.link == link]
        p = cand.points[cand.link == link].numpy()
        cap_center = geom.pos + geom.rot @ np.array([0, 0, geom.size[1]])
        d = (p - cap_center) / geom.size[0]
        assert np.allclose(np.linalg.norm(d, axis=1), 1.0)
        axis = geom.rot[:, 2]
        z = d @ axis
        assert np.all(z >= -1e-12)  # the distal hemisphere only
        assert abs(z.mean() - 0.5) < 0.1  # uniform on a hemisphere: E[z] = 1/2
        assert np.all(np.abs((d - np.outer(z, axis)).mean(0)) < 0.25)  # ~4 sigma for n = 96


def test_candidates_deterministic_in_seed(menagerie_root):
    a = load_hand("allegro", candidate_seed=7).contact_candidates()
    b = load_hand("allegro", candidate_seed=7).contact_candidates()
    c = load_hand("allegro", candidate_seed=8).contact_candidates()
    assert torch.equal(a.points, b.points) and torch.equal(a.normals, b.normals)
    assert not torch.equal(a.points, c.points)
    assert torch.equal(a.link, c.link)


def test_surface_points_on_hand_surface(allegro):
    sp = allegro.surface_points(2000, seed=0)
    assert sp.points.shape == (2000, 3)
    pose = allegro.identity_pose(1)
    rot, pos = allegro.forward_kinematics(pose)
    world = allegro.points_to_frame(rot, pos, sp.link, sp.points)
    sdf = allegro.signed_distance(pose, world, rot, pos)[0]
    # on the surface of the union: never outside; inside only where geoms overlap
    assert sdf.max() < 1e-9
    assert (sdf > -1e-9).float().mean() > 0.8
    assert set(sp.link.tolist()) == set(range(len(allegro.link_names)))


def test_hand_signed_distance_analytic_box(allegro):
    """A point straight out of the palm's inner face: distance = offset from the face."""
    pose = allegro.identity_pose(1)
    palm = [g for g in allegro.geoms if g.link == allegro.palm_index]
    (box,) = palm
    face_x = box.pos[0] + box.size[0]  # the +x face, where v_palm = +x points
    pts = torch.tensor(
        [[face_x + 0.01, 0.0, box.pos[2]], [face_x - 0.005, 0.0, box.pos[2]]], dtype=torch.float64
    )
    sdf = allegro.signed_distance(pose, pts)[0]
    assert sdf[0].item() == pytest.approx(0.01, abs=1e-12)
    assert sdf[1].item() == pytest.approx(-0.005, abs=1e-12)


def test_palm_normal_points_where_fingers_curl(allegro):
    pose = allegro.identity_pose(
        1, q=torch.zeros(16, dtype=torch.float64).clamp(allegro.joint_lower, allegro.joint_upper)
    )
    rot, pos = allegro.forward_kinematics(pose)
    tip = allegro.link_names.index("mf_tip")
    curled = pose.clone()
    curled[0, 9 + allegro.joint_names.index("mfj1")] = 1.2
    _, pos2 = allegro.forward_kinematics(curled)
    v = allegro.palm_normal(pose)[0]
    assert torch.allclose(v.norm(), torch.tensor(1.0, dtype=torch.float64))
    assert torch.dot(pos2[0, tip] - pos[0, tip], v) > 0.03


def test_self_penetration_zero_at_open_pose(allegro):
    kp = allegro.self_penetration_keypoints
    assert len(kp.pairs) > 0
    rot, pos = allegro.forward_kinematics(allegro.identity_pose(1))
    centers = allegro.points_to_frame(rot, pos, kp.link, kp.centers)
    assert self_penetration(kp, centers).item() == 0.0


def test_self_penetration_implies_mujoco_contact(menagerie_root, allegro):
    """Keypoint spheres sit inside the collision boxes, so our overlap ⇒ MuJoCo sees it."""
    import mujoco

    model = load_hand_mjmodel(allegro.spec, floating_base=True)
    data = mujoco.MjData(model)
    kp = allegro.self_penetration_keypoints
    gen = torch.Generator().manual_seed(0)
    n = 300
    q = allegro.joint_lower + torch.rand(n, 16, generator=gen, dtype=torch.float64) * (
        allegro.joint_upper - allegro.joint_lower
    )
    pose = allegro.identity_pose(n, q=q)
    rot, pos = allegro.forward_kinematics(pose)
    pen = self_penetration(kp, allegro.points_to_frame(rot, pos, kp.link, kp.centers))
    hits = torch.nonzero(pen > 1e-3).flatten().tolist()
    assert len(hits) >= 5, "random configurations should produce some finger collisions"
    for b in hits:
        data.qpos[:] = 0
        data.qpos[3] = 1.0
        data.qpos[7:] = q[b].numpy()
        mujoco.mj_forward(model, data)
        assert data.ncon > 0 and min(c.dist for c in data.contact[: data.ncon]) < 0


@pytest.mark.parametrize("name", ["leap", "shadow"])
def test_other_hands_have_candidates(menagerie_root, name):
    hand = load_hand(name)
    cand = hand.contact_candidates()
    spec = hand.spec
    expected = (
        len(spec.tip_bodies) * spec.num_tip_candidates
        + len(spec.finger_link_bodies) * spec.num_link_candidates
        + spec.num_palm_candidates
    )
    assert len(cand) == expected
    assert torch.allclose(cand.normals.norm(dim=-1), torch.ones(len(cand), dtype=torch.float64))


def test_sparse_penetration_depth_matches_dense_sdf(allegro):
    gen = torch.Generator().manual_seed(5)
    pose = allegro.identity_pose(6)
    pose[:, :3] += 0.02 * torch.randn(6, 3, generator=gen, dtype=torch.float64)
    points = (torch.rand(800, 3, generator=gen, dtype=torch.float64) - 0.5) * 0.2
    points[:, 2] += 0.02
    pose.requires_grad_(True)
    dense = (-allegro.signed_distance(pose, points)).clamp_min(0)
    sparse = allegro.penetration_depth(pose, points)
    assert (dense > 0).sum() > 20
    assert torch.allclose(sparse, dense, atol=1e-12)
    g_dense = torch.autograd.grad(dense.sum(), pose)[0]
    g_sparse = torch.autograd.grad(sparse.sum(), pose)[0]
    assert torch.allclose(g_sparse, g_dense, atol=1e-9)


def test_surface_points_with_corners_lie_on_the_hand(allegro):
    sp = allegro.surface_points(100, seed=0, with_corners=True)
    n_boxes = sum(g.kind == "box" for g in allegro.geoms)
    n_round = len(allegro.geoms) - n_boxes
    assert sp.points.shape == (100 + 8 * n_boxes + 18 * n_round, 3)
    pose = allegro.identity_pose(1)
    rot, pos = allegro.forward_kinematics(pose)
    world = allegro.points_to_frame(rot, pos, sp.link, sp.points)
    assert allegro.signed_distance(pose, world, rot, pos).max() < 1e-9
