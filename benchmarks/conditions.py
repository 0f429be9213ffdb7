"""The conditions a benchmark ran under, as one line: threads, load, machine, commit."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path


def conditions(extra: str = "") -> str:
    """``"conditions: OMP_NUM_THREADS=1, 2 CPUs, load 0.4, commit abc1234 (dirty), ..."``."""
    import dexnoma

    src = Path(dexnoma.__file__).resolve().parent
    try:
        commit = subprocess.run(
            ["git", "-C", str(src), "rev-parse", "--short", "HEAD"],
            capture_output=True, text=True, check=True,
        ).stdout.strip()  # fmt: skip
        dirty = subprocess.run(
            ["git", "-C", str(src), "status", "--porcelain", "--", "."],
            capture_output=True, text=True, check=True,
        ).stdout.strip()  # fmt: skip
        commit += " (dirty)" if dirty else ""
    except (OSError, subprocess.CalledProcessError):
        commit = "unknown"
    parts = [
        f"OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', 'unset')}",
        f"{os.cpu_count()} CPUs",
        f"load {os.getloadavg()[0]:.2f}",
        f"dexnoma {src.parent.parent.name}@{commit}",
    ]
    return "conditions: " + ", ".join(parts + ([extra] if extra else []))
