"""Open-loop trials stepped in C: batches through ``mujoco.rollout``, one MjData per thread.

    runner = RolloutRunner(scene.model, workers=2, control_spec=WRIST_AND_FINGERS)
    recordings = runner.run(state0, control)   # (N, nstate), (N, T, ncontrol)
    runner.close()

Every trial starts from its own initial state (``mjSTATE_FULLPHYSICS``, taken after
``mj_resetData`` + ``mj_forward``), a zero warm start and cleared warning counters, and gets
``control[i, t]`` (``mj_setState`` with ``control_spec``) before step ``t``: the same
physics, bit for bit, as setting those fields and calling ``mj_step`` from Python, with no
Python between the steps. The recorded state after each step and the sensor values (the
scene's contact sensors, ``scene_index``) are what a trial is judged from.

MuJoCo's roll-out stops a trial at the first warning (NaN/inf reset, full contact buffer,
...) and repeats the last state to the end. One extra step (the last control repeated) is
rolled out so that a warning raised in a trial's last step shows too: a trial ran clean iff
its clock never stood still (a stopped trial repeats its state). A trial that stopped is
run again alone, on one MjData, to read which warnings it raised (rare: the physics is
deterministic, so it stops at the same step; on one thread the last trial's warnings are
read from its MjData directly).
A MuJoCo error in a batch reruns its trials one by one; the failing ones get ``error``.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from mujoco import rollout as mj_rollout

_S = mujoco.mjtState
STATE_SPEC = int(_S.mjSTATE_FULLPHYSICS)
# what a floating-hand trial sets before each step: finger targets and the wrist mocap pose
WRIST_AND_FINGERS = int(_S.mjSTATE_CTRL | _S.mjSTATE_MOCAP_POS | _S.mjSTATE_MOCAP_QUAT)
ACTUATORS = int(_S.mjSTATE_CTRL)  # an arm trial: the servo targets only

_WARNING_NAMES = {int(v): k for k, v in mujoco.mjtWarning.__members__.items() if k != "mjNWARNING"}
_MJ_ERRORS = (mujoco.FatalError, ValueError, FloatingPointError, OverflowError)


@dataclass
class Recording:
    """One trial's roll-out. ``state (T, nstate)``: the state after each step
    (``mjSTATE_FULLPHYSICS``: time, qpos, qvel, act, ...); ``sensordata (T, nsensordata)``:
    the sensors computed in each step (before its integration, like ``data.contact`` after
    ``mj_step``). ``steps``: steps run before a warning stopped the trial (``T`` when none);
    ``warnings``: MuJoCo's warning names; ``error``: a MuJoCo error (nothing was recorded)."""

    state: np.ndarray
    sensordata: np.ndarray
    steps: int
    warnings: tuple[str, ...] = ()
    error: str = ""


def state_slices(model: mujoco.MjModel) -> tuple[slice, slice]:
    """``(qpos, qvel)`` column slices of a ``mjSTATE_FULLPHYSICS`` state (column 0: time)."""
    return slice(1, 1 + model.nq), slice(1 + model.nq, 1 + model.nq + model.nv)


def get_state(model: mujoco.MjModel, data: mujoco.MjData, spec: int = STATE_SPEC) -> np.ndarray:
    """``data``'s state vector for ``spec`` (``(mj_stateSize,)``)."""
    out = np.empty(mujoco.mj_stateSize(model, spec))
    mujoco.mj_getState(model, data, out, spec)
    return out


def warning_names(data: mujoco.MjData) -> tuple[str, ...]:
    """The names of MuJoCo's warnings raised in ``data`` (counters > 0)."""
    counts = data.warning.number  # (mjNWARNING,), vectorised: the per-item loop is slow
    return tuple(_WARNING_NAMES.get(i, str(i)) for i, c in enumerate(counts.tolist()) if c)


