"""Deterministic OMPL queries: a seed per query and a budget counted in work, not seconds.

    seed = query_seed(cell_seed, pose, u_world, q_start)   # an int in [1, 2**31 - 1]
    with seeded_ompl(seed):                                # every OMPL object made inside
        ...                                                # draws from this seed's stream
    budget = WorkBudget(max_checks=20_000, time_cap=5.0)
    setup.solve(budget.condition())                        # stops after 20,000 validity checks

OMPL seeds each random generator it creates (the planner's sampler, the nearest-neighbour
structure, the path simplifier) from one process-wide seed generator. ``RNG.setSeed``
re-seeds that generator even after it has been used (it then logs an error, which is
silenced here), so the generators made after it draw the same streams every time, in
whatever order queries run. The lock keeps two threads from interleaving their creations.

A ``WorkBudget`` ends a search after a number of validity checks (each one a collision
query of the scene), so how far a planner gets does not depend on the machine's speed or
load. Its time cap is a safety net only; a query that reaches it is marked ``time_capped``.
"""

from __future__ import annotations

import hashlib
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np

_LOCK = threading.RLock()
_SEED_MAX = 2**31 - 1


def query_seed(seed: int, *parts) -> int:
    """An OMPL seed in ``[1, 2**31 - 1]`` from ``seed`` and the query's arrays.

    The same seed and the same query (poses, directions, start joints as float64) give
    the same number on every platform; any difference in a part gives another."""
    h = hashlib.blake2b(digest_size=8)
    h.update(int(seed).to_bytes(8, "little", signed=True))
    for p in parts:
        a = np.ascontiguousarray(np.asarray(p, dtype=np.float64))
        h.update(np.asarray(a.shape, dtype=np.int64).tobytes() + b"|")
        h.update(a.tobytes())
    return 1 + int.from_bytes(h.digest(), "little") % (_SEED_MAX - 1)


@contextmanager
def seeded_ompl(seed: int) -> Iterator[None]:
    """Within the block, OMPL's new random generators are seeded from ``seed`` (≥ 1)."""
    from ompl import util as ou

    if not 1 <= int(seed) <= _SEED_MAX:
        raise ValueError(f"an OMPL seed is in [1, {_SEED_MAX}], not {seed}")
    with _LOCK:
        level = ou.getLogLevel()
        ou.setLogLevel(ou.LogLevel.LOG_NONE)  # "random generation already started": intended
        try:
            ou.RNG.setSeed(int(seed))
        finally:
            ou.setLogLevel(level)
        if level.value < ou.LogLevel.LOG_ERROR.value:  # errors only, unless quieter already
            ou.setLogLevel(ou.LogLevel.LOG_ERROR)
        try:
            yield
        finally:
            ou.setLogLevel(level)


class WorkBudget:
    """Counts validity checks; its termination condition fires at ``max_checks`` checks
    since :meth:`condition` was called, or, as a safety net, after ``time_cap`` seconds."""

    def __init__(self, max_checks: int, time_cap: float):
        if max_checks < 1:
            from dexnoma.errors import ConfigError

            raise ConfigError(f"a planner's check budget must be >= 1, not {max_checks}")
        self.max_checks = int(max_checks)
        self.time_cap = float(time_cap)
        self.checks = 0
        self.time_capped = False
        self._start_checks = 0
        self._deadline = float("inf")

    def count(self) -> None:
        self.checks += 1

    def exhausted(self) -> bool:
        if self.checks - self._start_checks >= self.max_checks:
            return True
        if time.perf_counter() > self._deadline:
            self.time_capped = True
            return True
        return False

    def condition(self):
        """A fresh OMPL ``PlannerTerminationCondition`` over the next ``max_checks`` checks."""
        from ompl import base as ob

        self._start_checks = self.checks
        self._deadline = time.perf_counter() + self.time_cap
        return ob.PlannerTerminationCondition(self.exhausted)
