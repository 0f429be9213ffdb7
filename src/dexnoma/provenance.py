"""The versions that made an output, recorded in every ``config.json``.

    versions()   # {"dexnoma": "0.1.0", "mujoco": "4.2.0", ..., "git_commit": "243e5cd…"}

Package versions come from the installed distributions' metadata (nothing is imported);
``git_commit`` is the commit of the checkout the ``dexnoma`` package runs from (its
``__init__.py`` is a tracked file there), with ``git_dirty`` when its tracked files differ
from it; both are absent for an installed wheel. Computed once per process.
"""

from __future__ import annotations

import platform
import subprocess
from functools import lru_cache
from importlib import metadata
from pathlib import Path

PACKAGES = ("dexnoma", "mujoco", "torch", "mink", "ompl", "numpy", "scipy", "trimesh")


def _git(root: Path, *args: str) -> str | None:
    try:
        out = subprocess.run(
            ["git", "-C", str(root), *args], capture_output=True, text=True, timeout=10
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() if out.returncode == 0 else None


@lru_cache(maxsize=1)
def _versions() -> tuple[tuple[str, str | bool], ...]:
    from dexnoma import __version__

    out: dict[str, str | bool] = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:  # dexnoma run from a source tree, uninstalled
            out[name] = __version__ if name == "dexnoma" else "not installed"
    package_dir = Path(__file__).resolve().parent
    # a checkout's own source, not a wheel installed into a venv inside some checkout
    tracked = _git(package_dir, "ls-files", "--error-unmatch", "__init__.py") is not None
    if tracked:
        commit = _git(package_dir, "rev-parse", "HEAD")
        if commit:
            out["git_commit"] = commit
            status = _git(package_dir, "status", "--porcelain", "--untracked-files=no")
            out["git_dirty"] = bool(status)
    return tuple(out.items())


def versions() -> dict[str, str | bool]:
    """Python, the direct dependencies that decide results, and the git commit if any."""
    return dict(_versions())