class RolloutRunner:
    """Roll out batches on ``workers`` threads (``mujoco.rollout``'s C thread pool).

    ``data``: the MjData to step in when ``workers`` is 1 (default a new one).
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        workers: int = 1,
        control_spec: int = WRIST_AND_FINGERS,
        data: mujoco.MjData | None = None,
    ) -> None:
        self.model = model
        self.workers = max(1, int(workers))
        self.control_spec = int(control_spec)
        self._pool = mj_rollout.Rollout(nthread=self.workers if self.workers > 1 else 0)
        if self.workers == 1:
            self._data = [mujoco.MjData(model) if data is None else data]
        else:
            self._data = [mujoco.MjData(model) for _ in range(self.workers)]
        self._single: mj_rollout.Rollout | None = None

    def close(self) -> None:
        self._pool.close()
        if self._single is not None:
            self._single.close()

    def __enter__(self) -> RolloutRunner:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def run(
        self,
        state0: np.ndarray,
        control: np.ndarray,
        models: list[mujoco.MjModel] | None = None,
    ) -> list[Recording]:
        """Roll out ``state0 (N, nstate)`` under ``control (N, T, ncontrol)``; ``models``:
        one model per trial (same sizes as the runner's), e.g. a perturbed copy."""
        state0 = np.ascontiguousarray(state0, dtype=np.float64)
        control = np.asarray(control, dtype=np.float64)
        n, steps = control.shape[:2]
        if n == 0:
            return []
        extra = np.ascontiguousarray(np.concatenate([control, control[:, -1:]], axis=1))
        model = self.model if models is None else list(models)
        try:
            state, sens = self._pool.rollout(
                model, self._data, state0, extra, control_spec=self.control_spec
            )
        except _MJ_ERRORS:
            return [self._one(i, state0, control, models) for i in range(n)]
        clock = np.concatenate([state0[:, :1], state[:, :, 0]], axis=1)  # (N, T + 2)
        clean = (np.diff(clock, axis=1) != 0).all(axis=1)  # no repeated state: never stopped
        out = []
        for i in range(n):
            if clean[i]:
                out.append(Recording(state[i, :steps], sens[i, :steps], steps))
            elif self.workers == 1 and i == n - 1:  # the one MjData still holds its warnings
                ran = _steps_run(state0[i, 0], state[i, :, 0])
                out.append(
                    Recording(state[i, :steps], sens[i, :steps], ran, warning_names(self._data[0]))
                )
            else:
                out.append(self._one(i, state0, control, models, state[i], sens[i]))
        return out

    def _one(self, i, state0, control, models, state=None, sens=None) -> Recording:
        """Trial ``i`` alone on one MjData: its warnings (and its recording, if not given)."""
        if self._single is None:
            self._single = mj_rollout.Rollout(nthread=0)
            self._scratch = mujoco.MjData(self.model)
        steps = control.shape[1]
        model = self.model if models is None else models[i]
        extra = np.concatenate([control[i], control[i, -1:]], axis=0)[None]
        try:
            st, sd = self._single.rollout(
                model, self._scratch, state0[i : i + 1], extra, control_spec=self.control_spec
            )
        except _MJ_ERRORS as exc:
            empty = np.zeros((0, state0.shape[1]))
            return Recording(empty, np.zeros((0, model.nsensordata)), 0, (), _first_line(exc))
        state = st[0] if state is None else state
        sens = sd[0] if sens is None else sens
        ran = _steps_run(state0[i, 0], state[:, 0])
        warned = warning_names(self._scratch) if ran < steps + 1 else ()  # not the extra step's
        return Recording(state[:steps], sens[:steps], min(ran, steps), warned)


def _steps_run(time0: float, times: np.ndarray) -> int:
    """Steps a roll-out ran before a warning stopped it, from its clock ``times (T + 1,)``
    after each step (``T + 1`` if it never stopped). A stopped roll-out repeats its last
    state, so the repeats (an unchanged clock) start right after the step that raised the
    warning; a NaN reset in that step sets the clock back, which is not a repeat."""
    repeats = np.flatnonzero(np.diff(np.concatenate([[time0], times])) == 0)
    return int(repeats[0]) if len(repeats) else len(times)


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__
