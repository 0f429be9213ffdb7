"""Training data for the diffusion model: the minimal protocol and its loaders.

Protocol: any ``torch.utils.data.Dataset`` whose items are dicts with ``"pose"`` ``(25,)``
and ``"bps"`` ``(4096,)`` float32 (tensors or arrays; extra keys are ignored), poses and
BPS in the direction-canonical frame. A dataset may also offer ``get_batch(indices (B,))
-> {"pose": (B, 25), "bps": (B, 4096)}`` for fast batched access
(:class:`TensorPoseDataset` does).

``.npz`` training file (read with ``allow_pickle=False``):

- ``poses`` ``(N, 25)`` float;
- ``bps`` ``(N, 4096)`` (one row per pose) or ``(M, 4096)`` (one row per object) with
- ``object_index`` ``(N,)`` int in ``[0, M)`` (optional; without it each pose is its own
  object for the validation split).

:func:`load_training_data` is the one place that turns a ``--data`` argument into
datasets; a directory is read as a consolidated dataset store
(``dexnoma.data.torch_dataset.PoseDataset``, its ``train`` and ``val`` splits).
"""

from __future__ import annotations

import json
import math
import os
import zipfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor
from torch.utils.data import DataLoader, Dataset, default_collate

from dexnoma.generative.errors import TrainingDataError

POSE_DIM = 25
BPS_DIM = 4096


class TensorPoseDataset(Dataset):
    """In-memory poses ``(N, 25)`` with BPS ``(N, 4096)``, or ``(M, 4096)`` per object plus
    ``object_index (N,)``. Items: ``{"pose": (25,), "bps": (4096,)}`` float32."""

    def __init__(self, poses: Tensor, bps: Tensor, object_index: Tensor | None = None):
        poses = torch.as_tensor(poses, dtype=torch.float32)
        bps = torch.as_tensor(bps, dtype=torch.float32)
        if poses.ndim != 2 or poses.shape[1] != POSE_DIM:
            raise TrainingDataError(f"poses must be (N, {POSE_DIM}), got {tuple(poses.shape)}")
        if bps.ndim != 2 or bps.shape[1] != BPS_DIM:
            raise TrainingDataError(f"bps must be (N or M, {BPS_DIM}), got {tuple(bps.shape)}")
        if object_index is None:
            if bps.shape[0] != poses.shape[0]:
                raise TrainingDataError(
                    f"{poses.shape[0]} poses but {bps.shape[0]} BPS rows; give one BPS per "
                    "pose or an object_index per pose"
                )
        else:
            object_index = torch.as_tensor(object_index, dtype=torch.int64)
            if object_index.shape != (poses.shape[0],):
                raise TrainingDataError("object_index must have one entry per pose")
            if len(object_index) and (
                int(object_index.min()) < 0 or int(object_index.max()) >= bps.shape[0]
            ):
                raise TrainingDataError(f"object_index must lie in [0, {bps.shape[0]})")
        if not (torch.isfinite(poses).all() and torch.isfinite(bps).all()):
            raise TrainingDataError("poses and bps must be finite")
        self.poses = poses
        self.bps = bps
        self.object_index = object_index

    def __len__(self) -> int:
        return int(self.poses.shape[0])

    def __getitem__(self, i: int) -> dict[str, Tensor]:
        row = i if self.object_index is None else int(self.object_index[i])
        return {"pose": self.poses[i], "bps": self.bps[row]}

    def get_batch(self, indices: Tensor) -> dict[str, Tensor]:
        rows = indices if self.object_index is None else self.object_index[indices]
        return {"pose": self.poses[indices], "bps": self.bps[rows]}

    def objects(self) -> Tensor:
        """``(N,)`` object id of each pose (the pose's own index without ``object_index``)."""
        if self.object_index is None:
            return torch.arange(len(self))
        return self.object_index

    def subset(self, pose_indices: Tensor) -> TensorPoseDataset:
        """The poses at ``pose_indices`` (the per-object BPS table is shared)."""
        if self.object_index is None:
            return TensorPoseDataset(self.poses[pose_indices], self.bps[pose_indices])
        return TensorPoseDataset(
            self.poses[pose_indices], self.bps, self.object_index[pose_indices]
        )


def split_by_object(
    data: TensorPoseDataset, val_fraction: float, seed: int
) -> tuple[TensorPoseDataset, TensorPoseDataset | None]:
    """Hold out ``ceil(val_fraction * objects)`` whole objects (seeded) for validation."""
    objects = data.objects()
    ids = torch.unique(objects)
    n_val = math.ceil(val_fraction * len(ids)) if val_fraction > 0 else 0
    if n_val == 0 or n_val >= len(ids):
        return data, None
    g = torch.Generator().manual_seed(int(seed))
    val_ids = ids[torch.randperm(len(ids), generator=g)[:n_val]]
    is_val = torch.isin(objects, val_ids)
    return data.subset(torch.nonzero(~is_val).squeeze(1)), data.subset(
        torch.nonzero(is_val).squeeze(1)
    )


