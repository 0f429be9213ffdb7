"""``HandModel``: one hand from Menagerie, ready for batched differentiable use.

    hand = load_hand("allegro")            # MENAGERIE_ROOT or a download
    R, p = hand.forward_kinematics(pose)   # pose (B, 25) → (B, L, 3, 3), (B, L, 3)
    cand = hand.contact_candidates()       # Table II candidates in link frames
    v = hand.palm_normal(pose)             # (B, 3) v_palm in the pose frame

Everything is float64 on the CPU after loading; ``hand.to(dtype, device)`` gives a copy
on another dtype/device (the MjModel stays on the host).
"""

from __future__ import annotations

import dataclasses
from functools import cached_property

import numpy as np
import torch
from torch import Tensor

from dexnoma.assets import compile_spec, load_robot_spec
from dexnoma.hand.contacts import (
    ContactCandidates,
    SurfacePoints,
    sample_contact_candidates,
    sample_hand_surface,
)
from dexnoma.hand.fitting import fit_hand_geoms
from dexnoma.hand.geoms import (
    CollisionGeom,
    GeomSet,
    collision_geoms_from_mjmodel,
    hand_penetration_depth,
    hand_signed_distance,
)
from dexnoma.hand.keypoints import (
    SelfPenetrationKeypoints,
    build_keypoints,
    keep_reachable_pairs,
)
from dexnoma.hand.kinematics import (
    KinematicTree,
    forward_kinematics,
    transform_link_directions,
    transform_link_points,
    tree_from_mjmodel,
)
from dexnoma.hand.spec import HandSpec, get_hand_spec

DEFAULT_NUM_SURFACE_POINTS = 1024
KEYPOINT_MIN_RADIUS = 0.006
"""Geoms thinner than this (m) carry no self-penetration spheres (``keypoints.py``)."""
KEYPOINT_PAIR_MARGIN = 0.02
"""Keypoint pairs that never come within this (m) in the sampled configurations are dropped."""
KEYPOINT_SAMPLES = 4096
"""Random joint configurations (uniform in the limits, seed 0) that decide reachability."""


