"""Label a batch of poses by simulation, and augment the successes.

sim = ObjectSim.from_mesh(mesh, parts, ValidateConfig())
report = validate(sim, poses, u_dir, task="push", workers=2, augment=True)
report.labels()        # success, reason, metrics per pose (originals + kept perturbations)
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field

import numpy as np
import trimesh

from dexnoma.errors import ConfigError
from dexnoma.sim.augment import AugmentConfig, perturb_pose
from dexnoma.sim.dexgraspbench import DexGraspBenchConfig
from dexnoma.sim.grasp import GraspConfig
from dexnoma.sim.grasp_validate import (
    grasp_items,
    grasp_metric_labels,
    grasp_summary,
    grasp_trial,
)
from dexnoma.sim.parallel import run_trials
from dexnoma.sim.push import PushConfig, push_trials
from dexnoma.sim.scene import Scene, SceneConfig, build_scene
from dexnoma.sim.trial import TrialResult

TASKS = ("push", "pull", "grasp")


@dataclass(frozen=True)
class ValidateConfig:
    """Everything that decides a label; saved beside the outputs."""

    scene: SceneConfig = field(default_factory=SceneConfig)
    push: PushConfig = field(default_factory=PushConfig)
    grasp: GraspConfig = field(default_factory=GraspConfig)
    grasp_protocol: str = "dexnoma"  # or "dexgraspbench" (sim/grasp_validate.py)
    dexgraspbench: DexGraspBenchConfig = field(default_factory=DexGraspBenchConfig)
    augment: AugmentConfig = field(default_factory=AugmentConfig)
    hand: str = "allegro"

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class ObjectSim:
    """The scenes for one object (the force-test scene is built on first use)."""

    scene: Scene
    mesh: trimesh.Trimesh
    parts: tuple[trimesh.Trimesh, ...]
    config: ValidateConfig

    @classmethod
    def from_mesh(
        cls, mesh: trimesh.Trimesh, parts: Sequence[trimesh.Trimesh], config: ValidateConfig
    ) -> ObjectSim:
        scene = build_scene(mesh, parts, config.scene, hand=config.hand)
        return cls(scene, mesh, tuple(parts), config)


def simulate(
    sim: ObjectSim,
    poses: np.ndarray,
    u_dir,
    task: str = "push",
    workers: int | None = None,
    progress: Callable[[int, int], None] | None = None,
    pregrasp: np.ndarray | None = None,
) -> list[TrialResult]:
    """One trial per pose ``(N, D)``: the push test (push, pull; ``push_trials``, stepped in
    C) or the grasp tests of ``config.grasp_protocol`` (``run_trials``, a thread pool;
    ``pregrasp (N, D)``: optional pre-grasps for the DexGraspBench protocol)."""
    if task not in TASKS:
        raise ConfigError(f"unknown task {task!r}; valid: {', '.join(TASKS)}")
    poses = np.asarray(poses, dtype=np.float64)
    if task == "grasp":
        items = grasp_items(poses, pregrasp)
        return run_trials(sim.scene, grasp_trial(sim), items, workers, progress)
    if u_dir is None:
        raise ConfigError("a push/pull validation needs a direction; pass --direction X,Y")
    # stepped in C: batches through mujoco.rollout on `workers` threads
    return push_trials(sim.scene, poses, u_dir, sim.config.push, workers, progress)


@dataclass
class ValidationReport:
    """Originals' results, then the kept perturbations (``source`` = index of the original)."""

    poses: np.ndarray  # (N + A, D)
    results: list[TrialResult]  # originals (N) then kept augmented (A)
    source: np.ndarray  # (N + A,) -1 for originals
    num_original: int
    num_augment_trials: int
    seconds: float
    extra: dict[str, np.ndarray] = field(default_factory=dict)  # grasp: dgb_* metrics
    pregrasp_rule: str | None = None  # grasp: how the pre-grasps and squeezes were made

    def labels(self) -> dict[str, np.ndarray]:
        r = self.results
        return {
            "success": np.array([x.success for x in r], dtype=bool),
            "reason": np.array([x.reason for x in r], dtype="<U24"),
            "final_object_pose": np.array([x.final_object_pose for x in r], dtype=np.float64),
            "distance_to_target": np.array([x.distance_to_target for x in r]),
            "displacement": np.array([x.displacement for x in r]),
            "rotation_deg": np.array([x.rotation_deg for x in r]),
            "tilt_deg": np.array([x.tilt_deg for x in r]),
            "toppled": np.array([x.toppled for x in r], dtype=bool),
            "hand_table_contact": np.array([x.hand_table_contact for x in r], dtype=bool),
            "initial_penetration": np.array([x.initial_penetration for x in r]),
            "num_hand_object_contacts": np.array(
                [x.num_hand_object_contacts for x in r], dtype=np.int64
            ),
            "contact_fraction": np.array([x.contact_fraction for x in r]),
            "sim_time": np.array([x.sim_time for x in r]),
            "wall_time": np.array([x.wall_time for x in r]),
            "augmented": self.source >= 0,
            "source_index": self.source.astype(np.int64),
            **self.extra,
        }

    def summary(self) -> dict:
        orig = self.results[: self.num_original]
        n = max(1, len(orig))
        trials = self.num_original + self.num_augment_trials
        return {
            "num_poses": self.num_original,
            "num_success": int(sum(x.success for x in orig)),
            "success_rate": sum(x.success for x in orig) / n,
            "failure_reasons": dict(Counter(x.reason for x in orig if not x.success)),
            "num_augment_trials": self.num_augment_trials,
            "num_augmented_kept": len(self.results) - self.num_original,
            "num_trials": trials,
            "seconds": round(self.seconds, 3),
            "trials_per_second": round(trials / max(self.seconds, 1e-9), 3),
            **grasp_summary(self.extra, self.results[: self.num_original]),
            **({"pregrasp_rule": self.pregrasp_rule} if self.pregrasp_rule else {}),
        }


