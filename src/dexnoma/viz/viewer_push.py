"""The viewer's ``push_result`` input kind: a folder written by ``dexnoma push`` or
``dexnoma demo`` (``plan.json`` + ``candidates.npz``), shown in the world frame: the
executed pose first, then the candidates (feasible first, by score), then the execution
every ``EXECUTION_STEP`` s (palm by the arm's FK), the planned palm path and the object's
final pose."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from dexnoma.viz.viewer_kinds import (
    ViewerInputError,
    ViewOptions,
    input_kind,
    load_view_object,
    mesh_path_for,
)
from dexnoma.viz.viewer_scene import ViewData

# ------------------------------------------------------------------ push results

EXECUTION_STEP = 0.25  # s between the execution samples the pose slider steps through


def _push_folder(p: Path) -> Path | None:
    """The folder of a ``dexnoma push`` result (the folder, or its ``plan*.json``)."""
    folder = p.parent if p.is_file() and p.name.startswith("plan") and p.suffix == ".json" else p
    if not folder.is_dir():
        return None
    if (folder / "candidates.npz").is_file() or (folder / "candidates_00.npz").is_file():
        return folder
    return None


def _push_suffix(folder: Path, path: Path, options: ViewOptions) -> str:
    """``""`` for a single push, ``"_KK"`` for push ``K`` of a multi-step result."""
    if path.is_file():  # plan.json or plan_KK.json named directly
        return path.stem[len("plan") :]
    if (folder / "candidates.npz").is_file():
        if options.unit is not None:
            raise ViewerInputError(f"{folder} holds one push; --unit is for multi-step results")
        return ""
    pushes = sorted(folder.glob("candidates_[0-9][0-9].npz"))
    k = 0 if options.unit is None else options.unit
    if not str(k).isdigit() or int(k) >= len(pushes):
        raise ViewerInputError(
            f"--unit {k}: {folder} holds pushes 0..{len(pushes) - 1} of a multi-step run"
        )
    return f"_{int(k):02d}"


def _world_pose(T: np.ndarray, q: np.ndarray) -> np.ndarray:
    """A pose vector ``[t, rot6d, q]`` of the palm frame ``T (4, 4)``."""
    return np.concatenate([T[:3, 3], T[:3, 0], T[:3, 1], np.asarray(q, np.float64)])


def _palm_path(traj, meta: dict) -> np.ndarray:
    """``T_world_palm (T, 4, 4)`` along a plan's arm trajectory (Franka kinematics)."""
    import mujoco

    from dexnoma.planning.robot import PALM_SITE, ArmConfig, arm_ik_model

    Tb = np.asarray(meta.get("T_world_base", ArmConfig().T_world_base()), np.float64)
    T_fp = np.asarray(meta.get("T_flange_palm", ArmConfig().T_flange_palm()), np.float64)
    arm = ArmConfig(base_pos=tuple(Tb[:3, 3]), base_yaw=float(np.arctan2(Tb[1, 0], Tb[0, 0])))
    # the model's palm site is at the default mount; correct to the file's T_flange_palm
    correct = np.linalg.inv(arm.T_flange_palm()) @ T_fp
    model = arm_ik_model(arm)
    data = mujoco.MjData(model)
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, PALM_SITE)
    out = np.tile(np.eye(4), (len(traj.arm), 1, 1))
    for i, q in enumerate(traj.arm):
        data.qpos[:7] = q
        mujoco.mj_kinematics(model, data)
        out[i, :3, :3] = data.site_xmat[site].reshape(3, 3)
        out[i, :3, 3] = data.site_xpos[site]
    return out @ correct


