"""Batched, differentiable forward kinematics in torch, derived from a compiled ``MjModel``.

The recursion is MuJoCo's own ``mj_kinematics`` for a tree of hinge/slide joints:
for each body, ``R = R_parent @ R_body``, ``p = p_parent + R_parent @ pos_body``; then for
each of its joints (in model order) a hinge rotates about ``axis`` through the joint anchor
by ``q - qpos0`` and a slide translates along ``axis`` by ``q - qpos0``. The root body's
model offset is replaced by the floating-base pose ``[t, rot6d]``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import torch
from torch import Tensor

from dexnoma.errors import AssetError
from dexnoma.geometry.rotations import axis_angle_to_matrix, quat_to_matrix, rot6d_to_matrix
from dexnoma.types import JOINTS_START

HINGE, SLIDE = "hinge", "slide"


@dataclass(frozen=True)
class KinematicTree:
    """A hand's kinematic tree; index 0 is the root body, bodies in topological order.

    ``body_pos (L, 3)``, ``body_rot (L, 3, 3)``: each body's frame in its parent's frame.
    ``joint_axis (J, 3)``, ``joint_anchor (J, 3)``: joint axis and anchor in its body's frame.
    ``joint_qpos0 (J,)``: the model's reference configuration.
    """

    body_names: tuple[str, ...]
    parent: tuple[int, ...]
    body_pos: Tensor
    body_rot: Tensor
    joint_names: tuple[str, ...]
    joint_body: tuple[int, ...]
    joint_type: tuple[str, ...]
    joint_axis: Tensor
    joint_anchor: Tensor
    joint_qpos0: Tensor

    @property
    def num_links(self) -> int:
        return len(self.body_names)

    @property
    def num_joints(self) -> int:
        return len(self.joint_names)

    def link_index(self, name: str) -> int:
        return self.body_names.index(name)

    @cached_property
    def joint_moves_link(self) -> Tensor:
        """``(L, J)`` bool: joint ``j`` moves link ``l`` (it is ``l``'s joint or an
        ancestor's); on the CPU, computed once per tree."""
        moves = torch.zeros(self.num_links, self.num_joints, dtype=torch.bool)
        for link in range(1, self.num_links):
            chain, b = set(), link
            while b > 0:
                chain.add(b)
                b = self.parent[b]
            moves[link] = torch.tensor([jb in chain for jb in self.joint_body])
        return moves

    def to(self, dtype: torch.dtype | None = None, device=None) -> KinematicTree:
        def move(x: Tensor) -> Tensor:
            return x.to(dtype=dtype, device=device)

        return KinematicTree(
            self.body_names,
            self.parent,
            move(self.body_pos),
            move(self.body_rot),
            self.joint_names,
            self.joint_body,
            self.joint_type,
            move(self.joint_axis),
            move(self.joint_anchor),
            move(self.joint_qpos0),
        )


def tree_from_mjmodel(model, root_body: str) -> KinematicTree:
    """Extract the subtree under ``root_body`` of a compiled ``mujoco.MjModel`` (float64)."""
    import mujoco

    root = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, root_body)
    if root < 0:
        raise AssetError(f"body {root_body!r} not in model")
    ids: list[int] = []
    for b in range(model.nbody):  # MuJoCo orders bodies topologically
        a = b
        while a > 0 and a != root:
            a = int(model.body_parentid[a])
        if a == root:
            ids.append(b)
    local = {b: i for i, b in enumerate(ids)}
    parent = tuple(-1 if b == root else local[int(model.body_parentid[b])] for b in ids)
    joint_names, joint_body, joint_type, axes, anchors, qpos0 = [], [], [], [], [], []
    for b in ids:
        for j in range(model.body_jntadr[b], model.body_jntadr[b] + model.body_jntnum[b]):
            jtype = int(model.jnt_type[j])
            if jtype == mujoco.mjtJoint.mjJNT_HINGE:
                joint_type.append(HINGE)
            elif jtype == mujoco.mjtJoint.mjJNT_SLIDE:
                joint_type.append(SLIDE)
            else:
                raise AssetError(
                    f"joint {model.joint(j).name!r}: only hinge and slide joints "
                    "are supported inside a hand"
                )
            joint_names.append(model.joint(j).name)
            joint_body.append(local[b])
            axes.append(model.jnt_axis[j])
            anchors.append(model.jnt_pos[j])
            qpos0.append(model.qpos0[model.jnt_qposadr[j]])

    def f64(x) -> Tensor:
        return torch.as_tensor(np.asarray(x, dtype=np.float64).copy())

    return KinematicTree(
        body_names=tuple(model.body(b).name for b in ids),
        parent=parent,
        body_pos=f64(model.body_pos[ids]),
        body_rot=quat_to_matrix(f64(model.body_quat[ids])),
        joint_names=tuple(joint_names),
        joint_body=tuple(joint_body),
        joint_type=tuple(joint_type),
        joint_axis=f64(np.reshape(axes, (-1, 3))),
        joint_anchor=f64(np.reshape(anchors, (-1, 3))),
        joint_qpos0=f64(qpos0),
    )


