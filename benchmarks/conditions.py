"""The conditions a benchmark ran under, as one line: threads, load, machine, commit."""

from __future__ import annotations

import os
from pathlib import Path


def conditions(extra: str = "") -> str:
    """``"conditions: OMP_NUM_THREADS=1, 2 CPUs, load 0.4, dexnoma main@abc1234 (dirty), ..."``
    (the checkout and commit of the ``dexnoma`` package that runs, from
    ``dexnoma.provenance.versions``)."""
    import dexnoma
    from dexnoma.provenance import versions

    v = versions()
    commit = str(v.get("git_commit", "unknown"))[:7] + (" (dirty)" if v.get("git_dirty") else "")
    checkout = Path(dexnoma.__file__).resolve().parents[2].name
    parts = [
        f"OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', 'unset')}",
        f"{os.cpu_count()} CPUs",
        f"load {os.getloadavg()[0]:.2f}",
        f"dexnoma {checkout}@{commit}",
    ]
    return "conditions: " + ", ".join(parts + ([extra] if extra else []))
