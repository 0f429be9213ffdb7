"""Diffusion = model + scheduler + normaliser: the training loss and the sampling loop.

Schedulers are diffusers' ``DDPMScheduler`` (training, and 100-step ancestral sampling)
and ``DDIMScheduler`` (few-step deterministic sampling, ``timestep_spacing="trailing"`` so
the first step starts from pure noise at t = T - 1), both on the same beta schedule.

Shapes: ``B`` batch, ``D`` pose dimension (25), ``K`` BPS size (4096).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import Tensor
from torch.utils.data import Dataset

from dexnoma.errors import ConfigError
from dexnoma.generative.config import RunConfig, SchedulerConfig
from dexnoma.generative.data import iterate_batches
from dexnoma.generative.normalizer import Normalizer
from dexnoma.llvm_order import check_triton_loadable
from dexnoma.models.unet import PoseUNet

SAMPLERS = ("ddim", "ddpm")


def _kwargs(cfg: SchedulerConfig) -> dict:
    if cfg.prediction_type not in ("epsilon", "sample"):
        raise ConfigError(f"prediction_type {cfg.prediction_type!r}: use epsilon or sample")
    return {
        "num_train_timesteps": cfg.num_train_timesteps,
        "beta_schedule": cfg.beta_schedule,
        "clip_sample": cfg.clip_sample,
        "prediction_type": cfg.prediction_type,
    }


def train_scheduler(cfg: SchedulerConfig):
    """diffusers ``DDPMScheduler`` with the run's settings (the forward process)."""
    check_triton_loadable()
    from diffusers import DDPMScheduler

    return DDPMScheduler(**_kwargs(cfg))


def sampling_scheduler(cfg: SchedulerConfig, kind: str, steps: int | None, device=None):
    """A scheduler with its timesteps set: ``ddpm`` (default ``num_train_timesteps`` steps)
    or ``ddim`` (default 10 steps, trailing spacing, eta = 0)."""
    check_triton_loadable()
    from diffusers import DDIMScheduler, DDPMScheduler

    if kind not in SAMPLERS:
        raise ConfigError(f"unknown scheduler {kind!r}; valid: {', '.join(SAMPLERS)}")
    t_max = cfg.num_train_timesteps
    if steps is None:
        steps = t_max if kind == "ddpm" else 10
    if not 1 <= steps <= t_max:
        raise ConfigError(f"steps must be in 1..{t_max} (the training steps), got {steps}")
    if kind == "ddpm":
        sched = DDPMScheduler(**_kwargs(cfg))
    else:
        sched = DDIMScheduler(**_kwargs(cfg), timestep_spacing="trailing")
    sched.set_timesteps(steps, device=device)
    return sched


def fit_normalizer(data: Dataset, batch_size: int = 4096) -> Normalizer:
    """Pose min/max and BPS mean/std over every item of ``data`` (one pass)."""
    n = len(data)  # type: ignore[arg-type]
    if n == 0:
        raise ConfigError("the training set is empty")
    lo = hi = None
    s = sq = None
    for batch in iterate_batches(data, torch.arange(n), batch_size):
        p, b = batch["pose"], batch["bps"].double()
        blo, bhi = p.amin(0), p.amax(0)
        lo = blo if lo is None else torch.minimum(lo, blo)
        hi = bhi if hi is None else torch.maximum(hi, bhi)
        s = b.sum(0) if s is None else s + b.sum(0)
        sq = (b * b).sum(0) if sq is None else sq + (b * b).sum(0)
    return Normalizer.from_stats(lo, hi, s / n, sq / n, n)


def diffusion_loss(
    model: PoseUNet,
    normalizer: Normalizer,
    scheduler,
    pose: Tensor,
    bps: Tensor,
    generator: torch.Generator,
) -> Tensor:
    """Mean squared error of the predicted noise (or x0) on ``pose (B, D)``, ``bps (B, K)``
    (raw units; normalised here). Noise and timesteps come from ``generator``."""
    x0 = normalizer.normalize_pose(pose)
    cond = normalizer.normalize_bps(bps)
    noise = torch.randn(x0.shape, generator=generator, device=x0.device, dtype=x0.dtype)
    t = torch.randint(
        0,
        scheduler.config.num_train_timesteps,
        (x0.shape[0],),
        generator=generator,
        device=x0.device,
    )
    xt = scheduler.add_noise(x0, noise, t)
    pred = model(xt, t, cond)
    target = noise if scheduler.config.prediction_type == "epsilon" else x0
    return F.mse_loss(pred, target)


@dataclass
class DiffusionModel:
    """A trained denoiser with its normaliser and run config (what sampling needs)."""

    model: PoseUNet
    normalizer: Normalizer
    config: RunConfig

    @property
    def device(self) -> torch.device:
        return self.model.out.weight.device

    def to(self, device: torch.device | str) -> DiffusionModel:
        return DiffusionModel(self.model.to(device), self.normalizer.to(device), self.config)

    @torch.inference_mode()
    def sample_normalized(
        self, bps: Tensor, n: int, kind: str, steps: int | None, generator: torch.Generator
    ) -> Tensor:
        """``bps (M, K)`` raw → ``(M, n, D)`` normalised samples in [-1, 1].

        The condition's FiLM terms are computed once for the M objects and the step terms
        once per denoising step; both broadcast over the M·n samples.
        """
        model, device = self.model.eval(), self.device
        sched = sampling_scheduler(self.config.scheduler, kind, steps, device=device)
        m = bps.shape[0]
        cond = self.normalizer.normalize_bps(bps.to(device=device, dtype=torch.float32))
        cond_films = model.condition(cond)
        if m > 1:
            cond_films = [f.repeat_interleave(n, dim=0) for f in cond_films]
        d = model.config.input_dim
        x = torch.randn((m * n, d), generator=generator, device=device)
        for t in sched.timesteps:
            eps = model.denoise(x, cond_films, model.step(t))
            x = sched.step(eps, int(t), x, generator=generator).prev_sample
        return x.clamp(-1.0, 1.0).reshape(m, n, d)
