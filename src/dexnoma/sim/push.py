"""The paper's push/pull test (§III-A): translate the wrist 20 cm along ``u_dir``.

    result = push_trial(scene, data, pose, u_dir, PushConfig())

Phases (the object frame is the world frame; the object starts at rest in its object-frame
pose, the hand at the pre-contact pose H, fingers held at H's joints throughout):

1. settle ``settle_time`` with the wrist held at H;
2. push: the wrist target moves ``distance`` along ``u_dir`` at ``speed``;
3. hold ``hold_time`` at the end, so the object comes to rest.

Success iff the object's centre of mass ends within ``success_distance`` (xy) of the
target (initial centre + distance · u_dir) and its orientation changed by at most
``max_rotation_deg``. A pose that starts more than ``max_initial_penetration`` inside the
object or the table fails without being simulated.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass

import mujoco
import numpy as np

from dexnoma.errors import ConfigError
from dexnoma.sim.scene import ROLE_HAND, ROLE_OBJECT, ROLE_TABLE, Scene
from dexnoma.sim.trial import (
    NumericalGuard,
    TrialResult,
    penetration_failure,
    quat_angle_deg,
    tilt_deg,
)


@dataclass(frozen=True)
class PushConfig:
    """Push test parameters (SI; angles in degrees).

    ``check_every``: steps between the numerical / contact checks (the contact metrics are
    sampled at that rate; the checks cost Python time, the steps run in C).
    """

    distance: float = 0.2
    speed: float = 0.1
    settle_time: float = 0.2
    hold_time: float = 0.5
    success_distance: float = 0.03
    max_rotation_deg: float = 45.0
    topple_tilt_deg: float = 45.0
    not_moved_distance: float = 0.02
    max_initial_penetration: float = 0.001
    max_velocity: float = 10.0
    max_angular_velocity: float = 1000.0
    check_every: int = 10

    def validate(self) -> None:
        if self.distance <= 0 or self.speed <= 0:
            raise ConfigError("push distance and speed must be positive")
        if self.settle_time < 0 or self.hold_time < 0 or self.check_every < 1:
            raise ConfigError("settle/hold times must be >= 0 and check_every >= 1")

    def to_dict(self) -> dict:
        return asdict(self)

    def num_steps(self, timestep: float) -> tuple[int, int, int]:
        """Steps in the settle, push and hold phases."""
        return (
            int(round(self.settle_time / timestep)),
            max(1, int(round(self.distance / self.speed / timestep))),
            int(round(self.hold_time / timestep)),
        )


def _as_direction(u_dir) -> np.ndarray:
    u = np.asarray(u_dir, dtype=np.float64).reshape(-1)
    if u.size == 2:
        u = np.array([u[0], u[1], 0.0])
    if u.size != 3 or abs(u[2]) > 1e-9 or not np.linalg.norm(u) > 1e-9:
        raise ConfigError("u_dir must be a non-zero direction in the table plane (z = 0)")
    return u / np.linalg.norm(u)


def push_trial(
    scene: Scene,
    data: mujoco.MjData,
    pose: np.ndarray,
    u_dir,
    config: PushConfig | None = None,
    recorder=None,
) -> TrialResult:
    """Simulate one push of ``pose (9 + J,)`` along ``u_dir``; never raises on bad physics.

    ``recorder(data)``, if given, is called every ``check_every`` steps (rendering).
    """
    config = PushConfig() if config is None else config
    u = _as_direction(u_dir)
    t_start = time.perf_counter()
    res = TrialResult(success=False, reason="ok")
    pose = np.asarray(pose, dtype=np.float64)
    guard = NumericalGuard(config.max_velocity, config.max_angular_velocity, scene.linear_dofs)
    if not np.isfinite(pose).all():
        res.reason, res.detail = "numerical_nan", "the pose has NaN/inf values"
        res.wall_time = time.perf_counter() - t_start
        return res
    scene.reset(data, pose)
    trouble = guard.check(data)
    if trouble is None and penetration_failure(scene, data, config.max_initial_penetration, res):
        res.wall_time = time.perf_counter() - t_start
        return res
    model = scene.model
    c0 = scene.object_center(data)
    q0 = scene.object_pose(data)[3:]
    target = c0 + config.distance * u
    wrist0 = data.mocap_pos[scene.mocap].copy()
    n_settle, n_push, n_hold = config.num_steps(model.opt.timestep)
    total = n_settle + n_push + n_hold
    step_len = config.distance / n_push
    role = scene.geom_role
    every = config.check_every
    mocap_pos = data.mocap_pos[scene.mocap]  # a view: writes go to MuJoCo
    max_contacts = 0
    contact_checks = push_checks = 0
    hand_table = False
    k = 0
    while k < total and trouble is None:
        chunk_end = min(total, k + every)
        if chunk_end <= n_settle or k >= n_settle + n_push:  # wrist still: step in C
            mujoco.mj_step(model, data, nstep=chunk_end - k)
            k = chunk_end
        while k < chunk_end:
            j = k - n_settle
            if 0 <= j < n_push:
                mocap_pos[:] = wrist0 + ((j + 1) * step_len) * u
            mujoco.mj_step(model, data)
            k += 1
        trouble = guard.check(data)
        ncon = data.ncon
        if ncon:
            g = data.contact.geom[:ncon]
            r1, r2 = role[g[:, 0]], role[g[:, 1]]
            hand = (r1 == ROLE_HAND) | (r2 == ROLE_HAND)
            n_ho = int((hand & ((r1 == ROLE_OBJECT) | (r2 == ROLE_OBJECT))).sum())
            hand_table |= bool((hand & ((r1 == ROLE_TABLE) | (r2 == ROLE_TABLE))).any())
        else:
            n_ho = 0
        max_contacts = max(max_contacts, n_ho)
        if n_settle <= k - 1 < n_settle + n_push:
            push_checks += 1
            contact_checks += n_ho > 0
        if recorder is not None:
            recorder(data)
    res.steps = k
    res.sim_time = float(data.time)
    res.num_hand_object_contacts = max_contacts
    res.contact_fraction = contact_checks / push_checks if push_checks else 0.0
    res.hand_table_contact = hand_table
    if trouble is not None:
        res.reason, res.detail = trouble
        res.wall_time = time.perf_counter() - t_start
        return res
    final = scene.object_pose(data)
    c1 = scene.object_center(data)
    res.final_object_pose = final
    res.distance_to_target = float(np.linalg.norm((c1 - target)[:2]))
    res.displacement = float(np.linalg.norm((c1 - c0)[:2]))
    res.rotation_deg = quat_angle_deg(q0, final[3:])
    res.tilt_deg = tilt_deg(final[3:])
    res.toppled = res.tilt_deg > config.topple_tilt_deg
    if res.toppled:
        res.reason = "toppled"
    elif res.rotation_deg > config.max_rotation_deg:
        res.reason = "rotated"
    elif res.distance_to_target > config.success_distance:
        res.reason = "not_moved" if res.displacement < config.not_moved_distance else "off_target"
    else:
        res.success, res.reason = True, "ok"
    res.wall_time = time.perf_counter() - t_start
    return res
