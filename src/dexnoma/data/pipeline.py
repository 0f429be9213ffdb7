"""One work unit: canonicalise, synthesise, validate, augment, encode; returns its shard.

The unit runs single-threaded (parallelism is across units), so the same unit and seed
give the same shard on any backend.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field

import numpy as np

from dexnoma.data.shards import Shard
from dexnoma.data.units import UnitSpec
from dexnoma.errors import ConfigError, DexnomaError

# The version of what a recipe makes, per task: bumped when the same recipe would make
# other data. Grasp 2 (16 December): E_fc's torque in object radii (the grasp default,
# docs/sim.md) and the squeeze-plan labels; push and pull are unchanged since 1.
GENERATOR_VERSIONS = {"push": "1", "pull": "1", "grasp": "2"}


def generator_version(task: str) -> str:
    """The generator version of a recipe of ``task``."""
    if task not in GENERATOR_VERSIONS:
        raise ConfigError(f"task must be one of {sorted(GENERATOR_VERSIONS)}, got {task!r}")
    return GENERATOR_VERSIONS[task]


@dataclass(frozen=True)
class GenerateConfig:
    """The full recipe of a dataset (saved as ``config.json`` in it)."""

    directions: int = 8
    scales: tuple[float, ...] = (1.0,)
    seed: int = 0
    task: str = "push"
    hand: str = "allegro"
    poses_per_unit: int = 64
    # Defaults chosen by measurement (docs/synthesis.md, "Settings by measurement").
    iterations: int = 200
    schedule: str = "compressed"  # "table4" (as written) or "compressed" (to the budget)
    weights: dict = field(default_factory=dict)  # overrides of EnergyWeights fields
    ff_form: str = "spread"  # E_ff: "spread" (Get a Grip) or "hinge" (2 cm)
    augment: bool = True
    bps_cloud_points: int = 4096
    split_fractions: tuple[float, float, float] = (0.8, 0.1, 0.1)
    validate: dict = field(default_factory=dict)  # overrides of ValidateConfig fields

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def optimizer(self):
        """The synthesis optimiser of this recipe (Table IV, compressed if asked)."""
        from dexnoma.synthesis.optimizer import OptimizerConfig

        opt = OptimizerConfig(iterations=self.iterations)
        return opt.compressed() if self.schedule == "compressed" else opt

    def energy(self):
        """The synthesis energy of this recipe, or ``None`` for the task's default."""
        from dexnoma.synthesis.energy import EnergyConfig, EnergyWeights

        if not self.weights and self.ff_form == EnergyConfig.ff_form:
            return None
        if self.task == "grasp":
            raise ConfigError("weights and ff_form apply to push and pull recipes")
        names = {f.name for f in dataclasses.fields(EnergyWeights)}
        unknown = sorted(set(self.weights) - names)
        if unknown:
            raise ConfigError(f"unknown energy weight(s) {unknown}; valid: {sorted(names)}")
        weights = dataclasses.replace(EnergyWeights(), **self.weights)
        return EnergyConfig(weights=weights, ff_form=self.ff_form)

    def validate_recipe(self) -> None:
        if self.schedule not in ("table4", "compressed"):
            raise ConfigError(f"schedule must be table4 or compressed, got {self.schedule!r}")
        if self.ff_form not in ("hinge", "spread"):
            raise ConfigError(f"ff_form must be hinge or spread, got {self.ff_form!r}")
        self.energy()


def rotate_about_z(angle: float) -> np.ndarray:
    """``(4, 4)`` rotation about z by ``angle`` (rad)."""
    c, s = math.cos(angle), math.sin(angle)
    T = np.eye(4)
    T[:2, :2] = [[c, -s], [s, c]]
    return T


def canonical_object(path: str, scale: float, direction_angle: float):
    """The object-frame mesh and its convex parts, rotated about z by ``-direction_angle``
    into the direction-canonical frame (push = +x). Returns ``(mesh, parts)``."""
    from dexnoma.objects.decompose import convex_decomposition
    from dexnoma.objects.load import load_object

    mesh, _ = load_object(path, scale=scale)
    parts = convex_decomposition(mesh).parts  # cached by the object-frame mesh
    T = rotate_about_z(-direction_angle)
    mesh.apply_transform(T)
    return mesh, [p.copy().apply_transform(T) for p in parts]


