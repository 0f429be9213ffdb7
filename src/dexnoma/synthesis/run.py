"""``synthesize``: initialise, optimise and label hand poses for one object and task.

    from dexnoma.synthesis.run import SynthesisConfig, synthesize
    result = synthesize(mesh, SynthesisConfig(task="push", direction=(1, 0), n=256))
    result.poses        # (n, 25) object frame, float32
    result.terms        # {term: (n,)} unweighted energy terms

Tasks are configurations of one energy: ``push`` / ``pull`` use E_dir and E_arm (pull
differs from push only in where the robot stands, which matters at the planning stage);
``grasp`` drops them and uses DexGraspNet's weights (see ``docs/synthesis.md``).
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

import numpy as np
import torch
import trimesh

from dexnoma.errors import ConfigError
from dexnoma.hand.model import HandModel, load_hand
from dexnoma.synthesis.clearance import ClearanceConfig, clear_penetration
from dexnoma.synthesis.energy import Energy, EnergyConfig, EnergyWeights, ObjectGeometry
from dexnoma.synthesis.init import InitConfig, grasp_init, push_init
from dexnoma.synthesis.optimizer import OptimizationResult, OptimizerConfig, optimize
from dexnoma.types import push_direction

TASKS = ("push", "pull", "grasp")

GRASP_WEIGHTS = EnergyWeights(
    fc=1.0,
    dis=100.0,
    pen=100.0,
    spen=10.0,
    joints=1.0,
    ff=0.0,
    fp=0.0,
    tpen=100.0,
    dir=0.0,
    arm=0.0,
)


@dataclass(frozen=True)
class SynthesisConfig:
    """Everything that determines a synthesis run (saved beside its output)."""

    task: str = "push"
    direction: tuple[float, float] = (1.0, 0.0)
    n: int = 256
    hand: str = "allegro"
    seed: int = 0
    batch_size: int = 512
    dtype: str = "float32"
    device: str = "cpu"
    energy: EnergyConfig | None = None  # None: the task's default
    optimizer: OptimizerConfig = field(default_factory=OptimizerConfig)
    init: InitConfig = field(default_factory=InitConfig)
    clearance: ClearanceConfig = field(default_factory=ClearanceConfig)
    sdf_resolution: int = 96
    grasp_contacts: str = "tips"  # grasp: "tips" (one per fingertip) or "any" (as pushes)

    def resolved_energy(self) -> EnergyConfig:
        if self.energy is not None:
            return self.energy
        if self.task == "grasp":  # E_fc's torque in object radii: docs/sim.md
            return EnergyConfig(weights=GRASP_WEIGHTS, use_direction=False, fc_form="radius")
        return EnergyConfig()

    def validate(self) -> None:
        if self.task not in TASKS:
            raise ConfigError(f"unknown task {self.task!r}; valid: {', '.join(TASKS)}")
        if self.n < 1 or self.batch_size < 1 or self.optimizer.iterations < 0:
            raise ConfigError("n and batch size must be >= 1 and iterations >= 0")
        if self.grasp_contacts not in ("tips", "any"):
            raise ConfigError(f"grasp_contacts must be tips or any, got {self.grasp_contacts!r}")
        if self.dtype not in ("float32", "float64"):
            raise ConfigError(f"dtype must be float32 or float64, got {self.dtype!r}")
        ff_form = self.resolved_energy().ff_form
        if ff_form not in ("hinge", "spread"):
            raise ConfigError(f"ff_form must be hinge or spread, got {ff_form!r}")
        fc_form = self.resolved_energy().fc_form
        if fc_form not in ("unit", "radius", "squeeze"):
            raise ConfigError(f"fc_form must be unit, radius or squeeze, got {fc_form!r}")
        fc_friction = self.resolved_energy().fc_friction
        if fc_friction < 0 or (fc_friction > 0 and fc_form == "squeeze"):
            raise ConfigError(
                f"fc_friction must be >= 0 and 0 with fc_form squeeze, got {fc_friction}"
            )
        if fc_form == "squeeze" and (self.task != "grasp" or self.grasp_contacts != "tips"):
            raise ConfigError(
                "fc_form squeeze weighs fingertip contacts: use it with task grasp and "
                "grasp_contacts tips"
            )
        push_direction(self.direction)

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["energy"] = dataclasses.asdict(self.resolved_energy())
        return d


@dataclass
class SynthesisResult:
    """``poses (n, D)`` float32 in the object frame, ``energy (n,)``, ``terms {name: (n,)}``,
    ``contact_idx (n, k)``, mean-energy and acceptance histories per batch; ``seconds``:
    the optimiser alone; ``setup_seconds``: the object geometry (collision mesh, SDF grid,
    surface samples)."""

    poses: np.ndarray
    energy: np.ndarray
    terms: dict[str, np.ndarray]
    contact_idx: np.ndarray
    clearance_shift: np.ndarray
    energy_history: list[list[float]]
    acceptance_history: list[list[float]]
    seconds: float
    config: SynthesisConfig
    setup_seconds: float = 0.0


def collision_mesh(mesh: trimesh.Trimesh, parts) -> trimesh.Trimesh:
    """The geometry MuJoCo collides with: the union of the convex parts' hulls (a convex
    decomposition bulges slightly outside a non-convex mesh). Falls back to ``mesh``."""
    from dexnoma.errors import MeshError
    from dexnoma.objects.shapes import union

    if not parts:
        return mesh
    hulls = [p.convex_hull for p in parts]
    if len(hulls) == 1:
        return hulls[0]
    try:
        return union(hulls)
    except (MeshError, ValueError):
        return mesh


def object_geometry(
    mesh: trimesh.Trimesh,
    dtype: torch.dtype,
    device: str,
    resolution: int = 96,
    num_points: int = 2048,
    seed: int = 0,
):
    """The energy's view of an object: grid SDF, surface points, centre of mass."""
    from dexnoma.objects.pointcloud import sample_surface
    from dexnoma.objects.sdf import ObjectSDF

    sdf = ObjectSDF.from_mesh(mesh, resolution=resolution).to(device=device, dtype=dtype)
    points, _ = sample_surface(mesh, num_points, seed=seed)
    # trimesh caches the centre read-only; torch.tensor copies it
    center = mesh.center_mass if mesh.is_watertight else mesh.bounding_box.centroid
    return ObjectGeometry(
        sdf=sdf.query,
        surface_points=torch.as_tensor(points, dtype=dtype, device=device),
        center=torch.tensor(np.array(center), dtype=dtype, device=device),
        inside_box=torch.as_tensor(sdf.negative_box, dtype=dtype, device=device),
    )


