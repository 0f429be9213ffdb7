"""Physics options of the validation scene (``SceneConfig``) and their MuJoCo enums.

Used by ``dexnoma.sim.scene`` (building the MjSpec, which re-exports it) and
``dexnoma.sim.scene_index`` (the compiled scene keeps its config).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import mujoco

from dexnoma.errors import ConfigError


@dataclass(frozen=True)
class SceneConfig:
    """Physics parameters (SI). Defaults are chosen for speed with a stable push.

    Attributes:
        timestep: integration step (s).
        integrator: ``implicitfast`` (stable with the finger position servos at 4 ms).
        cone: friction cone, ``pyramidal`` (cheaper) or ``elliptic``.
        solver, iterations, ls_iterations: constraint solver (``Newton``, few iterations).
        density: object density (kg/m³); mass = density × mesh volume.
        friction_object, friction_table, friction_hand: sliding friction per geom; MuJoCo
            uses the larger of the two geoms in a contact (object–table 0.5, hand–object 1.0).
        torsional_friction, rolling_friction: the object's other friction coefficients.
        weld_timeconst: time constant (s) of the wrist weld to the mocap target (≥ 2 dt).
        hand_gravcomp: compensate gravity on the hand bodies (a robot arm would).
        finger_kp: gain of the finger position actuators (Menagerie: 10 N·m/rad).
        table_size: half-size of the (visual) table plane (m); collision is infinite.
        table: include the table (the grasp force test runs without it).
        gravity: (m/s²); the grasp force test sets it to zero and applies forces instead.
    """

    timestep: float = 0.004
    integrator: str = "implicitfast"
    cone: str = "pyramidal"
    solver: str = "Newton"
    iterations: int = 10
    ls_iterations: int = 6
    density: float = 500.0
    friction_object: float = 0.5
    friction_table: float = 0.5
    friction_hand: float = 1.0
    torsional_friction: float = 0.005
    rolling_friction: float = 0.0001
    weld_timeconst: float = 0.01
    hand_gravcomp: bool = True
    finger_kp: float = 10.0
    table_size: float = 1.0
    table: bool = True
    gravity: tuple[float, float, float] = (0.0, 0.0, -9.81)

    def validate(self) -> None:
        if not 1e-4 <= self.timestep <= 0.02:
            raise ConfigError(f"timestep must be in [1e-4, 0.02] s, got {self.timestep}")
        if self.integrator not in _INTEGRATORS:
            raise ConfigError(f"integrator must be one of {sorted(_INTEGRATORS)}")
        if self.cone not in _CONES:
            raise ConfigError(f"cone must be one of {sorted(_CONES)}, got {self.cone!r}")
        if self.solver not in _SOLVERS:
            raise ConfigError(f"solver must be one of {sorted(_SOLVERS)}, got {self.solver!r}")
        if self.density <= 0 or self.finger_kp <= 0 or self.iterations < 1:
            raise ConfigError("density, finger_kp and iterations must be positive")
        if self.weld_timeconst < 2 * self.timestep:
            raise ConfigError(
                f"weld_timeconst {self.weld_timeconst} s must be >= 2 x timestep for stability"
            )

    def to_dict(self) -> dict:
        return asdict(self)


_INTEGRATORS = {
    "euler": mujoco.mjtIntegrator.mjINT_EULER,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
    "rk4": mujoco.mjtIntegrator.mjINT_RK4,
}
_CONES = {"pyramidal": mujoco.mjtCone.mjCONE_PYRAMIDAL, "elliptic": mujoco.mjtCone.mjCONE_ELLIPTIC}
_SOLVERS = {
    "Newton": mujoco.mjtSolver.mjSOL_NEWTON,
    "CG": mujoco.mjtSolver.mjSOL_CG,
    "PGS": mujoco.mjtSolver.mjSOL_PGS,
}
