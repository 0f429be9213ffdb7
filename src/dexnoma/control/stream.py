"""The simulated world as a closed loop steps it: every stretch is recorded (for the
verdict and the video) and shown to the tracker, the camera that sees the true object.

    world = TrackedWorld(scene, data, tracker)
    ok = world.step(arm_controls(base, scene, q_from, q_to, n))   # False once MuJoCo warned
    run = world.recorded()                                         # planning.execute.Recorded
"""

from __future__ import annotations

import mujoco
import numpy as np

from dexnoma.control.tracker import PoseTracker
from dexnoma.errors import ConfigError
from dexnoma.planning.execute import Recorded, roll
from dexnoma.sim.rollouts import state_slices
from dexnoma.sim.scene import Scene


class TrackedWorld:
    """The simulated world as the loop steps it: records every stretch and shows each
    one to the tracker (the camera sees the true object)."""

    def __init__(self, scene: Scene, data: mujoco.MjData, tracker: PoseTracker):
        self.scene, self.data, self.tracker = scene, data, tracker
        self.t_begin = float(data.time)
        self.parts: list[Recorded] = []
        self.trouble = None
        qp, _ = state_slices(scene.model)
        self._oq = np.arange(qp.start, qp.stop)[scene.object_qpos : scene.object_qpos + 7]
        self._look(np.array([data.time]), self.object_pose()[None])

    def object_pose(self) -> np.ndarray:
        o = self.scene.object_qpos
        return self.data.qpos[o : o + 7].copy()

    @property
    def now(self) -> float:
        return float(self.data.time)

    def _look(self, times: np.ndarray, poses: np.ndarray) -> None:
        self.tracker.capture_until(times, poses)

    def step(self, control: np.ndarray) -> bool:
        """Step ``control (n, nu)``; False once MuJoCo warned (the run then ends)."""
        if not len(control):
            return True
        t0 = self.now
        state, sens, trouble = roll(self.scene.model, self.data, control)
        times = t0 + (np.arange(len(state)) + 1) * self.scene.model.opt.timestep
        self.parts.append(Recorded(state, sens, control, times - self.t_begin))
        self._look(times, state[:, self._oq])
        if trouble is not None:
            self.trouble = trouble
            return False
        return True

    def recorded(self) -> Recorded:
        if not self.parts:
            raise ConfigError("nothing was simulated")
        return Recorded(
            np.concatenate([p.state for p in self.parts]),
            np.concatenate([p.sens for p in self.parts]),
            np.concatenate([p.control for p in self.parts]),
            np.concatenate([p.times for p in self.parts]),
            self.trouble,
        )


def arm_controls(base: np.ndarray, scene: Scene, q_from: np.ndarray, q_to: np.ndarray, n: int):
    """``(n, nu)`` controls moving the arm targets linearly from ``q_from`` to ``q_to``."""
    out = np.repeat(base[None], n, axis=0)
    s = (np.arange(n) + 1) / n
    out[:, scene.arm_ctrl] = q_from + s[:, None] * (q_to - q_from)
    return out
