"""Render, then sample, in one process: with the default (CUDA) torch, triton and Mesa's
LLVM must not meet in the wrong order (``dexnoma.llvm_order``). Each case runs in a fresh
interpreter, since the order is a property of the process and a wrong one is a segfault."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
import textwrap

import pytest

SPHERE = "<mujoco><worldbody><geom type='sphere' size='.1'/></worldbody></mujoco>"


def _run(code: str) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    env.setdefault("MUJOCO_GL", "egl")
    return subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)],
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
    )


def _skip_without_gl(proc: subprocess.CompletedProcess) -> None:
    if proc.returncode == 3:
        pytest.skip(f"no offscreen OpenGL here: {proc.stdout.strip()[-200:]}")


def test_render_then_sample_the_shipped_model():
    proc = _run(
        f"""
        import sys
        import mujoco
        import numpy as np
        from dexnoma.errors import ConfigError
        from dexnoma.sim.render import open_renderer

        model = mujoco.MjModel.from_xml_string("{SPHERE}")
        data = mujoco.MjData(model)
        try:
            renderer = open_renderer(model, 64, 48)
        except ConfigError as exc:
            print(exc)
            sys.exit(3)
        mujoco.mj_forward(model, data)
        renderer.update_scene(data)
        image = renderer.render()
        renderer.close()
        assert image.shape == (48, 64, 3) and image.std() > 0, image.shape

        from dexnoma.generative.sampling import sample
        bps = np.random.default_rng(0).uniform(0.0, 0.1, 4096).astype(np.float32)
        poses = sample(None, bps, n=4, seed=0)
        assert poses.shape == (4, 25) and np.isfinite(poses).all()
        print("ok", "triton" in sys.modules)
        """
    )
    _skip_without_gl(proc)
    assert proc.returncode == 0, (proc.returncode, proc.stderr[-2000:])
    assert proc.stdout.startswith("ok")
    if importlib.util.find_spec("triton") is not None:
        assert proc.stdout.strip() == "ok True"  # triton was there, and it was loaded


@pytest.mark.skipif(importlib.util.find_spec("triton") is None, reason="triton not installed")
def test_a_foreign_renderer_first_is_an_error_not_a_crash():
    proc = _run(
        f"""
        import sys
        import mujoco
        from dexnoma.errors import ConfigError
        from dexnoma.generative.config import SchedulerConfig
        from dexnoma.generative.diffusion import sampling_scheduler

        model = mujoco.MjModel.from_xml_string("{SPHERE}")
        try:
            renderer = mujoco.Renderer(model, 48, 64)
        except Exception as exc:
            print(exc)
            sys.exit(3)
        try:
            sampling_scheduler(SchedulerConfig(), "ddim", 10)
        except ConfigError as exc:
            print("error:", exc)
            sys.exit(0)
        print("no error: triton loaded without a crash")
        """
    )
    _skip_without_gl(proc)
    assert proc.returncode == 0, (proc.returncode, proc.stderr[-2000:])
    # either Mesa's LLVM was mapped and we refused with a message, or it was not (a GPU
    # driver's GL) and triton loaded fine; never a crash
    assert proc.stdout.startswith(("error: an OpenGL renderer", "no error")), proc.stdout
