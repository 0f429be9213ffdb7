"""Annealed RMSProp optimiser with contact switching (paper Table IV, after DexGraspNet).

Each step: resample every selected contact index with probability ``switch_probability``
(uniform over all candidates, so the Table II counts set how often palm, links and tips
are chosen); take an RMSProp-style step ``pose -= s_k · ∇E / (√v + ε)`` with
``v ← μ · mean_B(∇E²) + (1 − μ) · v`` and ``s_k = step_size · decay^⌊k / step_period⌋``;
with ``project_joints``, clamp the proposal's joints into the hand's limits; accept per
pose with the Metropolis rule ``u < exp((E_old − E_new) / T_k)``,
``T_k = T0 · decay^⌊k / annealing_period⌋``; restore rejected poses and contacts.
(The μ-weighting of the *new* squared gradient is DexGraspNet's; we keep it so that the
paper's μ = 0.98 means what it meant there.)
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import torch
from torch import Tensor

from dexnoma.geometry.rotations import normalize_rot6d


@dataclass(frozen=True)
class OptimizerConfig:
    """Table IV. ``num_contacts``: contacts selected per pose. ``project_joints``: clamp
    every proposal's joints into the limits given to :func:`optimize` (not in the paper,
    whose E_joints penalty alone leaves annealed grasps up to 1 rad out, ``docs/sim.md``)."""

    switch_probability: float = 0.5
    mu: float = 0.98
    step_size: float = 0.005
    step_period: int = 50
    starting_temperature: float = 18.0
    annealing_period: int = 30
    temperature_decay: float = 0.95
    step_decay: float = 0.95
    num_contacts: int = 4
    iterations: int = 2000
    project_joints: bool = False

    def compressed(self) -> OptimizerConfig:
        """The Table IV schedule squeezed into ``iterations``: both decay periods scaled by
        ``iterations / 2000`` (rounded down), so that any budget ends at least as cold
        (T ≈ 0.6) and with as small a step as 2000 steps of the schedule as written
        (``docs/synthesis.md``)."""
        f = self.iterations / 2000
        return dataclasses.replace(
            self,
            step_period=max(1, int(self.step_period * f)),
            annealing_period=max(1, int(self.annealing_period * f)),
        )


@dataclass
class OptimizationResult:
    """Final poses ``(B, D)``, contacts ``(B, n)``, energies ``(B,)``, history of means."""

    pose: Tensor
    contact_idx: Tensor
    energy: Tensor
    terms: dict[str, Tensor]
    energy_history: list[float] = field(default_factory=list)
    acceptance_history: list[float] = field(default_factory=list)
    seconds: float = 0.0


def step_size(k: int, config: OptimizerConfig) -> float:
    """RMSProp step size at step ``k``: ``step_size · decay^⌊k / step_period⌋``."""
    return config.step_size * config.step_decay ** (k // config.step_period)


def temperature(k: int, config: OptimizerConfig) -> float:
    """Annealing temperature at step ``k``: ``T0 · decay^⌊k / annealing_period⌋``."""
    return config.starting_temperature * config.temperature_decay ** (k // config.annealing_period)


EnergyFn = Callable[[Tensor, Tensor], tuple[Tensor, dict[str, Tensor]]]


def _energy_and_grad(energy: EnergyFn, pose: Tensor, idx: Tensor):
    p = pose.detach().requires_grad_(True)
    e, parts = energy(p, idx)
    (grad,) = torch.autograd.grad(e.sum(), p)
    # one non-finite pose must not poison the batch-shared RMSProp statistics; its
    # proposal is rejected anyway (a NaN energy never passes the Metropolis test)
    grad = torch.nan_to_num(grad, nan=0.0, posinf=0.0, neginf=0.0)
    return e.detach(), {k: v.detach() for k, v in parts.items()}, grad


def optimize(
    energy: EnergyFn,
    pose: Tensor,
    num_candidates: int,
    config: OptimizerConfig,
    generator: torch.Generator,
    callback: Callable[[int, Tensor, Tensor], None] | None = None,
    joint_limits: tuple[Tensor, Tensor] | None = None,
) -> OptimizationResult:
    """Minimise ``energy`` from ``pose (B, D)``; randomness only from ``generator``.

    ``generator`` must live on ``pose.device``. ``joint_limits``: ``(lower (J,), upper
    (J,))`` of ``pose[:, 9:]``, required with ``config.project_joints`` (the start is
    clamped too).
    """
    if config.project_joints and joint_limits is None:
        raise ValueError("project_joints needs joint_limits")
    lower, upper = joint_limits if config.project_joints else (None, None)
    t0 = time.perf_counter()
    b = pose.shape[0]
    dev = pose.device
    idx = torch.randint(
        0, num_candidates, (b, config.num_contacts), generator=generator, device=dev
    )
    pose = pose.detach().clone()
    if lower is not None:
        pose[:, 9:] = torch.clamp(pose[:, 9:], lower, upper)
    e, parts, grad = _energy_and_grad(energy, pose, idx)
    ema = torch.zeros(pose.shape[1], dtype=pose.dtype, device=dev)
    hist_e, hist_a = [float(e.mean())], []
    for k in range(config.iterations):
        step, temp = step_size(k, config), temperature(k, config)
        ema = config.mu * grad.square().mean(0) + (1 - config.mu) * ema
        new_pose = pose - step * grad / (ema.sqrt() + 1e-6)
        new_pose[:, 3:9] = normalize_rot6d(new_pose[:, 3:9])
        if lower is not None:
            new_pose[:, 9:] = torch.clamp(new_pose[:, 9:], lower, upper)
        switch = torch.rand(idx.shape, generator=generator, device=dev) < config.switch_probability
        new_idx = torch.where(
            switch,
            torch.randint(0, num_candidates, idx.shape, generator=generator, device=dev),
            idx,
        )
        new_e, new_parts, new_grad = _energy_and_grad(energy, new_pose, new_idx)
        u = torch.rand(b, generator=generator, device=dev, dtype=pose.dtype)
        accept = u < torch.exp((e - new_e) / temp)
        pose = torch.where(accept[:, None], new_pose, pose)
        idx = torch.where(accept[:, None], new_idx, idx)
        grad = torch.where(accept[:, None], new_grad, grad)
        e = torch.where(accept, new_e, e)
        parts = {n: torch.where(accept, new_parts[n], parts[n]) for n in parts}
        hist_e.append(float(e.mean()))
        hist_a.append(float(accept.double().mean()))
        if callback is not None:
            callback(k, pose, e)
    return OptimizationResult(pose, idx, e, parts, hist_e, hist_a, time.perf_counter() - t0)