class HandModel:
    """A hand: kinematic tree, joint limits, collision geoms, candidates, palm normal."""

    def __init__(
        self,
        spec: HandSpec,
        mj_model,
        dtype: torch.dtype = torch.float64,
        device: torch.device | str = "cpu",
        candidate_seed: int = 0,
    ) -> None:
        import mujoco

        self.spec = spec
        self.mj_model = mj_model
        self.dtype, self.device = dtype, torch.device(device)
        self.candidate_seed = candidate_seed
        tree64 = tree_from_mjmodel(mj_model, spec.root_body)
        self._tree64 = tree64
        self.tree: KinematicTree = tree64.to(dtype, self.device)
        body_ids = [
            mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_BODY, n) for n in tree64.body_names
        ]
        self.body_ids = body_ids
        self.geoms: list[CollisionGeom] = collision_geoms_from_mjmodel(mj_model, body_ids)
        jnt_ids = [
            mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in tree64.joint_names
        ]
        rng = np.array([mj_model.jnt_range[j] for j in jnt_ids], dtype=np.float64)
        limited = np.array([bool(mj_model.jnt_limited[j]) for j in jnt_ids])
        rng[~limited] = (-np.pi, np.pi)
        self.joint_lower = torch.as_tensor(rng[:, 0], dtype=dtype, device=self.device)
        self.joint_upper = torch.as_tensor(rng[:, 1], dtype=dtype, device=self.device)
        self.palm_index = tree64.link_index(spec.palm_body)
        self.palm_normal_local = torch.tensor(spec.palm_normal, dtype=dtype, device=self.device)
        body_to_link = {b: i for i, b in enumerate(body_ids)}
        self.excluded_pairs: set[frozenset[int]] = set()
        for k in range(mj_model.nexclude):
            sig = int(mj_model.exclude_signature[k])
            a, b = body_to_link.get(sig >> 16), body_to_link.get(sig & 0xFFFF)
            if a is not None and b is not None:
                self.excluded_pairs.add(frozenset((a, b)))

    # -------------------------------------------------------------------- basics

    @property
    def name(self) -> str:
        return self.spec.name

    @property
    def num_joints(self) -> int:
        return self.tree.num_joints

    @property
    def pose_dim(self) -> int:
        return 9 + self.num_joints

    @property
    def link_names(self) -> tuple[str, ...]:
        return self.tree.body_names

    @property
    def joint_names(self) -> tuple[str, ...]:
        return self.tree.joint_names

    def to(self, dtype: torch.dtype | None = None, device=None) -> HandModel:
        """A copy on another dtype/device (shares the MjModel)."""
        return HandModel(
            self.spec,
            self.mj_model,
            dtype or self.dtype,
            device if device is not None else self.device,
            self.candidate_seed,
        )

    def open_pose(self) -> Tensor:
        """``(J,)`` canonical open joint configuration, clipped to the limits."""
        if self.spec.open_pose is not None:
            q = torch.tensor(self.spec.open_pose, dtype=self.dtype, device=self.device)
        else:
            q = torch.zeros(self.num_joints, dtype=self.dtype, device=self.device)
        return torch.maximum(torch.minimum(q, self.joint_upper), self.joint_lower)

    def identity_pose(self, batch: int = 1, q: Tensor | None = None) -> Tensor:
        """``(batch, D)`` poses with the root at the origin, identity rotation, joints ``q``."""
        pose = torch.zeros(batch, self.pose_dim, dtype=self.dtype, device=self.device)
        pose[:, 3] = 1.0
        pose[:, 7] = 1.0
        pose[:, 9:] = self.open_pose() if q is None else q
        return pose

    # -------------------------------------------------------------------- kinematics

    def forward_kinematics(self, pose: Tensor) -> tuple[Tensor, Tensor]:
        """``pose (B, D)`` → link ``R (B, L, 3, 3)``, ``p (B, L, 3)`` in the pose frame."""
        return forward_kinematics(self.tree, pose)

    def palm_normal(self, pose: Tensor, link_rot: Tensor | None = None) -> Tensor:
        """``v_palm (B, 3)``: the palm's inner-face normal (unit) in the pose frame."""
        if link_rot is None:
            link_rot, _ = self.forward_kinematics(pose)
        return link_rot[:, self.palm_index] @ self.palm_normal_local

    def joint_limit_violation(self, q: Tensor) -> Tensor:
        """``(B,)``: Σ_j max(0, q_j − upper_j) + max(0, lower_j − q_j)."""
        return ((q - self.joint_upper).clamp_min(0) + (self.joint_lower - q).clamp_min(0)).sum(-1)

    # -------------------------------------------------------------------- points

    @cached_property
    def energy_geoms(self) -> list[CollisionGeom]:
        """The primitives the torch energy uses (signed distance, penetration, surface points,
        self-penetration keypoints): :attr:`geoms` itself, or for a hand with
        ``spec.fit_primitives`` each mesh geom replaced by its fitted covering primitive
        (``fitting.py``). ``geoms`` stays the MJCF's, as MuJoCo collides them; contact
        candidates are sampled on it."""
        if not self.spec.fit_primitives:
            return self.geoms
        return fit_hand_geoms(self.geoms)

    @cached_property
    def _candidates64(self) -> ContactCandidates:
        return sample_contact_candidates(
            self.spec, self.link_names, self.geoms, seed=self.candidate_seed
        )

    def contact_candidates(self) -> ContactCandidates:
        """The Table II candidates (deterministic in ``candidate_seed``)."""
        return self._candidates64.to(self.dtype, self.device)

    def surface_points(
        self, n: int = DEFAULT_NUM_SURFACE_POINTS, seed: int = 0, with_corners: bool = False
    ) -> SurfacePoints:
        """``n`` points area-uniform on the collision surface, in link frames; with
        ``with_corners`` plus every primitive's extreme points (``contacts.geom_corners``)."""
        surface = sample_hand_surface(self.energy_geoms, n, seed, with_corners)
        return surface.to(self.dtype, self.device)

    @cached_property
    def geom_set(self) -> GeomSet:
        """:attr:`energy_geoms` stacked for batched signed distance."""
        return GeomSet.from_geoms(self.energy_geoms).to(self.dtype, self.device)

    def signed_distance(
        self,
        pose: Tensor,
        points: Tensor,
        link_rot: Tensor | None = None,
        link_pos: Tensor | None = None,
    ) -> Tensor:
        """Signed distance (negative inside) of ``points (B|·, P, 3)`` to the hand, ``(B, P)``."""
        return hand_signed_distance(self.geom_set, *self._frames(pose, link_rot, link_pos), points)

    def penetration_depth(
        self,
        pose: Tensor,
        points: Tensor,
        link_rot: Tensor | None = None,
        link_pos: Tensor | None = None,
    ) -> Tensor:
        """``max(0, −signed distance)`` per point ``(B, P)``, cheap for energies (sparse)."""
        frames = self._frames(pose, link_rot, link_pos)
        return hand_penetration_depth(self.geom_set, *frames, points)

    def _frames(self, pose: Tensor, link_rot: Tensor | None, link_pos: Tensor | None):
        """The given link frames, or FK of ``pose`` when they are not given."""
        if link_rot is None or link_pos is None:
            return self.forward_kinematics(pose)
        return link_rot, link_pos

    @cached_property
    def self_penetration_keypoints(self) -> SelfPenetrationKeypoints:
        """Spheres inside :attr:`energy_geoms` and the sphere pairs E_spen checks
        (``keypoints.py``): non-adjacent links, apart at the open pose, and within
        ``KEYPOINT_PAIR_MARGIN`` in one of ``KEYPOINT_SAMPLES`` random configurations."""

        def centers_at(pose: Tensor, centers, links) -> Tensor:
            rot, pos = forward_kinematics(self._tree64, pose)
            return transform_link_points(rot, pos, torch.as_tensor(links), torch.as_tensor(centers))

        kp = build_keypoints(
            self.energy_geoms,
            self.tree.parent,
            self.excluded_pairs,
            lambda c, links: centers_at(self._identity64(), c, links)[0].numpy(),
            min_radius=KEYPOINT_MIN_RADIUS,
        )
        gen = torch.Generator().manual_seed(0)
        u = torch.rand(KEYPOINT_SAMPLES, self.num_joints, generator=gen, dtype=torch.float64)
        lo, hi = self.joint_lower.cpu().double(), self.joint_upper.cpu().double()
        poses = self._identity64().expand(KEYPOINT_SAMPLES, -1).clone()
        poses[:, 9:] = lo + u * (hi - lo)
        kp = keep_reachable_pairs(kp, centers_at(poses, kp.centers, kp.link), KEYPOINT_PAIR_MARGIN)
        return kp.to(self.dtype, self.device)

    def _identity64(self) -> Tensor:
        pose = torch.zeros(1, self.pose_dim, dtype=torch.float64)
        pose[:, 3] = pose[:, 7] = 1.0
        pose[:, 9:] = self.open_pose().to("cpu", torch.float64)
        return pose

    @staticmethod
    def points_to_frame(
        link_rot: Tensor, link_pos: Tensor, link_index: Tensor, points_link: Tensor
    ) -> Tensor:
        """Link-frame points ``(P, 3)`` → ``(B, P, 3)`` in the pose frame."""
        return transform_link_points(link_rot, link_pos, link_index, points_link)

    @staticmethod
    def directions_to_frame(link_rot: Tensor, link_index: Tensor, dirs_link: Tensor) -> Tensor:
        """Link-frame directions ``(P, 3)`` → ``(B, P, 3)`` in the pose frame."""
        return transform_link_directions(link_rot, link_index, dirs_link)


