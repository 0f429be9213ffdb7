"""The pre-trained grasp pose baseline (paper §IV): grasps, not conditioned on the push.

    poses = grasp_candidates(ctx, u_obj, n, seed)          # synthesised, lowest energy first
    poses = learned_grasp_candidates(ctx, u_obj, n, seed)  # (n, 25) object frame, best first

``grasp``: the output of the grasp task of the synthesis stage
(``SynthesisConfig(task="grasp")``: DexGraspNet's weights, no E_dir and no E_arm, one
contact per fingertip, a clearance that opens the penetrating finger), kept cheap: a batch
of ``GraspBaselineConfig.batch`` poses optimised for ``iterations`` steps on a coarse SDF.
Those the squeeze filter predicts to hold (``synthesis/grasp_filter.py``: a balanced
squeeze of ≥ 30 N within the servos' torques, joints within limits; geometry only, no
roll-out) come first, each group by energy (lowest first). The set is made once per
object and reused for every direction (``u_obj``, ``n`` and ``seed`` are ignored); the job
executes the first feasible one (rank mode ``"first"``).

``grasp-model`` (the paper's kind of baseline, ``dexnoma eval``'s default): ``n`` samples
(200, the budget of every sampled method) of a **grasp model**, the same diffusion code
trained on validated grasps (``dexnoma generate --task grasp --protocol dexgraspbench``,
then ``dexnoma train``; ``docs/generative.md`` "A grasp model"), conditioned on the
object's BPS only (no direction). The paper picks "the best actions from its output"
without saying by what; here the order is **analytic grasp quality, no roll-out**: samples
whose hand–object penetration (SDF, the eval's metric) is at most 2 mm first; among them
those the squeeze filter predicts to hold, then by the planned squeeze force (the filter's
predictor of DexGraspBench's test, ``docs/sim.md``), then by Q1 (link contacts, 8-edge
pyramids, μ = 0.3 as DexGraspBench), then by penetration; the job executes the first
feasible one. The shipped grasp model (``resources/model_grasp``) learned from 3,043
validated grasps; about 2 % of its samples of unseen scans hold (``docs/generative.md``).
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
    """Synthesise (once per context) and return ``(poses (B, 25), energy (B,))``: the
    grasps predicted to hold first, each group by energy ascending."""
    cached = ctx.cache.get(_KEY)
    if cached is not None and cached[0] == config:
        return cached[1], cached[2]
    from dexnoma.synthesis.optimizer import OptimizerConfig
    from dexnoma.synthesis.run import SynthesisConfig, synthesize

    parts = ctx.convex_parts()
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
    poses = np.asarray(result.poses, dtype=np.float64)
    hold = squeeze_scores(ctx, poses)["predicted_hold"]
    order = np.lexsort((np.where(np.isfinite(energy), energy, np.inf), ~hold))
    poses, energy = poses[order], energy[order]
    ctx.cache[_KEY] = (config, poses, energy)
    return poses, energy


def squeeze_scores(ctx, poses: np.ndarray) -> dict[str, np.ndarray]:
    """The squeeze filter's scores of ``poses (B, 25)`` (object frame) on the context's
    object (``synthesis.grasp_filter.grasp_scores``)."""
    from dexnoma.synthesis.grasp_filter import grasp_scores

    return grasp_scores(ctx.mesh, ctx.convex_parts(), poses, hand=ctx.hand_name)


def grasp_candidates(ctx, u_obj: np.ndarray, n: int, seed: int) -> np.ndarray:
    """The synthesised grasp set ``(B, 25)``: predicted to hold first, then by energy
    (module doc)."""
    return grasp_set(ctx)[0]


@dataclass(frozen=True)
class GraspQualityConfig:
    """The analytic order of the learned grasp baseline (module doc)."""

    max_penetration: float = 0.002  # m; deeper samples go last
    mu: float = 0.3  # friction of Q1 (DexGraspBench's)
    sdf_resolution: int = 64


def grasp_quality_order(
    hand,
    poses: np.ndarray,
    sdf,
    config: GraspQualityConfig = GraspQualityConfig(),
    squeeze: dict[str, np.ndarray] | None = None,
) -> np.ndarray:
    """Indices ``(B,)`` of ``poses (B, 25)`` (object frame), best first: penetration at most
    ``max_penetration`` first; then, given the squeeze filter's ``squeeze`` scores
    (``squeeze_scores``), those predicted to hold, then the planned force descending (a
    continuous value, so Q1 then orders only the grasps without a plan); then Q1
    descending, then penetration ascending."""
    from dexnoma.metrics.penetration import penetration_depth
    from dexnoma.metrics.wrench import Q1Config, hand_q1

    depth = penetration_depth(hand, poses, sdf).max_depth
    q1 = hand_q1(hand, poses, sdf, Q1Config(mu=config.mu))
    keys = [depth, -q1]
    if squeeze is not None:
        keys += [-squeeze["squeeze_force"], ~squeeze["predicted_hold"]]
    return np.lexsort((*keys, depth > config.max_penetration))


def learned_grasp_candidates(ctx, u_obj: np.ndarray, n: int, seed: int) -> np.ndarray:
    """``n`` samples ``(n, 25)`` of the grasp model (object frame), best first (module doc);
    ``u_obj`` is ignored: a grasp does not depend on the push."""
    from dexnoma.generative.sampling import sample_for_cloud
    from dexnoma.objects.sdf import ObjectSDF

    # the grasp dataset has one direction (0), so its canonical frame is the object frame
    poses, _, _ = sample_for_cloud(
        ctx.grasp_model(), ctx.cloud(), (1.0, 0.0), n=n, steps=ctx.steps, seed=seed
    )
    config = GraspQualityConfig()
    if ctx.clearance:  # as synthesised grasps: open penetrating fingers, then translate
        from dexnoma.generative.clearance import clear_samples

        poses, _ = clear_samples(poses, ctx.clearance_geometry(), ctx.hand(), task="grasp")
    if "grasp_sdf" not in ctx.cache:
        ctx.cache["grasp_sdf"] = ObjectSDF.from_mesh(ctx.mesh, resolution=config.sdf_resolution)
    poses = np.asarray(poses, dtype=np.float64)
    squeeze = squeeze_scores(ctx, poses)
    return poses[grasp_quality_order(ctx.hand(), poses, ctx.cache["grasp_sdf"], config, squeeze)]
