"""The ranking rows: the paper's Eq. 3 and the default eq3+fail (δ = 1) order the same
roll-outs differently; the terms averaged over sampled worlds."""

import pytest

from dexnoma.errors import ConfigError
from dexnoma.planning.execute import ExecutionResult
from dexnoma.ranking.score import RankConfig, mean_terms, rank_config, score_terms


def _result(distance, reason, collision=False):
    return ExecutionResult(
        success=reason == "ok", reason=reason, distance_to_target=distance, displacement=0.2,
        rotation_deg=0.0, tilt_deg=0.0, collision=collision,
    )  # fmt: skip


PALM = __import__("numpy").eye(4)
U = __import__("numpy").array([1.0, 0.0, 0.0])


def test_default_weights_penalise_a_toppled_rollout_that_ends_near_the_target():
    toppled = score_terms(_result(0.01, "toppled"), PALM, U)
    clean = score_terms(_result(0.025, "ok"), PALM, U)
    default, paper = RankConfig(), rank_config("eq3")
    assert default.delta == 1.0 and paper.delta == 0.0 and rank_config("eq3+fail") == default
    # the default (eq3+fail): the clean push wins; the paper's Eq. 3 prefers the toppled one
    assert default.score(clean) < default.score(toppled)
    assert paper.score(toppled) < paper.score(clean)
    assert default.score(toppled) - paper.score(toppled) == pytest.approx(1.0)
    assert default.score(toppled) == pytest.approx(10 * 0.01 + 0.5 * -1.0 + 1.0)
    with pytest.raises(ConfigError, match="--rank"):
        rank_config("eq4")


def test_terms_are_averaged_over_worlds():
    worlds = [
        [_result(0.01, "ok"), None],
        [_result(0.05, "off_target", collision=True), None],
        [_result(0.03, "toppled"), None],
        [_result(0.01, "ok"), None],
    ]
    terms = mean_terms(worlds, [PALM, PALM], U)
    assert terms[1] is None  # infeasible: never simulated
    t = terms[0]
    assert t["l_goal"] == pytest.approx(0.025) and t["l_coll"] == pytest.approx(0.25)
    assert t["l_fail"] == pytest.approx(0.25) and t["p_success"] == pytest.approx(0.5)
    assert t["l_dir"] == pytest.approx(-1.0)
    # one world: exactly the single roll-out's terms
    (single,) = mean_terms([[_result(0.02, "ok")]], [PALM], U)
    assert single == score_terms(_result(0.02, "ok"), PALM, U)
