"""Procedural object families and object sets (dexnoma.objects.procedural / make)."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
import trimesh

from dexnoma import __version__
from dexnoma.errors import ConfigError
from dexnoma.objects.category import categorize
from dexnoma.objects.families import FAMILY_NAMES
from dexnoma.objects.make import ProceduralConfig, make_objects, object_seed
from dexnoma.objects.normalize import rests_stably
from dexnoma.objects.procedural import FAMILIES, make_object

SEEDS = (0, 1, 7)


def test_registry_matches_the_light_name_list() -> None:
    assert tuple(FAMILIES) == FAMILY_NAMES
    assert len(FAMILY_NAMES) == 12


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("family", FAMILY_NAMES)
def test_family_is_a_valid_object(family: str, seed: int) -> None:
    mesh = make_object(family, np.random.default_rng(seed))
    assert mesh.is_watertight and mesh.is_winding_consistent
    assert mesh.volume > 0
    assert mesh.body_count == 1
    largest = float(np.max(mesh.extents))
    assert 0.03 - 1e-9 <= largest <= 0.30 + 1e-9
    lo, hi = mesh.bounds
    assert lo[2] == 0.0
    np.testing.assert_allclose((lo[:2] + hi[:2]) / 2, 0.0, atol=1e-9)
    assert rests_stably(mesh)


@pytest.mark.parametrize("family", FAMILY_NAMES)
def test_family_is_deterministic_by_seed(family: str) -> None:
    a = make_object(family, np.random.default_rng(3))
    b = make_object(family, np.random.default_rng(3))
    c = make_object(family, np.random.default_rng(4))
    np.testing.assert_array_equal(a.vertices, b.vertices)
    np.testing.assert_array_equal(a.faces, b.faces)
    assert a.vertices.shape != c.vertices.shape or not np.allclose(a.vertices, c.vertices)


def test_families_do_not_touch_the_global_rng() -> None:
    # the legacy global state is what must stay untouched, hence the legacy calls
    np.random.seed(123)  # noqa: NPY002
    expected = np.random.random()  # noqa: NPY002
    np.random.seed(123)  # noqa: NPY002
    for family in ("composite", "convex_hull", "vase"):
        make_object(family, np.random.default_rng(0))
    assert np.random.random() == expected  # noqa: NPY002


def test_extent_range_is_respected() -> None:
    for seed in range(5):
        mesh = make_object("box", np.random.default_rng(seed), min_extent=0.1, max_extent=0.12)
        assert 0.1 - 1e-9 <= float(np.max(mesh.extents)) <= 0.12 + 1e-9
    fixed = make_object("cylinder", np.random.default_rng(0), min_extent=0.08, max_extent=0.08)
    assert float(np.max(fixed.extents)) == pytest.approx(0.08)


def test_all_three_kinds_are_covered() -> None:
    kinds = Counter(
        categorize(make_object(f, np.random.default_rng(s)).extents)
        for f in ("box", "cylinder", "bottle", "l_shape")
        for s in range(6)
    )
    assert set(kinds) == {"flat", "volumetric", "tall"}
    assert all(
        categorize(make_object("bottle", np.random.default_rng(s)).extents) == "tall"
        for s in range(4)
    )


def test_unknown_family_and_bad_extents() -> None:
    with pytest.raises(ConfigError, match="unknown object family 'teapot'"):
        make_object("teapot", np.random.default_rng(0))
    with pytest.raises(ConfigError, match="min_extent"):
        make_object("box", np.random.default_rng(0), min_extent=0.2, max_extent=0.1)


def test_config_validation() -> None:
    with pytest.raises(ConfigError, match="--n must be >= 1"):
        ProceduralConfig(n=0)
    with pytest.raises(ConfigError, match="unknown object families teapot"):
        ProceduralConfig(families=("box", "teapot"))
    with pytest.raises(ConfigError, match="min_extent"):
        ProceduralConfig(min_extent=0.001)


def test_make_objects_writes_meshes_manifest_and_config(tmp_path: Path) -> None:
    config = ProceduralConfig(n=5, seed=11, families=("box", "l_shape", "cone"))
    entries = make_objects(config, tmp_path / "set")
    out = tmp_path / "set"
    names = [e["name"] for e in entries]
    assert names == ["box_000", "l_shape_001", "cone_002", "box_003", "l_shape_004"]
    assert sorted(p.name for p in out.iterdir()) == sorted(
        [f"{n}.obj" for n in names] + ["manifest.json", "config.json"]
    )
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["objects"] == entries
    saved = json.loads((out / "config.json").read_text())
    assert saved["dexnoma_version"] == __version__
    assert saved["config"] == {
        "n": 5,
        "seed": 11,
        "families": ["box", "l_shape", "cone"],
        "min_extent": 0.03,
        "max_extent": 0.3,
    }
    for e in entries:
        mesh = trimesh.load(out / e["file"], force="mesh")
        assert mesh.is_watertight
        np.testing.assert_allclose(mesh.extents, e["extents"], atol=1e-6)
        assert mesh.volume == pytest.approx(e["volume"], rel=1e-5)
        assert e["category"] == categorize(mesh.extents)
        # the recorded seed reproduces the object
        again = make_object(e["family"], np.random.default_rng(e["seed"]))
        np.testing.assert_allclose(again.extents, e["extents"], atol=1e-6)
        assert e["seed"] == object_seed(11, e["index"])
    assert not list(out.glob("*.tmp"))


def test_make_objects_is_reproducible(tmp_path: Path) -> None:
    config = ProceduralConfig(n=3, seed=2, families=("vase", "composite", "superellipsoid"))
    make_objects(config, tmp_path / "a")
    make_objects(config, tmp_path / "b")
    for name in ("vase_000.obj", "composite_001.obj", "superellipsoid_002.obj", "manifest.json"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()
