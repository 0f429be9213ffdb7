"""Offscreen rendering of a push trial to PNG frames and an MP4 (``mujoco.Renderer``).

Without a display set ``MUJOCO_GL=egl`` (Mesa's EGL works without a GPU) or
``MUJOCO_GL=osmesa`` (Debian ``libosmesa6``) before Python starts. PNG and MP4 are
written with ``imageio`` (MP4 through ``imageio-ffmpeg``), both installed with the package.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from dexnoma.errors import ConfigError
from dexnoma.llvm_order import load_triton_first
from dexnoma.sim.push import PushConfig, push_trial
from dexnoma.sim.scene import Scene


def open_renderer(model: mujoco.MjModel, width: int, height: int) -> mujoco.Renderer:
    """An offscreen ``mujoco.Renderer``; a missing OpenGL context is a ``ConfigError``.
    Loads triton first where it is installed (``dexnoma.llvm_order``)."""
    load_triton_first()
    try:
        return mujoco.Renderer(model, height=height, width=width)
    except Exception as exc:
        raise ConfigError(
            f"no OpenGL context for offscreen rendering ({str(exc).splitlines()[0]}); "
            "set MUJOCO_GL=egl or MUJOCO_GL=osmesa (apt-get install libosmesa6)"
        ) from None


def _camera(center: np.ndarray, u: np.ndarray, distance: float) -> mujoco.MjvCamera:
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = center
    cam.distance = distance
    # look across the push (from its left side), a little from behind the start
    side = np.degrees(np.arctan2(u[1], u[0])) + 110.0
    cam.azimuth = side
    cam.elevation = -25.0
    return cam


def render_push(
    scene: Scene,
    pose: np.ndarray,
    u_dir,
    out_dir: str | Path,
    config: PushConfig | None = None,
    *,
    width: int = 640,
    height: int = 480,
    video: bool = True,
) -> dict:
    """Run one push trial and write ``frame_XXXX.png`` (one per ``check_every`` steps) and
    ``push.mp4``. Returns ``{"frames", "video", "out", "success", "reason"}``."""
    try:
        import imageio.v3 as iio
    except ImportError as exc:
        raise ConfigError("rendering needs imageio; pip install imageio imageio-ffmpeg") from exc
    config = PushConfig() if config is None else config
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    u = np.array([*np.asarray(u_dir, dtype=float).reshape(-1)[:2], 0.0])
    u /= np.linalg.norm(u)
    renderer = open_renderer(scene.model, width, height)
    frames: list[np.ndarray] = []
    data = scene.make_data()
    try:
        scene.reset(data, np.asarray(pose, dtype=np.float64))
        center = scene.object_center(data) + 0.5 * config.distance * u
        cam = _camera(center, u, 0.75)
        opt = mujoco.MjvOption()
        opt.flags[mujoco.mjtVisFlag.mjVIS_CONTACTPOINT] = True

        def record(d: mujoco.MjData) -> None:
            renderer.update_scene(d, camera=cam, scene_option=opt)
            frames.append(renderer.render().copy())

        record(data)
        result = push_trial(scene, data, pose, u, config, recorder=record)
    finally:
        renderer.close()
    for i, img in enumerate(frames):
        iio.imwrite(out / f"frame_{i:04d}.png", img)
    video_path = None
    if video:
        fps = max(1, int(round(1.0 / (config.check_every * scene.model.opt.timestep))))
        try:
            iio.imwrite(out / "push.mp4", np.stack(frames), fps=fps, codec="libx264")
            video_path = str(out / "push.mp4")
        except Exception:  # no ffmpeg backend: frames only
            video_path = None
    return {
        "out": str(out),
        "frames": len(frames),
        "video": video_path,
        "success": result.success,
        "reason": result.reason,
    }
