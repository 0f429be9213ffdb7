"""The squeeze plan (an LP over contact forces) and the grasp filter built on it, on the
analytic pinch of a box: balanced forces in the friction cones whose joint torques are the
contact Jacobians' transposes (checked by finite differences), agreement with MuJoCo (the
planned squeeze holds the box still), and no plan without opposing contacts."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from grasp_fixtures import pinch_box

from dexnoma.errors import ConfigError
from dexnoma.sim.dexgraspbench import build_dgb_scene
from dexnoma.sim.squeeze import SqueezeConfig, plan_squeeze
from dexnoma.synthesis.grasp_filter import GraspFilterConfig, grasp_scores


@pytest.fixture(scope="module")
def pinch(box_scene):
    box, pose = pinch_box(box_scene)
    scene = build_dgb_scene(box, [box])
    return box, pose, scene


def test_the_pinch_plan_balances_in_the_cones_within_the_joint_budget(pinch):
    _, pose, scene = pinch
    data = scene.make_data()
    cfg = SqueezeConfig()
    plan = plan_squeeze(scene, data, pose, cfg)
    assert plan is not None and plan.normal_force > 1.0
    c = scene.object_center(data)
    f, p = plan.forces, plan.points
    scale = np.abs(f).sum()
    assert np.abs(f.sum(axis=0)).max() < 1e-6 * scale  # no net force
    assert np.abs(np.cross(p - c, f).sum(axis=0)).max() < 1e-6 * scale  # no net torque
    assert {0, 1, 3} <= set(plan.finger[np.linalg.norm(f, axis=1) > 1e-6].tolist())
    # each force in its friction cone about the normal of its contact
    from dexnoma.sim.grasp import scene_contacts

    scene.reset(data, pose)
    contacts, _ = scene_contacts(scene, data, margin=cfg.contact_distance)
    contacts = [k for k in contacts if k.dist < cfg.contact_distance]
    assert len(contacts) == len(f)
    for k, fi in zip(contacts, f, strict=True):
        fn = fi @ k.normal
        ft = np.linalg.norm(fi - fn * k.normal)
        assert fn >= -1e-9 and ft <= cfg.friction * fn + 1e-6
    dq = plan.torques / cfg.kp
    assert np.abs(dq).max() <= cfg.max_joint_step + 1e-9
    assert np.allclose(dq[8:12], 0.0)  # the ring finger touches nothing


def test_plan_torques_are_the_virtual_work_of_the_contact_forces(pinch):
    """``τ · δq = Σ f_i · δp_i`` for points fixed on the finger bodies (central differences)."""
    _, pose, scene = pinch
    data = scene.make_data()
    plan = plan_squeeze(scene, data, pose)
    from dexnoma.sim.grasp import scene_contacts

    scene.reset(data, pose)
    contacts, _ = scene_contacts(scene, data, margin=SqueezeConfig().contact_distance)
    contacts = [k for k in contacts if k.dist < SqueezeConfig().contact_distance]
    local = [
        data.xmat[k.hand_body].reshape(3, 3).T @ (k.pos - data.xpos[k.hand_body]) for k in contacts
    ]
    rng = np.random.default_rng(0)
    dq = rng.normal(size=len(scene.finger_qpos))
    eps = 1e-6

    def points(sign: float) -> np.ndarray:
        q = pose.copy()
        q[9:] += sign * eps * dq
        scene.reset(data, q)
        return np.array(
            [
                data.xpos[k.hand_body] + data.xmat[k.hand_body].reshape(3, 3) @ x
                for k, x in zip(contacts, local, strict=True)
            ]
        )

    dp = (points(1.0) - points(-1.0)) / (2 * eps)  # (m, 3) per unit δq
    assert plan.torques @ dq == pytest.approx(float((plan.forces * dp).sum()), rel=1e-5, abs=1e-8)


def _squeeze_shift(scene, data, pose, torques) -> float:
    """Object shift (m) after ramping the servo targets to ``q + τ / kp`` over 0.4 s and
    holding them 0.4 s (DexGraspBench's squeeze) in the free, gravity-free scene."""
    scene.reset(data, pose)
    start = scene.object_center(data)
    squeeze = np.clip(pose[9:] + torques / 5.0, *scene.ctrl_range.T)
    for f in np.linspace(0.1, 1.0, 10):
        data.ctrl[scene.finger_ctrl] = (1 - f) * pose[9:] + f * squeeze
        mujoco.mj_step(scene.model, data, 10)
    mujoco.mj_step(scene.model, data, 100)
    return float(np.linalg.norm(scene.object_center(data) - start))


def test_mujoco_holds_the_planned_squeeze_and_not_a_one_sided_one(pinch):
    """The planned torques keep the box within the soft contacts' give; the same torques
    with the thumb's reversed (the thumb backs off) push it several times as far."""
    _, pose, scene = pinch
    data = scene.make_data()
    plan = plan_squeeze(scene, data, pose)
    balanced = _squeeze_shift(scene, data, pose, plan.torques)
    assert balanced < 0.006
    one_sided = plan.torques.copy()
    one_sided[12:16] *= -1.0
    assert _squeeze_shift(scene, data, pose, one_sided) > 3 * balanced


def test_no_plan_without_opposing_contacts(pinch, open_q):
    _, pose, scene = pinch
    data = scene.make_data()
    opened = pose.copy()
    opened[9:] = open_q
    assert plan_squeeze(scene, data, opened) is None  # nothing touches
    no_thumb = pose.copy()
    no_thumb[21:25] = open_q[12:16]  # index and middle pads alone on one face
    assert plan_squeeze(scene, data, no_thumb) is None
    with pytest.raises(ConfigError, match="objective"):
        plan_squeeze(scene, data, pose, SqueezeConfig(objective="best"))


def test_grasp_filter_keeps_the_pinch_and_drops_open_and_out_of_range_grasps(pinch, open_q):
    box, pose, _ = pinch
    opened = pose.copy()
    opened[9:] = open_q
    bent = pose.copy()
    bent[10] = 2.1  # the index's proximal joint 0.49 rad past its 1.61 limit
    scores = grasp_scores(box, [box], np.stack([pose, opened, bent]))
    assert scores["predicted_hold"].tolist() == [True, False, False]
    assert scores["squeeze_force"][0] >= GraspFilterConfig().min_squeeze_force
    assert scores["squeeze_force"][1] == 0.0
    assert scores["joint_violation"][2] == pytest.approx(2.1 - 1.61, abs=0.005)
    assert scores["joint_violation"][0] == 0.0
    with pytest.raises(ConfigError, match="values"):
        grasp_scores(box, [box], pose[None, :20])


def test_a_non_finite_grasp_has_no_plan_and_the_plan_follows_the_tests_servos(pinch):
    from dexnoma.sim.dexgraspbench import DexGraspBenchConfig

    box, pose, _ = pinch
    broken = pose.copy()
    broken[12] = np.nan  # MuJoCo would crash on it: it never reaches the plan
    scores = grasp_scores(box, [box], np.stack([broken, pose]))
    assert scores["predicted_hold"].tolist() == [False, True]
    assert scores["squeeze_force"][0] == 0.0 and scores["joint_violation"][0] == np.inf
    scene = build_dgb_scene(box, [box])
    with pytest.raises(ConfigError, match="finite"):
        plan_squeeze(scene, scene.make_data(), broken)
    # stiffer servos sustain more force within the same joint budget
    stiff = grasp_scores(box, [box], pose[None], dgb=DexGraspBenchConfig(finger_kp=10.0))
    assert stiff["squeeze_force"][0] > 1.5 * scores["squeeze_force"][1]
