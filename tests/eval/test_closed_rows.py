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


def test_both_closed_rows_track_each_trial_with_the_same_stream(
    menagerie_root, tmp_path, monkeypatch
):
    import dexnoma.control.tracker as tracker_module
    from dexnoma.eval.config import rank_tracker_seed, tracker_seed

    seen: dict[str, list[int]] = {}
    current = {"method": None}
    real = tracker_module.PoseTracker

    class Recording(real):
        def __init__(self, config, seed):
            seen.setdefault(current["method"], []).append(int(seed))
            super().__init__(config, seed)

    monkeypatch.setattr(tracker_module, "PoseTracker", Recording)
    objects = "procedural:1:100"
    for method in ("noranking-closed", "dexnoma-closed"):
        current["method"] = method
        config = ProtocolConfig(methods=(method,), directions=1, trials=2, n=16, frames=False,
                                metrics=False)  # fmt: skip
        result = run_protocol(objects, tmp_path / method, config)
    oid = result.records[0]["object_id"]
    trial_streams = {tracker_seed(0, oid, 0, t) for t in range(2)}
    ranking_stream = rank_tracker_seed(0, oid, 0)
    for method, seeds in seen.items():
        assert trial_streams <= set(seeds), method  # every trial's own stream
    a = [s for s in seen["noranking-closed"] if s in trial_streams]
    b = [s for s in seen["dexnoma-closed"] if s in trial_streams]
    assert a == b  # the same streams, trial by trial, for both rows
    assert ranking_stream in seen["dexnoma-closed"]  # the ranking's roll-outs: their own stream
    assert ranking_stream not in a
