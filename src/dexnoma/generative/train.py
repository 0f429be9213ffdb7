"""The training loop: DDPM noise-prediction loss, Adam, cosine LR, EMA, resumable.

Determinism: the data order of epoch ``e`` is a permutation drawn from a generator seeded
with ``(seed, e)``; noise and timesteps come from one generator whose state is saved in
every checkpoint; the network is initialised from ``seed`` inside ``torch.random.fork_rng``
(the global RNG is neither used nor changed). So a run interrupted at any step and
resumed from its checkpoint ends with bit-identical weights to an uninterrupted run (on
the same device and thread count).

Outputs in ``out``: ``config.json``, ``checkpoint.safetensors`` (full state),
``model.safetensors`` (EMA weights, for sampling), ``history.json``, ``loss_curve.png``,
``tb/`` (TensorBoard).
"""

from __future__ import annotations

import copy
import json
import math
import os
import signal
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from torch import nn
from torch.utils.data import Dataset

from dexnoma import __version__
from dexnoma.errors import ConfigError
from dexnoma.generative.checkpoint import (
    CHECKPOINT_FILE,
    MODEL_FILE,
    TrainState,
    read_checkpoint,
    restore_training,
    save_checkpoint,
    save_model_file,
)
from dexnoma.generative.config import RunConfig
from dexnoma.generative.curves import plot_loss_curve
from dexnoma.generative.data import iterate_batches, num_batches
from dexnoma.generative.diffusion import diffusion_loss, fit_normalizer, train_scheduler
from dexnoma.generative.normalizer import Normalizer
from dexnoma.llvm_order import check_triton_loadable
from dexnoma.models.unet import PoseUNet, count_parameters
from dexnoma.provenance import versions


def resolve_device(device: str) -> torch.device:
    """``auto`` → CUDA when available, else CPU; ``cuda`` without a GPU is a ConfigError."""
    if device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if device.startswith("cuda"):
        if not torch.cuda.is_available():
            raise ConfigError(f"--device {device} but no CUDA device is available; use cpu")
        return torch.device(device)
    if device != "cpu":
        raise ConfigError(f"unknown device {device!r}; use auto, cpu or cuda")
    return torch.device("cpu")


@dataclass
class TrainResult:
    out: Path
    history: list[dict[str, Any]]
    steps: int
    epochs_done: int
    interrupted: bool
    resumed: bool
    seconds: float
    num_parameters: int
    extra: dict[str, Any] = field(default_factory=dict)


def epoch_order(n: int, seed: int, epoch: int) -> torch.Tensor:
    """The data order of one epoch: a permutation of ``n`` seeded by ``(seed, epoch)``."""
    g = torch.Generator().manual_seed((int(seed) * 1_000_003 + int(epoch) * 7919 + 17) % 2**63)
    return torch.randperm(n, generator=g)


def init_model(config: RunConfig) -> PoseUNet:
    """The network with weights drawn from a generator seeded by ``config.train.seed``
    (PyTorch's default ``Linear`` init; the global RNG is neither read nor seeded)."""
    with torch.device("meta"):
        model = PoseUNet(config.model)
    model = model.to_empty(device="cpu")
    g = torch.Generator().manual_seed(int(config.train.seed))
    for module in model.modules():
        if isinstance(module, nn.Linear):
            nn.init.kaiming_uniform_(module.weight, a=math.sqrt(5), generator=g)
            if module.bias is not None:
                bound = 1.0 / math.sqrt(module.in_features)
                nn.init.uniform_(module.bias, -bound, bound, generator=g)
        elif isinstance(module, nn.GroupNorm):
            nn.init.ones_(module.weight)
            nn.init.zeros_(module.bias)
    return model


@torch.inference_mode()
def evaluate(
    model,
    normalizer: Normalizer,
    scheduler,
    data: Dataset,
    batch_size: int,
    seed: int,
    device: torch.device,
) -> float:
    """Mean loss over ``data`` with fixed (seeded) noise and timesteps."""
    model.eval()
    g = torch.Generator(device=device).manual_seed(int(seed) + 2)
    total, count = 0.0, 0
    for batch in iterate_batches(data, torch.arange(len(data)), batch_size):  # type: ignore[arg-type]
        pose, bps = batch["pose"].to(device), batch["bps"].to(device)
        loss = diffusion_loss(model, normalizer, scheduler, pose, bps, g)
        total += float(loss) * pose.shape[0]
        count += pose.shape[0]
    return total / max(count, 1)


def _write_json(path: Path, obj: Any) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(obj, indent=1, sort_keys=True))
    os.replace(tmp, path)


