"""Grasp tests, ours and DexGraspBench's: an analytic pinch of a box fitted to the hand
holds under both; the same wrist with the fingers open, or away from the box, fails."""

from __future__ import annotations

import numpy as np
import pytest
from grasp_fixtures import pinch_box
from sim_fixtures import box_mesh

from dexnoma.sim.dexgraspbench import (
    DexGraspBenchConfig,
    build_dgb_scene,
    dgb_trial,
    grasp_stages,
)
from dexnoma.sim.dexgraspbench_metrics import dgb_metrics
from dexnoma.sim.grasp import (
    closing_targets,
    force_scene_config,
    force_trial,
    lift_trial,
    opened_joints,
    scene_contacts,
)
from dexnoma.sim.scene import SceneConfig, build_scene


@pytest.fixture(scope="module")
def pinch(box_scene):
    """``(box mesh, closed pinch pose, same wrist with the open joints)``."""
    box, pose = pinch_box(box_scene)
    open_pose = pose.copy()
    open_pose[9:] = np.asarray(box_scene.hand.open_pose)
    return box, pose, open_pose


@pytest.fixture(scope="module")
def dgb_scene(pinch):
    box = pinch[0]
    return build_dgb_scene(box, [box])


def test_no_grasp_fails_force_and_lift(box_scene, flat_push_pose):
    mesh = box_mesh()
    free_scene = build_scene(mesh, [mesh], force_scene_config(SceneConfig()))
    away = flat_push_pose.copy()
    away[0] -= 0.05  # 5 cm behind the box: nothing holds it
    f = force_trial(free_scene, free_scene.make_data(), away)
    assert not f.success and f.reason == "slipped" and f.displacement > 0.02
    lift = lift_trial(box_scene, box_scene.make_data(), away)
    assert not lift.success and lift.reason == "dropped" and abs(lift.displacement) < 0.01


def test_pinch_box_touches_with_the_tips_only(pinch):
    box, pose, _ = pinch
    scene = build_scene(box, [box])
    data = scene.make_data()
    scene.reset(data, pose)
    ho, _ = scene_contacts(scene, data, margin=1e-3)
    names = {scene.model.body(c.hand_body).name for c in ho}
    assert {"hand/ff_tip", "hand/mf_tip", "hand/th_tip"} <= names
    assert all(n.endswith("_tip") or n.endswith("_distal") for n in names)
    assert min(c.dist for c in ho) > -1e-4  # touching, not inside
    assert box.bounds[0, 2] == 0.0 and 0.03 < box.extents.min() < 0.06


def test_opening_backs_the_near_fingers_off_and_closing_mirrors_it(pinch):
    box, pose, _ = pinch
    scene = build_scene(box, [box])
    data = scene.make_data()
    q = pose[9:]
    opened = opened_joints(scene, data, pose, 0.01, 0.02)
    moved = np.abs(opened - q) > 1e-9
    assert moved[[1, 5, 13]].all() and not moved[8:12].any()  # the ring finger is far
    pre = pose.copy()
    pre[9:] = opened
    for f in (0.0, 0.25, 0.5, 0.75):  # the line from the pre-grasp to the grasp is clear
        mid = pose.copy()
        mid[9:] = (1 - f) * opened + f * q
        scene.reset(data, mid)
        ho, _ = scene_contacts(scene, data, margin=0.05)
        assert min(c.dist for c in ho) > (1 - f) * 0.01 - 2e-3
    scene.reset(data, pre)
    ho, _ = scene_contacts(scene, data, margin=0.05)
    assert min(c.dist for c in ho) == pytest.approx(0.01, abs=1e-3)
    scene.reset(data, pose)
    cfg = _ours()
    targets = closing_targets(scene, data, cfg)
    back = opened_joints(scene, data, pose, cfg.close_margin, cfg.contact_search)
    step = np.clip(q - back, -cfg.max_joint_step, cfg.max_joint_step)
    assert np.allclose(targets, np.clip(q + step, *scene.ctrl_range.T))
    assert (targets[moved] > q[moved] - 1e-12).sum() >= 3  # the squeeze closes, mostly


def _ours():
    from dexnoma.sim.grasp import GraspConfig

    return GraspConfig()


def test_pinch_holds_under_our_tests_and_open_fingers_fail(pinch):
    box, pose, open_pose = pinch
    from dexnoma.sim.grasp_validate import ours_physics

    free = build_dgb_scene(box, [box], ours_physics(DexGraspBenchConfig(), "force"))
    table = build_dgb_scene(box, [box], ours_physics(DexGraspBenchConfig(), "lift"))
    assert free.object_mass == pytest.approx(500 * box.volume)  # 128 g
    f = force_trial(free, free.make_data(), pose)
    assert f.success, (f.reason, f.displacement, f.rotation_deg)
    lift = lift_trial(table, table.make_data(), pose)
    assert lift.success and lift.displacement > 0.17
    f_open = force_trial(free, free.make_data(), open_pose)
    assert not f_open.success and f_open.reason == "slipped" and f_open.displacement > 0.05


def test_dexgraspbench_scene_damps_the_fingers_linearly_only(dgb_scene):
    """MuJoCo 4's joint damping is a vector (linear + two higher-order terms); the
    reference's hand XML sets the linear term alone, and so must the scene."""
    m = dgb_scene.model
    hand = [m.jnt_dofadr[m.actuator_trnid[a, 0]] for a in range(m.nu)]
    assert len(hand) >= 16
    np.testing.assert_allclose(m.dof_damping[hand], 0.1)
    assert not m.dof_dampingpoly.any()


