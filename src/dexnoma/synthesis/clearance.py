"""Clearance: move optimised poses out of residual penetration (a pre-contact pose).

The energy trades penetration against contact distance, so optimised poses can end a few
millimetres inside the object or the table, while validation fails any pose that starts
more than 1 mm in. This step translates each pose (joints and orientation unchanged) out
of the table along +z and out of the object along the object's outward normal at the
deepest penetration, by the depth plus a margin, a few times over. Penetration is measured
both ways, as MuJoCo's contacts see it: hand points (area samples plus every primitive's
corners) inside the object SDF, and object surface points inside the hand's primitives
(exact). A pose whose fingers wrap both sides of the object may not clear; validation
then fails it with the penetration reason.
"""

from __future__ import annotations

from dataclasses import dataclass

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


@torch.no_grad()
def clear_penetration(
    hand: HandModel, pose: Tensor, obj: ObjectGeometry, config: ClearanceConfig = ClearanceConfig()
) -> tuple[Tensor, Tensor]:
    """Translate poses ``(B, D)`` out of table and object.

    Returns the new poses and the total translation applied per pose ``(B,)`` (m).
    """
    pts = hand.surface_points(config.num_hand_points, seed=1, with_corners=True)
    obj_points = obj.surface_points.to(pose)
    _, obj_normals = sdf_with_normals(obj.sdf, obj_points)
    pose = pose.clone()
    start = pose[:, :3].clone()
    b = torch.arange(pose.shape[0], device=pose.device)
    zero = torch.zeros(pose.shape[0], dtype=pose.dtype, device=pose.device)
    for _ in range(config.iterations):
        rot, pos = hand.forward_kinematics(pose)
        world = hand.points_to_frame(rot, pos, pts.link, pts.points)  # (B, P, 3)
        table = (-world[..., 2].min(dim=1).values).clamp_min(0)
        d = obj.sdf(world)
        deepest = d.argmin(dim=1)
        depth_hand = (-d[b, deepest]).clamp_min(0)
        _, normal_hand = sdf_with_normals(obj.sdf, world[b, deepest])
        inside_hand = hand.penetration_depth(pose, obj_points, rot, pos)  # (B, P_obj)
        depth_obj, j = inside_hand.max(dim=1)
        use_obj = depth_obj > depth_hand
        depth = torch.where(use_obj, depth_obj, depth_hand)
        normal = torch.where(use_obj[:, None], obj_normals[j], normal_hand)
        if not bool(((table > 0) | (depth > 0)).any()):
            break
        shift = torch.zeros_like(pose[:, :3])
        shift[:, 2] += torch.where(table > 0, table + config.margin, zero)
        shift += torch.where(depth > 0, depth + config.margin, zero)[:, None] * normal
        pose[:, :3] += shift
    return pose, (pose[:, :3] - start).norm(dim=-1)
