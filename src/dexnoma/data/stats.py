"""Dataset statistics and their plots (paper Figs. 12 and 13).

Writes ``joint_histograms.png`` (one panel per joint, joint limits as red lines),
``top_objects.png`` (the objects with most successful poses), ``poses_per_object.png``
and ``stats.json``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from dexnoma.data.store import open_store, read_table


def dataset_stats(path: str | Path, out: str | Path, top: int = 20) -> dict:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from dexnoma.hand import load_hand

    root = open_store(path)
    units, poses = read_table(path, "units"), read_table(path, "poses")
    config = dict(root.attrs["config"])
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    ok = poses["success"] if "success" in poses else np.zeros(0, bool)
    good = poses["pose"][ok] if ok.any() else np.zeros((0, 25), np.float32)
    per_unit = (
        np.bincount(poses["unit"][ok], minlength=len(units["object_id"]))
        if ok.any()
        else np.zeros(len(units["object_id"]), int)
    )
    objects = sorted(set(units["object_id"].tolist()))
    per_object = {o: int(per_unit[units["object_id"] == o].sum()) for o in objects}

    hand = load_hand(config.get("hand", "allegro"))
    lo, hi = hand.joint_lower.numpy(), hand.joint_upper.numpy()
    fig, axes = plt.subplots(4, 4, figsize=(12, 9))
    for j, ax in enumerate(axes.flat[: hand.num_joints]):
        if len(good):
            ax.hist(good[:, 9 + j], bins=40, color="#4c72b0")
        ax.axvline(lo[j], color="red", lw=1)
        ax.axvline(hi[j], color="red", lw=1)
        ax.set_title(hand.joint_names[j], fontsize=9)
    fig.suptitle(f"joint angles of {len(good)} successful poses (red: joint limits)")
    fig.tight_layout()
    fig.savefig(out / "joint_histograms.png", dpi=80)
    plt.close(fig)

    ranked = sorted(per_object.items(), key=lambda kv: -kv[1])[:top]
    fig, ax = plt.subplots(figsize=(10, 4))
    ax.bar(range(len(ranked)), [v for _, v in ranked], color="#55a868")
    ax.set_xticks(range(len(ranked)), [k for k, _ in ranked], rotation=60, ha="right", fontsize=8)
    ax.set_ylabel("successful poses")
    ax.set_title(f"top {len(ranked)} objects by successful poses")
    fig.tight_layout()
    fig.savefig(out / "top_objects.png", dpi=80)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(6, 4))
    ax.hist(list(per_object.values()), bins=30, color="#c44e52")
    ax.set_xlabel("successful poses per object")
    ax.set_ylabel("objects")
    fig.tight_layout()
    fig.savefig(out / "poses_per_object.png", dpi=80)
    plt.close(fig)

    original = ~poses["augmented"] if "augmented" in poses else np.zeros(0, bool)
    n_opt = int(original.sum())
    n_opt_ok = int((original & ok).sum())
    n_aug_kept = int((~original & ok).sum()) if len(ok) else 0
    aug_trials = 10 * n_opt_ok if config.get("augment", False) else 0
    reasons, counts = (
        np.unique(poses["reason"][original & ~ok], return_counts=True)
        if n_opt
        else (np.array([]), np.array([]))
    )
    summary = {
        "num_units": len(units["object_id"]),
        "num_objects": len(objects),
        "num_poses": int(ok.sum()),
        "num_optimised": n_opt,
        "success_rate_optimised": n_opt_ok / n_opt if n_opt else 0.0,
        "augmentation_keep_rate": n_aug_kept / aug_trials if aug_trials else 0.0,
        "failure_reasons": {str(r): int(c) for r, c in zip(reasons, counts, strict=True)},
        "poses_per_object": {
            "min": min(per_object.values(), default=0),
            "median": float(np.median(list(per_object.values()) or [0])),
            "max": max(per_object.values(), default=0),
        },
        "top_objects": dict(ranked),
        "splits": {k: len(v) for k, v in dict(root.attrs["splits"]).items()},
        "failed_units": int((units["error"] != "").sum()),
        "plots": ["joint_histograms.png", "top_objects.png", "poses_per_object.png"],
    }
    (out / "stats.json").write_text(json.dumps(summary, indent=1))
    return summary
