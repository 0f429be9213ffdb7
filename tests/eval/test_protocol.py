"""The evaluation protocol and its report: a tiny real run through `dexnoma eval`, resume,
infeasible cells shown "-", placement noise, the results log, bad input."""

import contextlib
import csv
import io
import json
import shutil

import numpy as np
import pytest

from dexnoma.cli import main
from dexnoma.errors import ConfigError
from dexnoma.eval.protocol import (
    NoiseConfig,
    ProtocolConfig,
    ProtocolResult,
    ResultLog,
    run_protocol,
    trial_placements,
)
from dexnoma.eval.report import cell_text, table_rows, write_report
from dexnoma.generative import checkpoint

TINY = [
    "--objects", "procedural:1:100", "--methods", "fixed,dexnoma,nn", "--directions", "1",
    "--trials", "2", "--n", "16", "--workers", "1",
]  # fmt: skip


def _eval(out, *extra):
    return main(["eval", *TINY, "--out", str(out), *extra])


def _table(out):
    with open(out / "table.csv") as f:
        return list(csv.reader(f))


@pytest.fixture(scope="module")
def tiny(menagerie_root, tmp_path_factory):
    """One real run: 1 procedural object, 1 direction, 2 trials, fixed + dexnoma (n 16)."""
    from dexnoma.baselines import nearest

    out = tmp_path_factory.mktemp("eval") / "report"
    err, std = io.StringIO(), io.StringIO()
    with pytest.MonkeyPatch.context() as mp:  # as without a shipped index (test_nn_shipped)
        mp.setattr(nearest, "shipped_index", lambda: None)
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(std):
            rc = _eval(out, "--json")
    return out, rc, json.loads(std.getvalue().splitlines()[-1]), err.getvalue()


def test_tiny_run_writes_table_csv_and_reports(tiny):
    out, rc, summary, err = tiny
    assert rc == 0
    # nn without --data is skipped with a warning line, not a crash
    assert "method nn skipped" in err and "--data" in err
    assert summary["methods"] == ["fixed", "dexnoma"] and "nn" in summary["skipped_methods"]
    assert summary["num_objects"] == 1 and summary["num_cells"] == 2 == summary["new_cells"]
    for name in ("table.csv", "results.csv", "report.md", "report.html", "summary.json",
                 "success_by_kind.png", "success_by_direction.png", "config.json"):  # fmt: skip
        assert (out / name).is_file(), name
    rows = _table(out)
    assert rows[0] == ["object_id", "category", "direction_deg", "fixed", "dexnoma"]
    assert len(rows) == 2 and rows[1][0] == "box_000" and rows[1][1] in ("flat", "volumetric")
    for cell in rows[1][3:]:
        assert cell == "-" or cell in {f"{s}/2" for s in range(3)}
    records = [json.loads(x) for x in (out / "results.jsonl").read_text().splitlines()]
    assert [r["method"] for r in records] == ["fixed", "dexnoma"]
    for r in records:
        assert len(r["trials"]) == 2 and r["successes"] == sum(t["success"] for t in r["trials"])
        assert r["num_candidates"] == (1 if r["method"] == "fixed" else 16)
        # the trials are re-placements of the nominal pose by at most the documented noise
        for t in r["trials"]:
            assert abs(t["placement"]["x"]) <= 0.01 + 1e-9
            assert abs(np.degrees(t["placement"]["yaw"])) <= 5 + 1e-6
    fixed = records[0]
    assert fixed["feasible"] and "penetration_depth" in fixed["metrics"]
    md = (out / "report.md").read_text()
    assert "Table VI" in md and "| fixed |" in md and "success_by_kind.png" in md
    html = (out / "report.html").read_text()
    for frame in fixed.get("frames", {}).values():  # rendered when OpenGL is available
        assert (out / frame).is_file() and frame in html
    assert summary["success_rate"]["fixed"] == fixed["successes"] / 2
    # under the gap by default, every rate with its interval, the paired difference
    assert summary["reality"] == "gap" and fixed["reality"] == "gap"
    assert all("world" in t for t in fixed["trials"])
    for m in ("fixed", "dexnoma"):
        lo, hi = summary["success_rate_ci95"][m]
        assert 0.0 <= lo <= summary["success_rate"][m] <= hi <= 1.0
    assert {(d["a"], d["b"]) for d in summary["paired_differences"]} == {("dexnoma", "fixed")}
    assert (out / "rates.csv").is_file() and (out / "paired.csv").is_file()
    assert "Paired differences" in md and "Calibration" in md and "Reality: gap" in md
    saved = json.loads((out / "config.json").read_text())
    assert saved["config"]["reality"]["mode"] == "gap"
    assert {"mujoco", "torch", "mink", "ompl", "numpy", "dexnoma"} <= set(saved["versions"])


