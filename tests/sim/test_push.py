"""The push test on an analytic box and flat-palm pose."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from sim_fixtures import BOX_EXTENTS, pose_from

from dexnoma.errors import ConfigError
from dexnoma.sim.push import PushConfig, push_trial
from dexnoma.sim.scene import SceneConfig, build_scene, pose_to_pos_quat


def test_scene_indices(box_scene):
    s = box_scene
    assert s.object_mass == pytest.approx(500.0 * np.prod(BOX_EXTENTS))
    assert len(s.finger_qpos) == len(s.finger_ctrl) == 16
    names = [s.model.joint(int(j)).name for j in range(s.model.njnt)]
    from dexnoma.hand import load_hand

    joints = [n for n in names if n.startswith("hand/") and n != "hand/root"]
    assert joints == ["hand/" + n for n in load_hand("allegro").joint_names]


def test_reset_places_the_palm_like_the_pose(box_scene, flat_push_pose):
    data = box_scene.make_data()
    box_scene.reset(data, flat_push_pose)
    t, quat = pose_to_pos_quat(flat_push_pose)
    np.testing.assert_allclose(data.xpos[box_scene.palm_body], t, atol=1e-12)
    np.testing.assert_allclose(data.xquat[box_scene.palm_body], quat, atol=1e-12)


def test_flat_palm_push_along_x_succeeds(box_scene, flat_push_pose):
    r = push_trial(box_scene, box_scene.make_data(), flat_push_pose, (1.0, 0.0))
    assert r.success, (r.reason, r.detail, r.distance_to_target)
    assert r.reason == "ok"
    assert r.distance_to_target < 0.03 and r.rotation_deg < 45.0
    assert r.final_object_pose[0] > 0.15  # it really moved ~20 cm along +x
    assert r.num_hand_object_contacts > 0 and r.contact_fraction > 0.5
    assert not r.toppled and r.initial_penetration <= 0.001
    assert r.sim_time == pytest.approx(0.2 + 2.0 + 0.5, abs=0.01)


def test_push_rotated_90_degrees_away_fails(box_scene, flat_push_pose, open_q):
    data = box_scene.make_data()
    # the direction rotated by 90°: the hand slides past the box's side
    r = push_trial(box_scene, data, flat_push_pose, (0.0, 1.0))
    assert not r.success and r.reason == "not_moved"
    # the pose rotated by 90° about the box's vertical axis, pushing +x: palm faces +y
    rz = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    t = rz @ flat_push_pose[:3]  # behind the −y face, with 1 cm more clearance
    t[1] = -BOX_EXTENTS[1] / 2 - (BOX_EXTENTS[0] / 2 + flat_push_pose[0]) * -1 - 0.01
    r2 = push_trial(box_scene, data, pose_from(rz, t, open_q), (1.0, 0.0))
    assert not r2.success and r2.reason in ("not_moved", "off_target")


def test_pose_inside_the_object_fails_with_penetration(box_scene, flat_push_pose):
    inside = flat_push_pose.copy()
    inside[0] += 0.02  # 2 cm into the box
    r = push_trial(box_scene, box_scene.make_data(), inside, (1.0, 0.0))
    assert not r.success and r.reason == "penetration_object"
    assert r.initial_penetration_object > 0.001 and r.steps == 0


def test_pose_inside_the_table_fails_with_penetration(box_scene, flat_push_pose):
    low = flat_push_pose.copy()
    low[2] -= 0.02  # the palm box 10 mm and the thumb tip ~12 mm below the table top
    r = push_trial(box_scene, box_scene.make_data(), low, (1.0, 0.0))
    assert not r.success and r.reason == "penetration_table"
    assert 0.008 < r.initial_penetration_table < 0.015  # palm edge 10 mm, thumb tip 12 mm


def test_nan_pose_is_reported_not_raised(box_scene, flat_push_pose):
    bad = flat_push_pose.copy()
    bad[12] = np.nan
    r = push_trial(box_scene, box_scene.make_data(), bad, (1.0, 0.0))
    assert not r.success and r.reason == "numerical_nan"


def test_unstable_physics_is_reported_not_raised(
    unstable_scene, flat_push_pose, monkeypatch, tmp_path
):
    monkeypatch.chdir(tmp_path)  # MuJoCo's default warning handler writes MUJOCO_LOG.TXT
    scene = unstable_scene
    r = push_trial(scene, scene.make_data(), flat_push_pose, (1.0, 0.0))
    assert not r.success and r.reason.startswith("numerical_")
    assert "BADQACC" in r.detail


def test_direction_must_lie_in_the_table_plane(box_scene, flat_push_pose):
    with pytest.raises(ConfigError):
        push_trial(box_scene, box_scene.make_data(), flat_push_pose, (1.0, 0.0, 0.5))


def test_bad_scene_config_is_a_config_error(menagerie_root):
    box = trimesh.creation.box((0.05, 0.05, 0.05))
    with pytest.raises(ConfigError, match="cone"):
        build_scene(box, [box], SceneConfig(cone="round"))
    with pytest.raises(ConfigError, match="weld_timeconst"):
        build_scene(box, [box], SceneConfig(timestep=0.01, weld_timeconst=0.01))


def test_push_phases(box_scene):
    assert PushConfig().num_steps(box_scene.model.opt.timestep) == (50, 500, 125)
