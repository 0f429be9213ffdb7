"""The parts of a protocol record that do not decide it: the per-trial dict, the method's
provenance, the survey metrics of the chosen pose and the rendered frames
(``dexnoma.eval.cells`` assembles the record)."""

from __future__ import annotations

import math
import sys
from dataclasses import asdict
from pathlib import Path

import numpy as np


def warn(text: str) -> None:
    sys.stderr.write(f"dexnoma: warning: {text}\n")


def trial_dict(i: int, placement, result, world=None) -> dict:
    """One trial of a record: placement, outcome and, under the gap, its physics draw."""
    out = {"index": i, "placement": {k: round(v, 5) for k, v in placement.to_dict().items()}}
    if world is not None:
        out["world"] = world.to_dict()
    if result is None:
        out.update(success=False, reason="infeasible")
        return out
    out.update(
        success=bool(result.success),
        reason=result.reason,
        distance_to_target=round(float(result.distance_to_target), 4),
        rotation_deg=round(float(result.rotation_deg), 2),
        tilt_deg=round(float(result.tilt_deg), 2),
        collision=bool(result.collision),
        collisions=list(result.collisions),
        contact_fraction=round(float(result.hand_object_contact_fraction), 3),
    )
    if result.reason == "collision":  # what the push alone would have been judged
        out["push_reason"] = result.push_reason
    return out


def episode_trial_dict(i: int, placement, episode, world=None) -> dict:
    """One closed-loop trial: ``trial_dict``'s fields for the episode's end (judged
    against the true start), its pushes, how it ended and what the tracker saw."""
    out = trial_dict(i, placement, None, world)  # index, placement, world; "infeasible"
    if episode is None:
        return out
    pushes = episode.pushes
    out.update(
        success=bool(episode.success),
        reason=episode.reason,
        distance_to_target=round(float(episode.distance_to_target), 4),
        rotation_deg=round(float(episode.rotation_deg), 2),
        tilt_deg=round(float(episode.tilt_deg), 2),
        collision=bool(episode.collisions),
        collisions=list(episode.collisions),
        contact_fraction=round(float(pushes[0].hand_object_contact_fraction), 3) if pushes else 0.0,
        num_pushes=len(pushes),
        end=episode.end,
        episode_sim_time=round(float(episode.sim_time), 3),
        tracked_distance_to_target=round(float(episode.tracked_distance), 4),
        pushes=[
            {
                "reason": r.reason,
                "stop": (r.loop or {}).get("stop"),
                "distance_to_target": round(float(r.distance_to_target), 4),
                "travel": (r.loop or {}).get("travel"),
            }  # fmt: skip
            for r in pushes
        ],
    )
    return out


def predicted(results: list) -> dict | None:
    """What the ranking's roll-out(s) of the chosen plan predicted: ``p_success`` (the
    fraction of roll-outs that succeeded), mean ``l_goal`` (m) and the roll-outs' count."""
    runs = [r for r in results if r is not None]
    if not runs:
        return None
    return {
        "p_success": round(float(np.mean([bool(r.success) for r in runs])), 4),
        "l_goal": round(float(np.mean([r.distance_to_target for r in runs])), 4),
        "rollouts": len(runs),
    }


def provenance(name: str, config, ctx) -> dict:
    """Where a method's candidates came from (model, dataset and neighbour, grasp setup)."""
    if name.startswith("dexnoma") or name == "noranking":
        return {"model": config.model or "shipped", "steps": config.steps}
    if name == "nn":
        found = ctx.cache.get("nn_last")
        return {
            "data": config.data or "shipped",
            "neighbour": None
            if found is None
            else {
                "object_id": found.object_id,
                "direction_deg": round(math.degrees(found.direction_angle), 3),
                "bps_distance": round(found.distance, 5),
                "units": found.units,
            },
        }
    if name == "grasp-model":
        from dexnoma.baselines.grasp import GraspQualityConfig
        from dexnoma.synthesis.grasp_filter import GraspFilterConfig

        return {
            "grasp_model": config.grasp_model or "shipped",
            "steps": config.steps,
            "order": asdict(GraspQualityConfig()),
            "squeeze_filter": asdict(GraspFilterConfig()),
        }
    if name == "grasp":
        from dexnoma.baselines.grasp import GraspBaselineConfig
        from dexnoma.synthesis.grasp_filter import GraspFilterConfig
        from dexnoma.synthesis.run import SynthesisConfig

        return {
            "grasp": asdict(GraspBaselineConfig()),
            "fc_form": SynthesisConfig(task="grasp").resolved_energy().fc_form,
            "order": "predicted to hold by the squeeze filter first, then energy",
            "squeeze_filter": asdict(GraspFilterConfig()),
        }
    return {}


def pose_metrics(hand, mesh, sdf_box: dict, candidates: np.ndarray, chosen: int) -> dict:
    """Survey §2 metrics: the chosen pose (penetration, contacts, Q1; object frame of
    ``mesh``) and the diversity of the candidate set. ``sdf_box`` caches the SDF."""
    from dexnoma.metrics.contacts import contact_stats
    from dexnoma.metrics.diversity import pose_diversity
    from dexnoma.metrics.penetration import penetration_depth
    from dexnoma.metrics.wrench import hand_q1
    from dexnoma.objects.sdf import ObjectSDF

    if "sdf" not in sdf_box:
        sdf_box["sdf"] = ObjectSDF.from_mesh(mesh, resolution=64)
    sdf = sdf_box["sdf"]
    pose = candidates[chosen][None]
    depth = penetration_depth(hand, pose, sdf)
    contacts = contact_stats(hand, pose, sdf)
    out = {
        "penetration_depth": round(float(depth.max_depth[0]), 6),
        "num_contacts": int(contacts.num_contacts[0]),
        "contact_ratio": round(float(contacts.contact_ratio[0]), 4),
        "q1": round(float(hand_q1(hand, pose, sdf)[0]), 5),
    }
    if len(candidates) >= 2:
        div = pose_diversity(candidates)
        out.update(
            candidates_translation_std=round(float(div.translation_std), 5),
            candidates_rotation_std=round(float(div.rotation_std), 5),
            candidates_joint_std=round(float(div.joint_std), 5),
            candidates_cluster_entropy=round(float(div.cluster_entropy), 4),
        )
    return out


def render_frames(scene, record: dict, plan, traj, ex, placement, u_world, out: Path) -> dict:
    """PNGs of the first trial in ``scene`` (the executing world): the pre-contact
    configuration and the final state. Raises ``RuntimeError``/``DexnomaError`` without
    OpenGL (the caller stops rendering)."""
    from dexnoma.viz.arm_render import render_configuration

    stem = f"{record['object_id']}_d{record['direction_index']}_{record['method']}"
    folder = out / "frames"
    folder.mkdir(parents=True, exist_ok=True)
    center = np.array([placement.x, placement.y, 0.0])
    shots = {
        "pre_contact": (plan.descend[-1], plan.q_hand, placement.qpos()),
        "final": (traj.arm[-1], traj.hand[-1], np.asarray(ex.final_object_pose)),
    }
    written = {}
    for what, (q_arm, q_hand, obj) in shots.items():
        path = folder / f"{stem}_{what}.png"
        render_configuration(scene, q_arm, q_hand, obj, path, center, u_world)
        written[what] = str(path.relative_to(out))
    return written
