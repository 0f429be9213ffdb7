"""Robust labels (``dexnoma validate --worlds M``): the worlds are seeded and paired, the
placement offset is the analytic change of frame, a pose that always succeeds gets
p_success 1, the same pose on a slippery table less, and the command writes the labels."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from dexnoma.sim.reality import PhysicsGap
from dexnoma.sim.robust_labels import WorldsConfig, label_worlds, offset_poses, world_labels


def test_worlds_are_seeded_paired_and_within_their_ranges():
    cfg = WorldsConfig(worlds=40, seed=3)
    a = label_worlds(cfg)
    assert a == label_worlds(cfg) and a != label_worlds(WorldsConfig(worlds=40, seed=4))
    assert label_worlds(WorldsConfig(worlds=5, seed=3)) == a[:5]  # a prefix: paired over M
    fo = np.array([w.physics.friction_object for w in a])
    off = np.array([w.offset for w in a])
    sc = np.array([w.scale for w in a])
    assert 0.6 <= fo.min() and fo.max() <= 1.4 and np.ptp(fo) > 0.5
    assert np.abs(off[:, :2]).max() <= 0.01 and np.abs(off[:, 2]).max() <= math.radians(5)
    assert 0.93 <= sc.min() and sc.max() <= 1.07 and np.ptp(sc) > 0.1
    # another stream than the evaluation's trial worlds
    from dexnoma.eval.config import ProtocolConfig, trial_worlds

    assert not {w.physics for w in a} & set(trial_worlds(ProtocolConfig(trials=40), "x", 0))


def test_an_offset_is_the_change_to_the_displaced_objects_frame():
    from dexnoma.types import pose_matrix

    rng = np.random.default_rng(0)
    pose = np.concatenate([rng.normal(size=3) * 0.1, [1, 0, 0, 0, 0.6, 0.8], rng.normal(size=16)])
    offset = (0.01, -0.007, math.radians(4.0))
    moved, u = offset_poses(pose[None], [1.0, 0.0, 0.0], offset)
    c, s = math.cos(offset[2]), math.sin(offset[2])
    T_off = np.eye(4)
    T_off[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    T_off[:3, 3] = [offset[0], offset[1], 0.0]
    # the hand stays where it was in the table frame: T_off · T_obj'_hand = T_hand
    np.testing.assert_allclose(T_off @ pose_matrix(moved[0]), pose_matrix(pose), atol=1e-12)
    np.testing.assert_allclose(T_off[:3, :3] @ u, [1.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_array_equal(moved[0, 9:], pose[9:])  # the joints do not move


@pytest.fixture(scope="module")
def spatula_centre(allegro, box_mesh):
    from dexnoma.baselines.fixed import spatula_pose

    return spatula_pose(allegro, np.asarray(box_mesh.vertices), np.array([1.0, 0.0, 0.0]))


def test_p_success_is_one_for_a_pose_that_always_succeeds_and_less_when_slippery(
    box_mesh, spatula_centre
):
    from dexnoma.sim.validate import ValidateConfig

    poses = np.stack([spatula_centre, spatula_centre])
    poses[1, 1] += 0.05  # a push at the box's edge: it turns away
    u = [1.0, 0.0, 0.0]
    prior = world_labels(box_mesh, [box_mesh], poses, u, WorldsConfig(worlds=6), ValidateConfig())
    assert prior["world_success"].shape == (2, 6) and prior["world_reason"].shape == (2, 6)
    assert prior["p_success"][0] == 1.0 and prior["p_success"][1] < 0.5
    assert set(prior["world_reason"][1]) - {"ok"} <= {"rotated", "off_target"}
    slippery = WorldsConfig(
        worlds=6, physics=PhysicsGap(friction_object=(0.1, 0.2), friction_hand=(0.1, 0.2))
    )
    low = world_labels(box_mesh, [box_mesh], poses[:1], u, slippery, ValidateConfig())
    assert low["p_success"][0] < 1.0 and low["p_topple"][0] > 0.0
    np.testing.assert_array_equal(low["p_success"], low["world_success"].mean(axis=1))


def test_validate_worlds_writes_the_labels_and_refuses_grasps(
    tmp_path, box_mesh, spatula_centre, allegro, capsys
):
    from dexnoma.cli import main
    from dexnoma.posefile import PoseFile, load_poses, save_poses

    mesh_path = tmp_path / "box.obj"
    box_mesh.export(mesh_path)

    def pose_file(task):
        return save_poses(
            tmp_path / f"{task}.npz",
            PoseFile(
                poses=spatula_centre[None].astype(np.float32), frame="object", task=task,
                direction=(1.0, 0.0), hand="allegro", joint_names=allegro.joint_names,
            ),
        )  # fmt: skip

    out = tmp_path / "robust.npz"
    argv = ["validate", str(pose_file("push")), "--object", str(mesh_path), "--out", str(out)]
    assert main(argv + ["--worlds", "3", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["worlds"]["worlds"] == 3 and summary["worlds"]["num_poses"] == 1
    labels = load_poses(out).labels
    assert labels["world_success"].shape == (1, 3) and labels["p_success"].shape == (1,)
    meta = json.loads((tmp_path / "robust.npz.json").read_text())
    assert len(meta["config"]["worlds"]["draws"]) == 3
    grasp = ["validate", str(pose_file("grasp")), "--object", str(mesh_path), "--out",
             str(tmp_path / "g.npz"), "--worlds", "2"]  # fmt: skip
    assert main(grasp) == 2
    assert "--worlds" in capsys.readouterr().err
