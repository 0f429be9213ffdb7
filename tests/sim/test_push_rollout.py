"""The push test stepped in C (``mujoco.rollout``) against the per-step loop it replaced."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from push_reference import reference_push_trial
from sim_fixtures import BOX_EXTENTS, pose_from

from dexnoma.sim.augment import AugmentConfig, perturb_pose
from dexnoma.sim.push import PushConfig, check_steps, push_trial, push_trials
from dexnoma.sim.rollouts import RolloutRunner, get_state
from dexnoma.sim.trial import contact_summary

LIMITS = np.full(16, 3.0)


def _shifted(pose, axis, by):
    out = pose.copy()
    out[axis] += by
    return out


@pytest.fixture(scope="module")
def fixed_cases(flat_push_pose, open_q):
    """(pose, direction) pairs covering every push outcome on the box."""
    back = _shifted(flat_push_pose, 0, -0.006)
    rz = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    t = rz @ flat_push_pose[:3]
    t[1] = -BOX_EXTENTS[1] / 2 + BOX_EXTENTS[0] / 2 + flat_push_pose[0] - 0.01
    nan = flat_push_pose.copy()
    nan[12] = np.nan
    plus_x = [
        *perturb_pose(back, -LIMITS, LIMITS, AugmentConfig(num_per_pose=4, seed=5)),
        _shifted(flat_push_pose, 0, 0.02),  # inside the box
        _shifted(flat_push_pose, 2, -0.02),  # inside the table
        nan,
        _shifted(flat_push_pose, 1, 0.07),  # catches one end of the box: it turns
        _shifted(flat_push_pose, 2, 0.045),  # pushes high on the face
        pose_from(rz, t, open_q),  # palm facing +y, moving +x: slides past
    ]
    return [(p, (1.0, 0.0)) for p in plus_x] + [(flat_push_pose, (0.0, 1.0))]


def test_labels_agree_with_the_per_step_loop(box_scene, fixed_cases):
    ref = [reference_push_trial(box_scene, box_scene.make_data(), p, u) for p, u in fixed_cases]
    new = []
    for u in {u for _, u in fixed_cases}:
        idx = [i for i, (_, v) in enumerate(fixed_cases) if v == u]
        poses = np.array([fixed_cases[i][0] for i in idx])
        new += list(zip(idx, push_trials(box_scene, poses, u, workers=2), strict=True))
    new = [r for _, r in sorted(new, key=lambda x: x[0])]
    reasons = {r.reason for r in ref}
    assert {"ok", "penetration_object", "penetration_table", "numerical_nan"} <= reasons
    assert {"rotated", "not_moved"} <= reasons
    for a, b in zip(ref, new, strict=True):
        assert (a.success, a.reason, a.steps) == (b.success, b.reason, b.steps)
        assert a.num_hand_object_contacts == b.num_hand_object_contacts
        assert a.contact_fraction == b.contact_fraction
        assert a.hand_table_contact == b.hand_table_contact
        assert a.initial_penetration == b.initial_penetration
        assert a.sim_time == pytest.approx(b.sim_time, abs=1e-12)
        # the same physics bit for bit: the same final state
        np.testing.assert_array_equal(a.final_object_pose, b.final_object_pose)
        # the centre now comes from the final state (the loop read xipos one step earlier)
        for key in ("distance_to_target", "displacement"):
            assert getattr(b, key) == pytest.approx(getattr(a, key), abs=1e-4, nan_ok=True)
        assert b.rotation_deg == pytest.approx(a.rotation_deg, abs=1e-9, nan_ok=True)


def test_unstable_physics_agrees_and_batches_read_each_trials_warnings(
    unstable_scene, flat_push_pose, monkeypatch, tmp_path
):
    monkeypatch.chdir(tmp_path)  # MuJoCo's default warning handler writes MUJOCO_LOG.TXT
    scene = unstable_scene
    ref = reference_push_trial(scene, scene.make_data(), flat_push_pose, (1.0, 0.0))
    # three trials on two threads: the first two are rerun alone to read their warnings
    new = push_trials(scene, np.stack([flat_push_pose] * 3), (1.0, 0.0), workers=2)
    assert ref.reason == "numerical_nan" and "BADQACC" in ref.detail
    for r in new:
        assert (r.reason, r.detail, r.steps) == (ref.reason, ref.detail, ref.steps)


def test_results_do_not_depend_on_threads_or_batches(box_scene, flat_push_pose):
    back = _shifted(flat_push_pose, 0, -0.006)
    poses = perturb_pose(back, -LIMITS, LIMITS, AugmentConfig(num_per_pose=5))
    poses = np.concatenate([poses, _shifted(flat_push_pose, 0, 0.02)[None]])
    one = push_trials(box_scene, poses, (1.0, 0.0), workers=1)
    two = push_trials(box_scene, poses, (1.0, 0.0), workers=2, batch_size=4)
    assert [r.reason for r in one] == [r.reason for r in two]
    assert one[-1].reason == "penetration_object" and sum(r.success for r in one) >= 4
    for a, b in zip(one, two, strict=True):
        np.testing.assert_array_equal(a.final_object_pose, b.final_object_pose)
        assert a.contact_fraction == b.contact_fraction


def test_contact_sensors_count_like_the_geom_roles(box_scene, flat_push_pose):
    data = box_scene.make_data()
    pose = _shifted(_shifted(flat_push_pose, 0, 0.004), 2, -0.012)  # touches box and table
    box_scene.reset(data, pose)
    counts = contact_summary(box_scene, data)
    assert counts["hand_object"] > 0 and counts["hand_table"] > 0
    ho, ht = box_scene.sensor_hand_object, box_scene.sensor_hand_table
    assert data.sensordata[ho] == counts["hand_object"]
    assert data.sensordata[ht] == counts["hand_table"]
    assert data.sensordata[ho + 1] == pytest.approx(counts["min_dist_hand_object"], abs=1e-15)
    assert data.sensordata[ht + 1] == pytest.approx(counts["min_dist_hand_table"], abs=1e-15)


def test_rollout_is_the_python_loop_bit_for_bit(box_scene, flat_push_pose):
    """Stepping ``mj_step`` with the same controls from Python gives the same states."""
    m = box_scene.model
    data = box_scene.make_data()
    box_scene.reset(data, flat_push_pose)
    state0 = get_state(m, data)
    control = np.repeat(get_state(m, data, RolloutRunner(m).control_spec)[None], 30, axis=0)
    control[:, m.nu] += np.linspace(0.0, 0.01, 30)  # the wrist moves 1 cm along x
    with RolloutRunner(m, workers=2) as runner:
        rec = runner.run(np.stack([state0] * 2), np.stack([control] * 2))
    for k in range(30):
        data.mocap_pos[box_scene.mocap] = control[k, m.nu : m.nu + 3]
        mujoco.mj_step(m, data)
        np.testing.assert_array_equal(rec[1].state[k], get_state(m, data))
    assert rec[0].steps == rec[1].steps == 30 and rec[0].warnings == ()


def test_recorder_sees_the_recorded_checks(box_scene, flat_push_pose):
    seen = []
    r = push_trial(
        box_scene,
        box_scene.make_data(),
        flat_push_pose,
        (1.0, 0.0),
        recorder=lambda d: seen.append((d.time, d.qpos[box_scene.object_qpos])),
    )
    ks = check_steps(675, PushConfig().check_every)
    assert len(seen) == len(ks) == 68
    np.testing.assert_allclose([t for t, _ in seen], ks * box_scene.model.opt.timestep)
    assert seen[-1][1] == r.final_object_pose[0]


def test_runner_takes_one_model_per_trial(box_scene, flat_push_pose):
    """A perturbed copy per trial (a reality gap) rolls out as that model alone would."""
    import copy

    m = box_scene.model
    heavy = copy.copy(m)
    heavy.body_mass[box_scene.object_body] *= 4.0
    data = box_scene.make_data()
    box_scene.reset(data, _shifted(flat_push_pose, 0, 0.001))  # touching the box
    state0 = get_state(m, data)[None]
    control = get_state(m, data, RolloutRunner(m).control_spec)[None, None].repeat(40, axis=1)
    control[0, :, m.nu] += np.linspace(0.0, 0.01, 40)
    with RolloutRunner(m, workers=2) as runner:
        both = runner.run(np.repeat(state0, 2, axis=0), control.repeat(2, axis=0), [m, heavy])
    with RolloutRunner(heavy) as alone:
        ref = alone.run(state0, control)[0]
    np.testing.assert_array_equal(both[1].state, ref.state)
    assert not np.array_equal(both[0].state, both[1].state)


@pytest.mark.parametrize("workers", [1, 2])
def test_a_warning_stops_a_trial_at_its_step(box_scene, flat_push_pose, workers):
    """A NaN control at step k raises MuJoCo's bad-ctrl warning there: the recording says
    so at that step, in any trial of a batch, the last step included (the extra step)."""
    m = box_scene.model
    data = box_scene.make_data()
    box_scene.reset(data, flat_push_pose)
    state0 = get_state(m, data)
    control = np.repeat(get_state(m, data, RolloutRunner(m).control_spec)[None], 20, axis=0)
    batch = np.stack([control] * 4)
    for i, k in ((0, 4), (1, 19), (3, 0)):  # trial i gets a bad control before step k + 1
        batch[i, k, 0] = np.nan
    with RolloutRunner(m, workers=workers) as runner:
        recs = runner.run(np.stack([state0] * 4), batch)
    assert [r.steps for r in recs] == [5, 20, 20, 1]
    bad = ("mjWARN_BADCTRL",)
    assert [r.warnings for r in recs] == [bad, bad, (), bad]  # on one thread: last read direct
    np.testing.assert_array_equal(recs[0].state[5:], np.repeat(recs[0].state[4:5], 15, axis=0))