def synthesize(
    mesh: trimesh.Trimesh,
    config: SynthesisConfig,
    hand: HandModel | None = None,
    progress=None,
    collision_parts=None,
) -> SynthesisResult:
    """Run the optimiser over ``config.n`` poses in batches of ``config.batch_size``.

    ``mesh`` must already be in the object frame. ``collision_parts``: the convex parts
    the simulator will collide with; when given, the energy uses their union (so that a
    pose clear of it is clear in MuJoCo). ``progress``: optional callable ``(poses_done)``
    called after each batch.
    """
    config.validate()
    dtype = getattr(torch, config.dtype)
    hand = (hand or load_hand(config.hand)).to(dtype, config.device)
    t_setup = time.perf_counter()
    geometry = object_geometry(
        collision_mesh(mesh, collision_parts),
        dtype,
        config.device,
        config.sdf_resolution,
        seed=config.seed,
    )
    setup_seconds = time.perf_counter() - t_setup
    u = torch.tensor(push_direction(config.direction), dtype=dtype, device=config.device)
    energy, opt_config = _task_energy(hand, geometry, u, config)
    init_gen = torch.Generator().manual_seed(config.seed)
    opt_gen = torch.Generator(device=config.device).manual_seed(config.seed + 1)
    batches: list[OptimizationResult] = []
    for start in range(0, config.n, config.batch_size):
        b = min(config.batch_size, config.n - start)
        if config.task == "grasp":
            pose0 = grasp_init(hand, geometry.surface_points, b, init_gen, config.init)
        else:
            pose0 = push_init(hand, geometry.surface_points, u, b, init_gen, config.init)
        limits = (hand.joint_lower, hand.joint_upper)
        batches.append(
            optimize(energy, pose0, energy.num_local, opt_config, opt_gen, joint_limits=limits)
        )
        if progress is not None:
            progress(start + b)
    terms = {k: torch.cat([r.terms[k] for r in batches]).cpu().numpy() for k in batches[0].terms}
    poses = torch.cat([r.pose for r in batches])
    shift = torch.zeros(len(poses), dtype=dtype, device=config.device)
    if config.clearance.enabled:
        clearance = config.clearance.for_task(config.task)
        poses, shift = clear_penetration(hand, poses, geometry, clearance)
    return SynthesisResult(
        poses=poses.cpu().numpy().astype(np.float32),
        clearance_shift=shift.cpu().numpy(),
        energy=torch.cat([r.energy for r in batches]).cpu().numpy(),
        terms=terms,
        contact_idx=energy.global_index(torch.cat([r.contact_idx for r in batches])).cpu().numpy(),
        energy_history=[r.energy_history for r in batches],
        acceptance_history=[r.acceptance_history for r in batches],
        seconds=sum(r.seconds for r in batches),
        setup_seconds=setup_seconds,
        config=config,
    )


def _task_energy(hand, geometry, u, config: SynthesisConfig):
    """The energy and optimiser settings of the task: a grasp with ``grasp_contacts ==
    "tips"`` selects one contact per fingertip (``synthesis/grasp_energy.py``)."""
    if config.task != "grasp":
        return Energy(hand, geometry, u, config.resolved_energy(), seed=config.seed), (
            config.optimizer
        )
    if config.grasp_contacts == "any":
        energy = Energy(hand, geometry, None, config.resolved_energy(), seed=config.seed)
        return energy, config.optimizer
    from dexnoma.synthesis.grasp_energy import TipContactEnergy

    energy = TipContactEnergy(hand, geometry, config.resolved_energy(), seed=config.seed)
    return energy, dataclasses.replace(config.optimizer, num_contacts=energy.num_tips)


def palm_alignment_deg(hand: HandModel, poses: np.ndarray, direction) -> np.ndarray:
    """Angle (deg) between v_palm and u_dir per pose, ``(n,)``."""
    h = hand.to(torch.float64, "cpu")
    v = h.palm_normal(torch.as_tensor(poses, dtype=torch.float64)).numpy()
    u = np.asarray(push_direction(direction))
    return np.degrees(np.arccos(np.clip(v @ u, -1.0, 1.0)))
