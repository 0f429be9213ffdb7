"""``dexnoma eval --backend ray``: each object's cells run as a Ray task, and the records
equal a local run's, less wall-clock timings (planning is seeded per query)."""

from __future__ import annotations

import json

import pytest

from dexnoma.errors import ConfigError
from dexnoma.eval.protocol import ProtocolConfig, run_protocol

pytest.importorskip("ray")

OBJECTS = "procedural:2:100"
TIMING_KEYS = ("seconds", "sampling_seconds", "sampling_seconds_per_pose", "path")


def _config() -> ProtocolConfig:
    return ProtocolConfig(
        methods=("fixed", "dexnoma"), directions=1, trials=2, n=16, frames=False, metrics=False
    )


def _canonical(record: dict) -> str:
    return json.dumps({k: v for k, v in record.items() if k not in TIMING_KEYS}, sort_keys=True)


def test_a_ray_eval_on_two_workers_gives_the_records_of_a_local_run(menagerie_root, tmp_path):
    local = run_protocol(OBJECTS, tmp_path / "local", _config())
    ray_run = run_protocol(OBJECTS, tmp_path / "ray", _config(), backend="ray", ray_workers=2)
    assert ray_run.new_cells == len(local.records) == 4  # 2 objects × 1 direction × 2 methods
    # the same cells in the same order (objects in the run's order, whatever finished first)
    assert [r["object_id"] for r in ray_run.records] == [r["object_id"] for r in local.records]
    for a, b in zip(local.records, ray_run.records, strict=True):
        assert _canonical(a) == _canonical(b), (a["object_id"], a["method"])
    assert any(r["num_feasible"] > 0 for r in local.records)
    # the Ray run's folder resumes like a local one: nothing left to run
    again = run_protocol(OBJECTS, tmp_path / "ray", _config())
    assert again.new_cells == 0
    assert [_canonical(r) for r in again.records] == [_canonical(r) for r in ray_run.records]


def test_an_unknown_backend_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match="unknown backend"):
        run_protocol(OBJECTS, tmp_path, _config(), backend="dask")
