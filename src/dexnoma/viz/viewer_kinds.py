"""The viewer's input-kind registry and the helpers every kind's loader shares.

A kind is one decorated function (see :mod:`dexnoma.viz.viewer_inputs` for the built-in
ones and :mod:`dexnoma.viz.viewer_push` for push results)::

    @input_kind("push_result", detect=lambda p: (p / "plan.json").is_file())
    def load_push_result(path: Path, options: ViewOptions) -> ViewData: ...
"""

from __future__ import annotations

import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dexnoma.errors import DexnomaError, MeshError
from dexnoma.viz.viewer_scene import ViewData

HINT = (
    "pass a mesh, a pose file (.npz), a dataset shard (.npz), a dataset folder or a "
    "dexnoma push output folder"
)


class ViewerInputError(DexnomaError):
    """A path the viewer cannot show (missing, of no known kind, or inconsistent)."""


@dataclass(frozen=True)
class ViewOptions:
    """``object_path``: a mesh that replaces the one an input names; ``unit``: which
    dataset unit (row index or unit id; default the first with poses)."""

    object_path: str | None = None
    unit: str | None = None


Loader = Callable[[Path, ViewOptions], ViewData]


@dataclass(frozen=True)
class InputKind:
    name: str
    detect: Callable[[Path], bool]
    load: Loader


KINDS: dict[str, InputKind] = {}


def input_kind(name: str, detect: Callable[[Path], bool]) -> Callable[[Loader], Loader]:
    """Register ``load(path, options) -> ViewData`` for paths where ``detect(path)``."""

    def register(load: Loader) -> Loader:
        KINDS[name] = InputKind(name, detect, load)
        return load

    return register


# ------------------------------------------------------------------------ helpers


def npz_keys(path: Path) -> set[str]:
    if not path.is_file() or path.suffix.lower() != ".npz":
        return set()
    try:
        with zipfile.ZipFile(path) as z:
            return {n[:-4] if n.endswith(".npy") else n for n in z.namelist()}
    except (zipfile.BadZipFile, OSError):
        return set()


def load_view_object(path: str, scale: float = 1.0, pose: str | int = "auto"):
    from dexnoma.objects.load import load_object

    return load_object(path, scale=scale, pose=pose)[0]


def mesh_path_for(named: str | None, options: ViewOptions, fallbacks=(), what: str = "") -> str:
    """The object mesh to show: ``--object``, the named file, or a fallback beside it."""
    if options.object_path is not None:
        return options.object_path
    if named is None:
        raise MeshError(f"{what} names no object mesh; pass --object MESH")
    if Path(named).is_file():
        return named
    for alt in fallbacks:
        if Path(alt).is_file():
            return str(alt)
    raise MeshError(f"the object mesh {named} named by {what} does not exist; pass --object MESH")


def pose_mode(value) -> str | int:
    return int(value) if str(value).lstrip("-").isdigit() else str(value)


def per_pose_arrays(arrays: dict[str, np.ndarray], n: int, skip=()) -> dict[str, np.ndarray]:
    return {
        k: np.asarray(v)
        for k, v in arrays.items()
        if k not in skip and np.ndim(v) >= 1 and len(v) == n
    }
