"""The energy terms of paper Eq. 1–2, one pure function each, one value per pose.

Every function takes tensors already expressed in the **object frame** (metres) and
returns ``(B,)``. Composition with the hand and the object lives in ``energy.py``.

Shapes: ``B`` poses, ``n`` selected contacts per pose, ``P`` points.
"""

from __future__ import annotations

import torch
from torch import Tensor


def tangent_basis(normals: Tensor) -> tuple[Tensor, Tensor]:
    """Two unit tangents ``(..., 3)`` each, orthogonal to the unit ``normals (..., 3)`` and
    to each other (differentiable; the helper axis is the world axis least aligned)."""
    helper = torch.zeros_like(normals)
    axis = normals.abs().argmin(-1, keepdim=True)
    helper.scatter_(-1, axis, 1.0)
    u1 = torch.cross(normals, helper, dim=-1)
    u1 = u1 / u1.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    return u1, torch.cross(normals, u1, dim=-1)


def force_closure(
    contact_points: Tensor,
    contact_normals: Tensor,
    center: Tensor,
    length: float = 1.0,
    friction: float = 0.0,
    iterations: int = 60,
) -> Tensor:
    """E_fc: the wrench left when each contact presses with a unit normal force (and, with
    ``friction`` μ > 0, the best friction force its cone allows).

        E = min_{t_i ⟂ n_i, ‖t_i‖ ≤ μ} ‖Σ_i f_i‖² + ‖Σ_i (x_i − c) / L × f_i‖²,  f_i = n_i + t_i

    With μ = 0 and L = 1 m it is DexGraspNet's ‖Σ_i n_i‖² + ‖Σ_i (x_i − c) × n_i‖² (Liu et
    al. 2022), where the torque part is ~1e-3 of the force part (arms of a few cm): the
    scale DexGraspNet's and the paper's weights were tuned with. ``length`` L (the object's
    radius) weighs torque like force. With μ > 0 the inner problem, a convex quadratic over
    discs, is solved by accelerated projected gradient (FISTA) without gradients; E is then
    evaluated at that friction, whose parameters ``t_i = μ (a_i u_i + b_i v_i)``
    (``tangent_basis``) live in unit discs that do not depend on the pose, so by the
    envelope theorem its gradient is E's. (The normals point out of the object; pressing
    is ``−n_i``, which does not change E.)

    Args:
        contact_points ``(B, n, 3)``: selected contact points x_i on the hand.
        contact_normals ``(B, n, 3)``: object surface normals n_i at x_i (unit, outward).
        center ``(3,)``: the torque reference point c (the object's centre of mass).
        length: L (m); friction: μ; iterations: of the inner solver (μ > 0).
    Returns ``(B,)``.
    """
    r = (contact_points - center) / length
    n = contact_normals

    def wrench_sq(f: Tensor) -> Tensor:
        return f.sum(1).square().sum(-1) + torch.cross(r, f, dim=-1).sum(1).square().sum(-1)

    if friction == 0.0:
        return wrench_sq(n)
    u, v = tangent_basis(n)

    def forces(ab: Tensor) -> Tensor:
        return n + friction * (ab[..., :1] * u + ab[..., 1:] * v)

    with torch.no_grad():
        k = n.shape[1]
        # ‖Σ f_i‖² + ‖Σ r_i × f_i‖² ≤ (k + Σ ‖r_i‖²) Σ ‖f_i‖²: the gradient's Lipschitz bound
        lip = 2 * friction**2 * (k + r.detach().square().sum((-1, -2)))  # (B,)
        step = (1.0 / lip)[:, None, None]
        ab = torch.zeros(*n.shape[:2], 2, dtype=n.dtype, device=n.device)
        y, t_prev = ab, 1.0
        for _ in range(iterations):
            f = forces(y)
            big_f = f.sum(1, keepdim=True)
            torque = torch.cross(r, f, dim=-1).sum(1, keepdim=True)
            g_f = 2 * big_f + 2 * torch.cross(torque.expand_as(r), r, dim=-1)
            g = friction * torch.stack([(g_f * u).sum(-1), (g_f * v).sum(-1)], dim=-1)
            nxt = y - step * g
            nxt = nxt / nxt.norm(dim=-1, keepdim=True).clamp_min(1.0)  # into the unit disc
            t_next = 0.5 * (1 + (1 + 4 * t_prev**2) ** 0.5)
            y = nxt + ((t_prev - 1) / t_next) * (nxt - ab)
            ab, t_prev = nxt, t_next
    return wrench_sq(forces(ab.detach()))


