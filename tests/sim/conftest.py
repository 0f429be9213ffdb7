"""Fixtures: the box scene, the open joints and the analytic flat-palm push pose."""

from __future__ import annotations

import numpy as np
import pytest
from sim_fixtures import box_mesh, flat_pose


@pytest.fixture(scope="session")
def box_scene(menagerie_root):
    from dexnoma.sim.scene import build_scene

    mesh = box_mesh()
    return build_scene(mesh, [mesh])


@pytest.fixture(scope="session")
def open_q(menagerie_root) -> np.ndarray:
    from dexnoma.hand import load_hand

    return load_hand("allegro").open_pose().numpy()


@pytest.fixture(scope="session")
def flat_push_pose(box_scene, open_q) -> np.ndarray:
    """Palm normal +x, fingers straight up, the hand's front 2 mm behind the box's −x face."""
    return flat_pose(box_scene, open_q)


@pytest.fixture(scope="session")
def unstable_scene(menagerie_root):
    """The box scene with explicit Euler and stiff finger servos: it blows up in ~10 steps."""
    from dexnoma.sim.scene import SceneConfig, build_scene

    mesh = box_mesh()
    cfg = SceneConfig(integrator="euler", finger_kp=1e7, timestep=0.01, weld_timeconst=0.02)
    return build_scene(mesh, [mesh], cfg)
