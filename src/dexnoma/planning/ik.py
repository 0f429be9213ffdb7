"""Inverse kinematics of the mounted palm with mink (differential IK, a QP per step).

    ik = ArmIK(ArmConfig())
    q, ok = ik.solve(T_world_palm, q_seed)           # (7,), bool
    path, ok = ik.solve_path(targets, q_start)        # (K, 7): track K palm poses in order

Each step solves mink's QP (``daqp``) for a joint velocity that reduces the palm-pose
error, inside the joint limits (``ConfigurationLimit``), with a weak posture task towards
the seed so the redundant joint stays near the start; the step is integrated over
``dt``. A solve succeeds when the position error is below ``pos_tol`` and the rotation
error below ``rot_tol`` within ``max_iters`` steps. ``solve`` retries from a few
deterministic seeds (home, and the home with the wrist turned by ±π/2).

``solve_path`` tracks closely spaced poses (the 1 cm push, descent and retract lines). Each
waypoint first takes damped-least-squares steps from the previous solution
(``dls_iters``, ``mj_jacSite``; about 20 µs a step against about 250 µs for a mink
iteration, which builds its QP in Python); a waypoint whose steps do not converge within
the tolerances, or would leave the joint limits, is solved by mink from the same start.
So every accepted waypoint meets the same tolerances and limits as a mink solution.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import mink
import mujoco
import numpy as np

from dexnoma.planning.robot import PALM_SITE, ArmConfig, arm_ik_model


@dataclass(frozen=True)
class IKConfig:
    """Tolerances (m, rad) and solver settings."""

    pos_tol: float = 1e-3
    rot_tol: float = 1e-2
    max_iters: int = 30  # successful solves converge within 21 steps (docs/deploy.md)
    path_iters: int = 20
    dt: float = 0.1
    damping: float = 1e-3
    posture_cost: float = 1e-3
    solver: str = "daqp"
    dls_iters: int = 3  # damped-least-squares steps per path waypoint before mink (0: mink only)
    dls_damping: float = 1e-2

    def to_dict(self) -> dict:
        return asdict(self)


def se3(T: np.ndarray) -> mink.SE3:
    """A mink ``SE3`` from a ``(4, 4)`` homogeneous transform."""
    return mink.SE3.from_rotation_and_translation(mink.SO3.from_matrix(T[:3, :3]), T[:3, 3])


class ArmIK:
    """Palm-pose IK for the Franka (one instance per thread/process: it holds state)."""

    def __init__(self, arm: ArmConfig | None = None, config: IKConfig | None = None):
        self.arm = ArmConfig() if arm is None else arm
        self.config = IKConfig() if config is None else config
        self.model = arm_ik_model(self.arm)
        self.home = np.asarray(self.arm.home, dtype=np.float64)
        self.lower = self.model.jnt_range[:, 0].copy()
        self.upper = self.model.jnt_range[:, 1].copy()
        self._conf = mink.Configuration(self.model, self.home)
        self._task = mink.FrameTask(
            PALM_SITE, "site", position_cost=1.0, orientation_cost=1.0, lm_damping=1e-3
        )
        self._posture = mink.PostureTask(self.model, cost=self.config.posture_cost)
        self._limits = [mink.ConfigurationLimit(self.model)]
        self._data = mujoco.MjData(self.model)
        self._site = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE, PALM_SITE)
        self._jac = np.zeros((6, self.model.nv))
        self._quat = np.zeros(4)
        self._err = np.zeros(6)

    def _pose_error(self, q: np.ndarray, T: np.ndarray) -> np.ndarray:
        """``(6,)`` world-frame error ``[target − palm position, rotation vector of
        R_target R_palmᵀ]`` at ``q``; leaves the kinematics of ``q`` in ``self._data``."""
        d = self._data
        d.qpos[:] = q
        mujoco.mj_kinematics(self.model, d)
        err = self._err
        err[:3] = T[:3, 3] - d.site_xpos[self._site]
        R = T[:3, :3] @ d.site_xmat[self._site].reshape(3, 3).T
        mujoco.mju_mat2Quat(self._quat, R.ravel())
        mujoco.mju_quat2Vel(err[3:], self._quat, 1.0)
        return err

    def _dls(self, T: np.ndarray, q0: np.ndarray, iters: int) -> tuple[np.ndarray, bool]:
        """Damped-least-squares steps towards ``T (4, 4)`` from ``q0 (7,)``: the joints and
        whether they meet the tolerances inside the joint limits."""
        c, d = self.config, self._data
        q = q0.copy()
        damp = c.dls_damping**2 * np.eye(6)
        pos_tol2, rot_tol2 = c.pos_tol**2, c.rot_tol**2
        for _ in range(iters + 1):
            err = self._pose_error(q, T)
            if err[:3] @ err[:3] < pos_tol2 and err[3:] @ err[3:] < rot_tol2:
                return q, True
            mujoco.mj_comPos(self.model, d)
            mujoco.mj_jacSite(self.model, d, self._jac[:3], self._jac[3:], self._site)
            J = self._jac
            q = q + J.T @ np.linalg.solve(J @ J.T + damp, err)
            if (q < self.lower).any() or (q > self.upper).any():
                return q, False
        return q, False

    def seeds(self) -> list[np.ndarray]:
        """Deterministic start configurations for ``solve``."""
        out = []
        for dq7 in (0.0, np.pi / 2, -np.pi / 2):
            q = self.home.copy()
            q[6] = np.clip(q[6] + dq7, self.lower[6], self.upper[6])
            out.append(q)
        return out

    def palm_pose(self, q: np.ndarray) -> np.ndarray:
        """``(4, 4)`` world palm pose at arm joints ``q (7,)``."""
        self._data.qpos[:] = q
        mujoco.mj_kinematics(self.model, self._data)
        T = np.eye(4)
        T[:3, :3] = self._data.site_xmat[self._site].reshape(3, 3)
        T[:3, 3] = self._data.site_xpos[self._site]
        return T

    def _converge(self, target: mink.SE3, q0: np.ndarray, iters: int) -> tuple[np.ndarray, bool]:
        c = self.config
        conf = self._conf
        conf.update(q0)
        self._task.set_target(target)
        self._posture.set_target(q0)
        for _ in range(iters + 1):
            err = self._task.compute_error(conf)
            if np.linalg.norm(err[:3]) < c.pos_tol and np.linalg.norm(err[3:]) < c.rot_tol:
                return conf.q.copy(), True
            try:
                v = mink.solve_ik(
                    conf,
                    [self._task, self._posture],
                    c.dt,
                    c.solver,
                    c.damping,
                    limits=self._limits,
                )
            except mink.NoSolutionFound:
                return conf.q.copy(), False
            conf.integrate_inplace(v, c.dt)
        return conf.q.copy(), False

    def solve(self, T_world_palm: np.ndarray, q_seed: np.ndarray | None = None):
        """Joint angles ``(7,)`` placing the palm at ``T_world_palm (4, 4)``, and success."""
        target = se3(np.asarray(T_world_palm, dtype=np.float64))
        seeds = self.seeds() if q_seed is None else [np.asarray(q_seed, float), *self.seeds()]
        best = seeds[0]
        for q0 in seeds:
            q, ok = self._converge(target, q0, self.config.max_iters)
            if ok:
                return q, True
            best = q
        return best, False

    def solve_path(self, targets: np.ndarray, q_start: np.ndarray):
        """Track palm poses ``targets (K, 4, 4)`` from ``q_start``; ``(K, 7)`` and success.

        Each waypoint starts from the previous solution (a continuous joint path); the
        path fails at the first waypoint that does not converge.
        """
        q = np.asarray(q_start, dtype=np.float64)
        out = np.empty((len(targets), 7))
        for k, T in enumerate(targets):
            q_dls, ok = (
                self._dls(T, q, self.config.dls_iters) if self.config.dls_iters else (q, False)
            )
            if ok:
                q = out[k] = q_dls
                continue
            q, ok = self._converge(se3(T), q, self.config.path_iters)
            out[k] = q
            if not ok:
                return out[: k + 1], False
        return out, True
