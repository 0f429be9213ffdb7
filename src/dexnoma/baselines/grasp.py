"""The pre-trained grasp pose baseline (paper §IV): grasps, not conditioned on the push.

    poses = grasp_candidates(ctx, u_obj, n, seed)      # (B, 25) object frame, best first

The paper queries a grasp model trained for grasping. Here the grasp is the output of the
grasp task of the synthesis stage (``SynthesisConfig(task="grasp")``: DexGraspNet's
weights, no E_dir and no E_arm, one contact per fingertip, a clearance that opens the
penetrating finger), kept cheap: a batch of ``GraspBaselineConfig.batch`` poses optimised
for ``iterations`` steps on a coarse SDF, sorted by energy (lowest first). At 1000
iterations a quarter of such grasps hold in DexGraspBench's test (``docs/sim.md``, "Grasp
yield"); the learned grasp model the paper uses is not built yet.
The set is made once per object and reused for every direction (a grasp does not depend
on the push; ``u_obj``, ``n`` and ``seed`` are ignored); the job executes the first
feasible one in that order (rank mode ``"first"``: the best grasp the arm can reach).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class GraspBaselineConfig:
    """How the grasp set is made (a few seconds per object on a laptop CPU)."""

    batch: int = 32
    iterations: int = 200
    sdf_resolution: int = 64
    seed: int = 0


_KEY = "grasp_set"


def grasp_set(ctx, config: GraspBaselineConfig = GraspBaselineConfig()):
    """Synthesise (once per context) and return ``(poses (B, 25), energy (B,))``, sorted by
    energy ascending."""
    cached = ctx.cache.get(_KEY)
    if cached is not None and cached[0] == config:
        return cached[1], cached[2]
    from dexnoma.objects.decompose import convex_decomposition
    from dexnoma.synthesis.optimizer import OptimizerConfig
    from dexnoma.synthesis.run import SynthesisConfig, synthesize

    parts = list(convex_decomposition(ctx.mesh).parts)
    result = synthesize(
        ctx.mesh,
        SynthesisConfig(
            task="grasp",
            n=config.batch,
            batch_size=config.batch,
            hand=ctx.hand_name,
            seed=config.seed,
            optimizer=OptimizerConfig(iterations=config.iterations),
            sdf_resolution=config.sdf_resolution,
        ),
        hand=ctx.hand(),
        collision_parts=parts,
    )
    energy = np.asarray(result.energy, dtype=np.float64)
    finite = np.isfinite(energy)
    order = np.argsort(np.where(finite, energy, np.inf), kind="stable")
    poses = np.asarray(result.poses, dtype=np.float64)[order]
    energy = energy[order]
    ctx.cache[_KEY] = (config, poses, energy)
    return poses, energy


def grasp_candidates(ctx, u_obj: np.ndarray, n: int, seed: int) -> np.ndarray:
    """The grasp set ``(B, 25)``, best (lowest energy) first (module doc)."""
    return grasp_set(ctx)[0]
