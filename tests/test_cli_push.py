"""``dexnoma push``: the spatula pose end to end, the multi-step mode, bad input → exit 2."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh

from dexnoma.cli import main
from dexnoma.planning.trajectory import load_plan
from dexnoma.posefile import load_poses


@pytest.fixture(scope="module")
def cylinder_path(tmp_path_factory, menagerie_root):
    cyl = trimesh.creation.cylinder(radius=0.04, height=0.12, sections=48)
    cyl.apply_translation((0.0, 0.0, 0.06))
    path = tmp_path_factory.mktemp("push") / "cylinder.obj"
    cyl.export(path)
    return path


@pytest.fixture(scope="module")
def box_path(tmp_path_factory, menagerie_root):
    box = trimesh.creation.box((0.08, 0.08, 0.12))
    box.apply_translation((0.0, 0.0, 0.06))
    path = tmp_path_factory.mktemp("push") / "box.obj"
    box.export(path)
    return path


def _summary(capsys) -> dict:
    return json.loads(capsys.readouterr().out.strip().splitlines()[-1])


def test_push_fixed_pose_writes_plan_and_succeeds(box_path, tmp_path, capsys):
    out = tmp_path / "run"
    rc = main(
        [
            "push",
            str(box_path),
            "--direction",
            "0,1",
            "--method",
            "fixed",
            "--out",
            str(out),
            "--json",
        ]
    )
    assert rc == 0
    s = _summary(capsys)
    assert s["success"] is True and s["num_candidates"] == 1 and s["num_feasible"] == 1
    traj, meta = load_plan(out / "plan.json")
    assert traj.arm.shape[1] == 7 and traj.hand.shape[1] == 16
    assert meta["direction_world"] == [0.0, 1.0, 0.0] and meta["execution"]["success"]
    assert len(meta["arm_joints"]) == 7
    cands = load_poses(out / "candidates.npz")
    assert cands.labels["feasible"].tolist() == [True]
    for name in ("config.json", "summary.json", "chosen.png"):
        assert (out / name).stat().st_size > 0


def test_push_under_the_reality_gap_plans_on_the_perceived_mesh(box_path, tmp_path, capsys):
    out = tmp_path / "gap"
    args = ["push", str(box_path), "--method", "fixed", "--direction", "0,1", "--json"]
    assert main([*args, "--reality", "gap", "--seed", "3", "--out", str(out)]) == 0
    s = _summary(capsys)
    config = json.loads((out / "config.json").read_text())
    assert config["reality"]["mode"] == "gap"
    draw = config["reality_draw"]
    assert 0.6 <= draw["physics"]["friction_object"] <= 1.4 and 0.5 <= draw["physics"]["mass"] <= 2
    assert 0 < abs(draw["placement"]["x"]) <= 0.01 and abs(draw["placement"]["y"]) <= 0.01
    # the spatula pose is built from the perceived mesh: another pose than on the true one
    nominal = tmp_path / "nominal"
    assert main([*args, "--out", str(nominal)]) == 0
    capsys.readouterr()
    pose_gap = load_poses(out / "candidates.npz").poses
    pose_nominal = load_poses(nominal / "candidates.npz").poses
    assert not np.allclose(pose_gap, pose_nominal)
    assert s["num_feasible"] == 1 and s["reason"] in ("ok", "off_target", "rotated", "toppled",
                                                      "not_moved")  # fmt: skip
    assert json.loads((nominal / "config.json").read_text())["reality"]["mode"] == "nominal"


def test_push_is_closed_loop_by_default_and_says_what_the_tracker_saw(box_path, tmp_path, capsys):
    out = tmp_path / "closed"
    args = ["push", str(box_path), "--method", "fixed", "--direction", "1,0", "--json"]
    assert main([*args, "--reality", "gap", "--seed", "1", "--out", str(out)]) == 0
    s = _summary(capsys)
    assert s["closed_loop"] is True and 1 <= s["num_pushes"] <= 3
    assert s["end"] in ("reached", "max_pushes", "toppled", "rotated", "no_feasible_pose")
    assert s["success"] == (s["reason"] == "ok")
    assert s["pushes"][0]["stop"] in ("reached", "max_travel", "tilt", "lost", "stalled", "ik")
    assert abs(s["tracked_distance_to_target"] - s["distance_to_target"]) < 0.02
    _, meta = load_plan(out / "plan.json")
    stream = meta["closed_loop"]["pose_stream"]
    assert stream["rate_hz"] == 30.0 and stream["latency_s"] == 0.05
    assert meta["closed_loop"]["parameters"]["control_hz"] == 10.0
    config = json.loads((out / "config.json").read_text())
    assert config["closed_loop"] is True and config["episode"]["max_pushes"] == 3
    assert config["loop"]["tracker"]["rate_hz"] == 30.0


def test_open_loop_push_is_the_papers_single_push(box_path, tmp_path, capsys):
    out = tmp_path / "open"
    args = ["push", str(box_path), "--method", "fixed", "--direction", "1,0", "--json"]
    assert main([*args, "--open-loop", "--out", str(out)]) == 0
    s = _summary(capsys)
    assert "closed_loop" not in s and s["success"] is True
    _, meta = load_plan(out / "plan.json")
    assert "closed_loop" not in meta and meta["execution"]["loop"] is None
    assert json.loads((out / "config.json").read_text())["closed_loop"] is False


def test_push_with_the_probability_ranking_rescores_the_nominal_best(box_path, tmp_path, capsys):
    out = tmp_path / "prob"
    args = ["push", str(box_path), "--method", "dexnoma-prob", "--n", "8", "--direction", "1,0"]
    assert main([*args, "--open-loop", "--json", "--out", str(out)]) == 0
    s = _summary(capsys)
    robust = s["robust"]
    assert robust["worlds"] == 16 and 1 <= len(robust["shortlist"]) <= min(8, s["num_feasible"])
    assert robust["rollouts"] == 16 * len(robust["shortlist"])
    assert s["chosen"] in robust["shortlist"] and robust["chosen"]["n"] == 16
    assert robust["heldout"]["n"] == 8  # the prediction's own worlds
    # the chosen plan has the best score of the shortlist: its bound less its topples
    from dexnoma.ranking.robust import ProbRankConfig, wilson_lower

    z = ProbRankConfig().z
    scores = [
        wilson_lower(k, 16, z) - 0.5 * t / 16
        for k, t in zip(robust["shortlist_successes"], robust["shortlist_topples"], strict=True)
    ]
    assert robust["chosen"]["score"] == pytest.approx(max(scores), abs=1e-4)
    ranker = json.loads((out / "config.json").read_text())["ranker"]
    assert ranker["prob"]["top_k"] == 8 and ranker["prior"]["physics"]["mass"] == [0.5, 2.0]


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--reality", "gap", "--goal", "0.1,0", "--open-loop"], "closed loop"),
        (["--direction", "1,0,1"], "table plane"),
        (["--position", "0.5,0"], "workspace"),
        (["--method", "magic"], "unknown method"),
        (["--max-pushes", "0"], "--max-pushes"),
        (["--time-budget", "-1"], "--time-budget"),
        (["--goal", "0,0", "--obstacle", "0,0"], "inside an obstacle"),
    ],
)
def test_push_bad_input_exits_2(box_path, tmp_path, capsys, extra, message):
    rc = main(["push", str(box_path), "--method", "fixed", "--out", str(tmp_path / "x"), *extra])
    assert rc == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]