def _squeeze_labels(mesh, parts, poses: np.ndarray, hand: str, vcfg) -> dict[str, np.ndarray]:
    """The grasp filter's scores of every grasp (``synthesis/grasp_filter.py``; geometry
    only, so a model or a selection may use them without reading the test's outcome), in
    the DexGraspBench scene of the recipe's validation settings ``vcfg``."""
    from dexnoma.synthesis.grasp_filter import grasp_scores

    scores = grasp_scores(mesh, parts, poses, hand=hand, dgb=vcfg.dexgraspbench)
    return {
        name: values.astype(np.float32) if values.dtype.kind == "f" else values
        for name, values in scores.items()
    }


def run_unit(unit: UnitSpec, config: GenerateConfig) -> Shard:
    """Solve one unit; an object that cannot be loaded gives a shard with ``error`` set."""
    import torch

    torch.set_num_threads(1)
    t0 = time.perf_counter()
    meta = {
        "unit": dataclasses.asdict(unit),
        "unit_id": unit.unit_id,
        "seed": unit.seed(config.seed),
        "generator_version": generator_version(config.task),
    }
    try:
        return _run(unit, config, meta, t0)
    except DexnomaError as exc:
        meta.update(error=str(exc), seconds=time.perf_counter() - t0)
        return Shard({}, meta)


def _run(unit: UnitSpec, config: GenerateConfig, meta: dict, t0: float) -> Shard:
    from dexnoma.objects.bps import bps_encode
    from dexnoma.objects.pointcloud import sample_surface
    from dexnoma.sim.validate import ObjectSim, ValidateConfig, validate
    from dexnoma.synthesis.run import SynthesisConfig, synthesize

    seed = meta["seed"]
    mesh, parts = canonical_object(unit.path, unit.scale, unit.direction_angle)
    t_load = time.perf_counter()

    syn = synthesize(
        mesh,
        SynthesisConfig(
            task=config.task,
            direction=(1.0, 0.0),
            n=config.poses_per_unit,
            hand=config.hand,
            seed=seed,
            batch_size=config.poses_per_unit,
            optimizer=config.optimizer(),
            energy=config.energy(),
        ),
        collision_parts=parts,
    )
    t_syn = time.perf_counter()

    vcfg = dataclasses.replace(ValidateConfig(hand=config.hand), **config.validate)
    sim = ObjectSim.from_mesh(mesh, parts, vcfg)
    report = validate(
        sim, syn.poses, (1.0, 0.0, 0.0), config.task, workers=1, augment=config.augment
    )
    t_val = time.perf_counter()

    cloud, _ = sample_surface(mesh, config.bps_cloud_points, seed=seed)
    bps = bps_encode(cloud)
    t_bps = time.perf_counter()
    labels = report.labels()
    n_orig, n_all = len(syn.poses), len(report.poses)
    source = labels["source_index"]
    origin = np.where(source >= 0, source, np.arange(n_all))  # the optimised pose behind each
    arrays: dict[str, np.ndarray] = {
        "pose": report.poses.astype(np.float32),
        "success": labels["success"],
        "augmented": labels["augmented"],
        "source_index": source.astype(np.int32),
        "reason": labels["reason"],
        "bps": bps.astype(np.float32),
        "energy": syn.energy[origin].astype(np.float32),
        "clearance_shift": syn.clearance_shift[origin].astype(np.float32),
    }
    for name in (
        "distance_to_target",
        "rotation_deg",
        "tilt_deg",
        "initial_penetration",
        "contact_fraction",
        "sim_time",
        "wall_time",
    ):
        arrays[name] = labels[name].astype(np.float32)
    for name in ("toppled", "hand_table_contact"):
        arrays[name] = labels[name]
    arrays["num_hand_object_contacts"] = labels["num_hand_object_contacts"].astype(np.int32)
    if config.task == "grasp":  # DexGraspBench's metrics of every grasp (docs/sim.md)
        for name in sorted(k for k in labels if k.startswith("dgb_")):
            values = np.asarray(labels[name])
            arrays[name] = values.astype(np.float32) if values.dtype.kind == "f" else values
        arrays.update(_squeeze_labels(mesh, parts, report.poses, config.hand, vcfg))
    for name, values in syn.terms.items():
        arrays[f"energy_{name}"] = values[origin].astype(np.float32)
    summary = report.summary()
    t_end = time.perf_counter()
    meta.update(
        num_optimised=n_orig,
        num_poses=n_all,
        num_success=int(arrays["success"].sum()),
        num_success_optimised=summary["num_success"],
        num_augment_trials=summary["num_augment_trials"],
        seconds=t_end - t0,
        seconds_stages={
            "load": t_load - t0,
            "synthesis": t_syn - t_load,
            "validation": t_val - t_syn,
            "bps": t_bps - t_val,
            "labels": t_end - t_bps,  # the squeeze plan's, for grasps
        },
    )
    return Shard(arrays, meta)
