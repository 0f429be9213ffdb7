import math

import pytest
import torch

from dexnoma.geometry.rotations import (
    axis_angle_to_matrix,
    matrix_to_quat,
    matrix_to_rot6d,
    normalize_rot6d,
    quat_to_matrix,
    random_rotation_matrices,
    rot6d_to_matrix,
    rotvec_to_matrix,
)
from dexnoma.types import HandPose


@pytest.fixture
def rotations() -> torch.Tensor:
    return random_rotation_matrices(500, torch.Generator().manual_seed(0), dtype=torch.float64)


def test_random_rotations_are_orthonormal(rotations):
    eye = torch.eye(3, dtype=torch.float64)
    assert torch.allclose(
        rotations.transpose(-1, -2) @ rotations, eye.expand_as(rotations), atol=1e-12
    )
    assert torch.allclose(torch.linalg.det(rotations), torch.ones(500, dtype=torch.float64))


def test_rot6d_round_trip(rotations):
    r6 = matrix_to_rot6d(rotations)
    assert r6.shape == (500, 6)
    assert torch.allclose(rot6d_to_matrix(r6), rotations, atol=1e-12)
    # the convention: first two columns stacked
    assert torch.equal(r6[:, :3], rotations[:, :, 0])
    assert torch.equal(r6[:, 3:], rotations[:, :, 1])


def test_rot6d_gram_schmidt_of_noisy_input(rotations):
    noisy = matrix_to_rot6d(rotations) * 1.7 + 0.01 * torch.randn(500, 6, dtype=torch.float64)
    r = rot6d_to_matrix(noisy)
    eye = torch.eye(3, dtype=torch.float64)
    assert torch.allclose(r.transpose(-1, -2) @ r, eye.expand_as(r), atol=1e-12)
    # the first column keeps the direction of the first input vector
    c0 = noisy[:, :3] / noisy[:, :3].norm(dim=-1, keepdim=True)
    assert torch.allclose(r[:, :, 0], c0, atol=1e-12)
    assert torch.allclose(normalize_rot6d(noisy), matrix_to_rot6d(r))


def test_quaternion_round_trip_and_wxyz_convention(rotations):
    q = matrix_to_quat(rotations)
    assert torch.all(q[:, 0] >= 0)
    assert torch.allclose(quat_to_matrix(q), rotations, atol=1e-10)
    # 90° about z, wxyz
    qz = torch.tensor([math.cos(math.pi / 4), 0, 0, math.sin(math.pi / 4)], dtype=torch.float64)
    rz = quat_to_matrix(qz)
    assert torch.allclose(
        rz @ torch.tensor([1.0, 0, 0], dtype=torch.float64),
        torch.tensor([0.0, 1.0, 0], dtype=torch.float64),
        atol=1e-12,
    )


def test_axis_angle_matches_quaternion():
    axis = torch.nn.functional.normalize(torch.randn(100, 3, dtype=torch.float64), dim=-1)
    angle = torch.rand(100, dtype=torch.float64) * 6 - 3
    q = torch.cat([torch.cos(angle / 2)[:, None], torch.sin(angle / 2)[:, None] * axis], -1)
    assert torch.allclose(axis_angle_to_matrix(axis, angle), quat_to_matrix(q), atol=1e-12)
    assert torch.allclose(rotvec_to_matrix(axis * angle[:, None]), quat_to_matrix(q), atol=1e-12)


def test_rot6d_decoding_gradient_float64():
    x = torch.randn(4, 6, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(rot6d_to_matrix, (x,))


def test_hand_pose_vector_round_trip(rotations):
    t = torch.randn(500, 3, dtype=torch.float64)
    q = torch.randn(500, 16, dtype=torch.float64)
    pose = HandPose.from_matrix(t, rotations, q)
    vec = pose.to_vector()
    assert vec.shape == (500, 25)
    back = HandPose.from_vector(vec)
    assert torch.equal(back.t, t) and torch.equal(back.q, q)
    assert torch.allclose(back.rotation, rotations, atol=1e-12)
    assert HandPose.from_vector(vec[0]).batch_size == 1
