"""A gap world keeps the object standing: the centre-of-mass shift stays inside the
footprint the object rests on (MuJoCo's own contacts), checked against MuJoCo itself."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
import trimesh

from dexnoma.sim.reality import PhysicsDraw, footprint, perturbed_model, standing_draw
from dexnoma.sim.trial import tilt_deg


def _scene(mesh):
    from dexnoma.planning.push import PushJobConfig
    from dexnoma.planning.robot import build_arm_scene

    c = PushJobConfig()
    return build_arm_scene(mesh, [mesh], c.arm, c.scene)


@pytest.fixture(scope="module")
def small_box(menagerie_root):
    box = trimesh.creation.box((0.02, 0.02, 0.03))
    box.apply_translation((0.0, 0.0, 0.015))
    return _scene(box)


@pytest.fixture(scope="module")
def ball(menagerie_root):
    return _scene(
        trimesh.creation.icosphere(subdivisions=3, radius=0.04).apply_translation((0, 0, 0.04))
    )


def _tilt_after(scene, model, seconds: float = 2.0) -> float:
    from dexnoma.planning.execute import reset_arm_scene
    from dexnoma.planning.robot import ArmConfig

    data = mujoco.MjData(model)
    home = np.asarray(ArmConfig().home)
    reset_arm_scene(
        scene, data, home, np.zeros(len(scene.finger_qpos)), np.r_[0, 0, 0, 1, 0, 0, 0.0]
    )
    for _ in range(int(seconds / model.opt.timestep)):
        mujoco.mj_step(model, data)
    o = scene.object_qpos
    return tilt_deg(data.qpos[o + 3 : o + 7])


def test_the_footprint_is_the_base_the_object_rests_on(small_box, ball):
    hull = footprint(small_box)
    assert len(hull) >= 4
    assert np.abs(hull).max() == pytest.approx(0.01, abs=1e-3)  # the 2 × 2 cm base
    assert len(footprint(ball)) < 3  # a ball rests on a point


def test_a_shift_that_would_tip_the_object_over_is_scaled_back(small_box, ball):
    raw = PhysicsDraw(com_shift=(0.015, 0.0))  # outside the 1 cm half-base
    assert _tilt_after(small_box, perturbed_model(small_box, raw)) > 45.0  # it falls by itself
    kept = standing_draw(small_box, raw)
    assert kept.com_shift[1] == 0.0 and 0.0 < kept.com_shift[0] <= 0.01 - 0.003 + 1e-9
    assert _tilt_after(small_box, perturbed_model(small_box, kept)) < 1.0  # it stands
    inside = PhysicsDraw(com_shift=(0.004, -0.003))
    assert standing_draw(small_box, inside) == inside  # a shift that keeps it standing stays
    assert standing_draw(ball, raw).com_shift == (0.0, 0.0)
