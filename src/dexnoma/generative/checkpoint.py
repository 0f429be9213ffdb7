"""Checkpoints and model files: safetensors tensors plus JSON metadata, nothing pickled.

Two files in a run folder, each written atomically (temporary file, then rename):

- ``model.safetensors`` (format ``dexnoma-diffusion-model``): the EMA weights
  (``model.<name>``) and the normaliser (``normalizer.<name>``); what sampling loads and
  what ships. Metadata: ``format``, ``version``, ``config`` (the run config, JSON),
  ``info`` (epochs, steps, losses), ``dexnoma_version``.
- ``checkpoint.safetensors`` (format ``dexnoma-diffusion-checkpoint``): the full training
  state: ``model.<name>`` (raw weights), ``ema.<name>`` (EMA weights),
  ``optim.<param index>.<key>`` (Adam moments and step counts), ``normalizer.<name>``,
  ``rng.noise`` (the noise generator's state, a uint8 tensor). Metadata adds ``state``:
  JSON with the epoch / batch / step counters, the optimiser's param groups, the LR
  scheduler's state, the EMA counters and the loss history.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import torch
from torch import Tensor

from dexnoma import __version__
from dexnoma.atomic import atomic_path
from dexnoma.generative.config import RunConfig
from dexnoma.generative.diffusion import DiffusionModel
from dexnoma.generative.errors import CheckpointError
from dexnoma.generative.normalizer import Normalizer
from dexnoma.models.unet import PoseUNet

MODEL_FORMAT = "dexnoma-diffusion-model"
CHECKPOINT_FORMAT = "dexnoma-diffusion-checkpoint"
VERSION = 1
MODEL_FILE = "model.safetensors"
CHECKPOINT_FILE = "checkpoint.safetensors"
TRAIN_HINT = "train one with `dexnoma train --data DATA --preset small --out RUN`"


def shipped_model_path() -> Path:
    """Where the packaged ``small`` model lives (``dexnoma/resources/model_small/``)."""
    return Path(str(resources.files("dexnoma") / "resources" / "model_small"))


def shipped_grasp_model_path() -> Path:
    """Where the packaged grasp model lives (``dexnoma/resources/model_grasp/``, the
    ``grasp-model`` baseline's; ``docs/generative.md`` "A grasp model")."""
    return Path(str(resources.files("dexnoma") / "resources" / "model_grasp"))


def _cpu(t: Tensor) -> Tensor:
    return t.detach().to("cpu").contiguous().clone()


def write_safetensors(path: Path, tensors: dict[str, Tensor], meta: dict[str, Any]) -> Path:
    """Atomically write ``tensors`` with JSON-encoded ``meta`` values."""
    from safetensors.torch import save_file

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    header = {k: v if isinstance(v, str) else json.dumps(v) for k, v in meta.items()}
    with atomic_path(path) as tmp:
        save_file({k: _cpu(v) for k, v in tensors.items()}, str(tmp), metadata=header)
    return path


def read_safetensors(path: Path, fmt: str) -> tuple[dict[str, Tensor], dict[str, Any]]:
    """Tensors and decoded metadata of a file of format ``fmt``; otherwise a one-line
    ``CheckpointError``."""
    from safetensors import safe_open

    try:
        with safe_open(str(path), framework="pt", device="cpu") as f:
            raw = f.metadata() or {}
            tensors = {k: f.get_tensor(k) for k in f.keys()}
    except Exception as exc:  # safetensors raises several types for damaged files
        raise CheckpointError(
            f"{path}: not a readable safetensors file ({type(exc).__name__}); the file is "
            f"damaged or incomplete: delete it and {TRAIN_HINT}"
        ) from None
    if raw.get("format") != fmt:
        raise CheckpointError(
            f"{path}: format {raw.get('format')!r} is not {fmt!r}; point at a dexnoma run "
            "folder or its model.safetensors"
        )
    try:
        meta = {
            k: v if k in ("format", "dexnoma_version") else json.loads(v) for k, v in raw.items()
        }
    except json.JSONDecodeError:
        raise CheckpointError(f"{path}: damaged metadata; delete it and {TRAIN_HINT}") from None
    if int(meta.get("version", -1)) > VERSION:
        raise CheckpointError(
            f"{path}: written by a newer dexnoma (file version {meta['version']}); upgrade"
        )
    return tensors, meta


def _group(tensors: dict[str, Tensor], prefix: str) -> dict[str, Tensor]:
    n = len(prefix) + 1
    return {k[n:]: v for k, v in tensors.items() if k.startswith(prefix + ".")}


def _prefixed(prefix: str, d: dict[str, Tensor]) -> dict[str, Tensor]:
    return {f"{prefix}.{k}": v for k, v in d.items()}


def build_model(config: RunConfig, weights: dict[str, Tensor], path: Path) -> PoseUNet:
    with torch.device("meta"):
        model = PoseUNet(config.model)
    try:
        model.load_state_dict(weights, strict=True, assign=True)
    except (RuntimeError, KeyError) as exc:
        first = str(exc).strip().splitlines()[0][:160]
        raise CheckpointError(
            f"{path}: weights do not match the stored model config ({first}); {TRAIN_HINT}"
        ) from None
    return model


def _normalizer(tensors: dict[str, Tensor], config: RunConfig, path: Path) -> Normalizer:
    d = _group(tensors, "normalizer")
    try:
        norm = Normalizer.from_tensors(d)
    except KeyError:
        raise CheckpointError(f"{path}: no normaliser statistics; {TRAIN_HINT}") from None
    ok = all(torch.isfinite(t).all() for t in d.values())
    dims = (config.model.input_dim, config.model.cond_dim)
    if not ok or norm.pose_lo.shape != (dims[0],) or norm.bps_mean.shape != (dims[1],):
        raise CheckpointError(f"{path}: invalid normaliser statistics; {TRAIN_HINT}")
    return norm


def _config(meta: dict[str, Any], path: Path) -> RunConfig:
    try:
        return RunConfig.from_dict(meta["config"])
    except (KeyError, TypeError, ValueError) as exc:
        raise CheckpointError(f"{path}: invalid run config ({exc}); {TRAIN_HINT}") from None


def save_model_file(
    path: Path, model: PoseUNet, normalizer: Normalizer, config: RunConfig, info: dict[str, Any]
) -> Path:
    """Write ``model``'s weights (pass the EMA copy) as a sampling model file."""
    tensors = _prefixed("model", model.state_dict()) | _prefixed("normalizer", normalizer.tensors())
    meta = {
        "format": MODEL_FORMAT,
        "version": VERSION,
        "config": config.to_dict(),
        "info": info,
        "dexnoma_version": __version__,
    }
    return write_safetensors(path, tensors, meta)


def resolve_model_path(path: str | os.PathLike | None) -> Path:
    """A run folder (its ``model.safetensors``, else its checkpoint) or a file; ``None`` is
    the shipped model. Missing: a ``CheckpointError`` saying how to get one."""
    shipped = path is None
    p = shipped_model_path() if shipped else Path(path)
    if p.is_dir():
        for name in (MODEL_FILE, CHECKPOINT_FILE):
            if (p / name).is_file():
                return p / name
    elif p.is_file():
        return p
    if shipped:
        raise CheckpointError(f"no shipped model at {p} yet; {TRAIN_HINT} and pass --model RUN")
    raise CheckpointError(f"{p}: no model there (no {MODEL_FILE}); {TRAIN_HINT}")


def load_model(path: str | os.PathLike | None = None, device: str = "cpu") -> DiffusionModel:
    """Load a model file, a training checkpoint (its EMA weights) or a run folder."""
    p = resolve_model_path(path)
    fmt = CHECKPOINT_FORMAT if _peek_format(p) == CHECKPOINT_FORMAT else MODEL_FORMAT
    tensors, meta = read_safetensors(p, fmt)
    config = _config(meta, p)
    weights = _group(tensors, "model" if fmt == MODEL_FORMAT else "ema")
    model = build_model(config, weights, p).eval()
    return DiffusionModel(model, _normalizer(tensors, config, p), config).to(device)


def _peek_format(path: Path) -> str | None:
    from safetensors import safe_open

    try:
        with safe_open(str(path), framework="pt", device="cpu") as f:
            return (f.metadata() or {}).get("format")
    except Exception:
        return None


@dataclass
class TrainState:
    """Counters and history of a run; ``batch_in_epoch > 0`` marks a mid-epoch save."""

    epoch: int = 0
    batch_in_epoch: int = 0
    step: int = 0
    epoch_loss_sum: float = 0.0
    epoch_loss_count: int = 0
    history: list[dict[str, Any]] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


@dataclass
class Checkpoint:
    """What :func:`read_checkpoint` returns; apply it with :func:`restore_training`."""

    config: RunConfig
    state: TrainState
    normalizer: Normalizer
    tensors: dict[str, Tensor]
    meta: dict[str, Any]


def save_checkpoint(
    path: Path,
    *,
    config: RunConfig,
    state: TrainState,
    model,
    ema,
    optimizer,
    lr_scheduler,
    normalizer: Normalizer,
    noise_generator: torch.Generator,
    info: dict[str, Any],
) -> Path:
    """Write the whole training state (see the module docstring)."""
    names = [n for n, _ in model.named_parameters()]
    tensors = _prefixed("model", model.state_dict())
    tensors |= {f"ema.{n}": p for n, p in zip(names, ema.shadow_params, strict=True)}
    opt = optimizer.state_dict()
    scalars: dict[str, dict[str, Any]] = {}
    for idx, st in opt["state"].items():
        for key, val in st.items():
            if isinstance(val, Tensor):
                tensors[f"optim.{idx}.{key}"] = val
            else:
                scalars.setdefault(str(idx), {})[key] = val
    tensors |= _prefixed("normalizer", normalizer.tensors())
    tensors["rng.noise"] = noise_generator.get_state()
    ema_state = {k: v for k, v in ema.state_dict().items() if k != "shadow_params"}
    ema_state["cur_decay_value"] = ema.cur_decay_value
    sched_state = {k: v for k, v in lr_scheduler.state_dict().items() if k != "lr_lambdas"}
    meta = {
        "format": CHECKPOINT_FORMAT,
        "version": VERSION,
        "config": config.to_dict(),
        "state": {
            "train": state.to_dict(),
            "optimizer_param_groups": opt["param_groups"],
            "optimizer_scalars": scalars,
            "lr_scheduler": sched_state,
            "ema": ema_state,
            "noise_device": noise_generator.device.type,
        },
        "info": info,
        "dexnoma_version": __version__,
    }
    return write_safetensors(path, tensors, meta)


def read_checkpoint(path: Path) -> Checkpoint:
    tensors, meta = read_safetensors(path, CHECKPOINT_FORMAT)
    config = _config(meta, path)
    try:
        state = TrainState(**meta["state"]["train"])
    except (KeyError, TypeError):
        raise CheckpointError(f"{path}: no training state; delete it and retrain") from None
    return Checkpoint(config, state, _normalizer(tensors, config, path), tensors, meta)


def restore_training(
    ckpt: Checkpoint,
    path: Path,
    *,
    model,
    ema,
    optimizer,
    lr_scheduler,
    noise_generator: torch.Generator,
) -> None:
    """Load weights, EMA, optimiser, LR schedule and generator state in place."""
    t, st = ckpt.tensors, ckpt.meta["state"]
    try:
        device = next(model.parameters()).device
        model.load_state_dict(_group(t, "model"), strict=True)
        names = [n for n, _ in model.named_parameters()]
        ema.shadow_params = [t[f"ema.{n}"].to(device) for n in names]
        ema_counters = st["ema"]
        ema.optimization_step = int(ema_counters["optimization_step"])
        ema.cur_decay_value = ema_counters.get("cur_decay_value")
        per_param: dict[int, dict[str, Any]] = {}
        for key, val in _group(t, "optim").items():
            idx, name = key.split(".", 1)
            per_param.setdefault(int(idx), {})[name] = val
        for idx, vals in st["optimizer_scalars"].items():
            per_param.setdefault(int(idx), {}).update(vals)
        optimizer.load_state_dict(
            {"state": per_param, "param_groups": st["optimizer_param_groups"]}
        )
        lr_scheduler.load_state_dict(dict(st["lr_scheduler"], lr_lambdas=[None]))
    except (KeyError, RuntimeError, ValueError, TypeError) as exc:
        raise CheckpointError(
            f"{path}: training state does not match the model ({type(exc).__name__}); "
            "delete the checkpoint or use a new --out"
        ) from None
    if st.get("noise_device") == noise_generator.device.type:
        noise_generator.set_state(t["rng.noise"])
    else:
        raise CheckpointError(
            f"{path}: saved on {st.get('noise_device')}, resuming on "
            f"{noise_generator.device.type}; resume with --device {st.get('noise_device')}"
        )
