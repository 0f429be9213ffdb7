"""How many threads torch uses when the command line runs a job.

torch's default is one thread per core. On a small machine with other work running that
is much slower than fewer threads: OpenMP threads wait for each other at every parallel
region, and a thread whose core is busy elsewhere holds all of them up (a busy 2-core
machine ran the demo's synthesis in 85 s with 2 threads and in 8 s with 1). The command
line therefore uses the cores that are free: the cores this process may run on minus the
1-minute load average, at least one.

An explicit choice wins: ``dexnoma --threads N``, then ``OMP_NUM_THREADS`` (which torch
reads itself). The Python API never changes the thread count; call
``torch.set_num_threads`` yourself, or :func:`configure_threads`.

Idle OpenMP threads also spin by default, taking a core another process (or another of
our threads) needs. Unless ``OMP_WAIT_POLICY`` is set, the command line sets it to
``PASSIVE`` before torch starts: on the shared 2-core development machine, 2 threads ran
the synthesis energy 5–10× slower than 1 thread with spinning, and 1.6× faster with
passive waiting (``docs/synthesis.md``).
"""

from __future__ import annotations

import math
import os
import sys

from dexnoma.errors import ConfigError

# the OMP_NUM_THREADS value this module set itself (not a user's explicit choice)
_OMP_SET_HERE: str | None = None


def usable_cores() -> int:
    """The cores this process may run on (its CPU affinity, else ``os.cpu_count()``)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def free_cores(cores: int, load: float) -> int:
    """``cores`` less the load average, rounded to the nearest core, in ``[1, cores]``."""
    if not math.isfinite(load):
        return cores
    return int(min(cores, max(1, math.floor(cores - load + 0.5))))


def _load_average() -> float:
    try:
        return float(os.getloadavg()[0])
    except (AttributeError, OSError):
        return 0.0


def configure_threads(threads: int | None = None) -> tuple[int, str]:
    """Set torch's intra-op thread count for this process and return ``(threads, why)``,
    ``why`` one of ``"--threads"``, ``"OMP_NUM_THREADS"``, ``"free cores"``.

    Torch is not imported for this: before it is, ``OMP_NUM_THREADS`` is set for the
    process (torch and its worker processes read it); after, ``torch.set_num_threads``.
    """
    global _OMP_SET_HERE
    if "torch" not in sys.modules:
        os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    if threads is not None:
        if int(threads) < 1:
            raise ConfigError(f"--threads must be >= 1, got {threads}")
        n, why = int(threads), "--threads"
    elif os.environ.get("OMP_NUM_THREADS", "").strip() not in ("", _OMP_SET_HERE):
        try:
            return max(1, int(os.environ["OMP_NUM_THREADS"].split(",")[0])), "OMP_NUM_THREADS"
        except ValueError:
            raise ConfigError(
                f"OMP_NUM_THREADS={os.environ['OMP_NUM_THREADS']!r} is not a whole number; "
                "set it to e.g. 1, or unset it"
            ) from None
    else:
        n, why = free_cores(usable_cores(), _load_average()), "free cores"
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(n)
    else:
        _OMP_SET_HERE = os.environ["OMP_NUM_THREADS"] = str(n)
    return n, why
