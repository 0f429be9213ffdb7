"""One shard per finished work unit: an ``.npz`` written atomically, verified on read.

A shard holds named arrays plus a JSON ``meta`` string with the unit, counts, timings, an
optional ``error`` (an object that could not be processed: the unit is finished, with no
poses) and a SHA-256 over the arrays' bytes. A shard that is missing, truncated,
unreadable, of another format version or whose checksum does not match is *not finished*:
the runner redoes it and never reads it as data.
"""

from __future__ import annotations

import hashlib
import json
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from dexnoma.atomic import atomic_savez

SHARD_VERSION = 1


@dataclass
class Shard:
    """``arrays``: name → array (per-pose arrays share their first dimension);
    ``meta``: JSON-serialisable unit description, counts and timings."""

    arrays: dict[str, np.ndarray] = field(default_factory=dict)
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def error(self) -> str | None:
        return self.meta.get("error")


def _checksum(arrays: dict[str, np.ndarray]) -> str:
    h = hashlib.sha256()
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(name.encode())
        h.update(str(a.dtype).encode())
        h.update(str(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def shard_path(folder: Path, unit_id: str) -> Path:
    return folder / f"{unit_id}.npz"


def write_shard(path: Path, shard: Shard) -> Path:
    """Write atomically: a temporary file in the same folder, fsync, then rename."""
    meta = dict(shard.meta, shard_version=SHARD_VERSION, checksum=_checksum(shard.arrays))
    payload = {f"a_{k}": np.asarray(v) for k, v in shard.arrays.items()}
    payload["meta"] = np.array(json.dumps(meta, sort_keys=True))
    atomic_savez(path, **payload)
    return path


def read_shard(path: Path) -> Shard | None:
    """The shard at ``path``, or ``None`` when it is missing, partial or corrupt."""
    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            arrays = {k[2:]: np.asarray(z[k]) for k in z.files if k.startswith("a_")}
    except (zipfile.BadZipFile, OSError, ValueError, KeyError, EOFError, json.JSONDecodeError):
        return None
    if meta.get("shard_version") != SHARD_VERSION or meta.get("checksum") != _checksum(arrays):
        return None
    return Shard(arrays, meta)