def test_pinch_holds_under_dexgraspbench_and_open_fingers_fail(pinch, dgb_scene):
    _, pose, open_pose = pinch
    data = dgb_scene.make_data()
    assert dgb_scene.object_mass == pytest.approx(0.1)
    assert dgb_scene.model.opt.impratio == 10 and dgb_scene.model.opt.noslip_iterations == 2
    res = dgb_trial(dgb_scene, data, pose)
    assert res.success and res.reason == "ok", (res.reason, res.displacement, res.rotation_deg)
    assert res.steps == 6 * (2 * 10 * 10 + 10 * 50)  # all six directions, 2.8 s each
    assert res.displacement < 0.05 and res.rotation_deg < 15
    bad = dgb_trial(dgb_scene, data, open_pose)
    assert not bad.success and bad.reason == "slipped" and bad.displacement >= 0.05


def test_dexgraspbench_rejects_a_deep_pregrasp_and_squeezes_past_the_grasp(pinch, dgb_scene):
    _, pose, _ = pinch
    data = dgb_scene.make_data()
    pre, grasp, squeeze = grasp_stages(dgb_scene, data, pose)
    assert np.allclose(squeeze[9:] - grasp[9:], grasp[9:] - pre[9:])
    assert np.allclose(pre[:9], pose[:9]) and np.allclose(squeeze[:9], pose[:9])
    deep = pose.copy()
    deep[0] += 0.02  # the palm 2 cm towards +x: the thumb goes into the box
    res = dgb_trial(dgb_scene, data, deep, pregrasp=deep)
    assert not res.success and res.reason == "penetration_object"
    assert res.initial_penetration > 0.01 and res.steps == 0
    shallow = dgb_trial(dgb_scene, data, pose, DexGraspBenchConfig(max_penetration=0.0))
    assert shallow.reason != "penetration_object"  # the derived pre-grasp is clear


def test_dexgraspbench_metrics_of_the_pinch(pinch, dgb_scene):
    box, pose, open_pose = pinch
    data = dgb_scene.make_data()
    rho = float(np.linalg.norm(box.vertices - box.center_mass, axis=1).max())
    m = dgb_metrics(dgb_scene, data, pose, length=rho)
    assert m["ho_pene"] < 1e-4 and m["self_pene"] == 0.0
    assert m["contact_num"] == 3 and m["num_tip_contacts"] == 3  # ff, mf, thumb tips
    assert 0.0 <= m["contact_dist"] < 0.005  # the ring finger is 1 cm (the margin) away
    assert m["q1"] > 0.0  # two pads against the thumb: force closure with friction
    m_open = dgb_metrics(dgb_scene, data, open_pose, length=rho)
    assert m_open["q1"] == 0.0 and m_open["contact_num"] < 3


def test_validate_api_runs_either_protocol_and_rejects_an_unknown_one(pinch):
    from dexnoma.errors import ConfigError
    from dexnoma.sim.validate import ObjectSim, ValidateConfig, validate

    box, pose, open_pose = pinch
    poses = np.stack([pose, open_pose])
    sim = ObjectSim.from_mesh(box, [box], ValidateConfig(grasp_protocol="dexgraspbench"))
    report = validate(sim, poses, None, "grasp", workers=1)
    assert report.labels()["success"].tolist() == [True, False]
    assert report.summary()["mean_q1_success"] > 0
    given = validate(sim, poses[:1], None, "grasp", workers=1, pregrasp=open_pose[None])
    assert given.results[0].steps > 0  # the given pre-grasp (open fingers) is clear
    with pytest.raises(ConfigError, match="pregrasp poses must match"):
        validate(sim, poses, None, "grasp", pregrasp=poses[:1])
    bad = ObjectSim.from_mesh(box, [box], ValidateConfig(grasp_protocol="graspit"))
    with pytest.raises(ConfigError, match="unknown grasp protocol 'graspit'; valid: dexnoma"):
        validate(bad, poses, None, "grasp")


def test_the_baseline_pregrasp_rule_scales_the_joints(pinch, dgb_scene):
    """DexGraspBench's baseline branch: pre-grasp 0.9 q and squeeze 1.1 q (the wrist kept);
    dexnoma's rule squeezes along the path it opened (squeeze = 2 grasp − pre-grasp)."""
    from dataclasses import replace

    from dexnoma.errors import ConfigError
    from dexnoma.sim.dexgraspbench import DexGraspBenchConfig, grasp_stages

    _, pose, _ = pinch
    data = dgb_scene.make_data()
    base = DexGraspBenchConfig(pregrasp_rule="baseline")
    pre, grasp, squeeze = grasp_stages(dgb_scene, data, pose, base)
    np.testing.assert_allclose(pre[9:], 0.9 * pose[9:])
    np.testing.assert_allclose(squeeze[9:], 1.1 * pose[9:])
    assert (pre[:9] == pose[:9]).all() and (squeeze[:9] == pose[:9]).all()
    pre_d, _, squeeze_d = grasp_stages(dgb_scene, data, pose, DexGraspBenchConfig())
    np.testing.assert_allclose(squeeze_d[9:], 2 * pose[9:] - pre_d[9:])
    assert not np.allclose(pre_d[9:], pre[9:])
    with pytest.raises(ConfigError, match="pre-grasp rule"):
        replace(base, pregrasp_rule="bodex").validate()
