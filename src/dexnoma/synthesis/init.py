"""Initial hand poses for the optimiser, in the object frame.

- push / pull: the palm's inner face on the trailing side of the object relative to
  ``u_dir``, facing ``u_dir``, fingers between straight down and sideways (``roll``), so
  that the wrist is above or beside the palm where an arm can reach it; jitter in gap,
  lateral offset, height and orientation; joints around the open pose; then lifted until
  the whole hand is ``table_clearance`` above the table.
- grasp: DexGraspNet-style, on the object's convex hull inflated by a random gap, the palm
  facing the hull, any roll; hull faces pointing down (the table side) are skipped; the
  joints (around the open pose) curl a random fraction ``grasp_curl`` of the way to the
  middle of their ranges (fingers half closed, the thumb towards opposition).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
from scipy.spatial import ConvexHull
from torch import Tensor

from dexnoma.geometry.rotations import matrix_to_rot6d, rotvec_to_matrix
from dexnoma.hand.model import HandModel


@dataclass(frozen=True)
class InitConfig:
    """Jitter ranges for the initial poses (metres, radians)."""

    gap: tuple[float, float] = (0.01, 0.04)  # palm face to object, along −u_dir / hull normal
    lateral: float = 0.3  # fraction of the object's half-width across u_dir
    height: tuple[float, float] = (0.25, 0.75)  # fraction of the object height
    min_height: float = 0.02  # palm-face centre above the table (m)
    roll_center: float = math.pi  # finger direction about u_dir: 0 up, π down
    roll_max: float = math.pi / 2  # ± around roll_center: from down to sideways
    table_clearance: float = 0.005  # lowest hand point above the table after the init (m)
    tilt_max: float = math.radians(15.0)  # random extra rotation about a random axis
    joint_std: float = 0.15  # rad, around the open pose
    grasp_curl: tuple[float, float] = (0.0, 0.0)  # grasp: fraction from open to mid-range


def hand_frame_axes(hand: HandModel) -> tuple[Tensor, Tensor, Tensor]:
    """Palm-frame ``(palm normal, finger direction, palm-face centre)`` at the open pose.

    The finger direction is the mean palm→fingertip direction orthogonalised against the
    palm normal; the face centre is the palm centre moved along the normal to the palm's
    surface.
    """
    cand = hand.contact_candidates().to(torch.float64, "cpu")
    h = hand.to(torch.float64, "cpu")
    rot, pos = h.forward_kinematics(h.identity_pose(1))
    n = h.palm_normal_local
    tips = torch.stack([pos[0, h.link_names.index(t)] for t in h.spec.tip_bodies])
    palm_pts = cand.points[cand.link == h.palm_index]
    center = palm_pts.mean(0)
    f = (tips - center).mean(0)
    f = f - (f @ n) * n
    face = center + n * ((palm_pts - center) @ n).max()
    return n, f / f.norm(), face


def _frame(a: Tensor, b: Tensor) -> Tensor:
    """Orthonormal ``(…, 3, 3)`` with columns ``[a, b, a × b]`` (a, b unit and orthogonal)."""
    return torch.stack([a, b, torch.cross(a, b, dim=-1)], dim=-1)


def _place(hand: HandModel, rot: Tensor, face_target: Tensor, q: Tensor) -> Tensor:
    _, _, face_local = hand_frame_axes(hand)
    t = face_target - (rot @ face_local.to(rot))
    return torch.cat([t, matrix_to_rot6d(rot), q], dim=-1)


def _joints(hand: HandModel, n: int, std: float, gen: torch.Generator) -> Tensor:
    q = hand.open_pose().double().cpu() + std * torch.randn(
        n, hand.num_joints, generator=gen, dtype=torch.float64
    )
    return torch.maximum(
        torch.minimum(q, hand.joint_upper.double().cpu()), hand.joint_lower.double().cpu()
    )


def _jitter(rot: Tensor, tilt_max: float, gen: torch.Generator) -> Tensor:
    n = rot.shape[0]
    axis = torch.nn.functional.normalize(
        torch.randn(n, 3, generator=gen, dtype=torch.float64), dim=-1
    )
    angle = tilt_max * torch.rand(n, 1, generator=gen, dtype=torch.float64)
    return rotvec_to_matrix(axis * angle) @ rot


def push_init(
    hand: HandModel,
    object_points: Tensor,
    u_dir: Tensor,
    n: int,
    gen: torch.Generator,
    config: InitConfig = InitConfig(),
) -> Tensor:
    """``(n, D)`` initial push/pull poses. ``object_points (P, 3)``, ``u_dir (3,)`` unit."""
    pts = object_points.double().cpu()
    u = u_dir.double().cpu()
    z = torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64)
    side = torch.cross(z, u, dim=-1)
    n_l, f_l, _ = hand_frame_axes(hand)

    def rand(lo: float, hi: float) -> Tensor:
        return lo + (hi - lo) * torch.rand(n, 1, generator=gen, dtype=torch.float64)

    roll = config.roll_center + rand(-config.roll_max, config.roll_max)
    fingers = torch.cos(roll) * z + torch.sin(roll) * side  # (n, 3), ⟂ u
    world = _frame(u.expand(n, 3), fingers)
    local = _frame(n_l, f_l)
    rot = _jitter(world @ local.T, config.tilt_max, gen)
    trailing = (pts @ u).min()
    half_width = (pts @ side).abs().max()
    height = pts[:, 2].max()
    face = (
        (trailing - rand(*config.gap)) * u
        + rand(-1, 1) * config.lateral * half_width * side
        + torch.clamp(rand(*config.height) * height, min=config.min_height) * z
    )
    q = _joints(hand, n, config.joint_std, gen)
    pose = lift_above_table(hand, _place(hand, rot, face, q), config.table_clearance)
    return pose.to(hand.dtype).to(hand.device)


def lift_above_table(hand: HandModel, pose: Tensor, clearance: float) -> Tensor:
    """Raise poses ``(n, D)`` so the lowest hand surface point is ``clearance`` above z = 0."""
    h = hand.to(torch.float64, "cpu")
    surf = h.surface_points(512, seed=0, with_corners=True)
    rot, pos = h.forward_kinematics(pose)
    z = h.points_to_frame(rot, pos, surf.link, surf.points)[..., 2]  # (n, P)
    out = pose.clone()
    out[:, 2] += torch.clamp(clearance - z.min(dim=1).values, min=0.0)
    return out


def grasp_init(
    hand: HandModel,
    object_points: Tensor,
    n: int,
    gen: torch.Generator,
    config: InitConfig = InitConfig(),
) -> Tensor:
    """``(n, D)`` initial grasp poses around the inflated convex hull of the object."""
    pts = object_points.double().cpu().numpy()
    hull = ConvexHull(pts)
    normals = hull.equations[:, :3]
    tri = pts[hull.simplices]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    area[normals[:, 2] < -0.5] = 0.0  # not from under the table
    seed = int(torch.randint(0, 2**31 - 1, (1,), generator=gen))
    rng = np.random.default_rng(seed)
    face = rng.choice(len(area), size=n, p=area / area.sum())
    u, v = rng.uniform(size=(2, n))
    flip = u + v > 1
    u[flip], v[flip] = 1 - u[flip], 1 - v[flip]
    t = tri[face]
    on_hull = t[:, 0] + u[:, None] * (t[:, 1] - t[:, 0]) + v[:, None] * (t[:, 2] - t[:, 0])
    outward = torch.as_tensor(normals[face])
    gap = config.gap[0] + (config.gap[1] - config.gap[0]) * torch.rand(
        n, 1, generator=gen, dtype=torch.float64
    )
    target = torch.as_tensor(on_hull) + gap * outward
    palm_dir = -outward
    helper = torch.where(
        palm_dir[:, 2:3].abs() > 0.9,
        torch.tensor([1.0, 0, 0]).double(),
        torch.tensor([0, 0, 1.0]).double(),
    )
    a = torch.nn.functional.normalize(torch.cross(palm_dir, helper, dim=-1), dim=-1)
    b = torch.cross(palm_dir, a, dim=-1)
    roll = 2 * math.pi * torch.rand(n, 1, generator=gen, dtype=torch.float64)
    fingers = torch.cos(roll) * a + torch.sin(roll) * b
    n_l, f_l, _ = hand_frame_axes(hand)
    rot = _jitter(_frame(palm_dir, fingers) @ _frame(n_l, f_l).T, config.tilt_max, gen)
    q = _joints(hand, n, config.joint_std, gen)
    lo_c, hi_c = config.grasp_curl
    if hi_c > 0:  # curl towards the middle of the joint ranges (thumb towards opposition)
        mid = 0.5 * (hand.joint_lower + hand.joint_upper).double().cpu()
        curl = lo_c + (hi_c - lo_c) * torch.rand(n, 1, generator=gen, dtype=torch.float64)
        q = q + curl * (mid - hand.open_pose().double().cpu())
        lo_q, hi_q = hand.joint_lower.double().cpu(), hand.joint_upper.double().cpu()
        q = torch.maximum(torch.minimum(q, hi_q), lo_q)
    return _place(hand, rot, target, q).to(hand.dtype).to(hand.device)
