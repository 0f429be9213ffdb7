"""The one pose-file format (``.npz``), written by ``synthesize`` and ``sample`` and read by
``validate``, ``push``, ``eval`` and ``view``. See ``docs/posefile.md``.

Keys (no object arrays, read with ``allow_pickle=False``):

- ``poses``: ``(N, D)`` float32 hand poses ``[t, rot6d, q]`` (see ``dexnoma.types``);
- ``meta``: a JSON string: ``format`` (``"dexnoma-poses"``), ``version``, ``frame``
  (``"object"`` or ``"world"``), ``task``, ``direction`` ``[x, y]``, ``hand``,
  ``joint_names``, ``object`` (path and sha256 of the mesh, or ``null``), ``config`` (the
  resolved config of the stage that wrote it), ``dexnoma_version``;
- ``label_<name>``: ``(N, ...)`` per-pose labels a stage adds (energies, contact indices,
  success, ...).
"""

from __future__ import annotations

import hashlib
import json
import os
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from dexnoma import __version__
from dexnoma.atomic import atomic_savez
from dexnoma.errors import DexnomaError

FORMAT = "dexnoma-poses"
VERSION = 1
FRAMES = ("object", "world")


@dataclass
class PoseFile:
    """Poses ``(N, D)``, their metadata and per-pose labels."""

    poses: np.ndarray
    frame: str
    task: str
    direction: tuple[float, float] | None
    hand: str
    joint_names: tuple[str, ...]
    object: dict[str, Any] | None = None
    config: dict[str, Any] = field(default_factory=dict)
    labels: dict[str, np.ndarray] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.poses.shape[0])

    def meta(self) -> dict[str, Any]:
        return {
            "format": FORMAT,
            "version": VERSION,
            "frame": self.frame,
            "task": self.task,
            "direction": None if self.direction is None else list(self.direction),
            "hand": self.hand,
            "joint_names": list(self.joint_names),
            "object": self.object,
            "config": self.config,
            "dexnoma_version": __version__,
        }


def file_sha256(path: str | os.PathLike) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def object_reference(path: str | os.PathLike | None) -> dict[str, Any] | None:
    """``{"path", "sha256"}`` of a mesh file (absolute path), or ``None``."""
    if path is None:
        return None
    return {"path": str(Path(path).resolve()), "sha256": file_sha256(path)}


def save_poses(path: str | os.PathLike, data: PoseFile) -> Path:
    """Write atomically (temporary file, then rename)."""
    if data.frame not in FRAMES:
        raise ValueError(f"frame must be one of {FRAMES}, got {data.frame!r}")
    if data.poses.ndim != 2:
        raise ValueError(f"poses must be (N, D), got {data.poses.shape}")
    for name, arr in data.labels.items():
        if len(arr) != len(data):
            raise ValueError(f"label {name!r} has {len(arr)} rows for {len(data)} poses")
    arrays = {"poses": data.poses.astype(np.float32), "meta": np.array(json.dumps(data.meta()))}
    arrays.update({f"label_{k}": np.asarray(v) for k, v in data.labels.items()})
    path = atomic_savez(path, **arrays)
    return path


def load_poses(path: str | os.PathLike) -> PoseFile:
    """Read a pose file; anything else is a ``DexnomaError`` naming the problem."""
    path = Path(path)
    if not path.is_file():
        raise DexnomaError(
            f"pose file {path} does not exist; write one with "
            "`dexnoma synthesize` or `dexnoma sample`"
        )
    try:
        with np.load(path, allow_pickle=False) as z:
            if "poses" not in z or "meta" not in z:
                raise DexnomaError(
                    f"{path} is not a dexnoma pose file (no poses/meta); "
                    "write one with `dexnoma synthesize` or `dexnoma sample`"
                )
            poses = np.asarray(z["poses"], dtype=np.float32)
            meta = json.loads(str(z["meta"]))
            labels = {
                k[len("label_") :]: np.asarray(z[k]) for k in z.files if k.startswith("label_")
            }
    except (zipfile.BadZipFile, OSError, ValueError, json.JSONDecodeError) as exc:
        raise DexnomaError(
            f"{path} is not a readable pose file ({type(exc).__name__}); "
            "write one with `dexnoma synthesize` or `dexnoma sample`"
        ) from None
    if meta.get("format") != FORMAT or poses.ndim != 2 or not np.isfinite(poses).all():
        raise DexnomaError(
            f"{path} is not a valid dexnoma pose file (format, shape or non-finite poses)"
        )
    direction = meta.get("direction")
    return PoseFile(
        poses=poses,
        frame=meta["frame"],
        task=meta["task"],
        direction=None if direction is None else (float(direction[0]), float(direction[1])),
        hand=meta["hand"],
        joint_names=tuple(meta["joint_names"]),
        object=meta.get("object"),
        config=meta.get("config", {}),
        labels=labels,
    )
