"""Offscreen rendering of a push (slow: CPU OpenGL)."""

from __future__ import annotations

import pytest

from dexnoma.errors import ConfigError


@pytest.mark.slow
def test_render_push_writes_frames(box_scene, flat_push_pose, tmp_path):
    pytest.importorskip("imageio")
    from dexnoma.sim.render import render_push

    try:
        out = render_push(box_scene, flat_push_pose, (1, 0), tmp_path, width=160, height=120)
    except ConfigError as exc:  # no GL context here: MUJOCO_GL=egl or osmesa
        pytest.skip(str(exc))
    assert out["success"] and out["frames"] == 69
    assert len(list(tmp_path.glob("frame_*.png"))) == 69
