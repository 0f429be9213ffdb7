"""Deterministic OMPL queries: a seed per query and a budget counted in work, not seconds.

    seed = query_seed(cell_seed, pose, u_world, q_start)   # an int in [1, 2**31 - 1]
    result = solve_query(lower, upper, start, goal, valid, seed, planner="RRTConnect",
                         resolution=0.004, max_checks=4000, simplify_checks=1000)
    result.path                                            # (K, D) start → goal, or None

``solve_query`` plans in the box ``[lower, upper]`` of R^D, a state ``q (D,)`` being free
when ``valid(q)``; the joint-space approach (``motion.py``) and the table path
(``multistep.py``) are both such queries. Underneath, ``seeded_ompl(seed)`` seeds every
OMPL object made in its block and a ``WorkBudget`` is the termination condition.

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
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass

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


@dataclass
class QueryResult:
    """A path ``(K, D)`` or ``None``, the validity checks the search and the simplifier
    spent, and whether the safety-net time cap fired."""

    path: np.ndarray | None
    search_checks: int = 0
    simplify_checks: int = 0
    time_capped: bool = False


def straight_line_checks(lower, upper, start, goal, resolution: float) -> np.ndarray:
    """The states ``(n, D)`` OMPL's discrete motion validator would check on the straight
    segment ``start → goal`` (excluding ``start``, ending at ``goal``): ``n = ⌈d / (resolution
    · extent)⌉`` evenly spaced, ``d`` the Euclidean distance and ``extent`` the box's
    diagonal, as ``RealVectorStateSpace::validSegmentCount`` has it."""
    start, goal = np.asarray(start, np.float64), np.asarray(goal, np.float64)
    extent = float(np.linalg.norm(np.asarray(upper, float) - np.asarray(lower, float)))
    n = max(1, int(np.ceil(np.linalg.norm(goal - start) / (resolution * extent))))
    t = np.arange(1, n + 1)[:, None] / n
    return start + t * (goal - start)


def solve_query(
    lower: np.ndarray,
    upper: np.ndarray,
    start: np.ndarray,
    goal: np.ndarray,
    valid: Callable[[np.ndarray], bool],
    seed: int,
    *,
    planner: str,
    resolution: float,
    max_checks: int,
    simplify_checks: int,
    time_cap: float = 10.0,
) -> QueryResult:
    """One seeded OMPL query from ``start (D,)`` to ``goal (D,)`` in the box, its search
    bounded by ``max_checks`` validity checks and its simplification by
    ``simplify_checks`` (0: none). ``valid`` gets a reused ``(D,)`` buffer; ``resolution``
    is OMPL's motion-check step as a fraction of the box's extent. The path's ends are
    OMPL's states, equal to ``start`` and ``goal`` up to float rounding."""
    from ompl import base as ob
    from ompl import geometric as og

    from dexnoma.errors import ConfigError

    planner_cls = getattr(og, planner, None)
    if planner_cls is None:
        raise ConfigError(f"OMPL has no geometric planner {planner!r}; try RRTConnect")
    budget = WorkBudget(max_checks, time_cap)
    dim = len(start)
    buf = np.empty(dim)

    def checked(state) -> bool:
        budget.count()
        for i in range(dim):
            buf[i] = state[i]
        return bool(valid(buf))

    with seeded_ompl(seed):
        space = ob.RealVectorStateSpace(dim)
        bounds = ob.RealVectorBounds(dim)
        for i in range(dim):
            bounds.setLow(i, float(lower[i]))
            bounds.setHigh(i, float(upper[i]))
        space.setBounds(bounds)
        setup = og.SimpleSetup(space)
        setup.setStateValidityChecker(checked)
        info = setup.getSpaceInformation()
        info.setStateValidityCheckingResolution(resolution)
        s0, s1 = space.allocState(), space.allocState()
        for i in range(dim):
            s0[i], s1[i] = float(start[i]), float(goal[i])
        setup.setStartAndGoalStates(s0, s1)
        setup.setPlanner(planner_cls(info))
        try:
            solved = setup.solve(budget.condition())
            result = QueryResult(None, budget.checks, time_capped=budget.time_capped)
            if not solved or not setup.haveExactSolutionPath():
                return result
            if simplify_checks > 0:
                budget.max_checks = simplify_checks
                setup.simplifySolution(budget.condition())
                result.simplify_checks = budget.checks - result.search_checks
                result.time_capped |= budget.time_capped
            path = setup.getSolutionPath()
            result.path = np.array(
                [[path.getState(k)[i] for i in range(dim)] for k in range(path.getStateCount())]
            )
        finally:
            setup.clear()
    return result
