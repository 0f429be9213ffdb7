"""Robot models through ``mujoco_menagerie`` and the package's own data files.

``mujoco_menagerie`` downloads a robot on first use; with ``MENAGERIE_ROOT`` set it loads
a local copy and never touches the network. Every failure becomes an ``AssetError`` whose
message says how to fix it.
"""

from __future__ import annotations

import os
from importlib import resources
from pathlib import Path

from dexnoma.errors import AssetError

_HOW_TO_FIX = (
    "set MENAGERIE_ROOT to a local MuJoCo Menagerie copy (a folder holding e.g. "
    "wonik_allegro/), or allow network access so mujoco_menagerie can download it"
)


def load_robot_spec(name: str, entry: str, drop_keyframes: bool = True):
    """Parse a Menagerie robot entry into an editable ``mujoco.MjSpec``.

    ``drop_keyframes`` removes the model's keyframes: they fix ``qpos`` sizes, so they break
    as soon as a joint is added (e.g. a floating base), and some shipped keyframes do not
    even compile (Shadow Hand).
    """
    try:
        import mujoco_menagerie
    except ImportError as exc:  # pragma: no cover - a dependency
        raise AssetError("mujoco_menagerie is missing; pip install mujoco-menagerie") from exc
    try:
        robot = mujoco_menagerie.get(name)
    except LookupError as exc:
        raise AssetError(f"unknown Menagerie robot {name!r}: {exc}") from None
    if entry not in robot.entry_names:
        valid = ", ".join(robot.entry_names)
        raise AssetError(f"Menagerie robot {name!r} has no entry {entry!r}; valid: {valid}")
    try:
        spec = robot.spec(entry)
    except Exception as exc:  # download / lookup / parse failures from the registry
        root = os.environ.get("MENAGERIE_ROOT")
        where = f" (MENAGERIE_ROOT={root})" if root else ""
        first_line = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise AssetError(
            f"could not load Menagerie robot {name!r}{where}: {first_line}; {_HOW_TO_FIX}"
        ) from None
    if drop_keyframes:
        for key in list(spec.keys):
            spec.delete(key)
    return spec


def compile_spec(spec, what: str):
    """Compile an ``MjSpec``; a compiler error becomes an ``AssetError``."""
    try:
        return spec.compile()
    except Exception as exc:
        first_line = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise AssetError(f"MuJoCo could not compile {what}: {first_line}") from None


def resource_path(filename: str) -> Path:
    """Path of a file shipped in ``dexnoma/resources``."""
    path = resources.files("dexnoma").joinpath("resources", filename)
    if not path.is_file():
        raise AssetError(f"packaged resource {filename!r} is missing; reinstall dexnoma")
    return Path(str(path))
