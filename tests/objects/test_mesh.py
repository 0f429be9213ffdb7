"""Loading, validation, units and repair of meshes (dexnoma.objects.mesh)."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest
import trimesh

from dexnoma.errors import ConfigError, MeshError, UnitsError
from dexnoma.objects.mesh import (
    check_units,
    component_summary,
    load_mesh,
    load_mesh_with_report,
    prepare_mesh,
    read_mesh,
    repair_mesh,
    suggest_scale,
)

TETRA_OBJ = "v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nv 0 0 0.1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n"


def write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def box_file(tmp_path: Path, extents=(0.1, 0.06, 0.04), name: str = "box.obj") -> Path:
    path = tmp_path / name
    trimesh.creation.box(extents=extents).export(path)
    return path


@pytest.mark.parametrize("suffix", [".obj", ".stl", ".ply", ".off", ".glb"])
def test_each_format_loads_as_one_watertight_mesh(tmp_path: Path, suffix: str) -> None:
    path = tmp_path / f"box{suffix}"
    trimesh.creation.box(extents=(0.1, 0.06, 0.04)).export(path)
    mesh = load_mesh(path)
    assert isinstance(mesh, trimesh.Trimesh)
    assert mesh.is_watertight
    np.testing.assert_allclose(sorted(mesh.extents), [0.04, 0.06, 0.1], atol=1e-6)
    assert mesh.volume == pytest.approx(0.1 * 0.06 * 0.04, rel=1e-5)


def test_glb_scene_is_concatenated_with_its_transforms(tmp_path: Path) -> None:
    scene = trimesh.Scene()
    scene.add_geometry(trimesh.creation.box(extents=(0.05, 0.05, 0.05)), node_name="a")
    scene.add_geometry(
        trimesh.creation.box(extents=(0.05, 0.05, 0.05)),
        node_name="b",
        transform=trimesh.transformations.translation_matrix([0.2, 0.0, 0.0]),
    )
    path = tmp_path / "scene.glb"
    scene.export(path)
    mesh = load_mesh(path)
    assert mesh.extents[0] == pytest.approx(0.25, abs=1e-6)
    assert [c["num_faces"] for c in component_summary(mesh)] == [12, 12]


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(MeshError, match="mesh file not found.*check the path"):
        read_mesh(tmp_path / "nope.obj")


def test_empty_file(tmp_path: Path) -> None:
    with pytest.raises(MeshError, match="mesh file is empty.*re-export"):
        read_mesh(write(tmp_path / "empty.obj", ""))


@pytest.mark.parametrize("name", ["notes.obj", "notes.stl", "notes.off"])
def test_text_file_with_a_mesh_suffix(tmp_path: Path, name: str) -> None:
    with pytest.raises(MeshError) as info:
        read_mesh(write(tmp_path / name, "just some notes\nnot a mesh\n"))
    message = str(info.value)
    assert "\n" not in message and name in message
    assert "no triangles" in message or "could not read" in message


def test_unsupported_suffix_names_the_valid_ones(tmp_path: Path) -> None:
    with pytest.raises(MeshError, match=r"unsupported mesh format '\.txt'.*\.obj, \.stl"):
        read_mesh(write(tmp_path / "notes.txt", "hello"))


def test_folder_is_not_a_mesh(tmp_path: Path) -> None:
    with pytest.raises(MeshError, match="is a folder"):
        read_mesh(tmp_path)


@pytest.mark.parametrize("bad", ["nan", "inf", "-inf"])
def test_non_finite_vertices(tmp_path: Path, bad: str) -> None:
    text = TETRA_OBJ.replace("v 0.1 0 0", f"v {bad} 0 0")
    with pytest.raises(MeshError, match="1 vertex with NaN/inf coordinates"):
        read_mesh(write(tmp_path / "nan.obj", text))


def test_in_memory_non_finite_vertices_rejected() -> None:
    mesh = trimesh.creation.box(extents=(0.1, 0.1, 0.1))
    v = mesh.vertices.copy()
    v[[0, 3], 1] = np.nan
    bad = trimesh.Trimesh(v, mesh.faces, process=False)
    with pytest.raises(MeshError, match="2 vertices with NaN/inf"):
        prepare_mesh(bad)


def test_millimetres_refused_with_the_scale_to_pass(tmp_path: Path) -> None:
    path = box_file(tmp_path, extents=(152.3, 80.0, 40.0), name="mm.stl")
    with pytest.raises(UnitsError) as info:
        load_mesh(path)
    message = str(info.value)
    assert "152.3 (m?) looks like millimetres" in message
    assert "--scale 0.001" in message and "\n" not in message


def test_scale_applies_before_the_unit_check(tmp_path: Path) -> None:
    mesh = load_mesh(box_file(tmp_path, extents=(152.3, 80.0, 40.0), name="mm.stl"), scale=0.001)
    assert float(np.max(mesh.extents)) == pytest.approx(0.1523)


@pytest.mark.parametrize(
    ("extent", "unit", "factor"),
    [(152.3, "millimetres", 0.001), (900.0, "millimetres", 0.001), (4.0, "centimetres", 0.01)],
)
def test_suggest_scale(extent: float, unit: str, factor: float) -> None:
    assert suggest_scale(extent) == (unit, factor)


def test_too_small_suggests_a_power_of_ten() -> None:
    tiny = trimesh.creation.box(extents=(0.002, 0.001, 0.001))
    with pytest.raises(UnitsError, match=r"--scale 100\b"):
        check_units(tiny)


def test_bad_scale_value_is_a_config_error(tmp_path: Path) -> None:
    for scale in (0.0, -1.0, float("nan")):
        with pytest.raises(ConfigError, match="scale must be a positive finite number"):
            load_mesh(box_file(tmp_path), scale=scale)


def test_flat_mesh_has_zero_volume(tmp_path: Path) -> None:
    quad = "v 0 0 0\nv 0.1 0 0\nv 0.1 0.1 0\nv 0 0.1 0\nf 1 2 3\nf 1 3 4\n"
    with pytest.raises(MeshError, match="zero volume.*closed solid"):
        load_mesh(write(tmp_path / "flat.obj", quad))


def test_all_degenerate_faces(tmp_path: Path) -> None:
    line = "v 0 0 0\nv 0.05 0 0\nv 0.1 0 0\nf 1 2 3\nf 1 3 2\n"
    with pytest.raises(MeshError, match="degenerate"):
        load_mesh(write(tmp_path / "line.obj", line))


def test_triangle_soup_is_merged_into_a_closed_mesh() -> None:
    box = trimesh.creation.box(extents=(0.1, 0.1, 0.1))
    soup = trimesh.Trimesh(
        box.vertices[box.faces].reshape(-1, 3), np.arange(36).reshape(-1, 3), process=False
    )
    repaired, report = repair_mesh(soup)
    assert not report.watertight_before and report.watertight
    assert report.merged_vertices == 36 - 8
    assert repaired.volume == pytest.approx(1e-3)


def test_duplicate_and_degenerate_faces_removed_and_hole_filled() -> None:
    box = trimesh.creation.box(extents=(0.1, 0.1, 0.1))
    faces = np.vstack([box.faces[1:], box.faces[3:4], [[0, 0, 1]]])  # hole, duplicate, degenerate
    mesh = trimesh.Trimesh(box.vertices, faces, process=False)
    repaired, report = repair_mesh(mesh)
    assert report.removed_duplicate_faces == 1
    assert report.removed_degenerate_faces == 1
    assert report.holes_filled and report.watertight
    assert repaired.volume == pytest.approx(1e-3)


def test_inverted_winding_is_fixed() -> None:
    box = trimesh.creation.box(extents=(0.1, 0.1, 0.1))
    inverted = trimesh.Trimesh(box.vertices, box.faces[:, ::-1], process=False)
    assert inverted.volume < 0
    repaired, _ = repair_mesh(inverted)
    assert repaired.volume == pytest.approx(1e-3)


def test_components_reported_largest_first() -> None:
    big = trimesh.creation.icosphere(subdivisions=2, radius=0.05)
    small = trimesh.creation.box(extents=(0.02, 0.02, 0.02))
    small.apply_translation([0.2, 0.0, 0.0])
    mesh, _ = prepare_mesh(trimesh.util.concatenate([small, big]))
    rows = component_summary(mesh)
    assert [r["num_faces"] for r in rows] == [320, 12]
    assert all(r["watertight"] for r in rows)
    assert rows[1]["volume"] == pytest.approx(8e-6)


def _manifest_files(root: Path, group: str, k: int) -> list[Path]:
    with open(root / "MANIFEST.csv", newline="") as fh:
        rows = [r for r in csv.DictReader(fh) if r["group"] == group]
    return [root / r["file"] for r in rows[:k]]


def test_real_scans_load_in_metres(shared_objects: Path) -> None:
    for path in _manifest_files(shared_objects, "kit", 3) + _manifest_files(
        shared_objects, "contactdb", 3
    ):
        mesh, report = load_mesh_with_report(path)
        assert 0.01 <= float(np.max(mesh.extents)) <= 1.0
        assert report is not None and report.watertight
        assert mesh.volume > 0
