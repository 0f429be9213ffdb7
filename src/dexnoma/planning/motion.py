"""Collision-free joint-space motions with OMPL (RRT-Connect + path simplification).

    result = plan_joint_motion(checker, q_start, q_goal, lower, upper, MotionConfig(), seed=7)
    result.path            # (K, 7) waypoints from q_start to q_goal, or None
    result.search_checks   # validity checks the search spent (its budget: max_checks)
    result.simplify_checks # those the simplifier spent (simplify_checks)
    result.time_capped     # True if the safety-net time cap ended it (then not reproducible)

The state space is the arm's 7 joint angles within their limits; a state is valid when
``checker.collides(q)`` is ``None``. OMPL checks each motion at ``resolution`` (a fraction
of the space's extent). A start or goal in collision returns no path at once.

Deterministic: OMPL's generators are seeded from ``seed`` for this query alone
(``ompl_seed.seeded_ompl``), and the search and the simplification each stop after a
number of validity checks (``max_checks``, ``simplify_checks``), so the same query gives
the same path on any machine under any load. ``time_cap`` only guards against a run-away
query; a result that reached it says so.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from dexnoma.errors import ConfigError
from dexnoma.planning.collision import CollisionChecker
from dexnoma.planning.ompl_seed import WorkBudget, seeded_ompl


@dataclass(frozen=True)
class MotionConfig:
    """``max_checks``: validity checks the search may spend (its budget);
    ``simplify_checks``: those the path simplifier may spend; ``time_cap`` (s): a safety
    net per stage, never the budget; ``resolution``: motion-check step as a fraction of
    the joint space's extent; ``simplify``: shortcut the path with OMPL's simplifier."""

    max_checks: int = 4000
    simplify_checks: int = 1000
    time_cap: float = 10.0
    resolution: float = 0.004
    simplify: bool = True
    planner: str = "RRTConnect"

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class MotionResult:
    """A path ``(K, 7)`` or ``None``, the validity checks the search and the simplifier
    spent (the start and goal checks not counted), and whether the time cap fired."""

    path: np.ndarray | None
    search_checks: int = 0
    simplify_checks: int = 0
    time_capped: bool = False


def plan_joint_motion(
    checker: CollisionChecker,
    q_start: np.ndarray,
    q_goal: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    config: MotionConfig | None = None,
    seed: int = 1,
) -> MotionResult:
    """A collision-free path from ``q_start (7,)`` to ``q_goal (7,)`` (inclusive)."""
    from ompl import base as ob
    from ompl import geometric as og

    config = MotionConfig() if config is None else config
    q_start = np.asarray(q_start, dtype=np.float64)
    q_goal = np.asarray(q_goal, dtype=np.float64)
    if checker.collides(q_start) is not None or checker.collides(q_goal) is not None:
        return MotionResult(None)
    planner_cls = getattr(og, config.planner, None)
    if planner_cls is None:
        raise ConfigError(f"OMPL has no geometric planner {config.planner!r}; try RRTConnect")
    search = WorkBudget(config.max_checks, config.time_cap)
    dim = len(q_start)
    buf = np.empty(dim)

    def valid(state) -> bool:
        search.count()
        for i in range(dim):
            buf[i] = state[i]
        return checker.collides(buf) is None

    with seeded_ompl(seed):
        space = ob.RealVectorStateSpace(dim)
        bounds = ob.RealVectorBounds(dim)
        for i in range(dim):
            bounds.setLow(i, float(lower[i]))
            bounds.setHigh(i, float(upper[i]))
        space.setBounds(bounds)
        setup = og.SimpleSetup(space)
        setup.setStateValidityChecker(valid)
        info = setup.getSpaceInformation()
        info.setStateValidityCheckingResolution(config.resolution)
        start, goal = space.allocState(), space.allocState()
        for i in range(dim):
            start[i], goal[i] = float(q_start[i]), float(q_goal[i])
        setup.setStartAndGoalStates(start, goal)
        setup.setPlanner(planner_cls(info))
        try:
            solved = setup.solve(search.condition())
            result = MotionResult(None, search.checks, time_capped=search.time_capped)
            if not solved or not setup.haveExactSolutionPath():
                return result
            if config.simplify:
                search.max_checks = config.simplify_checks
                setup.simplifySolution(search.condition())
                result.simplify_checks = search.checks - result.search_checks
                result.time_capped |= search.time_capped
            path = setup.getSolutionPath()
            out = np.array(
                [[path.getState(k)[i] for i in range(dim)] for k in range(path.getStateCount())]
            )
        finally:
            setup.clear()
    out[0], out[-1] = q_start, q_goal
    result.path = out
    return result
