"""The two-stage ranking on the probability of success (``ranking/robust.py``): the Wilson
bound's analytic values, the shortlist, the choice, and the ``dexnoma-prob`` row: its
two stages equal the full K-world ranking when the shortlist covers every plan."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dexnoma.errors import ConfigError
from dexnoma.planning.execute import ExecutionResult
from dexnoma.ranking.robust import (
    ProbRankConfig,
    choose_robust,
    shortlist,
    wilson_lower,
    world_stats,
)


def _result(reason: str, push_reason: str = "") -> ExecutionResult:
    return ExecutionResult(
        success=reason == "ok", reason=reason, distance_to_target=0.01, displacement=0.2,
        rotation_deg=0.0, tilt_deg=0.0, collision=reason == "collision",
        push_reason=push_reason or reason,
    )  # fmt: skip


def test_wilson_lower_bound_has_its_analytic_values():
    z = ProbRankConfig(confidence=0.9).z
    assert z == pytest.approx(1.2815516, abs=1e-6)
    # all successes: n / (n + z²); none: 0; and it grows with the successes and with n
    assert wilson_lower(16, 16, z) == pytest.approx(16 / (16 + z * z))
    assert wilson_lower(0, 16, z) == pytest.approx(0.0, abs=1e-12)
    assert wilson_lower(0, 0, z) == 0.0
    bounds = [wilson_lower(s, 16, z) for s in range(17)]
    assert all(b < c for b, c in zip(bounds, bounds[1:], strict=False))
    assert wilson_lower(8, 16, z) < wilson_lower(16, 32, z) < 0.5
    # against the closed form at p = 1/2: (p + z²/2n − z√(1/4n + z²/4n²)) / (1 + z²/n)
    n = 16
    closed = (0.5 + z * z / (2 * n) - z * math.sqrt(0.25 / n + z * z / (4 * n * n))) / (
        1 + z * z / n
    )
    assert wilson_lower(8, n, z) == pytest.approx(closed)


def test_shortlist_keeps_the_best_finite_feasible_scores_in_order():
    scores = np.array([0.3, np.nan, -0.2, 0.1, np.inf, -0.2, 0.0])
    feasible = np.array([True, True, True, True, True, True, False])
    assert shortlist(scores, feasible, 3) == [2, 5, 3]  # the tie in index order; 6 infeasible
    assert shortlist(scores, feasible, 10) == [2, 5, 3, 0]
    assert shortlist(scores, np.zeros(7, bool), 3) == []


def test_the_choice_bets_on_the_bound_and_penalises_topples():
    ok, off, topple = _result("ok"), _result("off_target"), _result("toppled")
    stopped = _result("collision", push_reason="toppled")  # a topple the safety stop ended
    # plan 0 (nominal best): 8 of 16; plan 1: 15 of 16; plan 2: 15 of 16 but its failure is
    # a topple; plan 3 infeasible (never simulated)
    worlds = []
    for w in range(16):
        worlds.append([ok if w < 8 else off, ok if w < 15 else off,
                       ok if w < 15 else stopped, None])  # fmt: skip
    z = ProbRankConfig().z
    stats = world_stats(worlds, [0, 1, 2, 3], z, topple_weight=0.5)
    assert set(stats) == {0, 1, 2}
    assert stats[0]["p_success"] == 0.5 and stats[1]["successes"] == 15
    assert stats[2]["p_topple"] == pytest.approx(1 / 16) and stats[1]["p_topple"] == 0
    assert stats[2]["failures"] == {"collision": 1}
    assert stats[1]["lcb"] == pytest.approx(wilson_lower(15, 16, z))
    nominal = np.array([-0.5, 0.0, -0.1, np.nan])
    assert choose_robust(stats, nominal) == 1
    # without the topple penalty plans 1 and 2 tie: the nominal score breaks it
    even = world_stats(worlds, [0, 1, 2, 3], z, topple_weight=0.0)
    assert choose_robust(even, nominal) == 2
    assert choose_robust({}, nominal) is None
    assert world_stats([[topple]], [0], z, 0.5)[0]["p_success"] == 0.0


def test_bad_settings_are_config_errors():
    with pytest.raises(ConfigError, match="--prob-top-k"):
        ProbRankConfig(top_k=0).validate()
    with pytest.raises(ConfigError, match="confidence"):
        ProbRankConfig(confidence=1.0).validate()


@pytest.fixture(scope="module")
def prob_cell(menagerie_root, tmp_path_factory):
    """One ``dexnoma-prob`` cell whose shortlist covers every plan, and its ObjectRun."""
    from dexnoma.data.units import list_objects
    from dexnoma.eval.cells import ObjectRun, SharedResources
    from dexnoma.eval.config import ProtocolConfig, direction_vectors
    from dexnoma.eval.protocol import _preflight

    config = ProtocolConfig(
        methods=("dexnoma", "dexnoma-prob"), directions=1, trials=2, n=8, frames=False,
        metrics=False, prob=ProbRankConfig(top_k=100, worlds=3, predict_worlds=2),
    )  # fmt: skip
    out = tmp_path_factory.mktemp("prob")
    (entry,) = list_objects("procedural:1:7", out, seed=0)
    shared = SharedResources()
    _preflight(config, shared)
    run = ObjectRun(entry, config, shared, config.methods, out)
    u_world = direction_vectors(1)[0]
    nominal = run.cell(0, u_world, "dexnoma")
    return run, u_world, nominal, run.cell(0, u_world, "dexnoma-prob")


def test_two_stages_equal_the_full_k_world_ranking_when_k_covers_every_plan(prob_cell):
    """The row's choice against the K-world ranking of every feasible plan, simulated here
    once more in the same worlds."""
    from dexnoma.baselines.methods import get_method
    from dexnoma.eval.config import rank_worlds
    from dexnoma.planning.world import table_direction
    from dexnoma.sim.reality import perturbed_scene

    run, u_world, nominal, prob = prob_cell
    assert prob["num_feasible"] == nominal["num_feasible"] > 1
    assert prob["plans_digest"] == nominal["plans_digest"]  # the same candidates and plans
    robust = prob["robust"]
    assert len(robust["shortlist"]) == prob["num_feasible"] and robust["worlds"] == 3
    assert robust["rollouts"] == 3 * prob["num_feasible"]
    # the prediction reads two further worlds, in which only the chosen plan ran
    assert prob["predicted"]["rollouts"] == 2 and robust["heldout"]["n"] == 2
    assert prob["predicted"]["p_success"] == pytest.approx(robust["heldout"]["p_success"])
    assert prob["seconds"]["rank"] > nominal["seconds"]["rank"]  # charged both stages

    method, u = get_method("dexnoma-prob"), table_direction(u_world)
    (plans, _) = run._cache[("plan", method.candidates, 0)]
    rolls = run.job.rollouts(plans, run.nominal)
    _, scores = run.job.score(plans, [rolls], u)
    scenes = run._rank_world_scenes()
    full = [
        run.job.rollouts(
            plans, w.placement, scene=perturbed_scene(scenes[k % len(scenes)], w.physics)
        )
        for k, w in enumerate(rank_worlds(run.config, run.entry.object_id, 0, 3))
    ]
    cfg = run.config.prob
    stats = world_stats(full, list(range(len(plans))), cfg.z, cfg.topple_weight)
    assert len(stats) == prob["num_feasible"]
    assert choose_robust(stats, scores) == prob["chosen"]
    assert stats[prob["chosen"]]["successes"] == robust["chosen"]["successes"]
    # the held-out worlds follow the choosing ones on the same stream
    heldout = rank_worlds(run.config, run.entry.object_id, 0, 5)[3:]
    again = [
        run.job.rollouts(
            [plans[prob["chosen"]]], w.placement,
            scene=perturbed_scene(scenes[(3 + k) % len(scenes)], w.physics),
        )[0]
        for k, w in enumerate(heldout)
    ]  # fmt: skip
    assert sum(r.success for r in again) == robust["heldout"]["successes"]
    # a shortlist of one is the nominal ranking's choice
    assert robust["shortlist"][0] == nominal["chosen"]


def test_the_wide_gap_is_wider_than_the_rankers_prior():
    from dexnoma.eval.config import ProtocolConfig, rank_worlds, trial_worlds
    from dexnoma.sim.reality import WIDE_PHYSICS, PhysicsGap, RealityGap

    wide = ProtocolConfig(trials=60, reality=RealityGap.from_mode("wide"), rank_worlds=60)
    wide.validate()
    assert wide.reality.enabled and wide.reality.physics == WIDE_PHYSICS
    trials = trial_worlds(wide, "mug", 0)
    fo = np.array([w.friction_object for w in trials])
    mass = np.array([w.mass for w in trials])
    assert 0.4 <= fo.min() < 0.6 and 1.4 < fo.max() <= 1.6
    assert 0.3 <= mass.min() < 0.5 and 2.0 < mass.max() <= 3.0
    # the rankers still assume the standard gap: their prior did not widen
    assert wide.prior == PhysicsGap()
    ranked = [w.physics for w in rank_worlds(wide, "mug", 0)]
    assert min(w.friction_object for w in ranked) >= 0.6 and max(w.mass for w in ranked) <= 2.0
    assert ranked == [w.physics for w in rank_worlds(ProtocolConfig(rank_worlds=60), "mug", 0)]


def test_reliability_bins_cells_by_their_prediction():
    from types import SimpleNamespace

    from dexnoma.eval.tables import reliability

    def cell(p, successes):
        return {"method": "m", "predicted": {"p_success": p}, "successes": successes,
                "num_trials": 5}  # fmt: skip

    records = [cell(0.05, 0), cell(0.93, 5), cell(1.0, 4), cell(0.55, 2), cell(0.5, 3)]
    bins = reliability(SimpleNamespace(methods=["m"], records=records))["m"]
    assert [b["bin"] for b in bins] == [[0.0, 0.1], [0.5, 0.6], [0.9, 1.0]]
    assert [b["cells"] for b in bins] == [1, 2, 2]
    assert bins[1]["predicted"] == pytest.approx(0.525) and bins[1]["rate"] == pytest.approx(0.5)
    assert bins[2]["rate"] == pytest.approx(0.9) and bins[2]["trials"] == 10


def test_the_closed_loop_row_ranks_closed_roll_outs_and_runs_episodes(prob_cell):
    run, u_world, _, _ = prob_cell
    closed = run.cell(0, u_world, "dexnoma-closed")
    both = run.cell(0, u_world, "dexnoma-prob-closed")
    assert both["plans_digest"] == closed["plans_digest"]
    assert both["robust"]["shortlist"][0] == closed["chosen"]  # the closed nominal best
    assert both["robust"]["rollouts"] == 3 * len(both["robust"]["shortlist"])
    assert all(t["num_pushes"] >= 1 for t in both["trials"])
    from dexnoma.baselines.methods import get_method

    key = ("rollout-prob-closed", get_method("dexnoma-prob-closed").candidates, 0)
    assert key in run._cache  # its own roll-outs: the feedback push, not the open loop's
