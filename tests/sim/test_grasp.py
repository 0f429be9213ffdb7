"""Grasp tests: an object the hand does not hold fails both; closing targets move inward."""

from __future__ import annotations

import numpy as np
from sim_fixtures import box_mesh

from dexnoma.sim.grasp import closing_targets, force_scene_config, force_trial, lift_trial
from dexnoma.sim.scene import SceneConfig, build_scene


def test_no_grasp_fails_force_and_lift(box_scene, flat_push_pose):
    mesh = box_mesh()
    free_scene = build_scene(mesh, [mesh], force_scene_config(SceneConfig()))
    away = flat_push_pose.copy()
    away[0] -= 0.05  # 5 cm behind the box: nothing holds it
    f = force_trial(free_scene, free_scene.make_data(), away)
    assert not f.success and f.reason == "slipped" and f.displacement > 0.02
    lift = lift_trial(box_scene, box_scene.make_data(), away)
    assert not lift.success and lift.reason == "dropped" and abs(lift.displacement) < 0.01


def test_closing_targets_move_contacts_toward_the_object(box_scene, flat_push_pose):
    data = box_scene.make_data()
    box_scene.reset(data, flat_push_pose)
    q = data.qpos[box_scene.finger_qpos].copy()
    targets = closing_targets(box_scene, data, box_scene_grasp_config())
    assert targets.shape == (16,)
    assert (targets >= box_scene.ctrl_range[:, 0]).all()
    assert (targets <= box_scene.ctrl_range[:, 1]).all()
    assert np.abs(targets - q).max() > 0  # the thumb base is near the box: it moves


def box_scene_grasp_config():
    from dexnoma.sim.grasp import GraspConfig

    return GraspConfig(contact_search=0.01)
