"""Object frame, stable poses and the flat / volumetric / tall rule."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest
import trimesh

from dexnoma.errors import ConfigError, MeshError
from dexnoma.objects.category import categorize
from dexnoma.objects.mesh import load_mesh
from dexnoma.objects.normalize import (
    normalize_mesh,
    num_stable_poses,
    rests_stably,
    stable_poses,
)


def _tumbled(mesh: trimesh.Trimesh, seed: int = 0) -> trimesh.Trimesh:
    """``mesh`` rotated and moved arbitrarily."""
    rng = np.random.default_rng(seed)
    T = trimesh.transformations.random_rotation_matrix(rng.random(3))
    T[:3, 3] = rng.uniform(-1.0, 1.0, size=3)
    out = mesh.copy()
    out.apply_transform(T)
    return out


def _assert_object_frame(mesh: trimesh.Trimesh) -> None:
    lo, hi = mesh.bounds
    assert lo[2] == 0.0
    np.testing.assert_allclose((lo[:2] + hi[:2]) / 2, 0.0, atol=1e-12)
    assert rests_stably(mesh)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_box_rests_on_its_largest_face(seed: int) -> None:
    box = trimesh.creation.box(extents=(0.05, 0.2, 0.1))
    n = normalize_mesh(_tumbled(box, seed))
    _assert_object_frame(n.mesh)
    # largest face down: height is the smallest extent, long side along x
    np.testing.assert_allclose(n.mesh.extents, [0.2, 0.1, 0.05], atol=1e-9)
    assert n.pose_probability == pytest.approx(max(stable_poses(box)[1]))


def test_transform_maps_the_input_to_the_object_frame() -> None:
    mesh = _tumbled(trimesh.creation.cone(radius=0.04, height=0.1, sections=32), seed=3)
    n = normalize_mesh(mesh)
    T = n.T_obj_input
    assert T.shape == (4, 4)
    np.testing.assert_allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-9)
    np.testing.assert_allclose(
        trimesh.transform_points(mesh.vertices, T), n.mesh.vertices, atol=1e-12
    )
    back = trimesh.transform_points(n.mesh.vertices, np.linalg.inv(T))
    np.testing.assert_allclose(back, mesh.vertices, atol=1e-12)


def test_tall_cylinder_lies_down_and_can_stand_on_request() -> None:
    # most probable pose of a 3:1 cylinder: a side facet (each ~3 % vs 2 % per cap)
    cyl = trimesh.creation.cylinder(radius=0.03, height=0.18, sections=32)
    lying = normalize_mesh(_tumbled(cyl))
    _assert_object_frame(lying.mesh)
    assert lying.mesh.extents[0] == pytest.approx(0.18)
    assert lying.mesh.extents[2] < 0.061
    assert categorize(lying.mesh.extents) == "flat"
    standing = normalize_mesh(cyl, pose="keep")
    _assert_object_frame(standing.mesh)
    assert standing.pose_probability is None
    assert categorize(standing.mesh.extents) == "tall"


def test_flat_bottomed_bottle_shape_stands_in_its_most_stable_pose() -> None:
    cone = trimesh.creation.cone(radius=0.05, height=0.1, sections=48)
    n = normalize_mesh(_tumbled(cone, seed=5))
    assert n.mesh.extents[2] == pytest.approx(0.1, abs=1e-9)  # on its base, tip up


@pytest.mark.parametrize("case", ["cone_on_tip", "box_on_edge"])
def test_keep_refuses_an_unstable_orientation(case: str) -> None:
    if case == "cone_on_tip":
        mesh = trimesh.creation.cone(radius=0.05, height=0.1, sections=48)
        mesh.apply_transform(trimesh.transformations.rotation_matrix(np.pi, [1, 0, 0]))
    else:
        mesh = trimesh.creation.box(extents=(0.1, 0.1, 0.1))
        mesh.apply_transform(trimesh.transformations.rotation_matrix(0.5, [1, 0, 0]))
    with pytest.raises(MeshError, match="does not rest stably"):
        normalize_mesh(mesh, pose="keep")


def test_pose_index_selects_a_less_probable_pose() -> None:
    box = trimesh.creation.box(extents=(0.05, 0.2, 0.1))
    n = normalize_mesh(box, pose=4)  # the least probable pair: on a 0.05 x 0.1 end
    _assert_object_frame(n.mesh)
    assert n.mesh.extents[2] == pytest.approx(0.2)
    with pytest.raises(ConfigError, match="out of range"):
        normalize_mesh(box, pose=6)
    with pytest.raises(ConfigError, match="pose must be"):
        normalize_mesh(box, pose="upright")  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("mesh", "expected"),
    [
        (trimesh.creation.box(extents=(0.1, 0.07, 0.04)), 6),
        (trimesh.creation.cylinder(radius=0.03, height=0.1, sections=48), 3),
        (trimesh.creation.icosphere(subdivisions=2, radius=0.05), 1),
        (trimesh.creation.cone(radius=0.05, height=0.1, sections=48), 2),
        (trimesh.creation.capsule(height=0.1, radius=0.03), 1),
    ],
    ids=["box", "cylinder", "sphere", "cone", "capsule"],
)
def test_num_stable_poses(mesh: trimesh.Trimesh, expected: int) -> None:
    assert num_stable_poses(mesh) == expected


def test_stable_poses_sorted_and_each_rests() -> None:
    box = trimesh.creation.box(extents=(0.1, 0.07, 0.04))
    transforms, probs = stable_poses(box)
    assert transforms.shape == (6, 4, 4)
    assert np.all(np.diff(probs) <= 0) and probs.sum() == pytest.approx(1.0)
    for T in transforms:
        placed = box.copy()
        placed.apply_transform(T)
        assert rests_stably(placed)


@pytest.mark.parametrize(
    ("extents", "category"),
    [
        ((0.2, 0.15, 0.03), "flat"),
        ((0.1, 0.08, 0.08), "volumetric"),
        ((0.06, 0.06, 0.2), "tall"),
        ((0.1, 0.05, 0.039), "flat"),  # thresholds: 0.4 and 1.5 x the largest of x, y
        ((0.1, 0.05, 0.041), "volumetric"),
        ((0.1, 0.05, 0.149), "volumetric"),
        ((0.1, 0.05, 0.151), "tall"),
    ],
)
def test_categorize(extents: tuple[float, float, float], category: str) -> None:
    assert categorize(extents) == category


def test_categorize_rejects_bad_extents() -> None:
    with pytest.raises(MeshError):
        categorize([0.1, 0.1])
    with pytest.raises(MeshError):
        categorize([0.0, 0.0, 0.1])


def test_real_scans_normalise(shared_objects: Path) -> None:
    with open(shared_objects / "MANIFEST.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    picks = [r for r in rows if r["group"] == "kit"][:2] + [
        r for r in rows if r["group"] == "contactdb"
    ][:2]
    for row in picks:
        mesh = load_mesh(shared_objects / row["file"])
        n = normalize_mesh(_tumbled(mesh))
        _assert_object_frame(n.mesh)
        assert n.mesh.volume == pytest.approx(mesh.volume, rel=1e-9)
        assert num_stable_poses(n.mesh) >= 1