def validate(
    sim: ObjectSim,
    poses: np.ndarray,
    u_dir,
    task: str = "push",
    *,
    workers: int | None = None,
    augment: bool = False,
    progress: Callable[[int, int], None] | None = None,
    pregrasp: np.ndarray | None = None,
) -> ValidationReport:
    """Simulate every pose; with ``augment``, perturb each success
    ``config.augment.num_per_pose`` times (stream = the pose's index), re-validate them
    and keep those that succeed. A grasp report also carries DexGraspBench's metrics
    (``dgb_*`` labels) and ``pregrasp (N, D)`` optional pre-grasps of the originals."""
    t0 = time.perf_counter()
    poses = np.asarray(poses, dtype=np.float64)
    results = simulate(sim, poses, u_dir, task, workers, progress, pregrasp)
    all_poses, source = [poses], [np.full(len(poses), -1)]
    kept: list[TrialResult] = []
    n_aug = 0
    if augment:
        from dexnoma.hand.model import load_hand

        hand = load_hand(sim.config.hand)
        lo, hi = hand.joint_lower.numpy(), hand.joint_upper.numpy()
        cand, parents = [], []
        for i, r in enumerate(results):
            if r.success:
                cand.append(perturb_pose(poses[i], lo, hi, sim.config.augment, stream=i))
                parents.append(np.full(sim.config.augment.num_per_pose, i))
        if cand:
            cand_a, parents_a = np.concatenate(cand), np.concatenate(parents)
            n_aug = len(cand_a)
            aug = simulate(sim, cand_a, u_dir, task, workers, progress)
            ok = np.array([a.success for a in aug], dtype=bool)
            all_poses.append(cand_a[ok])
            source.append(parents_a[ok])
            kept = [a for a in aug if a.success]
    out_poses = np.concatenate(all_poses)
    return ValidationReport(
        poses=out_poses,
        results=list(results) + kept,
        source=np.concatenate(source),
        num_original=len(poses),
        num_augment_trials=n_aug,
        seconds=time.perf_counter() - t0,
        extra=grasp_metric_labels(sim, out_poses) if task == "grasp" else {},
        pregrasp_rule=None
        if task != "grasp"
        else "given"
        if pregrasp is not None
        else sim.config.dexgraspbench.pregrasp_rule,
    )