def forward_kinematics(tree: KinematicTree, pose: Tensor) -> tuple[Tensor, Tensor]:
    """Link frames for a batch of poses.

    Args:
        tree: the hand's tree, same dtype/device as ``pose``.
        pose: ``(B, 9 + J)`` ``[t, rot6d, q]``; ``[t, rot6d]`` place the root body.

    Returns:
        ``R (B, L, 3, 3)`` and ``p (B, L, 3)``: each link's frame in the pose's frame.
    """
    if pose.shape[-1] != JOINTS_START + tree.num_joints:
        raise ValueError(
            f"pose has {pose.shape[-1]} values, this hand needs {JOINTS_START + tree.num_joints}"
        )
    q = pose[:, JOINTS_START:] - tree.joint_qpos0
    joint_rot = axis_angle_to_matrix(tree.joint_axis.expand(q.shape[0], -1, -1), q)  # (B,J,3,3)
    joints_of: list[list[int]] = [[] for _ in range(tree.num_links)]
    for j, b in enumerate(tree.joint_body):
        joints_of[b].append(j)

    rots: list[Tensor] = []
    poss: list[Tensor] = []
    for i in range(tree.num_links):
        if i == 0:
            rot, pos = rot6d_to_matrix(pose[:, 3:9]), pose[:, 0:3]
        else:
            rot_parent, pos_parent = rots[tree.parent[i]], poss[tree.parent[i]]
            rot = rot_parent @ tree.body_rot[i]
            pos = pos_parent + rot_parent @ tree.body_pos[i]
        for j in joints_of[i]:
            if tree.joint_type[j] == HINGE:
                anchor = pos + rot @ tree.joint_anchor[j]
                rot = rot @ joint_rot[:, j]
                pos = anchor - rot @ tree.joint_anchor[j]
            else:
                pos = pos + (rot @ tree.joint_axis[j]) * q[:, j : j + 1]
        rots.append(rot)
        poss.append(pos)
    return torch.stack(rots, dim=1), torch.stack(poss, dim=1)


def transform_link_points(
    link_rot: Tensor, link_pos: Tensor, link_index: Tensor, points_link: Tensor
) -> Tensor:
    """Map points given in their links' frames into the pose frame.

    Args:
        link_rot ``(B, L, 3, 3)``, link_pos ``(B, L, 3)``: from :func:`forward_kinematics`.
        link_index ``(P,)`` long: the link each point belongs to.
        points_link ``(P, 3)``: points in link frames.

    Returns:
        ``(B, P, 3)``.
    """
    return _per_link(link_rot, link_index, points_link) + link_pos.index_select(1, link_index)


def transform_link_directions(link_rot: Tensor, link_index: Tensor, dirs_link: Tensor) -> Tensor:
    """Rotate ``(P, 3)`` link-frame directions into the pose frame → ``(B, P, 3)``."""
    return _per_link(link_rot, link_index, dirs_link)


def _per_link(link_rot: Tensor, link_index: Tensor, vectors: Tensor) -> Tensor:
    """``R[:, link_index[i]] @ vectors[i]`` for all i → ``(B, P, 3)``.

    One small matmul per link instead of gathering a ``(B, P, 3, 3)`` tensor of rotations:
    several times faster forward and backward for the candidate sets used here.
    """
    order = torch.argsort(link_index, stable=True)
    links, counts = torch.unique_consecutive(link_index[order], return_counts=True)
    chunks = torch.split(vectors[order], counts.tolist())
    out = torch.cat(
        [link_rot[:, l] @ c.T for l, c in zip(links.tolist(), chunks, strict=True)], dim=-1
    )  # (B, 3, P) in sorted order
    inverse = torch.empty_like(order)
    inverse[order] = torch.arange(len(order), device=order.device)
    return out.transpose(1, 2).index_select(1, inverse)


def point_jacobian(
    tree: KinematicTree, link_rot: Tensor, link_pos: Tensor, points: Tensor, link_index: Tensor
) -> Tensor:
    """∂x/∂q of points fixed to links, the root held still: ``(B, n, 3, J)``.

    Args:
        tree: the hand's tree (one joint per body, as Allegro and LEAP).
        link_rot ``(B, L, 3, 3)``, link_pos ``(B, L, 3)``: from :func:`forward_kinematics`.
        points ``(B, n, 3)``: the points in the pose frame.
        link_index ``(n,)`` or ``(B, n)`` long: the link each point is fixed to.

    Column ``j`` is ``w_j × (x − o_j)`` for a hinge (axis ``w_j`` through ``o_j``, pose
    frame) and ``w_j`` for a slide, when joint ``j`` moves the point's link (its own joint
    or an ancestor's), else 0. Differentiable w.r.t. the pose (first order).
    """
    if len(set(tree.joint_body)) != len(tree.joint_body):
        raise ValueError("point_jacobian needs one joint per body")
    body = torch.tensor(tree.joint_body, device=link_rot.device)
    rot_j = link_rot.index_select(1, body)  # (B, J, 3, 3)
    axis = (rot_j @ tree.joint_axis[None, :, :, None]).squeeze(-1)  # (B, J, 3)
    anchor = (rot_j @ tree.joint_anchor[None, :, :, None]).squeeze(-1)
    origin = link_pos.index_select(1, body) + anchor  # (B, J, 3)
    hinge = torch.tensor([t == HINGE for t in tree.joint_type], device=points.device)
    arm = points[:, :, None, :] - origin[:, None]  # (B, n, J, 3)
    cols = torch.where(
        hinge[None, None, :, None],
        torch.cross(axis[:, None].expand_as(arm), arm, dim=-1),
        axis[:, None].expand_as(arm),
    )
    mask = tree.joint_moves_link.to(points.device)[link_index]  # (n, J) or (B, n, J)
    if mask.dim() == 2:
        mask = mask[None]
    return (cols * mask[..., None].to(cols.dtype)).transpose(-1, -2)