@input_kind("push_result", lambda p: _push_folder(p) is not None)
def load_push_view(path: Path, options: ViewOptions) -> ViewData:
    """A ``dexnoma push`` output folder in the world frame: the object at its placement,
    pose 0 the executed (chosen) pre-contact pose, then the other candidates (feasible
    first, by score) and the execution every ``EXECUTION_STEP`` s; the planned palm path
    and where the object ended. ``--unit K``: push ``K`` of a multi-step result."""
    from dexnoma.planning.trajectory import load_plan
    from dexnoma.planning.world import ObjectPlacement
    from dexnoma.posefile import load_poses
    from dexnoma.types import pose_matrix
    from dexnoma.viz.viewer_scene import push_items

    folder = _push_folder(path)
    suffix = _push_suffix(folder, path, options)
    pf = load_poses(folder / f"candidates{suffix}.npz")
    cfg, ref = pf.config or {}, pf.object or {}
    run = folder / "config.json"
    run_cfg = json.loads(run.read_text()) if run.is_file() else {}
    name = Path(ref.get("path", "")).name
    mesh_path = mesh_path_for(
        ref.get("path"), options, (folder / name, folder.parent / name), f"push result {folder}"
    )
    obj_mesh = load_view_object(mesh_path, float(run_cfg.get("scale", 1.0) or 1.0))
    placement = ObjectPlacement(**cfg.get("placement", {}))
    T_wo = placement.T_world_obj()
    if "direction_world" in cfg:
        u = np.asarray(cfg["direction_world"], np.float64)
    else:
        u = placement.direction_to_world([*pf.direction, 0.0])
    cands = np.asarray(pf.poses, np.float64)
    world = np.stack([_world_pose(T_wo @ pose_matrix(p), p[9:]) for p in cands])
    feasible = np.asarray(pf.labels.get("feasible", np.zeros(len(cands), bool)), bool)
    reason = np.asarray(pf.labels.get("reason", np.full(len(cands), "")), str)
    score = np.asarray(pf.labels.get("score", np.full(len(cands), np.nan)), np.float64)
    plan_path = folder / f"plan{suffix}.json"
    traj, meta = load_plan(plan_path) if plan_path.is_file() else (None, {})
    chosen = None
    if "pose_object_frame" in meta:
        gap = np.abs(cands - np.asarray(meta["pose_object_frame"])[None]).max(axis=1)
        chosen = int(np.argmin(gap)) if gap.min() < 1e-4 else None
    rank = np.where(feasible, np.nan_to_num(score, nan=np.inf), np.inf)
    order = [i for i in np.lexsort((np.arange(len(cands)), rank, ~feasible)) if i != chosen]
    order = ([chosen] if chosen is not None else []) + [int(i) for i in order]
    n = len(order)
    poses = [world[order]]
    labels = {
        "what": np.array(["chosen (executed)" if i == chosen else "candidate" for i in order]),
        "candidate": np.array(order, dtype=np.int64),
        "feasible": feasible[order],
        "reason": reason[order],
        "score": score[order],
        "t": np.full(n, np.nan),
        "phase": np.full(n, "", dtype=object),
    }
    info = {
        "push result": f"{folder.name}{' push ' + suffix[1:] if suffix else ''}",
        "object": Path(mesh_path).name,
        "placement": f"x {placement.x:.3f}, y {placement.y:.3f} m, "
        f"yaw {math.degrees(placement.yaw):.1f} deg",
        "direction (world)": f"{u[0]:.3f}, {u[1]:.3f}",
        "candidates": f"{len(cands)}, {int(feasible.sum())} feasible",
    }
    extra: list = []
    if traj is not None:
        path_T = _palm_path(traj, meta)
        dt = float(traj.times[1] - traj.times[0]) if len(traj.times) > 1 else EXECUTION_STEP
        every = max(1, round(EXECUTION_STEP / dt))
        steps = sorted(set(range(0, len(traj.times), every)) | {len(traj.times) - 1})
        phase_of = np.full(len(traj.times), "", dtype=object)
        for name_, a, b in traj.phases:
            phase_of[a : b + 1] = name_
        poses.append(np.stack([_world_pose(path_T[k], traj.hand[k]) for k in steps]))
        m = len(steps)
        more = {
            "what": np.full(m, "execution", dtype=object),
            "candidate": np.full(m, -1, dtype=np.int64),
            "feasible": np.ones(m, bool),
            "reason": np.full(m, "", dtype=object),
            "score": np.full(m, np.nan),
            "t": traj.times[steps],
            "phase": phase_of[steps],
        }
        labels = {k: np.concatenate([v, more[k]]) for k, v in labels.items()}
        ex = meta.get("execution") or {}
        final = ex.get("final_object_pose")
        extra = push_items(path_T[:, :3, 3], traj.phases, obj_mesh, final)
        if ex:
            gap = (run_cfg.get("reality") or {}).get("mode") in ("gap", "wide")
            info["execution"] = (
                f"{'success' if ex.get('success') else 'failure'} ({ex.get('reason')}), "
                f"{100 * float(ex.get('distance_to_target', float('nan'))):.1f} cm from the "
                f"target, turned {float(ex.get('rotation_deg', float('nan'))):.1f} deg; "
                + ("in a gap world" if gap else "in the planning world (a prediction, not a test)")
            )
        head = "0: the executed pose; 1" if chosen is not None else "0"
        info["poses"] = (
            f"{head}-{n - 1}: the candidates; {n}-{n + m - 1}: the execution every "
            f"{EXECUTION_STEP} s"
        )
    else:
        info["execution"] = "none (no feasible candidate)"
    mesh = obj_mesh.copy()
    mesh.apply_transform(T_wo)
    return ViewData(
        kind="push_result",
        source=folder,
        mesh=mesh,
        poses=np.vstack(poses),
        hand=pf.hand,
        direction=np.array([u[0], u[1], 0.0]),
        task="push",
        frame="world",
        labels={
            k: np.asarray(v) if v.dtype != object else v.astype(str) for k, v in labels.items()
        },
        info=info,
        extra_items=(lambda index: extra) if extra else None,
    )