def test_methods_of_one_run_meet_the_same_placements_and_worlds_trial_by_trial(tiny):
    """Pairing, read off the records themselves: every method of a cell is tried on the
    same placement and in the same physics world, trial by trial (and the trials differ)."""
    out = tiny[0]
    records = [json.loads(x) for x in (out / "results.jsonl").read_text().splitlines()]
    by_cell: dict = {}
    for r in records:
        by_cell.setdefault((r["object_id"], r["direction_index"]), []).append(r)
    assert by_cell and all(len(rs) == 2 for rs in by_cell.values())
    for rs in by_cell.values():
        a, b = ([(t["index"], t["placement"], t["world"]) for t in r["trials"]] for r in rs)
        assert a == b and len(a) == 2
        assert a[0][1:] != a[1][1:]  # two trials, two draws
        assert rs[0]["seed"] == rs[1]["seed"]


def test_resume_skips_finished_cells_and_gives_the_same_table(tiny, tmp_path, monkeypatch):
    from dexnoma.baselines import nearest

    monkeypatch.setattr(nearest, "shipped_index", lambda: None)  # as in the tiny run
    out, _, _, _ = tiny
    copy = tmp_path / "report"
    shutil.copytree(out, copy)
    log = copy / "results.jsonl"
    before = _table(copy)
    # everything finished: nothing is recomputed
    assert _eval(copy, "--json") == 0
    assert _table(copy) == before
    # lose the last cell and tear the log mid-line: only that cell is redone
    lines = log.read_text().splitlines(keepends=True)
    log.write_text(lines[0] + lines[1][:40])
    assert len(ResultLog(log).load()) == 1 and log.read_text() == lines[0]
    # --report-only: a report of the finished cells, nothing computed
    assert _eval(copy, "--report-only") == 0
    assert _table(copy)[1][3:] == [before[1][3], ""]
    config = ProtocolConfig(methods=("fixed", "dexnoma"), directions=1, trials=2, n=16, workers=1)
    result = run_protocol("procedural:1:100", copy, config)
    assert result.new_cells == 1 and [r["method"] for r in result.records] == ["fixed", "dexnoma"]
    write_report(result, copy)
    assert _table(copy) == before
    # other settings in the same folder: a one-line error, not mixed results
    with pytest.raises(ConfigError, match="other settings.*trials"):
        run_protocol("procedural:1:100", copy, ProtocolConfig(methods=("fixed",), trials=3))
    # a grasp model may be named later (no grasp-model cells yet), then no other one
    same = dict(directions=1, trials=2, n=16, workers=1)
    grasp_a, grasp_b = tmp_path / "grasp_a", tmp_path / "grasp_b"
    again = run_protocol(
        "procedural:1:100",
        copy,
        ProtocolConfig(methods=("fixed",), grasp_model=str(grasp_a), **same),
    )
    assert again.new_cells == 0
    with pytest.raises(ConfigError, match="other settings.*grasp_model"):
        run_protocol(
            "procedural:1:100",
            copy,
            ProtocolConfig(methods=("fixed",), grasp_model=str(grasp_b), **same),
        )


