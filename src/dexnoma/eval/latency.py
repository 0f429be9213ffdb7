"""Sampling latency (survey §2.4, "inference time"): wall-clock time of a callable.

``time_callable(fn, repeats=5, warmup=1, items=200)`` calls ``fn()`` ``warmup`` times
untimed, then ``repeats`` times with ``time.perf_counter``; ``items`` (e.g. poses per call)
gives a per-item time. Seconds throughout. For GPU work, make ``fn`` synchronise (e.g.
end with ``torch.cuda.synchronize()``), or the time is only the launch.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from dexnoma.metrics._inputs import integer


@dataclass(frozen=True)
class Latency:
    """``seconds (repeats,)`` per call; ``mean_s``, ``std_s``, ``min_s`` over them;
    ``per_item_s`` = ``mean_s / items``."""

    seconds: np.ndarray
    mean_s: float
    std_s: float
    min_s: float
    per_item_s: float


def time_callable(
    fn: Callable[[], object], *, repeats: int = 5, warmup: int = 1, items: int = 1
) -> Latency:
    """Time ``fn()`` (module docstring); returns a :class:`Latency`."""
    repeats = integer(repeats, "repeats", 1)
    warmup = integer(warmup, "warmup", 0)
    items = integer(items, "items", 1)
    for _ in range(warmup):
        fn()
    sec = np.empty(repeats)
    for i in range(repeats):
        start = time.perf_counter()
        fn()
        sec[i] = time.perf_counter() - start
    mean = float(sec.mean())
    return Latency(sec, mean, float(sec.std()), float(sec.min()), mean / items)
