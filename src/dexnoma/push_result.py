"""The push result folder that ``dexnoma push`` and ``dexnoma demo`` write.

    video = push_video(job, placement, u, enabled=True)          # or None
    outcome = job.run(candidates, u, placement, recorder=video)
    write_push_result(out, job, outcome, candidates, placement, u, source)

Files (``suffix`` numbers the pushes of a multi-step run: ``_00``, ``_01`` …):

- ``candidates{suffix}.npz``: the candidate poses (object frame, a pose file) with labels
  ``feasible``, ``reason``, ``score``; its config holds the placement, the world direction
  and the mesh scale;
- ``plan{suffix}.json``: the executed plan (``docs/deploy.md``), with the frames, joint
  names and the simulated execution in ``meta``;
- ``chosen{suffix}.png``: the arm at the chosen pre-contact pose;
- ``execution.mp4``: the execution (when a video recorder ran).

``config.json`` and ``summary.json`` are written by the caller with ``write_json``.
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dexnoma.atomic import atomic_write_text
from dexnoma.errors import ConfigError


@dataclass(frozen=True)
class PoseSource:
    """Where the candidates came from: the mesh file, its scale and the hand."""

    mesh_path: str
    scale: float = 1.0
    hand_name: str = "allegro"
    joint_names: tuple[str, ...] = ()


def write_json(path: Path, doc: dict) -> Path:
    atomic_write_text(path, json.dumps(doc, indent=1, default=str))
    return path


def push_video(job, placement, u: np.ndarray, *, enabled: bool = True, discs=(), scene=None):
    """An ``ExecutionVideo`` of ``scene`` (default ``job``'s), or ``None`` (disabled, or no OpenGL:
    a warning goes to stderr). A single push shows its target region (a green disc of the
    success radius) and looks at the middle of the travel. ``discs``: table markers; with
    them the whole workspace is in view (multi-step)."""
    if not enabled:
        return None
    from dexnoma.sim.render import TARGET_RGBA
    from dexnoma.viz.arm_render import ExecutionVideo

    scene = job.scene if scene is None else scene
    try:
        if discs:
            return ExecutionVideo(scene, np.zeros(3), u, distance=1.8, discs=discs)
        start = np.array([placement.x, placement.y, 0.0])
        ex = job.config.execute
        target = start + ex.push_distance * np.asarray(u, dtype=np.float64)
        marker = [(target, ex.success_distance, TARGET_RGBA)]
        # look at the middle of the travel, so that start and target are both in view
        return ExecutionVideo(scene, 0.5 * (start + target), u, discs=marker)
    except ConfigError as exc:
        sys.stderr.write(f"dexnoma: warning: no video ({exc})\n")
        return None


def joint_names(model, qposadr) -> list[str]:
    """Names of the joints at ``qposadr`` in ``model``."""
    return [model.joint(int(np.flatnonzero(model.jnt_qposadr == a)[0])).name for a in qposadr]


def write_push_result(
    out: Path,
    job,
    outcome,
    candidates: np.ndarray,
    placement,
    u: np.ndarray,
    source: PoseSource,
    *,
    video=None,
    suffix: str = "",
    loop=None,
) -> None:
    """Write the candidates, the plan, the picture (and the video) of one push into ``out``;
    ``loop``: the ``LoopConfig`` of a closed-loop push (``plan.json`` documents it)."""
    from dexnoma.planning.trajectory import save_plan
    from dexnoma.posefile import PoseFile, object_reference, save_poses

    out = Path(out)
    labels = {
        "feasible": outcome.feasible,
        "reason": np.array([p.reason for p in outcome.plans]),
        "score": outcome.scores,
    }
    save_poses(
        out / f"candidates{suffix}.npz",
        PoseFile(
            poses=candidates,
            frame="object",
            task="push",
            direction=tuple(placement.direction_to_object(u)[:2]),
            hand=source.hand_name,
            joint_names=source.joint_names,
            object=object_reference(source.mesh_path),
            config={
                "placement": placement.to_dict(),
                "direction_world": u.tolist(),
                "mesh_scale": source.scale,
            },
            labels=labels,
        ),
    )
    if outcome.chosen is None:
        return
    plan = outcome.plans[outcome.chosen]
    arm = job.config.arm
    meta = {
        "direction_world": u.tolist(),
        "placement": placement.to_dict(),
        "mesh_scale": source.scale,
        "pose_object_frame": candidates[outcome.chosen].tolist(),
        "T_world_palm": plan.T_world_palm.tolist(),
        "T_world_base": arm.T_world_base().tolist(),
        "T_flange_palm": arm.T_flange_palm().tolist(),
        "arm_joints": joint_names(job.scene.model, job.scene.arm_qpos),
        "hand_joints": list(source.joint_names),
        "execution": outcome.execution.to_dict() if outcome.execution else None,
    }
    if loop is not None:
        from dexnoma.control.feedback import loop_requirements

        meta["closed_loop"] = loop_requirements(loop, job.config.timing, meta["execution"])
    save_plan(out / f"plan{suffix}.json", outcome.trajectory, meta)
    _picture(out / f"chosen{suffix}.png", job, plan, placement, u)
    if video is not None and not suffix:
        video.save(out / "execution.mp4")


def _picture(path: Path, job, plan, placement, u) -> None:
    from dexnoma.viz.arm_render import render_configuration

    try:
        render_configuration(
            job.scene,
            plan.descend[-1],
            plan.q_hand,
            placement.qpos(),
            path,
            np.array([placement.x, placement.y, 0.0]),
            u,
        )
    except ConfigError as exc:  # no OpenGL here: the plan and summary still count
        sys.stderr.write(f"dexnoma: warning: no picture written ({exc})\n")
