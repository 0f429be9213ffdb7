"""Work units: one (object, scale, direction) each, with a stable id and its own seed.

Objects come from a folder of meshes or from a procedural spec ``procedural:N[:SEED]``
(the built-in families, written into the dataset folder so that a run is self-contained).
"""

from __future__ import annotations

import hashlib
import math
import os
from dataclasses import dataclass
from pathlib import Path

from dexnoma.errors import ConfigError

MESH_SUFFIXES = (".obj", ".stl", ".ply", ".off", ".glb")


@dataclass(frozen=True)
class ObjectEntry:
    """One object of a run: ``object_id`` (file stem) and the mesh path."""

    object_id: str
    path: str


@dataclass(frozen=True)
class UnitSpec:
    """One unit of work. ``direction_angle`` (rad) is the push direction in the object frame.

    The unit is solved in the *direction-canonical* frame: the object frame rotated about z
    by ``-direction_angle`` so that the push is +x.
    """

    object_id: str
    path: str
    scale: float
    direction_index: int
    direction_angle: float

    @property
    def unit_id(self) -> str:
        return f"{self.object_id}__s{self.scale:g}__d{self.direction_index}"

    def seed(self, run_seed: int) -> int:
        """A per-unit seed derived from the run seed and the unit id (order independent)."""
        digest = hashlib.sha256(f"{run_seed}:{self.unit_id}".encode()).digest()
        return int.from_bytes(digest[:4], "little") & 0x7FFFFFFF


def direction_angles(k: int) -> list[float]:
    """``k`` directions evenly spaced on the circle, starting at +x."""
    if k < 1:
        raise ConfigError(f"--directions must be >= 1, got {k}")
    return [2 * math.pi * i / k for i in range(k)]


def list_objects(spec: str | os.PathLike, workdir: Path, seed: int = 0) -> list[ObjectEntry]:
    """Objects of a run from a mesh folder or ``procedural:N[:SEED]``, or several of them
    joined by commas (in that order; object ids must be unique across them).

    Procedural objects are written (once) to ``workdir/objects``.
    """
    text = str(spec)
    if "," in text:
        entries = [e for part in text.split(",") for e in list_objects(part, workdir, seed)]
        seen: dict[str, str] = {}
        for e in entries:
            if e.object_id in seen:
                raise ConfigError(
                    f"object id {e.object_id!r} is in two sources ({seen[e.object_id]} and "
                    f"{e.path}); rename one or run them as separate datasets"
                )
            seen[e.object_id] = e.path
        return entries
    return _list_one(text, workdir, seed)


def _list_one(text: str, workdir: Path, seed: int) -> list[ObjectEntry]:
    if text.startswith("procedural:"):
        parts = text.split(":")
        try:
            n = int(parts[1])
            proc_seed = int(parts[2]) if len(parts) > 2 else seed
        except (IndexError, ValueError):
            raise ConfigError(
                f"bad procedural spec {text!r}; use procedural:N or procedural:N:SEED"
            ) from None
        return _procedural(n, proc_seed, workdir / "objects")
    folder = Path(text)
    if not folder.is_dir():
        raise ConfigError(
            f"--objects {text!r} is neither a folder of meshes nor procedural:N[:SEED]"
        )
    files = sorted(p for p in folder.iterdir() if p.suffix.lower() in MESH_SUFFIXES)
    if not files:
        raise ConfigError(f"no meshes ({', '.join(MESH_SUFFIXES)}) in {folder}")
    return [ObjectEntry(p.stem, str(p.resolve())) for p in files]


def _procedural(n: int, seed: int, out: Path) -> list[ObjectEntry]:
    from dexnoma.objects.make import ProceduralConfig, make_objects

    manifest = out / "manifest.json"
    if not manifest.is_file():
        make_objects(ProceduralConfig(n=n, seed=seed), out)
    files = sorted(p for p in out.iterdir() if p.suffix == ".obj")
    if len(files) != n:
        raise ConfigError(
            f"{out} holds {len(files)} objects, the spec asks for {n}; use a new --out folder"
        )
    return [ObjectEntry(p.stem, str(p.resolve())) for p in files]


def list_units(
    objects: list[ObjectEntry], directions: int, scales: tuple[float, ...]
) -> list[UnitSpec]:
    """All units in a fixed order: objects × scales × directions."""
    angles = direction_angles(directions)
    return [
        UnitSpec(o.object_id, o.path, float(s), i, a)
        for o in objects
        for s in scales
        for i, a in enumerate(angles)
    ]
