"""A ranking that bets on the probability of success, in two stages.

    cfg = ProbRankConfig()                                # k = 8 plans, K = 16 worlds
    top = shortlist(nominal_scores, feasible, cfg.top_k)  # stage 1: Eq. 3 of one roll-out
    stats = world_stats(runs_per_world, top)              # stage 2: K roll-outs of each
    best = choose_robust(stats, nominal_scores)           # the highest bound wins
    best, entry, _ = robust_choice(job, plans, scores, worlds, cfg, heldout=more)  # one call

Stage 1 is the nominal ranking: one roll-out of every feasible plan, scored by Eq. 3.
Stage 2 re-simulates the ``top_k`` best of them in K worlds drawn from the ranker's prior
(physics, placement and perceived-shape draws: ``eval.config.rank_worlds``; a roll-out ends
as soon as it has failed, ``ExecuteConfig.stop_early``). A plan's score is the one-sided
Wilson lower bound of its success probability over the K worlds at ``confidence``, less
``topple_weight`` times its topple frequency (a topple ends what a closed loop could still
recover); the highest score wins, ties broken by the nominal Eq. 3 score. Its prediction
is the fraction of successes in ``predict_worlds`` further worlds of the same prior, in
which only the chosen plan is rolled out (the choosing worlds' own fraction is biased up:
the best of k noisy estimates). With ``top_k`` covering every feasible plan the two
stages are the full K-world ranking.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from dexnoma.errors import ConfigError
from dexnoma.ranking.score import push_verdict


@dataclass(frozen=True)
class ProbRankConfig:
    """``top_k`` plans re-scored over ``worlds`` sampled worlds; the Wilson bound's one-sided
    ``confidence``; ``topple_weight``: what a topple costs beyond being a failure;
    ``predict_worlds``: further worlds, never used to choose, in which only the chosen plan
    is rolled out for its prediction (0: predict from the choosing worlds)."""

    top_k: int = 8
    worlds: int = 16
    confidence: float = 0.9
    topple_weight: float = 0.5
    predict_worlds: int = 8

    def validate(self) -> None:
        for name in ("top_k", "worlds"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ConfigError(f"--prob-{name.replace('_', '-')} must be an integer >= 1")
        if not 0.5 <= self.confidence < 1.0:
            raise ConfigError(f"ranking confidence must be in [0.5, 1), got {self.confidence}")
        if isinstance(self.predict_worlds, bool) or not isinstance(self.predict_worlds, int) \
                or self.predict_worlds < 0:  # fmt: skip
            raise ConfigError("ranking predict_worlds must be an integer >= 0")
        if self.topple_weight < 0:
            raise ConfigError("ranking topple_weight must be >= 0")

    @property
    def z(self) -> float:
        from scipy.stats import norm

        return float(norm.ppf(self.confidence))

    def to_dict(self) -> dict:
        return asdict(self)


def wilson_lower(successes: int, n: int, z: float) -> float:
    """The lower end of ``eval.stats.wilson`` at normal quantile ``z`` (0 for ``n == 0``)."""
    from dexnoma.eval.stats import wilson

    return wilson(successes, n, z)[0] if n > 0 else 0.0


def shortlist(scores: np.ndarray, feasible: np.ndarray, k: int) -> list[int]:
    """The ``k`` feasible plans with the lowest finite Eq. 3 ``scores (N,)``, best first
    (ties in index order)."""
    scores = np.asarray(scores, float)
    usable = np.flatnonzero(np.asarray(feasible, bool) & np.isfinite(scores))
    order = usable[np.argsort(scores[usable], kind="stable")]
    return [int(i) for i in order[:k]]


def world_stats(worlds: list[list], idx: list[int], z: float, topple_weight: float) -> dict:
    """Per plan index in ``idx``: its roll-outs ``worlds[w][j]`` (``j``: position in
    ``idx``) summed up as ``n``, ``successes``, ``topples``, ``p_success``, ``p_topple``,
    ``lcb`` and
    ``score`` (``lcb − topple_weight · p_topple``); ``failures``: the verdicts' counts. A
    plan never simulated (``None`` in every world: infeasible) has no entry."""
    out = {}
    for j, i in enumerate(idx):
        runs = [w[j] for w in worlds if w[j] is not None]
        n = len(runs)
        if n == 0:
            continue
        s = sum(bool(r.success) for r in runs)
        topples = sum(push_verdict(r) == "toppled" for r in runs)
        fails: dict[str, int] = {}
        for r in runs:
            if not r.success:
                fails[r.reason] = fails.get(r.reason, 0) + 1
        lcb = wilson_lower(s, n, z)
        p_topple = topples / n
        out[i] = {
            "n": n,
            "successes": s,
            "topples": topples,
            "p_success": s / n,
            "p_topple": p_topple,
            "lcb": lcb,
            "score": lcb - topple_weight * p_topple,
            "failures": fails,
        }
    return out


def choose_robust(stats: dict, nominal_scores: np.ndarray) -> int | None:
    """The plan of ``stats`` (:func:`world_stats`) with the highest ``score``, ties broken by
    the lower nominal Eq. 3 score, then the lower index; ``None`` when empty."""
    if not stats:
        return None
    return min(stats, key=lambda i: (-stats[i]["score"], float(nominal_scores[i]), i))


def stage_two(job, plans: list, scores: np.ndarray, worlds: list, config: ProbRankConfig,
              executor=None) -> tuple[list[int], list[list]]:  # fmt: skip
    """The shortlist of ``plans`` by their nominal ``scores (N,)`` and its roll-outs by
    ``job`` (a ``PushJob``) in ``worlds`` ``[(scene, placement)]``: one list per world, in
    shortlist order (``executor``: how a plan runs, default open loop)."""
    feasible = np.array([p.feasible for p in plans], dtype=bool)
    top = shortlist(scores, feasible, config.top_k)
    sub = [plans[i] for i in top]
    runs = [job.rollouts(sub, pl, scene=scene, executor=executor) for scene, pl in worlds]
    return top, runs


def robust_entry(top: list[int], runs: list[list], stats: dict, chosen: int | None,
                 config: ProbRankConfig) -> dict:  # fmt: skip
    """What a record or a summary keeps of the second stage (JSON-able)."""

    def rounded(x: dict) -> dict:
        return {k: round(v, 4) if isinstance(v, float) else v for k, v in x.items()}

    return {
        "shortlist": top,
        "worlds": config.worlds,
        "rollouts": sum(r is not None for world in runs for r in world),
        "stopped_early": sum(bool(r.stopped_early) for w in runs for r in w if r is not None),
        "chosen": None if chosen is None else rounded(stats[chosen]),
        "shortlist_successes": [stats[i]["successes"] for i in top if i in stats],
        "shortlist_topples": [stats[i]["topples"] for i in top if i in stats],
        "nominal_best": None if not top or top[0] not in stats else rounded(stats[top[0]]),
    }


def robust_choice(job, plans: list, scores: np.ndarray, worlds: list, config: ProbRankConfig,
                  executor=None, heldout: list | None = None):  # fmt: skip
    """Both stages' choice: ``(chosen, entry, predicting)``: the plan chosen (or ``None``),
    its ``robust_entry`` and the roll-outs its prediction reads, one per world. With
    ``heldout`` worlds ``[(scene, placement)]`` (never used to choose) the chosen plan is
    rolled out in them, and the entry's ``heldout`` gives their successes: an estimate
    free of the winner's curse; otherwise the prediction reads the choosing worlds."""
    top, runs = stage_two(job, plans, scores, worlds, config, executor)
    stats = world_stats(runs, top, config.z, config.topple_weight)
    chosen = choose_robust(stats, scores)
    entry = robust_entry(top, runs, stats, chosen, config)
    if chosen is None:
        return None, entry, []
    if not heldout:
        j = top.index(chosen)
        return chosen, entry, [w[j] for w in runs]
    plan = [plans[chosen]]
    again = [job.rollouts(plan, pl, scene=scene, executor=executor)[0] for scene, pl in heldout]
    s = sum(bool(r.success) for r in again)
    entry["heldout"] = {"n": len(again), "successes": s, "p_success": round(s / len(again), 4)}
    return chosen, entry, again
