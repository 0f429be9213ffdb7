"""Pictures and videos of the arm scene: the chosen pose, and an execution as an MP4.

    png = render_configuration(scene, q_arm, q_hand, object_qpos, "chosen.png", center, u)
    video = ExecutionVideo(scene, center, u, fps=25); execute(..., recorder=video)
    video.save("execution.mp4")

Needs an OpenGL context: ``MUJOCO_GL=egl`` (or ``osmesa``) on a machine without a display.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from dexnoma.sim.render import add_discs, open_renderer
from dexnoma.sim.scene import Scene

WIDTH, HEIGHT = 640, 480  # multiples of 16 (H.264 macro blocks)


def arm_camera(center: np.ndarray, u: np.ndarray, distance: float = 1.4) -> mujoco.MjvCamera:
    """A free camera looking at ``center`` across the push direction ``u``, from above."""
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = np.asarray(center, float) + np.array([0.0, 0.0, 0.12])
    cam.distance = distance
    cam.azimuth = float(np.degrees(np.arctan2(u[1], u[0]))) + 120.0
    cam.elevation = -28.0
    return cam


def render_configuration(
    scene: Scene,
    q_arm: np.ndarray,
    q_hand: np.ndarray,
    object_qpos: np.ndarray,
    path: str | Path,
    center: np.ndarray,
    u: np.ndarray,
) -> Path:
    """Write a PNG of the arm at ``q_arm (7,)``, fingers ``q_hand (J,)``, object at
    ``object_qpos (7,)``."""
    import imageio.v3 as iio

    data = mujoco.MjData(scene.model)
    data.qpos[scene.arm_qpos] = q_arm
    data.qpos[scene.finger_qpos] = q_hand
    data.qpos[scene.object_qpos : scene.object_qpos + 7] = object_qpos
    mujoco.mj_forward(scene.model, data)
    renderer = open_renderer(scene.model, WIDTH, HEIGHT)
    try:
        renderer.update_scene(data, camera=arm_camera(center, u))
        image = renderer.render().copy()
    finally:
        renderer.close()
    path = Path(path)
    iio.imwrite(path, image)
    return path


class ExecutionVideo:
    """A recorder for ``execute``: keeps a frame every ``1 / fps`` s of simulated time.

    Video frames are drawn without shadows and reflections (half the software-rendering
    time: about 60 ms instead of 120 ms a frame with Mesa on a CPU).
    """

    def __init__(
        self,
        scene: Scene,
        center: np.ndarray,
        u: np.ndarray,
        fps: int = 20,
        distance: float = 1.4,
        discs: list[tuple[np.ndarray, float, tuple]] = (),
    ):
        self.renderer = open_renderer(scene.model, WIDTH, HEIGHT)
        self.camera = arm_camera(center, u, distance)
        self.discs = list(discs)
        self.fps = int(fps)
        self.frames: list[np.ndarray] = []
        self._next = None

    def __call__(self, data: mujoco.MjData, phase: str) -> None:
        if self._next is None:
            self._next = float(data.time)
        if data.time + 1e-9 < self._next:
            return
        self._next += 1.0 / self.fps
        self.renderer.update_scene(data, camera=self.camera)
        self.renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
        self.renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
        add_discs(self.renderer.scene, self.discs)
        self.frames.append(self.renderer.render().copy())

    def save(self, path: str | Path) -> Path | None:
        """Write the MP4 (H.264); ``None`` when there are no frames."""
        import imageio.v3 as iio

        self.renderer.close()
        if not self.frames:
            return None
        path = Path(path)
        iio.imwrite(path, np.stack(self.frames), fps=self.fps, codec="libx264")
        return path