def test_infeasible_cell_is_a_dash(menagerie_root, tmp_path, monkeypatch):
    from dexnoma.baselines import methods as registry

    def below_table(ctx, u_obj, n, seed):
        pose = registry.fixed_candidates(ctx, u_obj, n, seed)
        pose[:, 2] -= 2.0  # 2 m under the table: no IK, no plan
        return pose

    monkeypatch.setitem(
        registry.METHODS, "fixed", registry.Method("fixed", below_table, "first", "test")
    )
    config = ProtocolConfig(methods=("fixed",), directions=1, trials=2, frames=False, workers=1)
    result = run_protocol("procedural:1:100", tmp_path, config)
    (r,) = result.records
    assert not r["feasible"] and r["successes"] == 0 and r["num_feasible"] == 0
    assert [t["reason"] for t in r["trials"]] == ["infeasible", "infeasible"]
    assert table_rows(result)[0]["cells"] == {"fixed": "-"}
    _, summary = write_report(result, tmp_path)
    assert _table(tmp_path)[1][3] == "-"
    assert summary["success_rate"] == {"fixed": 0.0} and summary["infeasible_cells"]["fixed"] == 1


def test_nominal_protocol_makes_the_decisions_of_its_golden_records(menagerie_root, tmp_path):
    """``--reality nominal`` against records that name the versions they were made with
    (tests/eval/eval_golden.py): the decisions exactly, each trial's verdict where its figures
    are clear of the verdict's thresholds (a borderline one may flip with a physics build),
    and the figures of the trials that slid (not those that toppled or turned over, whose
    end varies by centimetres between builds) within 5 mm and 3°."""
    from eval_golden import CHAOTIC, GOLDEN, OBJECTS, borderline, decisions, golden_config

    from dexnoma.planning.execute import ExecuteConfig

    golden = json.loads(GOLDEN.read_text())
    assert {"mujoco", "torch", "mink", "ompl", "numpy"} <= set(golden["recorded_with"])
    result = run_protocol(OBJECTS, tmp_path, golden_config())
    assert all(r["reality"] == "nominal" and "world" not in r["trials"][0] for r in result.records)
    got = decisions(result.records)
    want = golden["records"]
    assert len(got) == len(want) == 6
    compared = 0
    for g, w in zip(got, want, strict=True):
        gt, wt = g.pop("trials"), w.pop("trials")
        assert g == w  # chosen candidate, feasibility, reasons, seeds
        for a, b in zip(gt, wt, strict=True):
            assert a["placement"] == b["placement"]  # the draws are numpy's, exact
            if b["reason"] not in CHAOTIC:  # a slide's end is stable, a tumble's is not
                assert a["distance_to_target"] == pytest.approx(b["distance_to_target"], abs=5e-3)
                assert a["rotation_deg"] == pytest.approx(b["rotation_deg"], abs=3.0)
            if not borderline(b, ExecuteConfig()):
                assert (a["success"], a["reason"]) == (b["success"], b["reason"])
                compared += 1
    assert compared >= 6  # most verdicts are clear and compared


def test_cell_text():
    assert cell_text({"feasible": True, "successes": 3, "num_trials": 5}) == "3/5"
    assert cell_text({"feasible": False, "successes": 0, "num_trials": 5}) == "-"
    assert cell_text({"feasible": False, "error": "boom", "num_trials": 5}) == "err"


def _record(obj, kind, d, method, feasible, successes, trials=5):
    return {
        "object_id": obj, "category": kind, "direction_index": d, "direction_deg": 120.0 * d,
        "method": method, "feasible": feasible, "successes": successes, "num_trials": trials,
        "num_candidates": 10, "num_feasible": 3 if feasible else 0, "error": None,
        "trials": [{"success": i < successes, "reason": "ok" if i < successes else "toppled"}
                   for i in range(trials)],
        "seconds": {"total": 1.0},
    }  # fmt: skip


