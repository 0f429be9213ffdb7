"""Same command, same answer: an eval cell's records do not depend on the machine's load,
on the order its methods ran in, or on what was planned before; planning is seeded per
query and bounded by work."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import numpy as np
import pytest

from dexnoma.eval.protocol import ProtocolConfig, run_protocol

OBJECTS = "procedural:1:100"
# wall-clock figures, and the object file's path in the run's own folder: the only parts
# of a record that may differ between two runs
TIMING_KEYS = ("seconds", "sampling_seconds", "sampling_seconds_per_pose", "path")


def _config(methods: tuple[str, ...]) -> ProtocolConfig:
    return ProtocolConfig(
        methods=methods, directions=1, trials=2, n=16, workers=1, frames=False, metrics=False
    )


def _canonical(record: dict) -> str:
    """The record as bytes, less its wall-clock timings and its object's path."""
    return json.dumps({k: v for k, v in record.items() if k not in TIMING_KEYS}, sort_keys=True)


def _by_method(result) -> dict[str, dict]:
    return {r["method"]: r for r in result.records}


class _BusyCore:
    """A process spinning on one core for the duration of the block."""

    def __enter__(self):
        code = "import time\nt = time.time()\nwhile time.time() - t < 600: pass\n"
        self.proc = subprocess.Popen([sys.executable, "-c", code])
        time.sleep(0.2)
        return self

    def __exit__(self, *exc):
        self.proc.kill()
        self.proc.wait()


@pytest.fixture(scope="module")
def fresh(menagerie_root, tmp_path_factory):
    """One run of ``fixed`` and ``dexnoma`` (16 samples planned with OMPL) under the gap."""
    out = tmp_path_factory.mktemp("fresh")
    return run_protocol(OBJECTS, out, _config(("fixed", "dexnoma")))


def test_a_cell_run_again_with_the_other_core_busy_gives_byte_identical_records(fresh, tmp_path):
    with _BusyCore():
        again = run_protocol(OBJECTS, tmp_path, _config(("fixed", "dexnoma")))
    a, b = _by_method(fresh), _by_method(again)
    assert a.keys() == b.keys() == {"fixed", "dexnoma"}
    for m in a:
        assert _canonical(a[m]) == _canonical(b[m]), m
    # the run planned something real: feasible candidates, no query near its time cap
    assert a["dexnoma"]["num_feasible"] >= 1 and a["dexnoma"]["num_time_capped"] == 0


def test_a_method_added_on_resume_gets_the_plans_of_a_fresh_run(fresh, tmp_path):
    first = run_protocol(OBJECTS, tmp_path, _config(("fixed",)))
    assert [r["method"] for r in first.records] == ["fixed"]
    resumed = run_protocol(OBJECTS, tmp_path, _config(("fixed", "dexnoma")))
    assert resumed.new_cells == 1
    a, b = _by_method(fresh)["dexnoma"], _by_method(resumed)["dexnoma"]
    assert a["plans_digest"] == b["plans_digest"]
    assert _canonical(a) == _canonical(b)


def test_a_query_plans_the_same_whatever_was_planned_before(menagerie_root):
    """The planner's OMPL streams are the query's own: planning B after A, or B alone,
    gives B the same path; another seed gives another path. (The straight approach is
    turned off so that every approach is an OMPL search.)"""
    import trimesh

    from dexnoma.baselines.fixed import spatula_pose
    from dexnoma.hand import load_hand
    from dexnoma.planning.motion import MotionConfig
    from dexnoma.planning.plan import CandidatePlanner, PlanConfig
    from dexnoma.planning.world import ObjectPlacement

    box = trimesh.creation.box((0.08, 0.08, 0.12))
    box.apply_translation((0.0, 0.0, 0.06))
    hand, points = load_hand("allegro"), np.asarray(box.sample(2000, seed=0))
    search_only = PlanConfig(motion=MotionConfig(straight_first=False))
    planner = CandidatePlanner(box, [box], ObjectPlacement(), config=search_only)
    u_b, u_a = np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])
    pose = spatula_pose(hand, points, u_b)
    alone = planner.plan(pose, u_b, seed=5)
    between = planner.plan(spatula_pose(hand, points, u_a), u_a, seed=5)
    after = planner.plan(pose, u_b, seed=5)
    other = planner.plan(pose, u_b, seed=6)
    assert between.search_checks > 0  # it drew from OMPL's generators too
    assert alone.feasible and after.feasible and other.feasible
    assert np.array_equal(alone.approach, after.approach)
    assert alone.search_checks == after.search_checks > 0
    assert other.search_checks != alone.search_checks  # another stream, another search


def test_the_multistep_example_is_the_same_every_run_and_reaches_its_goal(menagerie_root, tmp_path):
    """Twice, in fresh processes (one with the other core busy): the same path, the same
    pushes and object positions, and the object within the goal tolerance (the README's
    multi-step example, closed loop, ``fixed`` pose, on an 8 × 8 × 12 cm box)."""
    import trimesh

    box = trimesh.creation.box((0.08, 0.08, 0.12))
    box.apply_translation((0.0, 0.0, 0.06))
    mesh = tmp_path / "box.obj"
    box.export(mesh)
    argv = [
        "push", str(mesh), "--method", "fixed", "--position=-0.2,-0.1", "--goal", "0.2,-0.1",
        "--obstacle", "0,-0.2", "--obstacle-radius", "0.1", "--json",
    ]  # fmt: skip
    code = "import sys; from dexnoma.cli import main; sys.exit(main(sys.argv[1:]))"
    summaries = []
    for k in range(2):
        cmd = [sys.executable, "-c", code, *argv, "--out", str(tmp_path / f"run{k}")]
        if k:
            with _BusyCore():
                proc = subprocess.run(cmd, capture_output=True, text=True, env=os.environ.copy())
        else:
            proc = subprocess.run(cmd, capture_output=True, text=True, env=os.environ.copy())
        assert proc.returncode == 0, proc.stderr[-2000:]
        summaries.append(json.loads(proc.stdout.strip().splitlines()[-1]))
    a, b = summaries
    assert a["success"] is True and a["reason"] == "ok" and a["num_pushes"] >= 2
    assert a["final_distance_to_goal"] <= 0.05
    assert (tmp_path / "run0" / "plan_00.json").exists()
    path = np.array(a["path"])
    # closed loop (the default): the path starts where the tracker sees the object
    assert np.allclose(path[0], [-0.2, -0.1], atol=0.005)
    assert np.allclose(path[-1], [0.2, -0.1])
    for key in ("path", "object_positions", "final_distance_to_goal", "num_pushes"):
        assert a[key] == b[key], key
    strip = [{k: v for k, v in p.items() if k != "seconds"} for p in a["pushes"]]
    assert strip == [{k: v for k, v in p.items() if k != "seconds"} for p in b["pushes"]]
