"""``dexnoma train --data DATASET --preset small|paper --out RUN``: diffusion training.

Resumable: run the same command again on the same ``--out`` and training continues from
the last checkpoint (options left out are taken from it; options given must match).
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

from dexnoma.cli import print_json


def register(subparsers: Any) -> None:
    p = subparsers.add_parser("train", help="train the pose diffusion model (resumable)")
    p.add_argument("--data", required=True, help="training data: .npz (poses, bps) or dataset")
    p.add_argument(
        "--preset",
        default=None,
        help="small (CPU, default), compact (a few thousand poses) or paper (Table V)",
    )
    p.add_argument("--out", required=True, help="run folder (resumes if it holds a checkpoint)")
    p.add_argument("--epochs", type=int, default=None, help="default: the preset's")
    p.add_argument("--batch-size", type=int, default=None, help="default: the preset's")
    p.add_argument("--lr", type=float, default=None, help="learning rate; default: preset's")
    p.add_argument("--seed", type=int, default=None, help="default 0")
    p.add_argument("--checkpoint-every", type=int, default=None, help="epochs between saves")
    p.add_argument("--device", default="auto", help="auto (cuda if available), cpu or cuda")
    p.add_argument(
        "--clip-joints",
        action="store_true",
        help="clip the training poses' joints to the hand's limits (the dataset's hand, "
        "allegro for .npz)",
    )
    p.add_argument(
        "--partial-views",
        default=None,
        metavar="DIR",
        help="a dataset's partial camera views (`dexnoma dataset views`): condition "
        "--partial-fraction of the training poses on one of them",
    )
    p.add_argument(
        "--partial-fraction",
        type=float,
        default=None,
        help="share of the poses on a partial view (default 0.5 with --partial-views)",
    )
    p.add_argument(
        "--init",
        default=None,
        metavar="MODEL",
        help="fine-tune: start from this model's weights and normaliser (a model file, run "
        "folder, or 'shipped')",
    )
    p.add_argument("--no-tensorboard", action="store_true", help="skip the TensorBoard logs")
    p.add_argument("--json", action="store_true", help="print one JSON summary line")
    p.set_defaults(func=run)


def _init_path(init: str | None) -> str | None:
    from dexnoma.generative.checkpoint import resolve_model_path

    if init is None:
        return None
    return str(resolve_model_path(None if init == "shipped" else init).resolve())


def _partial_fraction(args) -> float | None:
    from dexnoma.errors import ConfigError

    if args.partial_views is None:
        if args.partial_fraction not in (None, 0.0):
            raise ConfigError("--partial-fraction needs --partial-views DIR")
        return None
    return 0.5 if args.partial_fraction is None else args.partial_fraction


def _resolve_config(args):
    from dexnoma.errors import ConfigError
    from dexnoma.generative.checkpoint import CHECKPOINT_FILE, read_checkpoint
    from dexnoma.generative.config import preset

    ckpt_path = Path(args.out) / CHECKPOINT_FILE
    saved = read_checkpoint(ckpt_path).config if ckpt_path.is_file() else None
    if saved is not None and args.preset is not None and args.preset != saved.preset:
        raise ConfigError(
            f"{args.out} holds a {saved.preset!r} run, not {args.preset!r}; "
            "use a new --out or --preset " + saved.preset
        )
    config = saved if saved is not None else preset(args.preset or "small")
    changes = {
        "epochs": args.epochs,
        "batch_size": args.batch_size,
        "lr": args.lr,
        "seed": args.seed,
        "checkpoint_every": args.checkpoint_every,
        "partial_fraction": _partial_fraction(args),
        "init": _init_path(args.init),
    }
    changes = {k: v for k, v in changes.items() if v is not None}
    if saved is not None:
        differ = {k: v for k, v in changes.items() if getattr(saved.train, k) != v}
        if differ:
            k, v = next(iter(differ.items()))
            raise ConfigError(
                f"{args.out} was trained with {k}={getattr(saved.train, k)!r}, not {v!r}; "
                "resume with the same options or use a new --out"
            )
        return config, True
    config = config.with_train(**changes)
    config.train.validate()
    return config, False


def _with_partial_views(train_ds, info: dict, folder: str, config):
    """The training set with ``partial_fraction`` of its poses on a partial view."""
    from dexnoma.data.partial_views import PartialViews
    from dexnoma.data.torch_dataset import PartialViewDataset, PoseDataset
    from dexnoma.errors import ConfigError

    if not isinstance(train_ds, PoseDataset):
        raise ConfigError("--partial-views needs a dataset folder as --data (not an .npz)")
    views = PartialViews.load(folder, int(train_ds.bps.shape[0]))
    wrapped = PartialViewDataset(train_ds, views, config.train.partial_fraction, config.train.seed)
    info = info | {"partial_views": {"path": str(Path(folder).resolve()),
                                     "views": int(views.bps.shape[1]),
                                     "poses_on_a_view": wrapped.num_partial}}  # fmt: skip
    return wrapped, info


def run(args) -> int:
    from dexnoma.errors import ConfigError
    from dexnoma.generative.checkpoint import CHECKPOINT_FILE, MODEL_FILE
    from dexnoma.generative.data import load_training_data
    from dexnoma.generative.train import resolve_device, train

    resolve_device(args.device)  # a bad --device fails before any work
    config, resuming = _resolve_config(args)
    train_ds, val_ds, info = load_training_data(
        args.data, config.train.val_fraction, config.train.seed, clip_joints=args.clip_joints
    )
    if config.train.partial_fraction > 0:
        if args.partial_views is None:
            raise ConfigError(f"{args.out} trains on partial views; give --partial-views DIR")
        train_ds, info = _with_partial_views(train_ds, info, args.partial_views, config)
    if resuming:
        sys.stderr.write(f"train: resuming {args.out}\n")
    sys.stderr.write(
        f"train: preset {config.preset}, {info['num_train']} train / {info['num_val']} val "
        f"poses, {config.train.epochs} epochs, batch {config.train.batch_size}\n"
    )
    result = train(
        config,
        train_ds,
        val_ds,
        args.out,
        device=args.device,
        data_info=info,
        progress=True,
        tensorboard=not args.no_tensorboard,
    )
    last = result.history[-1] if result.history else {}
    out = Path(args.out)
    summary = {
        "out": str(out),
        "preset": config.preset,
        "model": str(out / MODEL_FILE),
        "epochs": config.train.epochs,
        "epochs_done": result.epochs_done,
        "steps": result.steps,
        "train_loss": last.get("train_loss"),
        "val_loss": last.get("val_loss"),
        "num_parameters": result.num_parameters,
        "num_train": info["num_train"],
        "num_val": info["num_val"],
        "resumed": result.resumed,
        "interrupted": result.interrupted,
        "device": result.extra["device"],
        "seconds": round(result.seconds, 3),
        "model_mb": round((out / MODEL_FILE).stat().st_size / 2**20, 3),
        "checkpoint_mb": round((out / CHECKPOINT_FILE).stat().st_size / 2**20, 3),
    }
    if args.json:
        print_json(summary)
    elif result.interrupted:
        sys.stdout.write(f"interrupted at step {result.steps}; run the same command to resume\n")
    else:
        val = "" if summary["val_loss"] is None else f", val loss {summary['val_loss']:.4f}"
        sys.stdout.write(
            f"trained {result.epochs_done} epochs ({result.steps} steps) in "
            f"{result.seconds:.1f} s: train loss {summary['train_loss']:.4f}{val}; "
            f"model {summary['model']}\n"
        )
    return 130 if result.interrupted else 0