def test_aggregates_per_kind_count_infeasible_as_failures(tmp_path):
    records = [
        _record("plate", "flat", 0, "dexnoma", True, 4),
        _record("plate", "flat", 0, "fixed", False, 0),
        _record("bottle", "tall", 0, "dexnoma", True, 1),
        _record("bottle", "tall", 0, "fixed", True, 2),
    ]
    objects = [
        {"object_id": "plate", "category": "flat"},
        {"object_id": "bottle", "category": "tall"},
    ]
    result = ProtocolResult(
        ProtocolConfig(directions=1), records, objects, ["dexnoma", "fixed"], {}, 1.0
    )
    _, summary = write_report(result, tmp_path)
    assert summary["success_rate"] == {"dexnoma": 0.5, "fixed": 0.2}
    assert summary["success_rate_by_kind"]["fixed"] == {"flat": 0.0, "tall": 0.4}
    assert _table(tmp_path)[1:] == [
        ["plate", "flat", "0.0", "4/5", "-"],
        ["bottle", "tall", "0.0", "1/5", "2/5"],
    ]
    assert "| plate | flat | 0 | 4/5 | - |" in (tmp_path / "report.md").read_text()


def test_trial_placements_are_seeded_and_bounded():
    config = ProtocolConfig(trials=50, nominal=(0.1, -0.05, 10.0), noise=NoiseConfig(0.01, 5.0))
    a = trial_placements(config, "obj", 1)
    assert a == trial_placements(config, "obj", 1)  # same for every method, every run
    assert a != trial_placements(config, "obj", 2)
    xy = np.array([[p.x, p.y] for p in a]) - [0.1, -0.05]
    yaw = np.degrees([p.yaw for p in a]) - 10.0
    assert np.abs(xy).max() <= 0.01 and np.abs(xy).max() > 0.008
    assert np.abs(yaw).max() <= 5.0 and len({p.x for p in a}) == 50


def test_bad_input_is_a_one_line_error(menagerie_root, tmp_path, capsys, monkeypatch):
    assert main(["eval", "--objects", "procedural:1:100", "--methods", "magic",
                 "--out", str(tmp_path / "a")]) == 2  # fmt: skip
    assert "unknown method 'magic'" in capsys.readouterr().err
    assert main(["eval", "--objects", str(tmp_path / "none"), "--out", str(tmp_path / "b")]) == 2
    assert "--objects" in capsys.readouterr().err
    assert main(["eval", *TINY, "--trials", "0", "--out", str(tmp_path / "c")]) == 2
    assert "--trials" in capsys.readouterr().err
    rc = main(["eval", "--objects", "procedural:1:100", "--methods", "nn", "--data",
               str(tmp_path / "nodata"), "--out", str(tmp_path / "d")])  # fmt: skip
    err = capsys.readouterr().err
    assert rc == 2 and "not a dexnoma dataset" in err.strip().splitlines()[-1]
    # a broken install (no shipped grasp model) names the fix
    monkeypatch.setattr(checkpoint, "shipped_grasp_model_path", lambda: tmp_path / "gone")
    rc = main(["eval", "--objects", "procedural:1:100", "--methods", "grasp-model",
               "--out", str(tmp_path / "e")])  # fmt: skip
    err = capsys.readouterr().err
    assert rc == 2 and "needs --grasp-model RUN" in err and err.count("\n") == 1
    missing = str(tmp_path / "nomodel")
    rc = main(["eval", "--objects", "procedural:1:100", "--methods", "grasp-model",
               "--grasp-model", missing, "--out", str(tmp_path / "f")])  # fmt: skip
    assert rc == 2 and "no model there" in capsys.readouterr().err
    # Ray's options without its backend, and a local Ray of no CPUs
    assert main(["eval", *TINY, "--address", "auto", "--out", str(tmp_path / "g")]) == 2
    assert "need --backend ray" in capsys.readouterr().err
    rc = main(["eval", *TINY, "--backend", "ray", "--ray-workers", "0",
               "--out", str(tmp_path / "h")])  # fmt: skip
    assert rc == 2 and "--ray-workers 0" in capsys.readouterr().err


