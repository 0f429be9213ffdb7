"""Write a set of procedural objects: OBJ files, ``manifest.json`` and ``config.json``.

Object ``i`` of a set is family ``families[i % len(families)]`` drawn from
``numpy.random.default_rng(object_seed(seed, i))``, written as ``<family>_<i:03d>.obj``.
Files are written atomically (temporary file, then rename), so an interrupted run leaves
only whole files; rerunning with the same config rewrites the same objects.
"""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import trimesh

from dexnoma import __version__
from dexnoma.errors import ConfigError
from dexnoma.objects.category import categorize
from dexnoma.objects.families import FAMILY_NAMES
from dexnoma.objects.procedural import make_object
from dexnoma.provenance import versions


@dataclass(frozen=True)
class ProceduralConfig:
    """What ``dexnoma objects make`` generates (``config.json`` holds the resolved one)."""

    n: int = 12
    seed: int = 0
    families: tuple[str, ...] = field(default=FAMILY_NAMES)
    min_extent: float = 0.03
    max_extent: float = 0.30

    def __post_init__(self) -> None:
        if self.n < 1:
            raise ConfigError(f"--n must be >= 1, got {self.n}")
        if self.seed < 0:
            raise ConfigError(f"--seed must be >= 0, got {self.seed}")
        if not self.families:
            raise ConfigError("give at least one family")
        unknown = [f for f in self.families if f not in FAMILY_NAMES]
        if unknown:
            raise ConfigError(
                f"unknown object families {', '.join(unknown)}; "
                f"choose from {', '.join(FAMILY_NAMES)}"
            )
        if not 0.01 <= self.min_extent <= self.max_extent <= 1.0:
            raise ConfigError(
                "need 0.01 <= min_extent <= max_extent <= 1.0 (metres), got "
                f"{self.min_extent}, {self.max_extent}"
            )


def object_seed(seed: int, index: int) -> int:
    """The seed of object ``index`` in a set made with ``seed`` (independent streams)."""
    return int(np.random.SeedSequence([seed, index]).generate_state(1, dtype=np.uint32)[0])


def _atomic_write_bytes(path: Path, data: bytes) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_json(path: Path, obj: Any) -> None:
    """Write ``obj`` as indented JSON, atomically."""
    _atomic_write_bytes(path, (json.dumps(obj, indent=2, sort_keys=True) + "\n").encode())


def describe(mesh: trimesh.Trimesh) -> dict[str, Any]:
    """Category, extents (m) and volume (m^3) of an object-frame mesh."""
    return {
        "category": categorize(mesh.extents),
        "extents": [round(float(x), 6) for x in mesh.extents],
        "volume": float(abs(mesh.volume)),
    }


def make_objects(config: ProceduralConfig, out_dir: str | Path) -> list[dict[str, Any]]:
    """Generate ``config.n`` objects into ``out_dir``; returns the manifest entries.

    Each entry: ``name``, ``file``, ``family``, ``seed`` (the object's own seed:
    ``make_object(family, default_rng(seed))`` reproduces it), ``index``, ``category``,
    ``extents``, ``volume``.
    """
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out} exists and is not a folder; pass a folder path")
    out.mkdir(parents=True, exist_ok=True)
    entries: list[dict[str, Any]] = []
    for i in range(config.n):
        family = config.families[i % len(config.families)]
        seed = object_seed(config.seed, i)
        mesh = make_object(
            family, np.random.default_rng(seed), config.min_extent, config.max_extent
        )
        name = f"{family}_{i:03d}"
        data = mesh.export(file_type="obj", include_normals=False, include_texture=False)
        _atomic_write_bytes(out / f"{name}.obj", data.encode() if isinstance(data, str) else data)
        entries.append(
            {"name": name, "file": f"{name}.obj", "family": family, "seed": seed, "index": i}
            | describe(mesh)
        )
    resolved = asdict(config) | {"families": list(config.families)}
    doc = {"config": resolved, "dexnoma_version": __version__, "versions": versions()}
    write_json(out / "config.json", doc)
    write_json(out / "manifest.json", {"objects": entries, "dexnoma_version": __version__})
    return entries
