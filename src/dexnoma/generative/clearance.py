"""Sampled poses through the synthesis pipeline's clearance step.

Every pose of the dataset left the optimiser through ``synthesis.clearance``: translated
(joints and orientation unchanged) out of the table and the object by the residual
penetration plus 0.5 mm. The model learns that distribution only up to its own error, a
few millimetres to a centimetre, and a hand that starts a centimetre inside the object or
the table is neither plannable (``pre_contact_collision``) nor a valid push (the
simulator's initial-penetration check). So the model's samples pass through the same
step before they are used, after their joints are clipped to the hand's limits (the
shipped model's samples reach 0.3 rad beyond them, `docs/dataset.md`; a real hand cannot):

    geometry = clearance_geometry(mesh, parts)             # once per object
    poses, shift = clear_samples(poses_obj, geometry)       # (n, 25) → (n, 25), (n,) m
    grasps, _ = clear_samples(grasp_samples, geometry, task="grasp")

A grasp model's samples get the grasp variant, as synthesised grasps do: each finger inside
the object first opens towards the open pose until it is clear, then the hand translates,
with the grasps' 2 mm margin.

The object geometry is the one the robot has (the perceived mesh under the reality gap),
never the scoring world's. ``docs/generative.md`` ("Clearance of the samples") has the
measured effect.
"""

from __future__ import annotations

import numpy as np
import torch

from dexnoma.hand.model import HandModel, load_hand
from dexnoma.synthesis.clearance import ClearanceConfig, clear_penetration
from dexnoma.synthesis.energy import ObjectGeometry


def clearance_geometry(mesh, parts=None, resolution: int = 96) -> ObjectGeometry:
    """The clearance step's view of an object (object frame, float64, CPU): the grid SDF
    of the union of its convex ``parts`` (the simulator's collision shape; ``None``: the
    mesh itself), as ``synthesize`` builds it."""
    from dexnoma.synthesis.run import collision_mesh, object_geometry

    return object_geometry(collision_mesh(mesh, parts), torch.float64, "cpu", resolution)


def within_joint_limits(poses: np.ndarray, hand: HandModel) -> np.ndarray:
    """Poses ``(n, 9 + J)`` with their joints clipped to ``hand``'s limits (a copy)."""
    out = np.array(poses, dtype=np.float64, copy=True)
    lo = hand.joint_lower.double().cpu().numpy()
    hi = hand.joint_upper.double().cpu().numpy()
    out[:, 9:] = np.clip(out[:, 9:], lo, hi)
    return out


def clear_samples(
    poses_obj: np.ndarray,
    geometry: ObjectGeometry,
    hand: HandModel | None = None,
    config: ClearanceConfig | None = None,
    task: str = "push",
) -> tuple[np.ndarray, np.ndarray]:
    """Object-frame poses ``(n, 25)`` → cleared poses ``(n, 25)`` (float64) and the
    translation applied to each ``(n,)`` (m). Joints are first clipped to the hand's
    limits; ``task`` then resolves ``config`` as ``synthesize`` does: ``"push"``/``"pull"``
    translate only, ``"grasp"`` opens the penetrating fingers first and uses
    ``grasp_margin``."""
    poses = np.asarray(poses_obj, dtype=np.float64)
    if len(poses) == 0:
        return poses.reshape(0, poses.shape[-1] if poses.ndim == 2 else 25), np.zeros(0)
    hand = (hand or load_hand("allegro")).to(torch.float64, "cpu")
    poses = within_joint_limits(poses, hand)
    config = (ClearanceConfig() if config is None else config).for_task(task)
    cleared, shift = clear_penetration(hand, torch.as_tensor(poses), geometry, config)
    return cleared.numpy(), shift.numpy()
