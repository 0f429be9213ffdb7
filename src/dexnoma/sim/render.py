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
from dexnoma.sim.scene import ROLE_OBJECT, Scene
from dexnoma.types import PushDirection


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


TARGET_RGBA = (0.1, 0.75, 0.2, 0.55)  # the target region (success radius) on the table


def add_discs(scn: mujoco.MjvScene, discs) -> None:
    """Draw flat discs ``(center (2|3,), radius, rgba)`` on the table top (visual only:
    targets, goals and obstacles the physics does not know about)."""
    for center, radius, rgba in discs:
        if scn.ngeom >= scn.maxgeom:
            return
        pos = np.array([center[0], center[1], 0.001])
        mujoco.mjv_initGeom(
            scn.geoms[scn.ngeom],
            mujoco.mjtGeom.mjGEOM_CYLINDER,
            np.array([radius, 0.001, 0.0]),
            pos,
            np.eye(3).reshape(-1),
            np.asarray(rgba, dtype=np.float32),
        )
        scn.ngeom += 1


def travel_view_distance(scene: Scene, travel: float, fovy_deg: float | None = None) -> float:
    """A free camera's distance (m) at which the object's whole travel, ``travel`` plus
    its footprint and a margin, fits in the vertical field of view."""
    fovy = float(scene.model.vis.global_.fovy if fovy_deg is None else fovy_deg)
    object_geoms = np.flatnonzero(scene.geom_role == ROLE_OBJECT)
    radius = float(scene.model.geom_rbound[object_geoms].max()) if object_geoms.size else 0.1
    span = travel + 2.0 * radius + 0.15  # start to target, the object, the hand's reach
    return max(0.6, 0.5 * span / np.tan(np.radians(0.5 * fovy)) * 1.2)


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
    u = PushDirection.of(u_dir).vector
    renderer = open_renderer(scene.model, width, height)
    frames: list[np.ndarray] = []
    data = scene.make_data()
    try:
        scene.reset(data, np.asarray(pose, dtype=np.float64))
        start = scene.object_center(data)
        target = start + config.distance * u
        cam = _camera(0.5 * (start + target), u, travel_view_distance(scene, config.distance))
        opt = mujoco.MjvOption()
        opt.flags[mujoco.mjtVisFlag.mjVIS_CONTACTPOINT] = True
        marker = [(target, config.success_distance, TARGET_RGBA)]

        def record(d: mujoco.MjData) -> None:
            renderer.update_scene(d, camera=cam, scene_option=opt)
            add_discs(renderer.scene, marker)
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
