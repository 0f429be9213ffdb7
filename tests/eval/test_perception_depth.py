"""``dexnoma eval --perception depth``: the planning world is the camera's reconstruction,
planned where the camera sees the object; the trials stand around the true placement."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dexnoma.errors import ConfigError


@pytest.fixture(scope="module")
def depth_run(menagerie_root, tmp_path_factory):
    from dexnoma.data.units import list_objects
    from dexnoma.eval.cells import ObjectRun, SharedResources
    from dexnoma.eval.config import ProtocolConfig, direction_vectors
    from dexnoma.eval.protocol import _preflight

    config = ProtocolConfig(
        methods=("dexnoma", "noranking"), directions=1, trials=2, n=8, frames=False,
        metrics=False, perception="depth",
    )  # fmt: skip
    out = tmp_path_factory.mktemp("depth")
    (entry,) = list_objects("procedural:1:7", out, seed=0)
    shared = SharedResources()
    _preflight(config, shared)
    run = ObjectRun(entry, config, shared, config.methods, out)
    u_world = direction_vectors(1)[0]
    return run, [run.cell(0, u_world, m) for m in config.methods]


def test_depth_perception_plans_on_the_reconstruction_where_the_camera_sees_it(depth_run):
    from dexnoma.eval.config import rank_worlds, trial_placements

    run, (ranked, random) = depth_run
    for record in (ranked, random):
        assert record["perception"] == "depth" and record["error"] is None
        assert record["num_candidates"] == 8 and record["num_feasible"] >= 1
    cam = ranked["camera"]
    assert cam["seen_points"] > 200 and 0 < cam["offset_mm"] < 25
    assert set(cam["seconds"]) >= {"render", "noise", "segment", "reconstruct"}
    # the planner's object is where the camera put it, not the truth
    assert (run.nominal.x, run.nominal.y) != (0.0, 0.0)
    assert math.hypot(run.nominal.x, run.nominal.y) * 1e3 == pytest.approx(
        cam["offset_mm"], abs=1e-3
    )
    # the model conditions on the seen points (a partial view), the planner on the hull
    assert run.ctx.cloud() is run.seen_cloud and run.seen_cloud.shape == (4096, 3)
    assert run.seen.is_watertight and abs(run.seen.bounds[0, 2]) < 1e-6
    # the rankers' worlds are centred where the camera saw it; the trials around the truth
    worlds = rank_worlds(run.config, run.entry.object_id, 0, 200, run._centre())
    centre = np.mean([[w.placement.x, w.placement.y] for w in worlds], axis=0)
    np.testing.assert_allclose(centre, [run.nominal.x, run.nominal.y], atol=2e-3)
    placements = trial_placements(run.config, run.entry.object_id, 0)
    assert [t["placement"]["x"] for t in ranked["trials"]] == pytest.approx(
        [p.x for p in placements], abs=1e-5
    )


def test_depth_perception_refuses_what_it_cannot_do():
    from dexnoma.eval.config import ProtocolConfig
    from dexnoma.sim.reality import RealityGap

    with pytest.raises(ConfigError, match="part of the gap"):
        ProtocolConfig(perception="depth", reality=RealityGap("nominal")).validate()
    with pytest.raises(ConfigError, match="open-loop rows only"):
        ProtocolConfig(methods=("dexnoma", "dexnoma-closed"), perception="depth").validate()
    with pytest.raises(ConfigError, match="mesh or depth"):
        ProtocolConfig(perception="lidar").validate()