class _StopFlag:
    """Set by SIGINT (first Ctrl-C: stop after this step and save) or by ``should_stop``."""

    def __init__(self) -> None:
        self.set = False
        self._previous = None

    def __enter__(self) -> _StopFlag:
        if threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGINT, self._handler)
        return self

    def _handler(self, signum, frame) -> None:
        if self.set:
            raise KeyboardInterrupt
        self.set = True
        sys.stderr.write("\ntrain: stopping after this step; the checkpoint will be saved\n")

    def __exit__(self, *exc) -> None:
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)


def _tensorboard_writer(log_dir: Path, step: int):
    """A TensorBoard ``SummaryWriter``, or ``None`` (with one line on stderr) when the
    optional ``tensorboard`` package is not installed: ``history.json`` has the losses."""
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError:
        print(
            "dexnoma train: tensorboard is not installed, so no TensorBoard logs "
            "(history.json has the losses; pip install 'dexnoma[tensorboard]' for them)",
            file=sys.stderr,
        )
        return None
    return SummaryWriter(log_dir=str(log_dir), purge_step=step or None)


def train(
    config: RunConfig,
    train_data: Dataset,
    val_data: Dataset | None,
    out: str | os.PathLike,
    *,
    device: str = "auto",
    data_info: dict[str, Any] | None = None,
    progress: bool = True,
    tensorboard: bool = True,
    should_stop: Callable[[int], bool] | None = None,
) -> TrainResult:
    """Train (or resume, when ``out`` holds a checkpoint of the same config) and return
    the history. ``should_stop(step)`` is asked after every optimiser step; ``True`` saves
    a checkpoint and returns with ``interrupted=True`` (as Ctrl-C does)."""
    check_triton_loadable()
    from diffusers.optimization import get_cosine_schedule_with_warmup
    from diffusers.training_utils import EMAModel

    tc = config.train
    tc.validate()
    out = Path(out)
    dev = resolve_device(device)
    n_train = len(train_data)  # type: ignore[arg-type]
    if n_train == 0:
        raise ConfigError("the training set is empty")
    steps_per_epoch = num_batches(n_train, tc.batch_size)
    total_steps = tc.epochs * steps_per_epoch
    ckpt_path = out / CHECKPOINT_FILE
    ckpt = read_checkpoint(ckpt_path) if ckpt_path.is_file() else None
    if ckpt is not None and ckpt.config != config:
        raise ConfigError(
            f"{out} holds a run with a different config ({_diff(ckpt.config, config)}); "
            "use a new --out or the same options"
        )
    t_start = time.perf_counter()
    model = init_model(config).to(dev)
    if ckpt is None and tc.init is not None:  # fine-tune: its weights and its normaliser
        normalizer = _start_from(model, config, tc.init).to(dev)
    else:
        normalizer = (ckpt.normalizer if ckpt else fit_normalizer(train_data)).to(dev)
    sched = train_scheduler(config.scheduler)
    optimizer = torch.optim.Adam(
        model.parameters(),
        lr=tc.lr,
        betas=tuple(tc.betas),
        eps=tc.eps,
        weight_decay=tc.weight_decay,
        amsgrad=tc.amsgrad,
    )
    lr_sched = get_cosine_schedule_with_warmup(optimizer, tc.warmup_steps, total_steps)
    ema = EMAModel(model.parameters(), power=tc.ema_power, use_ema_warmup=True)
    noise_gen = torch.Generator(device=dev).manual_seed(tc.seed + 1)
    state = TrainState()
    if ckpt is not None:
        restore_training(
            ckpt,
            ckpt_path,
            model=model,
            ema=ema,
            optimizer=optimizer,
            lr_scheduler=lr_sched,
            noise_generator=noise_gen,
        )
        state = ckpt.state
    ema_model = copy.deepcopy(model)
    ema.copy_to(ema_model.parameters())
    out.mkdir(parents=True, exist_ok=True)
    run_info = {
        "config": config.to_dict(),
        "data": data_info or {},
        "device": str(dev),
        "steps_per_epoch": steps_per_epoch,
        "num_parameters": count_parameters(model),
        "dexnoma_version": __version__,
        "versions": versions(),
    }
    _write_json(out / "config.json", run_info)
    writer = _tensorboard_writer(out / "tb", state.step) if tensorboard else None

    def save() -> None:
        last = state.history[-1] if state.history else {}
        info = {
            "epochs_done": state.epoch,
            "steps": state.step,
            "train_loss": last.get("train_loss"),
            "val_loss": last.get("val_loss"),
            "data": data_info or {},
        }
        save_checkpoint(
            ckpt_path,
            config=config,
            state=state,
            model=model,
            ema=ema,
            optimizer=optimizer,
            lr_scheduler=lr_sched,
            normalizer=normalizer,
            noise_generator=noise_gen,
            info=info,
        )
        ema.copy_to(ema_model.parameters())
        save_model_file(out / MODEL_FILE, ema_model, normalizer, config, info)
        _write_json(out / "history.json", state.history)
        if state.history:
            plot_loss_curve(
                state.history,
                out / "loss_curve.png",
                f"dexnoma diffusion ({config.preset}), {n_train} poses",
            )

    from tqdm.auto import tqdm

    bar = tqdm(
        total=total_steps,
        initial=state.step,
        file=sys.stderr,
        disable=not progress,
        unit="step",
        desc="train",
        dynamic_ncols=True,
    )
    resumed = ckpt is not None
    interrupted = False
    with _StopFlag() as stop:

        def stopping() -> bool:
            if should_stop is not None and should_stop(state.step):
                stop.set = True
            return stop.set

        for epoch in range(state.epoch, tc.epochs):
            model.train()
            order = epoch_order(n_train, tc.seed, epoch)
            for batch in iterate_batches(train_data, order, tc.batch_size, state.batch_in_epoch):
                pose = batch["pose"].to(dev, non_blocking=True)
                bps = batch["bps"].to(dev, non_blocking=True)
                loss = diffusion_loss(model, normalizer, sched, pose, bps, noise_gen)
                optimizer.zero_grad(set_to_none=True)
                loss.backward()
                torch.nn.utils.clip_grad_norm_(model.parameters(), tc.grad_clip)
                optimizer.step()
                lr_sched.step()
                ema.step(model.parameters())
                value = loss.item()
                state.epoch_loss_sum += value
                state.epoch_loss_count += 1
                state.batch_in_epoch += 1
                state.step += 1
                bar.update(1)
                if state.step % tc.log_every == 0:
                    bar.set_postfix(epoch=epoch + 1, loss=f"{value:.4f}")
                    if writer is not None:
                        writer.add_scalar("loss/train_step", value, state.step)
                        writer.add_scalar("lr", lr_sched.get_last_lr()[0], state.step)
                if state.batch_in_epoch < steps_per_epoch and stopping():
                    save()
                    interrupted = True
                    break
            if interrupted:
                break
            ema.copy_to(ema_model.parameters())
            val = None
            if val_data is not None and len(val_data):  # type: ignore[arg-type]
                val = evaluate(
                    ema_model, normalizer, sched, val_data, tc.val_batch_size, tc.seed, dev
                )
            record = {
                "epoch": epoch + 1,
                "step": state.step,
                "train_loss": state.epoch_loss_sum / max(state.epoch_loss_count, 1),
                "val_loss": val,
                "lr": lr_sched.get_last_lr()[0],
                "seconds": round(time.perf_counter() - t_start, 3),
            }
            state.history.append(record)
            state.epoch, state.batch_in_epoch = epoch + 1, 0
            state.epoch_loss_sum, state.epoch_loss_count = 0.0, 0
            if writer is not None:
                writer.add_scalar("loss/train", record["train_loss"], epoch + 1)
                if val is not None:
                    writer.add_scalar("loss/val", val, epoch + 1)
            val_txt = "" if val is None else f", val {val:.4f}"
            bar.write(
                f"epoch {epoch + 1}/{tc.epochs}: train {record['train_loss']:.4f}{val_txt}",
                file=sys.stderr,
            )
            last = state.epoch == tc.epochs
            if last or state.epoch % tc.checkpoint_every == 0 or stopping():
                save()
            if not last and stopping():
                interrupted = True
                break
    bar.close()
    if writer is not None:
        writer.close()
    return TrainResult(
        out,
        state.history,
        state.step,
        state.epoch,
        interrupted,
        resumed,
        time.perf_counter() - t_start,
        count_parameters(model),
        {"steps_per_epoch": steps_per_epoch, "total_steps": total_steps, "device": str(dev)},
    )


def _start_from(model: PoseUNet, config: RunConfig, path: str):
    """Load the weights of the model file at ``path`` into ``model``; its normaliser."""
    from dexnoma.generative.checkpoint import load_model

    start = load_model(path)
    if start.config.model != config.model:
        raise ConfigError(
            f"--init {path} is a {start.config.preset!r} network of another shape; "
            f"fine-tune with --preset {start.config.preset}"
        )
    model.load_state_dict(start.model.state_dict())
    return start.normalizer


def _diff(a: RunConfig, b: RunConfig) -> str:
    da, db = a.to_dict(), b.to_dict()
    parts = []
    for sec in da:
        if isinstance(da[sec], dict):
            parts += [
                f"{sec}.{k}: {da[sec][k]!r} there, {db[sec].get(k)!r} now"
                for k in da[sec]
                if da[sec][k] != db[sec].get(k)
            ]
        elif da[sec] != db[sec]:
            parts.append(f"{sec}: {da[sec]!r} there, {db[sec]!r} now")
    return "; ".join(parts[:3]) or "unknown"


__all__ = ["TrainResult", "epoch_order", "evaluate", "init_model", "resolve_device", "train"]