def read_npz(path: str | os.PathLike) -> TensorPoseDataset:
    path = Path(path)
    if not path.is_file():
        raise TrainingDataError(f"{path}: no such training data file; give a .npz or dataset")
    try:
        with np.load(path, allow_pickle=False) as z:
            if "poses" not in z or "bps" not in z:
                raise TrainingDataError(
                    f"{path}: needs arrays 'poses' (N, 25) and 'bps' (N or M, 4096); "
                    f"found {sorted(z.files)}"
                )
            poses, bps = z["poses"], z["bps"]
            index = z["object_index"] if "object_index" in z else None
    except (zipfile.BadZipFile, OSError, ValueError, EOFError) as exc:
        raise TrainingDataError(
            f"{path}: not a readable .npz ({type(exc).__name__}); write it with numpy.savez"
        ) from None
    if index is not None and not np.issubdtype(index.dtype, np.integer):
        raise TrainingDataError(f"{path}: object_index must be integers")
    try:
        data = TensorPoseDataset(
            torch.from_numpy(np.asarray(poses, np.float32)),
            torch.from_numpy(np.asarray(bps, np.float32)),
            None if index is None else torch.from_numpy(index.astype(np.int64)),
        )
    except TrainingDataError as exc:
        raise TrainingDataError(f"{path}: {exc}") from None
    if len(data) == 0:
        raise TrainingDataError(f"{path}: holds no poses")
    return data


def load_training_data(
    path: str | os.PathLike, val_fraction: float, seed: int, clip_joints: bool = False
) -> tuple[Dataset, Dataset | None, dict[str, Any]]:
    """``--data`` → ``(train, val or None, info)``; ``info`` goes into ``config.json``.

    ``clip_joints``: clip the poses' joints to the limits of the dataset's hand (a store's
    ``config.json`` names it; ``allegro`` for ``.npz``), :func:`clip_training_joints`;
    ``info["clipped_joints"]`` records the hand and how many poses changed."""
    path = Path(path)
    if path.is_dir():
        from dexnoma.data.torch_dataset import PoseDataset

        train, val = PoseDataset(path, "train"), PoseDataset(path, "val")
        if len(train) == 0:
            raise TrainingDataError(f"{path}: the train split holds no successful poses")
        val = val if len(val) else None
        info = {"path": str(path.resolve()), "kind": "store", "split": "store train/val"}
        recipe = path / "config.json"
        hand = json.loads(recipe.read_text()).get("hand") if recipe.is_file() else None
        hand = hand or "allegro"
    else:
        data = read_npz(path)
        train, val = split_by_object(data, val_fraction, seed)
        info = {
            "path": str(path.resolve()),
            "kind": "npz",
            "split": f"{val_fraction:g} of the objects held out (seed {seed})",
            "num_objects": int(torch.unique(data.objects()).numel()),
        }
        hand = "allegro"
    if clip_joints:
        from dexnoma.hand.model import load_hand

        limits = load_hand(hand)
        changed = clip_training_joints([train, val], limits.joint_lower, limits.joint_upper)
        info["clipped_joints"] = {"hand": hand, "poses_changed": changed}
    return train, val, info | _sizes(train, val)


def clip_training_joints(datasets: list[Dataset | None], lower: Tensor, upper: Tensor) -> int:
    """Clip the joints ``pose[:, 9:]`` of in-memory datasets (their ``poses (N, 25)``
    tensor) to ``[lower, upper] (J,)`` in place; returns how many poses changed.

    Optimised poses may leave the hand's limits (E_joints is a soft penalty) and the
    samples are clipped before they are used (``generative/clearance.py``), so a model
    trained on clipped joints learns the distribution that is executed."""
    changed = 0
    for data in datasets:
        if data is None:
            continue
        poses = getattr(data, "poses", None)
        if not isinstance(poses, Tensor) or poses.ndim != 2 or poses.shape[1] != POSE_DIM:
            raise TrainingDataError(
                f"cannot clip the joints of a {type(data).__name__}: it has no (N, {POSE_DIM}) "
                "poses tensor; clip them when writing the data instead"
            )
        clipped = poses[:, 9:].clamp(lower.to(poses), upper.to(poses))
        changed += int((clipped != poses[:, 9:]).any(dim=1).sum())
        poses[:, 9:] = clipped
    return changed


def _sizes(train: Dataset, val: Dataset | None) -> dict[str, int]:
    return {"num_train": len(train), "num_val": 0 if val is None else len(val)}  # type: ignore[arg-type]


def iterate_batches(
    data: Dataset, order: Tensor, batch_size: int, start_batch: int = 0
) -> Iterator[dict[str, Tensor]]:
    """Batches ``{"pose": (B, 25), "bps": (B, 4096)}`` in the order ``order (N,)``,
    skipping the first ``start_batch`` batches (for resuming mid-epoch)."""
    order = order[start_batch * batch_size :]
    if hasattr(data, "get_batch"):
        for i in range(0, len(order), batch_size):
            yield data.get_batch(order[i : i + batch_size])
        return
    loader = DataLoader(
        data, batch_size=batch_size, sampler=order.tolist(), collate_fn=default_collate
    )
    for batch in loader:
        yield {
            "pose": torch.as_tensor(batch["pose"], dtype=torch.float32),
            "bps": torch.as_tensor(batch["bps"], dtype=torch.float32),
        }


def num_batches(n: int, batch_size: int) -> int:
    return (n + batch_size - 1) // batch_size
