"""The ceiling analysis (``dexnoma eval --ceiling``): its table's analytic values, and on a
real cell: the hindsight pass plans what the method rows planned, bounds every choice,
and resumes without running a finished cell again."""

from __future__ import annotations

import json

import pytest

from dexnoma.eval.ceiling import CEILING_NAME, ceiling_summary


def test_the_summary_has_its_analytic_values():
    rows = [
        {"object_id": "a", "direction_index": 0, "num_trials": 5, "plans_digest": "x",
         "successes": [5, 4, None, 1, 0]},
        {"object_id": "b", "direction_index": 0, "num_trials": 5, "plans_digest": "y",
         "successes": [2, 3]},
        {"object_id": "c", "direction_index": 0, "num_trials": 5, "plans_digest": "z",
         "successes": [None]},  # no feasible candidate: a 0 for the oracle too
    ]  # fmt: skip
    records = [
        {"object_id": "a", "direction_index": 0, "method": "m", "chosen": 3,
         "plans_digest": "x", "successes": 2},
        {"object_id": "b", "direction_index": 0, "method": "m", "chosen": 1,
         "plans_digest": "y", "successes": 3},
        {"object_id": "b", "direction_index": 0, "method": "other", "chosen": 0,
         "plans_digest": "elsewhere", "successes": 1},  # other plans: not ranked
    ]  # fmt: skip
    c = ceiling_summary(rows, records)
    assert c["cells"] == 3 and c["trials"] == 15 and c["robust_need"] == 4
    assert c["oracle"] == pytest.approx((5 + 3 + 0) / 15)
    assert c["pool_mean"] == pytest.approx((10 / 4 + 2.5) / 15)
    assert c["robust_candidates"] == pytest.approx(2 / 6)
    assert c["cells_with_robust"] == pytest.approx(1 / 3)
    m = c["methods"]["m"]
    assert set(c["methods"]) == {"m"} and m["cells"] == 2
    assert m["hindsight_success"] == pytest.approx((1 + 3) / 10)
    assert m["trial_success"] == pytest.approx((2 + 3) / 10)
    assert m["better_candidates"] == pytest.approx((2 + 0) / 2)
    assert m["percentile"] == pytest.approx((2 / 4 + 0) / 2)


@pytest.fixture(scope="module")
def ceiling_run(menagerie_root, tmp_path_factory):
    from dexnoma.eval.ceiling import run_ceiling
    from dexnoma.eval.protocol import ProtocolConfig, run_protocol
    from dexnoma.eval.report import write_report

    config = ProtocolConfig(
        methods=("dexnoma", "noranking"), directions=1, trials=3, n=10, frames=False,
        metrics=False,
    )  # fmt: skip
    out = tmp_path_factory.mktemp("ceiling")
    result = run_protocol("procedural:1:3", out, config)
    rows = run_ceiling("procedural:1:3", out, config)
    _, summary = write_report(result, out)
    return out, config, result, rows, summary


def test_hindsight_plans_what_the_rows_planned_and_bounds_their_choices(ceiling_run):
    out, config, result, rows, summary = ceiling_run
    (row,) = rows
    by = {r["method"]: r for r in result.records}
    assert row["plans_digest"] == by["dexnoma"]["plans_digest"]
    assert row["num_feasible"] == by["dexnoma"]["num_feasible"]
    feasible = [s for s in row["successes"] if s is not None]
    assert len(feasible) == row["num_feasible"] and row["rollouts"] == 3 * len(feasible)
    assert all(0 <= s <= 3 for s in feasible)
    c = summary["ceiling"]
    assert c["cells"] == 1 and c["oracle"] == pytest.approx(max(feasible) / 3, abs=1e-4)
    for m in ("dexnoma", "noranking"):
        x = c["methods"][m]
        assert x["hindsight_success"] <= c["oracle"] + 1e-9
        assert x["hindsight_success"] == pytest.approx(
            row["successes"][by[m]["chosen"]] / 3, abs=1e-4
        )
    text = (out / "report.md").read_text()
    assert "## Ceiling" in text and "## Reliability" in text
    assert (out / "reliability.png").stat().st_size > 0  # the diagram of the same bins


def test_a_finished_cell_is_not_run_again(ceiling_run):
    from dexnoma.eval.ceiling import run_ceiling

    out, config, _, rows, _ = ceiling_run
    before = (out / CEILING_NAME).read_text()
    again = run_ceiling("procedural:1:3", out, config)
    assert (out / CEILING_NAME).read_text() == before and again == rows
    assert json.loads(before.splitlines()[0])["object_id"] == rows[0]["object_id"]
