"""The analytical score of Eq. 3, V = α·L_goal + β·L_coll + γ·L_dir (+ δ·L_fail).

    terms = score_terms(execution_result, T_world_palm, u_world)
    V = RankConfig().score(terms)              # lower is better
    best = select(scores, feasible)            # index of the lowest V among the feasible

``L_goal`` (m): distance of the object's final centre to the target in the table plane;
``L_coll`` ∈ {0, 1}: a collision during the simulated execution (the arm with anything,
the hand with the table, or the hand with the object before the push); ``L_dir`` =
E_dir = −cos(u_dir, v_palm) ∈ [−1, 1]. The paper gives no values for α, β, γ; ours are
α = 10 m⁻¹ (a 3 cm miss costs 0.3), β = 1 (a collision outweighs any miss within the
push length), γ = 0.5. ``δ·L_fail`` is our addition (``L_fail`` = 1 when the object
toppled or turned by more than 45°, which L_goal alone does not see); δ = 0 is the paper's
score exactly.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from dexnoma.errors import ConfigError


@dataclass(frozen=True)
class RankConfig:
    """Weights of Eq. 3 (α in 1/m; β, γ, δ unitless)."""

    alpha: float = 10.0
    beta: float = 1.0
    gamma: float = 0.5
    delta: float = 1.0

    def validate(self) -> None:
        if min(self.alpha, self.beta, self.gamma, self.delta) < 0:
            raise ConfigError("ranking weights alpha, beta, gamma, delta must be >= 0")

    def to_dict(self) -> dict:
        return asdict(self)

    def score(self, terms: dict[str, float]) -> float:
        """V for one candidate's ``terms`` (``l_goal``, ``l_coll``, ``l_dir``, ``l_fail``)."""
        return float(
            self.alpha * terms["l_goal"]
            + self.beta * terms["l_coll"]
            + self.gamma * terms["l_dir"]
            + self.delta * terms["l_fail"]
        )


def palm_direction_term(
    T_world_palm: np.ndarray, u_world: np.ndarray, palm_normal=(1.0, 0.0, 0.0)
) -> float:
    """E_dir = −cos(u_dir, v_palm) for a palm pose ``(4, 4)`` and unit ``u_world (3,)``."""
    v = np.asarray(T_world_palm)[:3, :3] @ np.asarray(palm_normal, dtype=np.float64)
    return float(-(v @ u_world) / max(np.linalg.norm(v) * np.linalg.norm(u_world), 1e-12))


def score_terms(
    result, T_world_palm: np.ndarray, u_world: np.ndarray, palm_normal=(1.0, 0.0, 0.0)
) -> dict[str, float]:
    """Eq. 3's terms from an ``ExecutionResult`` of the candidate's plan."""
    return {
        "l_goal": float(result.distance_to_target),
        "l_coll": float(bool(result.collision)),
        "l_dir": palm_direction_term(T_world_palm, u_world, palm_normal),
        "l_fail": float(push_verdict(result) in ("toppled", "rotated", "numerical_nan")),
    }


def push_verdict(result) -> str:
    """The push's own verdict (a safety stop's ``collision`` is L_coll's business)."""
    return result.push_reason or result.reason


def select(scores: np.ndarray, feasible: np.ndarray) -> int | None:
    """Index of the lowest score among ``feasible (N,)`` candidates, or ``None``.

    A NaN or infinite score (a roll-out that blew up) is never chosen: it counts as a
    failed roll-out with nothing to predict from; with no finite score, ``None``."""
    scores = np.asarray(scores, float)
    usable = np.asarray(feasible, bool) & np.isfinite(scores)
    if not usable.any():
        return None
    return int(np.argmin(np.where(usable, scores, np.inf)))


def mean_terms(
    worlds: list[list], palms: list[np.ndarray], u_world: np.ndarray, palm_normal=(1.0, 0.0, 0.0)
) -> list[dict[str, float] | None]:
    """Eq. 3's terms per candidate averaged over roll-outs in several worlds.

    ``worlds``: one list per world of ``ExecutionResult`` (``None`` where the candidate
    was not simulated: infeasible); ``palms``: the candidates' ``T_world_palm (4, 4)``.
    With one world this is :func:`score_terms` of each result; with K it is the mean of
    each term over the K roll-outs (``l_coll``, ``l_fail`` become frequencies) plus
    ``p_success``, the fraction of the K roll-outs that succeeded.
    """
    out: list[dict[str, float] | None] = []
    for i, T in enumerate(palms):
        runs = [w[i] for w in worlds if w[i] is not None]
        if not runs:
            out.append(None)
            continue
        each = [score_terms(r, T, u_world, palm_normal) for r in runs]
        terms = (
            each[0]
            if len(each) == 1
            else {k: float(np.mean([e[k] for e in each])) for k in each[0]}
        )
        if len(worlds) > 1:
            terms["p_success"] = float(np.mean([bool(r.success) for r in runs]))
        out.append(terms)
    return out


RANK_SCORES = ("eq3", "eq3+fail")


def rank_config(name: str, base: RankConfig | None = None) -> RankConfig:
    """The weights of a named score: ``eq3`` is the paper's Eq. 3 (δ = 0), ``eq3+fail``
    adds ``δ·L_fail`` (δ of ``base``, default 1)."""
    from dataclasses import replace

    base = RankConfig() if base is None else base
    if name == "eq3":
        return replace(base, delta=0.0)
    if name == "eq3+fail":
        return base if base.delta > 0 else replace(base, delta=RankConfig().delta)
    raise ConfigError(f"--rank {name!r}: use {' or '.join(RANK_SCORES)}")
