"""Frozen configs of the diffusion stage and the two presets (``paper``, ``small``).

``paper`` is Table V of the DexNoMa paper (Diffusion Policy defaults for the network);
``small`` is sized to train on 2 CPU cores in under an hour on ~100k poses and to sample
200 poses with 10 DDIM steps in under a second. See ``docs/generative.md``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields, replace
from typing import Any

from dexnoma.errors import ConfigError
from dexnoma.models.unet import UnetConfig


def _from_dict(cls, d: dict[str, Any]):
    names = {f.name for f in fields(cls)}
    unknown = set(d) - names
    if unknown:
        raise ValueError(f"unknown {cls.__name__} keys {sorted(unknown)}")
    kw = {k: tuple(v) if isinstance(v, list) else v for k, v in d.items()}
    return cls(**kw)


@dataclass(frozen=True)
class SchedulerConfig:
    """diffusers ``DDPMScheduler`` settings (Table V); DDIM sampling reuses them."""

    num_train_timesteps: int = 100
    beta_schedule: str = "squaredcos_cap_v2"
    clip_sample: bool = True
    prediction_type: str = "epsilon"

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> SchedulerConfig:
        return _from_dict(cls, d)


@dataclass(frozen=True)
class TrainConfig:
    """Optimisation (Table V): Adam, gradient clipping, cosine schedule with warm-up, EMA.

    ``checkpoint_every``: epochs between checkpoints (and always at the end; Table V
    ``snapshot_freq``); ``log_every``: optimiser steps between TensorBoard scalars
    (``print_freq``); ``val_fraction``: share of the objects held out for validation when
    the data file has no split of its own; ``partial_fraction``: share of the training
    poses conditioned on a partial camera view (``--partial-views``) instead of the full
    cloud; ``init``: the model file whose weights and normaliser the run starts from
    (fine-tuning; ``None``: the seeded initialisation).
    """

    epochs: int = 200
    batch_size: int = 16
    lr: float = 1e-4
    weight_decay: float = 1e-6
    betas: tuple[float, float] = (0.9, 0.999)
    eps: float = 1e-8
    amsgrad: bool = False
    grad_clip: float = 1.0
    warmup_steps: int = 500
    ema_power: float = 0.75
    seed: int = 0
    checkpoint_every: int = 25
    log_every: int = 10
    val_fraction: float = 0.1
    val_batch_size: int = 1024
    partial_fraction: float = 0.0
    init: str | None = None

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> TrainConfig:
        return _from_dict(cls, d)

    def validate(self) -> None:
        checks = [
            (self.epochs >= 1, "epochs must be >= 1"),
            (self.batch_size >= 1, "batch size must be >= 1"),
            (self.lr > 0, "learning rate must be > 0"),
            (self.grad_clip > 0, "grad_clip must be > 0"),
            (self.warmup_steps >= 0, "warmup_steps must be >= 0"),
            (self.checkpoint_every >= 1, "checkpoint_every must be >= 1"),
            (0.0 <= self.val_fraction < 1.0, "val_fraction must be in [0, 1)"),
            (0.0 <= self.partial_fraction <= 1.0, "partial_fraction must be in [0, 1]"),
        ]
        for ok, msg in checks:
            if not ok:
                raise ConfigError(f"{msg} (got {self})")


@dataclass(frozen=True)
class RunConfig:
    """Everything a training run is: preset name, network, scheduler, optimisation."""

    preset: str
    model: UnetConfig
    scheduler: SchedulerConfig
    train: TrainConfig

    def to_dict(self) -> dict[str, Any]:
        return {
            "preset": self.preset,
            "model": self.model.to_dict(),
            "scheduler": self.scheduler.to_dict(),
            "train": self.train.to_dict(),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> RunConfig:
        return cls(
            preset=str(d["preset"]),
            model=UnetConfig.from_dict(d["model"]),
            scheduler=SchedulerConfig.from_dict(d["scheduler"]),
            train=TrainConfig.from_dict(d["train"]),
        )

    def with_train(self, **changes: Any) -> RunConfig:
        return replace(self, train=replace(self.train, **changes))


PRESETS: dict[str, RunConfig] = {
    # Table V; network = Diffusion Policy defaults (down_dims 256/512/1024, step embedding
    # 256, GroupNorm 8, the raw normalised BPS as the global condition of every FiLM).
    "paper": RunConfig("paper", UnetConfig(), SchedulerConfig(), TrainConfig()),
    # CPU-sized: same scheduler and EMA; narrower U-Net, the BPS projected to 128 values
    # once per object, bigger batches with a higher learning rate, fewer epochs.
    "small": RunConfig(
        "small",
        UnetConfig(down_dims=(128, 256, 512), step_embed_dim=64, cond_embed_dim=128),
        SchedulerConfig(),
        TrainConfig(epochs=30, batch_size=256, lr=3e-4, checkpoint_every=5, log_every=20),
    ),
    # For a few thousand poses (the shipped grasp model): half of small's widths, more
    # epochs so that the warm-up and the cosine decay span enough steps.
    "compact": RunConfig(
        "compact",
        UnetConfig(down_dims=(64, 128, 256), step_embed_dim=64, cond_embed_dim=128),
        SchedulerConfig(),
        TrainConfig(epochs=150, batch_size=128, lr=3e-4, checkpoint_every=25, log_every=20),
    ),
}


def preset(name: str) -> RunConfig:
    """The named preset; an unknown name is a ``ConfigError`` listing the valid ones."""
    if name not in PRESETS:
        raise ConfigError(f"unknown preset {name!r}; valid: {', '.join(PRESETS)}")
    return PRESETS[name]