def load_hand_mjmodel(spec: HandSpec, floating_base: bool = False):
    """Compile the hand's Menagerie MJCF (keyframes dropped).

    With ``floating_base`` a free joint is added to the root body, so that
    ``qpos = [t (3), quat wxyz (4), q (J)]`` places the root like our pose vector does.
    """
    mj_spec = load_robot_spec(spec.menagerie_name, spec.entry)
    if floating_base:
        mj_spec.body(spec.root_body).add_freejoint()
    return compile_spec(mj_spec, f"{spec.menagerie_name}/{spec.entry}")


def load_hand(
    name: str = "allegro",
    dtype: torch.dtype = torch.float64,
    device: torch.device | str = "cpu",
    candidate_seed: int = 0,
) -> HandModel:
    """Load a hand by short name (``allegro``, ``leap``, ``shadow``)."""
    spec = get_hand_spec(name)
    return HandModel(spec, load_hand_mjmodel(spec), dtype, device, candidate_seed)


def with_spec(hand: HandModel, **changes) -> HandModel:
    """A hand with some :class:`HandSpec` fields replaced (e.g. candidate counts)."""
    return HandModel(
        dataclasses.replace(hand.spec, **changes),
        hand.mj_model,
        hand.dtype,
        hand.device,
        hand.candidate_seed,
    )