def _log_line(obj: str, d: int, method: str = "fixed") -> str:
    return json.dumps({"object_id": obj, "direction_index": d, "method": method}) + "\n"


def test_result_log_repairs_a_torn_last_line_and_says_so(tmp_path, capsys):
    log = tmp_path / "results.jsonl"
    good = _log_line("a", 0) + _log_line("a", 1)
    log.write_text(good + _log_line("a", 2)[:25])
    assert set(ResultLog(log).load()) == {("a", 0, "fixed"), ("a", 1, "fixed")}
    assert log.read_text() == good
    err = capsys.readouterr().err
    assert "torn last line" in err and "line 3" in err


def test_result_log_stops_at_a_corrupt_line_and_recomputes_only_when_asked(tmp_path, capsys):
    log = tmp_path / "results.jsonl"
    text = _log_line("a", 0) + "{garbled\n" + _log_line("a", 2)
    log.write_text(text)
    with pytest.raises(ConfigError, match=r"results.jsonl line 2 is not a valid record.*"
                       r"--recompute-corrupt"):  # fmt: skip
        ResultLog(log).load()
    assert log.read_text() == text  # nothing dropped
    done = ResultLog(log).load(recompute_corrupt=True)
    assert set(done) == {("a", 0, "fixed"), ("a", 2, "fixed")}
    assert log.read_text() == _log_line("a", 0) + _log_line("a", 2)
    assert (tmp_path / "results.jsonl.corrupt").read_text() == "{garbled\n"
    assert "set aside corrupt line(s) 2" in capsys.readouterr().err


def test_eval_cli_names_the_corrupt_line_and_exits_2(tmp_path, capsys):
    out = tmp_path / "report"
    out.mkdir()
    (out / "results.jsonl").write_text("not json\n" + _log_line("box_000", 0))
    rc = main(["eval", *TINY, "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and "line 1 is not a valid record" in err and "Traceback" not in err


def test_a_complete_but_garbled_last_line_is_corrupt_not_torn(tmp_path):
    log = tmp_path / "results.jsonl"
    log.write_text(_log_line("a", 0) + "{garbled\n")
    with pytest.raises(ConfigError, match="line 2 is not a valid record"):
        ResultLog(log).load()


def test_a_folder_of_the_earlier_trial_rules_is_refused(tmp_path):
    """Trials made before deterministic planning and the safety stop do not mix with new
    ones: such a folder is refused with a one-line error naming the fix."""
    config = ProtocolConfig(methods=("fixed",), directions=1, trials=2, n=16, workers=1)
    key = json.loads(json.dumps(config.resume_key()))
    del key["trial_rules"]  # what a folder of an earlier dexnoma holds
    (tmp_path / "config.json").write_text(json.dumps({"resume_key": key}))
    (tmp_path / "results.jsonl").write_text(_log_line("box_000", 0))
    with pytest.raises(ConfigError, match="trial_rules 1; now 3.*new --out"):
        run_protocol("procedural:1:100", tmp_path, config, compute=False)


def test_report_only_and_recompute_corrupt_together_are_refused(tmp_path, capsys):
    rc = main(["eval", *TINY, "--out", str(tmp_path), "--report-only", "--recompute-corrupt"])
    assert rc == 2 and "drop one" in capsys.readouterr().err


def test_how_the_trials_ended_counts_the_safety_stops_that_changed_a_verdict():
    from types import SimpleNamespace

    from dexnoma.eval.tables import failure_reasons

    trials = [
        {"reason": "ok"},
        {"reason": "collision", "push_reason": "ok"},  # the rule turned a success into a stop
        {"reason": "collision", "push_reason": "toppled"},
    ]
    record = {"method": "dexnoma", "trials": trials, "num_trials": 3, "error": None}
    counts = failure_reasons(SimpleNamespace(records=[record]))["dexnoma"]
    assert counts == {"ok": 1, "collision": 2, "collision, push ok": 1}
