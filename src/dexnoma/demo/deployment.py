"""The demo's last stage: plan every sample with the Franka, rank the feasible ones
(Eq. 3), execute the best, and write what ``dexnoma push`` writes into ``push/``."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from dexnoma.demo.records import (
    DemoConfig,
    Progress,
    Stage,
    cm_text,
    reasons_text,
    strip_image,
    terms_text,
)


def deployment_stage(out: Path, config: DemoConfig, state: dict, say: Progress) -> Stage:
    from dexnoma.planning.push import PushJob, PushJobConfig
    from dexnoma.provenance import versions
    from dexnoma.push_result import PoseSource, push_video, write_json, write_push_result
    from dexnoma.viz.pose_render import render_poses

    method, placement, cands = state["method"], state["placement"], state["candidates"]
    u = np.array([*config.direction, 0.0])
    push_dir = out / "push"
    push_dir.mkdir(exist_ok=True)
    say(f"deployment: planning {len(cands)} candidates with the Franka, ranking, executing")
    job_config = PushJobConfig(rank_mode=method.rank_mode, workers=config.workers, seed=config.seed)
    job = PushJob(state["mesh"], state["parts"], job_config, placement)
    hand_joints = tuple(state["hand"].joint_names)
    source = PoseSource(str(state["mesh_path"]), 1.0, "allegro", hand_joints)
    stage = Stage(
        "deployment",
        "5. Planning, ranking and execution with the arm",
        "Every sample is placed in the world and planned with the Franka (IK, collision "
        "checks, an OMPL approach, a Cartesian descent and push); the feasible ones are "
        "simulated with the whole arm and scored with Eq. 3 (V = α L_goal + β L_coll + "
        "γ L_dir + δ L_fail, docs/deploy.md); the lowest V is executed. This is what "
        "`dexnoma push` does.",
    )
    video = push_video(job, placement, u, enabled=config.video)
    if config.video and video is None:
        stage.notes.append("No video: no OpenGL context for offscreen rendering.")
    outcome = job.run(cands, u, placement, recorder=video)
    outcome.timings["sample"] = state["t_sample"]
    say("deployment: writing the plan and the pictures")
    write_push_result(push_dir, job, outcome, cands, placement, u, source, video=video)
    s = outcome.summary()
    s.update(out=str(push_dir), method=method.name, execution_world="planning")
    write_json(push_dir / "summary.json", s)
    job_doc = {
        "method": method.name,
        "n": len(cands),
        "steps": config.steps,
        "placement": placement.to_dict(),
        "direction": u.tolist(),
        "job": job_config.to_dict(),
        "versions": versions(),
    }
    write_json(push_dir / "config.json", job_doc)
    feasible = outcome.feasible
    first = ([outcome.chosen] if outcome.chosen is not None else []) + [
        int(i) for i in np.flatnonzero(feasible) if i != outcome.chosen
    ]
    shown = (first + [i for i in range(len(cands)) if not feasible[i]])[:4]
    titles = [
        f"sample {i}: " + ("chosen" if i == outcome.chosen else outcome.plans[i].reason)
        for i in shown
    ]
    render_poses(
        out / "candidates.png", state["hand"], state["mesh"], cands[shown], config.direction, titles
    )
    stage.facts = {
        "candidates": s["num_candidates"],
        "feasible with the arm": s["num_feasible"],
        "infeasible because": reasons_text(s["infeasible_reasons"]),
        "chosen sample": "none" if s["chosen"] is None else s["chosen"],
        "its score V": s["chosen_score"],
        "its Eq. 3 terms": terms_text(s["chosen_terms"]),
        "execution (in the planning world: the ranking's own prediction, not a test)": (
            "success" if s["success"] else "failure"
        )
        + f" ({s['reason']})",
        "object's distance to the target": cm_text(s["distance_to_target"]),
        "object's rotation": "–" if s["rotation_deg"] is None else f"{s['rotation_deg']:.1f}°",
        "times": ", ".join(f"{k} {v:.1f} s" for k, v in s["seconds"].items()),
        "push result": "push/ (view it: dexnoma view push)",
    }
    stage.images.append(("candidates.png", "Samples: the chosen one and the feasible first"))
    if (push_dir / "chosen.png").is_file():
        stage.images.append(("push/chosen.png", "The arm at the chosen pre-contact pose"))
    if (push_dir / "execution.mp4").is_file():
        frames = video.frames
        strip_image(
            out / "execution.png", [frames[round(k * (len(frames) - 1) / 3)] for k in range(4)]
        )
        stage.images.append(("execution.png", "The executed push, four frames"))
        stage.videos.append(("push/execution.mp4", "The executed push"))
    if outcome.chosen is None:
        stage.notes.append("No sample could be planned with the arm, so nothing was executed.")
    state["success"] = bool(s["success"])
    state["numbers"].update(
        num_feasible=s["num_feasible"],
        chosen=s["chosen"],
        chosen_score=s["chosen_score"],
        reason=s["reason"],
        distance_to_target=s["distance_to_target"],
        rotation_deg=s["rotation_deg"],
    )
    return stage
