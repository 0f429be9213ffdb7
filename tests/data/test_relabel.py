"""The relabelling campaign (``dexnoma dataset relabel``): successes and the failures near
them get robust labels; resumed equals uninterrupted; other worlds are refused."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from dexnoma.errors import ConfigError

PACKS = Path(__file__).resolve().parents[2] / "data" / "reference"


def test_targets_are_the_successes_and_the_failures_that_moved_the_object():
    from dexnoma.data.relabel import unit_targets

    arrays = {
        "success": np.array([True, False, False, False, True, False]),
        "reason": np.array(["ok", "off_target", "not_moved", "toppled", "ok", "rotated"]),
        "augmented": np.array([False, False, False, False, True, True]),
    }
    # the augmented failure (5) is not stored in a real unit, but would not be a target
    assert unit_targets(arrays).tolist() == [0, 1, 3, 4]


@pytest.mark.skipif(not (PACKS / "manifest.json").is_file(), reason="no reference packs")
def test_resumed_equals_uninterrupted_and_other_worlds_are_refused(menagerie_root, tmp_path):
    from dexnoma.data.relabel import read_relabel_manifest, read_relabel_pack, relabel
    from dexnoma.sim.robust_labels import WorldsConfig

    cfg = WorldsConfig(worlds=2)
    whole = relabel(PACKS, tmp_path / "whole", cfg, max_units=2, units_per_pack=1)
    relabel(PACKS, tmp_path / "parts", cfg, max_units=1, units_per_pack=1)
    again = relabel(PACKS, tmp_path / "parts", cfg, max_units=1, units_per_pack=1)
    assert whole["units"] == again["units"] == 2 and again["new_units"] == 1
    a, b = read_relabel_manifest(tmp_path / "whole"), read_relabel_manifest(tmp_path / "parts")
    assert [p["units"] for p in a["packs"]] == [p["units"] for p in b["packs"]]
    for pa, pb in zip(a["packs"], b["packs"], strict=True):
        xa, xb = (
            read_relabel_pack(tmp_path / "whole", pa),
            read_relabel_pack(tmp_path / "parts", pb),
        )
        assert xa.keys() == xb.keys()
        for k in xa:
            np.testing.assert_array_equal(xa[k], xb[k])
    x = read_relabel_pack(tmp_path / "whole", a["packs"][0])
    n = int(x["unit_offsets"][-1])
    assert x["world_success"].shape == (n, 2) and x["world_reason"].shape == (n, 2)
    np.testing.assert_allclose(x["p_success"], x["world_success"].mean(axis=1))
    ok = a["reasons"].index("ok")
    np.testing.assert_array_equal(x["world_success"], x["world_reason"] == ok)
    assert len(a["worlds"]["draws"]) == 2
    with pytest.raises(ConfigError, match="other worlds"):
        relabel(PACKS, tmp_path / "parts", WorldsConfig(worlds=3), max_units=1)
    json.dumps(a)  # the manifest is plain JSON


def test_relabel_without_packs_exits_2(tmp_path, capsys):
    from dexnoma.cli import main

    assert main(["dataset", "relabel", str(tmp_path), "--out", str(tmp_path / "o")]) == 2
    assert "packs folder" in capsys.readouterr().err
