"""The loss-curve picture (train and validation loss per epoch, like paper Fig. 14)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any


def plot_loss_curve(history: list[dict[str, Any]], path: str | os.PathLike, title: str) -> Path:
    """Write a PNG of ``train_loss`` and ``val_loss`` (log scale) against the epoch.

    Uses matplotlib's object API with the Agg canvas (no global backend change)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    path = Path(path)
    fig = Figure(figsize=(6, 4), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    epochs = [h["epoch"] for h in history]
    ax.plot(epochs, [h["train_loss"] for h in history], label="train", marker=".")
    val = [(h["epoch"], h["val_loss"]) for h in history if h.get("val_loss") is not None]
    if val:
        ax.plot(*zip(*val, strict=True), label="validation (EMA weights)", marker=".")
    ax.set_xlabel("epoch")
    ax.set_ylabel("noise-prediction MSE")
    if history and min(h["train_loss"] for h in history) > 0:
        ax.set_yscale("log")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    tmp = path.with_name(path.name + ".tmp.png")
    fig.savefig(tmp)
    os.replace(tmp, path)
    return path