def squeeze_force_closure(
    contact_points: Tensor,
    contact_normals: Tensor,
    center: Tensor,
    contact_jacobian: Tensor,
    min_lever_sq: float = 1e-6,
) -> Tensor:
    """E_fc with the forces a squeeze presses with instead of unit forces.

    Squeezing a finger by a distance ``s`` along its steepest approach to the object (the
    joint direction ``a_i = J_iᵀ n_i``: the squeeze of DexGraspBench's test with our
    pre-grasp, ``sim/dexgraspbench.py``) with position servos of stiffness ``k`` holds,
    at rest against the object, joint torques ``k s a_i / ‖a_i‖²``, which a normal force
    ``λ_i = k s / ‖a_i‖²`` along ``n_i`` balances (``J_iᵀ (λ_i n_i) = λ_i a_i``). Unequal
    levers give unequal forces: four unit normals that cancel (E_fc = 0) can still push the
    object out of the hand when squeezed. This is E_fc with ``λ_i / mean(λ)`` in place of
    1 (E_fc itself when the ``‖a_i‖`` are equal):

        E = ‖Σ_i λ̂_i n_i‖² + ‖Σ_i λ̂_i (x_i − c) × n_i‖²

    Args:
        contact_points ``(B, n, 3)``, contact_normals ``(B, n, 3)`` (unit, outward),
        center ``(3,)``: as :func:`force_closure`.
        contact_jacobian ``(B, n, 3, J)``: ∂x_i/∂q of each contact (its finger's joints;
        ``hand.kinematics.point_jacobian``), m/rad.
        min_lever_sq: floor of ``‖a_i‖²`` (m²; a contact no joint can press).
    """
    a = (contact_normals[..., :, None] * contact_jacobian).sum(-2)  # (B, n, J)
    lam = 1.0 / a.square().sum(-1).clamp_min(min_lever_sq)
    lam = lam / lam.mean(-1, keepdim=True)
    return force_closure(contact_points, lam[..., None] * contact_normals, center)


def contact_distance(contact_sdf: Tensor, standoff: float) -> Tensor:
    """E_dis = Σ_i |d(x_i) − standoff|: the selected contacts sit ``standoff`` m off the
    surface (a *pre*-contact pose). ``contact_sdf (B, n)`` → ``(B,)``."""
    return (contact_sdf - standoff).abs().sum(-1)


def joint_limits(q: Tensor, lower: Tensor, upper: Tensor) -> Tensor:
    """E_joints = Σ_j max(0, q_j − upper_j) + max(0, lower_j − q_j). ``q (B, J)``."""
    return ((q - upper).clamp_min(0) + (lower - q).clamp_min(0)).sum(-1)


def hand_in_object(object_sdf_at_hand: Tensor) -> Tensor:
    """Σ_p max(0, −d_obj(p)) over hand surface points. ``(B, P)`` → ``(B,)``."""
    return (-object_sdf_at_hand).clamp_min(0).sum(-1)


def object_in_hand(hand_sdf_at_object: Tensor) -> Tensor:
    """Σ_p max(0, −d_hand(p)) over object surface points. ``(B, P)`` → ``(B,)``.

    The energy evaluates the same sum only where it can be non-zero
    (``synthesis.penetration.object_in_hand``).
    """
    return (-hand_sdf_at_object).clamp_min(0).sum(-1)


def table_penetration(hand_points_z: Tensor, table_z: float = 0.0) -> Tensor:
    """E_tpen = Σ_p max(0, table_z − z_p) over hand surface points. ``(B, P)`` → ``(B,)``."""
    return (table_z - hand_points_z).clamp_min(0).sum(-1)


def self_penetration(centers: Tensor, radii: Tensor, pairs: Tensor) -> Tensor:
    """E_spen = Σ_pairs max(0, r_i + r_j − ‖c_i − c_j‖).

    ``centers (B, K, 3)``, ``radii (K,)``, ``pairs (M, 2)`` → ``(B,)``. The definition;
    the energy evaluates the same sum only over pairs that can overlap
    (``synthesis.penetration.KeypointPairs``).
    """
    i, j = pairs[:, 0], pairs[:, 1]
    gap = (centers[:, i] - centers[:, j]).norm(dim=-1)
    return (radii[i] + radii[j] - gap).clamp_min(0).sum(-1)


def direction(palm_normal: Tensor, u_dir: Tensor) -> Tensor:
    """E_dir = −cos(u_dir, v_palm) (paper Eq. 2). ``palm_normal (B, 3)``, ``u_dir (3,)``."""
    cos = (palm_normal * u_dir).sum(-1) / (palm_normal.norm(dim=-1) * u_dir.norm()).clamp_min(1e-12)
    return -cos


def arm(palm_normal: Tensor) -> Tensor:
    """E_arm = max(0, (v_palm)_z) (paper Eq. 2): a palm facing up needs the arm below it."""
    return palm_normal[:, 2].clamp_min(0)


def contact_spread(contact_points: Tensor, min_separation: float) -> Tensor:
    """E_ff (Get a Grip's contact spread): Σ_{i<j} max(0, δ − ‖x_i − x_j‖) — selected
    contacts closer than δ are pushed apart. ``(B, n, 3)`` → ``(B,)``."""
    n = contact_points.shape[1]
    i, j = torch.triu_indices(n, n, offset=1, device=contact_points.device)
    gap = (contact_points[:, i] - contact_points[:, j]).norm(dim=-1)
    return (min_separation - gap).clamp_min(0).sum(-1)


def contact_spread_unbounded(contact_points: Tensor) -> Tensor:
    """E_ff as Get a Grip defines it: −Σ_{i<j} ‖x_i − x_j‖, a spread that always pushes
    the selected contacts apart (no distance at which it stops). ``(B, n, 3)`` → ``(B,)``."""
    n = contact_points.shape[1]
    i, j = torch.triu_indices(n, n, offset=1, device=contact_points.device)
    return -(contact_points[:, i] - contact_points[:, j]).norm(dim=-1).sum(-1)


def palm_to_contact(contact_points: Tensor, palm_center: Tensor) -> Tensor:
    """E_fp (Get a Grip's palm-to-contact distance): mean ‖x_i − palm centre‖.

    ``contact_points (B, n, 3)``, ``palm_center (B, 3)`` → ``(B,)``.
    """
    return (contact_points - palm_center[:, None]).norm(dim=-1).mean(-1)
