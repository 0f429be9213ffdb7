"""The composed energy E (paper Eq. 1) for a batch of hand poses against one object.

    E = w_fc E_fc + w_dis E_dis + w_joints E_joints
        + w_pen (E_pen_hand_in_object + E_pen_object_in_hand) + w_tpen E_tpen + w_spen E_spen
        + w_dir E_dir + w_arm E_arm + w_ff E_ff + w_fp E_fp

Weights default to paper Table III; w_dir and w_arm (not given in the paper) are ours, see
``docs/synthesis.md``. Everything is in the object frame; the table is z = 0.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch
from torch import Tensor

from dexnoma.hand.kinematics import point_jacobian
from dexnoma.hand.model import HandModel
from dexnoma.synthesis import penetration, terms

SDFFn = Callable[[Tensor], Tensor]
"""Signed distance to the object (positive outside), ``(..., 3) → (...)``, differentiable."""


@dataclass(frozen=True)
class EnergyWeights:
    """Table III (w_fc … w_tpen) plus the two DexNoMa terms."""

    fc: float = 0.5
    dis: float = 500.0
    pen: float = 300.0
    spen: float = 100.0
    joints: float = 1.0
    ff: float = 3.0
    fp: float = 0.0
    tpen: float = 100.0
    dir: float = 20.0
    arm: float = 20.0


@dataclass(frozen=True)
class EnergyConfig:
    """Term weights and geometric parameters of the energy.

    ``standoff``: target signed distance of the selected contacts (m); a pre-contact pose
    hovers just off the surface so that it does not start in penetration.
    ``contact_min_separation``: δ of the contact-spread term E_ff (m).
    ``ff_form``: ``"spread"`` (Get a Grip's −Σ ‖x_i − x_j‖, the paper's source; default by
    measurement, ``docs/synthesis.md``) or ``"hinge"`` (E_ff = Σ max(0, δ − ‖x_i − x_j‖)).
    ``fc_form``: ``"unit"`` (E_fc of unit normals, torque arms in metres: DexGraspNet's),
    ``"radius"`` (the same with torque arms in units of the object's radius, so that
    torque weighs like force; the grasp default by measurement, ``docs/sim.md``) or
    ``"squeeze"`` (each normal weighted by the force the squeeze presses that contact
    with, ``terms.squeeze_force_closure``; for grasps, whose contacts are fingertips).
    ``fc_friction``: μ of friction cones in E_fc (``terms.force_closure``; 0: none).
    ``num_hand_points`` / ``num_object_points``: surface samples for the penetration terms.
    """

    weights: EnergyWeights = EnergyWeights()
    standoff: float = 0.002
    contact_min_separation: float = 0.02
    ff_form: str = "spread"
    fc_form: str = "unit"
    fc_friction: float = 0.0
    num_hand_points: int = 512
    num_object_points: int = 256
    use_direction: bool = True


@dataclass(frozen=True)
class ObjectGeometry:
    """What the energy needs of an object, in the object frame.

    ``sdf``: signed distance (positive outside); ``surface_points (P, 3)``;
    ``center (3,)``: torque reference (centre of mass); ``inside_box (2, 3)``: optional
    box outside of which ``sdf`` is non-negative (hand points outside it are not read).
    """

    sdf: SDFFn
    surface_points: Tensor
    center: Tensor
    inside_box: Tensor | None = None


TERM_NAMES = (
    "fc",
    "dis",
    "joints",
    "pen_hand_in_object",
    "pen_object_in_hand",
    "tpen",
    "spen",
    "dir",
    "arm",
    "ff",
    "fp",
)


NORMAL_STEP = 1e-3
"""Central-difference step (m) for contact normals: about the SDF grid spacing."""


def sdf_with_normals(sdf: SDFFn, points: Tensor, h: float = NORMAL_STEP) -> tuple[Tensor, Tensor]:
    """Signed distance and outward unit normal at ``points (..., 3)``.

    The normal is the normalised central difference of the SDF with step ``h``: on a
    trilinear grid it is the cell-averaged gradient, and it is differentiable w.r.t. the
    points with first-order autograd only (no double backward through the SDF).
    """
    offsets = h * torch.eye(3, dtype=points.dtype, device=points.device)
    probe = torch.cat(
        [points[..., None, :], points[..., None, :] + offsets, points[..., None, :] - offsets],
        dim=-2,
    )  # (..., 7, 3)
    values = sdf(probe)
    grad = (values[..., 1:4] - values[..., 4:7]) / (2 * h)
    return values[..., 0], grad / grad.norm(dim=-1, keepdim=True).clamp_min(1e-9)


class Energy:
    """Evaluates E and its per-term breakdown for ``(B, D)`` poses and ``(B, n)`` contacts."""

    def __init__(
        self,
        hand: HandModel,
        obj: ObjectGeometry,
        u_dir: Tensor | None,
        config: EnergyConfig = EnergyConfig(),
        seed: int = 0,
    ) -> None:
        self.hand, self.obj, self.config = hand, obj, config
        self.u_dir = None if u_dir is None else u_dir.to(hand.dtype)
        self.candidates = hand.contact_candidates()
        self.hand_points = hand.surface_points(config.num_hand_points, seed=seed, with_corners=True)
        self.keypoints = hand.self_penetration_keypoints
        n_obj = obj.surface_points.shape[0]
        gen = torch.Generator().manual_seed(seed)
        pick = torch.randperm(n_obj, generator=gen)[: config.num_object_points]
        self.object_points = obj.surface_points[pick].to(hand.dtype)
        # the torque arm unit of fc_form "radius": the object's radius about its centre
        radius = (obj.surface_points - obj.center.to(obj.surface_points)).norm(dim=-1).amax()
        self.object_radius = max(float(radius), 1e-3)
        self.palm_center_local = _palm_center(hand)
        self.link_spheres = penetration.LinkSpheres.from_geoms(hand.geom_set)
        self.link_points = penetration.LinkPoints.from_points(
            self.hand_points.link, self.hand_points.points
        )
        self.keypoint_pairs = penetration.KeypointPairs.from_keypoints(self.keypoints)
        box = obj.inside_box
        self.inside_box = None if box is None else box.to(hand.dtype)

    @property
    def num_local(self) -> int:
        """Contact candidates the optimiser picks from (its ``num_candidates``)."""
        return len(self.candidates)

    def global_index(self, contact_idx: Tensor) -> Tensor:
        """The optimiser's contact indices as indices into ``hand.contact_candidates()``
        (the same here; a subclass with its own candidate slots maps them)."""
        return contact_idx

    def terms(self, pose: Tensor, contact_idx: Tensor) -> dict[str, Tensor]:
        """Every term, unweighted, ``{name: (B,)}``."""
        hand, cfg = self.hand, self.config
        rot, pos = hand.forward_kinematics(pose)
        b = torch.arange(pose.shape[0], device=pose.device)[:, None]
        link = self.candidates.link[contact_idx]  # (B, n)
        x = (rot[b, link] @ self.candidates.points[contact_idx][..., None]).squeeze(-1)
        x = x + pos[b, link]  # (B, n, 3) contact points, object frame
        d_contact, n_contact = sdf_with_normals(self.obj.sdf, x)
        v_palm = hand.palm_normal(pose, rot)
        palm_center = pos[:, hand.palm_index] + rot[:, hand.palm_index] @ self.palm_center_local
        center = self.obj.center.to(x)
        if cfg.fc_form == "squeeze":
            jac = point_jacobian(hand.tree, rot, pos, x, link)
            fc = terms.squeeze_force_closure(x, n_contact, center, jac)
        else:
            length = self.object_radius if cfg.fc_form == "radius" else 1.0
            fc = terms.force_closure(x, n_contact, center, length, cfg.fc_friction)
        out = {
            "fc": fc,
            "dis": terms.contact_distance(d_contact, cfg.standoff),
            "joints": terms.joint_limits(pose[:, 9:], hand.joint_lower, hand.joint_upper),
            "pen_hand_in_object": self.hand_in_object(rot, pos),
            "pen_object_in_hand": penetration.object_in_hand(
                hand.geom_set, self.link_spheres, rot, pos, self.object_points
            ),
            "tpen": self.link_points.table_penetration(rot, pos),
            "spen": self.keypoint_pairs.penetration(rot, pos),
            "ff": (
                terms.contact_spread_unbounded(x)
                if cfg.ff_form == "spread"
                else terms.contact_spread(x, cfg.contact_min_separation)
            ),
            "fp": terms.palm_to_contact(x, palm_center),
        }
        if cfg.use_direction and self.u_dir is not None:
            out["dir"] = terms.direction(v_palm, self.u_dir)
            out["arm"] = terms.arm(v_palm)
        else:
            zero = torch.zeros_like(out["fc"])
            out["dir"], out["arm"] = zero, zero
        return out

    def hand_in_object(self, rot: Tensor, pos: Tensor) -> Tensor:
        """E_pen,ho ``(B,)`` from link frames: the SDF read at the hand points that can be
        inside the object (all of them when the object gives no ``inside_box``)."""
        if self.inside_box is None:  # read the SDF at every hand point
            hp = self.hand.points_to_frame(rot, pos, self.hand_points.link, self.hand_points.points)
            return terms.hand_in_object(self.obj.sdf(hp))
        return self.link_points.hand_in_object(self.obj.sdf, rot, pos, self.inside_box)

    def total(self, parts: dict[str, Tensor]) -> Tensor:
        """Weighted sum ``(B,)`` of :meth:`terms`."""
        w = self.config.weights
        return (
            w.fc * parts["fc"]
            + w.dis * parts["dis"]
            + w.joints * parts["joints"]
            + w.pen * (parts["pen_hand_in_object"] + parts["pen_object_in_hand"])
            + w.tpen * parts["tpen"]
            + w.spen * parts["spen"]
            + w.dir * parts["dir"]
            + w.arm * parts["arm"]
            + w.ff * parts["ff"]
            + w.fp * parts["fp"]
        )

    def __call__(self, pose: Tensor, contact_idx: Tensor) -> tuple[Tensor, dict[str, Tensor]]:
        parts = self.terms(pose, contact_idx)
        return self.total(parts), parts


def _palm_center(hand: HandModel) -> Tensor:
    """Centre of the palm's collision geometry, palm frame ``(3,)``."""
    geoms = [g for g in hand.geoms if g.link == hand.palm_index]
    centers = torch.stack([torch.as_tensor(g.pos) for g in geoms]).mean(0)
    return centers.to(dtype=hand.dtype, device=hand.device)
