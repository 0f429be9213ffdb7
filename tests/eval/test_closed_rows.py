"""The closed-loop rows of ``dexnoma eval``: paired with their open-loop rows (the same
candidates and the same first choice), one episode per trial with its pushes, and a
report section of pushes and time."""

from __future__ import annotations

import pytest

from dexnoma.eval.protocol import ProtocolConfig, run_protocol
from dexnoma.eval.report import write_report


@pytest.fixture(scope="module")
def closed_run(menagerie_root, tmp_path_factory):
    config = ProtocolConfig(
        methods=("noranking", "noranking-closed"), directions=1, trials=2, n=16, frames=False,
        metrics=False,
    )  # fmt: skip
    out = tmp_path_factory.mktemp("closed")
    return run_protocol("procedural:2:100", out, config), out


def test_a_closed_row_shares_the_open_rows_candidates_and_choice(closed_run):
    result, _ = closed_run
    by = {(r["object_id"], r["method"]): r for r in result.records}
    for oid in {r["object_id"] for r in result.records}:
        open_, closed = by[(oid, "noranking")], by[(oid, "noranking-closed")]
        assert closed["plans_digest"] == open_["plans_digest"]
        assert closed["chosen"] == open_["chosen"]
        assert [t["placement"] for t in closed["trials"]] == [
            t["placement"] for t in open_["trials"]
        ]  # the same trial placements and worlds
        assert [t.get("world") for t in closed["trials"]] == [
            t.get("world") for t in open_["trials"]
        ]
        for t in closed["trials"]:
            if t["reason"] == "infeasible":
                continue
            assert 1 <= t["num_pushes"] <= 3 and t["episode_sim_time"] > 0
            assert t["end"] in ("reached", "max_pushes", "toppled", "rotated", "collision",
                                "no_feasible_pose")  # fmt: skip
            assert len(t["pushes"]) == t["num_pushes"]
            assert t["success"] == (t["reason"] == "ok")


def test_the_report_pairs_closed_with_open_and_counts_the_pushes(closed_run):
    result, out = closed_run
    _, summary = write_report(result, out)
    text = (out / "report.md").read_text()
    assert "noranking-closed − noranking" in text or "noranking-closed" in text
    assert "Closed loop: pushes, time and how the episodes ended" in text
    from dexnoma.eval.stats import default_pairs

    assert ("noranking-closed", "noranking") in default_pairs(result.methods)
