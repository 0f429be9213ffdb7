"""Collision-free joint-space motions with OMPL (RRT-Connect + path simplification).

    result = plan_joint_motion(checker, q_start, q_goal, lower, upper, MotionConfig(), seed=7)
    result.path            # (K, 7) waypoints from q_start to q_goal, or None
    result.search_checks   # validity checks the search spent (its budget: max_checks)
    result.simplify_checks # those the simplifier spent (simplify_checks)
    result.time_capped     # True if the safety-net time cap ended it (then not reproducible)

The straight joint-space segment is tried first (``straight_first``): checked at OMPL's
motion resolution, a free one is the path ``[q_start, q_goal]`` and no search runs. Most
approaches above a table are free, and that segment is what the simplifier would shorten
a search's path towards anyway.

The state space is the arm's 7 joint angles within their limits; a state is valid when
``checker.collides(q)`` is ``None``. OMPL checks each motion at ``resolution`` (a fraction
of the space's extent). A start or goal in collision returns no path at once.

Deterministic: OMPL's generators are seeded from ``seed`` for this query alone
(``ompl_query.solve_query``), and the search and the simplification each stop after a
number of validity checks (``max_checks``, ``simplify_checks``), so the same query gives
the same path on any machine under any load. ``time_cap`` only guards against a run-away
query; a result that reached it says so.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from dexnoma.planning.collision import CollisionChecker
from dexnoma.planning.ompl_query import QueryResult as MotionResult
from dexnoma.planning.ompl_query import solve_query, straight_line_checks

__all__ = ["MotionConfig", "MotionResult", "plan_joint_motion"]


@dataclass(frozen=True)
class MotionConfig:
    """``max_checks``: validity checks the search may spend (its budget);
    ``simplify_checks``: those the path simplifier may spend; ``time_cap`` (s): a safety
    net per stage, never the budget; ``resolution``: motion-check step as a fraction of
    the joint space's extent; ``simplify``: shortcut the path with OMPL's simplifier;
    ``straight_first``: take the straight segment when it is free (no search)."""

    max_checks: int = 4000
    simplify_checks: int = 1000
    time_cap: float = 10.0
    resolution: float = 0.004
    simplify: bool = True
    planner: str = "RRTConnect"
    straight_first: bool = True

    def to_dict(self) -> dict:
        return asdict(self)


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
    config = MotionConfig() if config is None else config
    q_start = np.asarray(q_start, dtype=np.float64)
    q_goal = np.asarray(q_goal, dtype=np.float64)
    if checker.collides(q_start) is not None or checker.collides(q_goal) is not None:
        return MotionResult(None)
    if config.straight_first:
        line = straight_line_checks(lower, upper, q_start, q_goal, config.resolution)
        for q in line:
            if checker.collides(q) is not None:
                break
        else:
            return MotionResult(np.vstack([q_start, q_goal]), search_checks=len(line))
    result = solve_query(
        lower, upper, q_start, q_goal, lambda q: checker.collides(q) is None, seed,
        planner=config.planner, resolution=config.resolution, max_checks=config.max_checks,
        simplify_checks=config.simplify_checks if config.simplify else 0,
        time_cap=config.time_cap,
    )  # fmt: skip
    if result.path is not None:
        result.path[0], result.path[-1] = q_start, q_goal
    return result
