"""Clearance: move optimised poses out of residual penetration (a pre-contact pose).

The energy trades penetration against contact distance, so optimised poses can end a few
millimetres inside the object or the table, while validation fails any pose that starts
more than 1 mm in. With ``open_fingers`` (grasps), each finger whose links are inside the
object first opens towards the hand's open pose, ``q + λ (q_open − q)`` with the smallest
``λ ∈ [0, 1]`` (bisection, per pose and finger) that clears it, so a grasp keeps its
wrist and its other fingers on the surface (translating the whole hand to clear one finger
pulls the others off the object). Then this step translates each pose (joints and
orientation unchanged) out
of the table along +z and out of the object along the object's outward normal at the
deepest penetration, by the depth plus a margin, a few times over. Penetration is measured
both ways, as MuJoCo's contacts see it: hand points (area samples plus every primitive's
corners) inside the object SDF, and object surface points inside the hand's primitives
(exact). A pose whose fingers wrap both sides of the object may not clear; validation
then fails it with the penetration reason.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import torch
from torch import Tensor

from dexnoma.hand.model import HandModel
from dexnoma.synthesis.energy import ObjectGeometry, sdf_with_normals


@dataclass(frozen=True)
class ClearanceConfig:
    enabled: bool = True
    margin: float = 0.0005  # m beyond the measured depth
    iterations: int = 16
    num_hand_points: int = 2048
    open_fingers: bool | None = None  # open penetrating fingers first; None: grasps only
    grasp_margin: float = 0.002  # m, the margin of grasps (the grid SDF errs ~1-2 mm)
    open_iterations: int = 10  # bisection steps on λ

    def for_task(self, task: str) -> ClearanceConfig:
        """This config resolved for ``task``: grasps open their penetrating fingers first
        (unless ``open_fingers`` says otherwise) and use ``grasp_margin``."""
        config = self
        if config.open_fingers is None:
            config = replace(config, open_fingers=task == "grasp")
        if task == "grasp":
            config = replace(config, margin=config.grasp_margin)
        return config


@torch.no_grad()
def clear_penetration(
    hand: HandModel, pose: Tensor, obj: ObjectGeometry, config: ClearanceConfig = ClearanceConfig()
) -> tuple[Tensor, Tensor]:
    """Translate poses ``(B, D)`` out of table and object.

    Returns the new poses and the total translation applied per pose ``(B,)`` (m).
    """
    pts = hand.surface_points(config.num_hand_points, seed=1, with_corners=True)
    if config.open_fingers:  # None counts as off here; synthesize() resolves it per task
        pose = open_penetrating_fingers(hand, pose, obj, pts, config)
    obj_points = obj.surface_points.to(pose)
    _, obj_normals = sdf_with_normals(obj.sdf, obj_points)
    pose = pose.clone()
    start = pose[:, :3].clone()
    # a pose that is clear does not move, so it stays clear: only the rest go on
    active = torch.arange(pose.shape[0], device=pose.device)
    for _ in range(config.iterations):
        current = pose[active]
        b = torch.arange(len(active), device=pose.device)
        rot, pos = hand.forward_kinematics(current)
        world = hand.points_to_frame(rot, pos, pts.link, pts.points)  # (A, P, 3)
        table = (-world[..., 2].min(dim=1).values).clamp_min(0)
        d = obj.sdf(world)
        deepest = d.argmin(dim=1)
        depth_hand = (-d[b, deepest]).clamp_min(0)
        _, normal_hand = sdf_with_normals(obj.sdf, world[b, deepest])
        inside_hand = hand.penetration_depth(current, obj_points, rot, pos)  # (A, P_obj)
        depth_obj, j = inside_hand.max(dim=1)
        use_obj = depth_obj > depth_hand
        depth = torch.where(use_obj, depth_obj, depth_hand)
        normal = torch.where(use_obj[:, None], obj_normals[j], normal_hand)
        moving = (table > 0) | (depth > 0)
        if not bool(moving.any()):
            break
        zero = torch.zeros_like(table)
        shift = torch.zeros_like(current[:, :3])
        shift[:, 2] += torch.where(table > 0, table + config.margin, zero)
        shift += torch.where(depth > 0, depth + config.margin, zero)[:, None] * normal
        pose[active, :3] += shift
        active = active[moving]
    return pose, (pose[:, :3] - start).norm(dim=-1)


def finger_joint_masks(hand: HandModel) -> tuple[Tensor, Tensor]:
    """``(F, L)`` link and ``(F, J)`` joint masks of each finger (the links from a tip
    body up to, not including, the palm)."""
    tree = hand.tree
    links = torch.zeros(len(hand.spec.tip_bodies), tree.num_links, dtype=torch.bool)
    for f, tip in enumerate(hand.spec.tip_bodies):
        i = tree.link_index(tip)
        while i > 0 and i != hand.palm_index:
            links[f, i] = True
            i = tree.parent[i]
    body = torch.tensor(tree.joint_body)
    return links, links[:, body]


@torch.no_grad()
def open_penetrating_fingers(hand: HandModel, pose: Tensor, obj: ObjectGeometry, pts, config):
    """``(B, D)`` poses with each penetrating finger opened just enough (module docstring).

    ``pts``: the hand surface points (``HandModel.surface_points``) that measure depth; a
    finger is clear when all its points are ``config.margin`` outside the object.
    """
    links, joints = finger_joint_masks(hand)
    links, joints = links.to(pose.device), joints.to(pose.device, pose.dtype)
    point_finger = links[:, pts.link]  # (F, P)
    q_open = hand.open_pose().to(pose)
    delta = (q_open - pose[:, 9:])[:, None, :] * joints[None]  # (B, F, J)

    def depth(p: Tensor, dlt: Tensor, lam: Tensor) -> Tensor:  # (b, F) deepest per finger
        trial = p.clone()
        trial[:, 9:] += (lam[..., None] * dlt).sum(1)
        rot, pos = hand.forward_kinematics(trial)
        sdf = obj.sdf(hand.points_to_frame(rot, pos, pts.link, pts.points))
        d = (config.margin - sdf).clamp_min(0)  # clear: every point ``margin`` outside
        return torch.where(point_finger[None], d[:, None, :], 0).amax(-1)

    zero = torch.zeros(pose.shape[0], links.shape[0], dtype=pose.dtype, device=pose.device)
    inside = depth(pose, delta, zero) > 0
    hi = torch.zeros_like(zero)
    rows = torch.nonzero(inside.any(1)).squeeze(1)  # the others keep their fingers
    if len(rows):
        p, dlt, ins = pose[rows], delta[rows], inside[rows]
        lo, up = torch.zeros_like(zero[rows]), torch.where(ins, 1.0, 0.0).to(pose)
        for _ in range(config.open_iterations):
            mid = 0.5 * (lo + up)
            clear = depth(p, dlt, mid) <= 0
            up = torch.where(ins & clear, mid, up)
            lo = torch.where(ins & ~clear, mid, lo)
        hi[rows] = up
    out = pose.clone()
    out[:, 9:] += (hi[..., None] * delta).sum(1)
    return out
