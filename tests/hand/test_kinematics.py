"""FK against MuJoCo's own mj_kinematics (the ground truth)."""

import numpy as np
import pytest
import torch

from dexnoma.geometry.rotations import matrix_to_quat, random_rotation_matrices
from dexnoma.hand.model import load_hand, load_hand_mjmodel
from dexnoma.types import HandPose


def _random_poses(hand, n: int, seed: int) -> torch.Tensor:
    gen = torch.Generator().manual_seed(seed)
    rot = random_rotation_matrices(n, gen, dtype=torch.float64)
    t = (torch.rand(n, 3, generator=gen, dtype=torch.float64) - 0.5) * 0.6
    u = torch.rand(n, hand.num_joints, generator=gen, dtype=torch.float64)
    q = hand.joint_lower + u * (hand.joint_upper - hand.joint_lower)
    return HandPose.from_matrix(t, rot, q).to_vector()


def _mujoco_link_frames(hand, poses: torch.Tensor):
    import mujoco

    model = load_hand_mjmodel(hand.spec, floating_base=True)
    data = mujoco.MjData(model)
    ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, n) for n in hand.link_names]
    pose = HandPose.from_vector(poses)
    quat = matrix_to_quat(pose.rotation).numpy()
    # qpos order of the floating model must be [free (7), hand joints in our order]
    names = [model.joint(j).name for j in range(1, model.njnt)]
    assert tuple(names) == hand.joint_names
    xpos, xmat = [], []
    for b in range(poses.shape[0]):
        data.qpos[:3] = pose.t[b].numpy()
        data.qpos[3:7] = quat[b]
        data.qpos[7:] = pose.q[b].numpy()
        mujoco.mj_kinematics(model, data)
        xpos.append(data.xpos[ids].copy())
        xmat.append(data.xmat[ids].reshape(-1, 3, 3).copy())
    return np.stack(xpos), np.stack(xmat)


@pytest.mark.parametrize("name", ["allegro", "leap", "shadow"])
def test_fk_matches_mujoco_on_random_configurations(menagerie_root, name):
    hand = load_hand(name)
    poses = _random_poses(hand, 128, seed=1)
    rot, pos = hand.forward_kinematics(poses)
    xpos, xmat = _mujoco_link_frames(hand, poses)
    assert pos.shape == (128, len(hand.link_names), 3)
    assert np.abs(pos.numpy() - xpos).max() < 1e-6  # metres
    assert np.abs(rot.numpy() - xmat).max() < 1e-6


def test_allegro_dimensions(menagerie_root):
    hand = load_hand("allegro")
    assert hand.num_joints == 16 and hand.pose_dim == 25
    assert len(hand.link_names) == 21 and hand.link_names[0] == "palm"
    # limits straight from the MJCF: ffj1 is a "proximal" joint, -0.196 .. 1.61
    j = hand.joint_names.index("ffj1")
    assert float(hand.joint_lower[j]) == pytest.approx(-0.196)
    assert float(hand.joint_upper[j]) == pytest.approx(1.61)
    assert torch.all(hand.joint_lower < hand.joint_upper)


def test_fk_is_differentiable_float64(menagerie_root):
    hand = load_hand("allegro")
    pose = _random_poses(hand, 2, seed=3).requires_grad_(True)

    def tips(p):
        _, pos = hand.forward_kinematics(p)
        return pos[:, [5, 10, 15, 20]]

    assert torch.autograd.gradcheck(tips, (pose,), eps=1e-6, atol=1e-5)


def test_fk_float32_and_batch_consistency(menagerie_root):
    hand = load_hand("allegro")
    poses = _random_poses(hand, 8, seed=4)
    _, p64 = hand.forward_kinematics(poses)
    hand32 = hand.to(torch.float32)
    _, p32 = hand32.forward_kinematics(poses.float())
    assert p32.dtype == torch.float32
    assert torch.allclose(p32.double(), p64, atol=1e-5)
    _, single = hand.forward_kinematics(poses[3:4])
    assert torch.allclose(single[0], p64[3], atol=1e-12)


def test_wrong_pose_width_is_rejected(menagerie_root):
    hand = load_hand("allegro")
    with pytest.raises(ValueError, match="needs 25"):
        hand.forward_kinematics(torch.zeros(2, 24, dtype=torch.float64))


@pytest.mark.parametrize("name", ["allegro", "leap"])
def test_point_jacobian_matches_mujoco_mj_jac(menagerie_root, name):
    """∂x/∂q of the contact candidates (their links' joints only) against mj_jac."""
    import mujoco

    from dexnoma.hand.kinematics import point_jacobian

    hand = load_hand(name)
    poses = _random_poses(hand, 3, seed=7)
    rot, pos = hand.forward_kinematics(poses)
    cand = hand.contact_candidates()
    pick = torch.arange(0, len(cand), 37)
    link = cand.link[pick]
    x = rot[:, link] @ cand.points[pick][..., None]
    x = x.squeeze(-1) + pos[:, link]
    jac = point_jacobian(hand.tree, rot, pos, x, link)  # (B, n, 3, J)
    assert jac.shape == (3, len(pick), 3, hand.num_joints)
    model = load_hand_mjmodel(hand.spec, floating_base=True)
    data = mujoco.MjData(model)
    pose = HandPose.from_vector(poses)
    quat = matrix_to_quat(pose.rotation).numpy()
    ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, n) for n in hand.link_names]
    jacp = np.zeros((3, model.nv))
    for b in range(3):
        data.qpos[:3], data.qpos[3:7], data.qpos[7:] = pose.t[b], quat[b], pose.q[b]
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        for i, l in enumerate(link.tolist()):
            mujoco.mj_jac(model, data, jacp, None, x[b, i].numpy(), ids[l])
            np.testing.assert_allclose(jac[b, i].numpy(), jacp[:, 6:], atol=1e-9)


def test_point_jacobian_is_the_fk_derivative_float64(menagerie_root):
    """Finite differences of FK in each joint, and first-order differentiable itself."""
    from dexnoma.hand.kinematics import point_jacobian

    hand = load_hand("allegro")
    pose = _random_poses(hand, 2, seed=3)
    cand = hand.contact_candidates()
    link, local = cand.link[::50], cand.points[::50]

    def points(p):
        rot, pos = hand.forward_kinematics(p)
        return (rot[:, link] @ local[..., None]).squeeze(-1) + pos[:, link]

    rot, pos = hand.forward_kinematics(pose)
    jac = point_jacobian(hand.tree, rot, pos, points(pose), link)
    h = 1e-6
    for j in range(hand.num_joints):
        step = torch.zeros_like(pose)
        step[:, 9 + j] = h
        fd = (points(pose + step) - points(pose - step)) / (2 * h)
        torch.testing.assert_close(jac[..., j], fd, atol=1e-7, rtol=0)
    pose = pose.clone().requires_grad_(True)
    rot, pos = hand.forward_kinematics(pose)
    f = lambda p: point_jacobian(hand.tree, *hand.forward_kinematics(p), points(p), link).sum()  # noqa: E731
    assert torch.autograd.gradcheck(f, (pose,), eps=1e-6, atol=1e-5)
