"""Videos show the push's target and frame its whole travel (``sim/render.py``)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from dexnoma.sim.render import TARGET_RGBA, add_discs, travel_view_distance
from dexnoma.sim.scene import ROLE_OBJECT


def test_travel_fits_in_the_field_of_view(box_scene):
    d = travel_view_distance(box_scene, 0.2, fovy_deg=45.0)
    radius = box_scene.model.geom_rbound[box_scene.geom_role == ROLE_OBJECT].max()
    assert 2 * d * np.tan(np.radians(22.5)) >= 0.2 + 2 * radius  # start, target, object
    assert travel_view_distance(box_scene, 0.4, fovy_deg=45.0) > d  # longer push, further


def test_discs_are_drawn_into_the_scene(box_scene):
    scn = mujoco.MjvScene(box_scene.model, maxgeom=2)
    add_discs(scn, [(np.array([0.2, 0.0, 0.0]), 0.03, TARGET_RGBA)] * 3)
    assert scn.ngeom == 2  # full: the third is dropped, no overflow
    g = scn.geoms[0]
    assert g.type == mujoco.mjtGeom.mjGEOM_CYLINDER
    assert g.size[0] == pytest.approx(0.03) and g.pos[0] == pytest.approx(0.2)
    assert g.rgba[3] == pytest.approx(TARGET_RGBA[3])
