"""``dexnoma synthesize MESH --task push|pull|grasp --direction X,Y --n N --out F``."""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path
from typing import Any

from dexnoma.cli import DIRECTION_FORMAT, print_json


def register(subparsers: Any) -> None:
    p = subparsers.add_parser("synthesize", help="energy-optimised hand poses for one object")
    p.add_argument("mesh", metavar="MESH", help="object mesh (OBJ/STL/PLY/OFF/GLB), metres")
    p.add_argument("--task", default="push", help="push, pull or grasp (default push)")
    p.add_argument(
        "--direction",
        default="1,0",
        help=f"push direction in the object frame, {DIRECTION_FORMAT} (default 1,0)",
    )
    p.add_argument("--n", type=int, default=256, help="number of poses (default 256)")
    p.add_argument("--iters", type=int, default=2000, help="optimiser steps (default 2000)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--hand", default="allegro", help="allegro, leap or shadow")
    p.add_argument("--batch-size", type=int, default=512, help="poses optimised together")
    p.add_argument(
        "--scale", type=float, default=1.0, help="multiply the mesh first (0.001: mm to m)"
    )
    p.add_argument(
        "--pose",
        default="auto",
        help="object resting pose: auto, stable, keep or a stable-pose index (default auto)",
    )
    p.add_argument("--device", default="cpu", help="cpu or cuda")
    p.add_argument(
        "--grasp-filter",
        action="store_true",
        help="grasp: keep only grasps predicted to hold (a balanced squeeze of >= 30 N "
        "within the joint limits; every grasp file carries the scores as labels)",
    )
    p.add_argument("--out", required=True, help="output pose file (.npz)")
    p.add_argument("--json", action="store_true", help="print one JSON summary line")
    p.set_defaults(func=run)


def run(args) -> int:
    import numpy as np

    from dexnoma.errors import ConfigError
    from dexnoma.objects.load import load_object
    from dexnoma.posefile import PoseFile, object_reference, save_poses
    from dexnoma.synthesis.optimizer import OptimizerConfig
    from dexnoma.synthesis.run import SynthesisConfig, palm_alignment_deg, synthesize
    from dexnoma.types import push_direction

    if args.device.startswith("cuda"):
        import torch

        if not torch.cuda.is_available():
            raise ConfigError("--device cuda but no CUDA device is available; use --device cpu")
    u = push_direction(args.direction)
    config = SynthesisConfig(
        task=args.task,
        direction=(u[0], u[1]),
        n=args.n,
        hand=args.hand,
        seed=args.seed,
        batch_size=args.batch_size,
        device=args.device,
        optimizer=OptimizerConfig(iterations=args.iters),
    )
    config.validate()
    if args.grasp_filter and args.task != "grasp":
        raise ConfigError("--grasp-filter selects grasps; use it with --task grasp")
    mesh, T_obj_input = load_object(args.mesh, scale=args.scale, pose=_pose_arg(args.pose))
    t0 = time.perf_counter()

    def progress(done: int) -> None:
        sys.stderr.write(f"\rsynthesize: {done}/{config.n} poses, {time.perf_counter() - t0:.0f} s")
        sys.stderr.flush()

    from dexnoma.objects.decompose import convex_decomposition

    t_parts = time.perf_counter()
    parts = convex_decomposition(mesh).parts  # cached; the geometry MuJoCo will collide with
    decomposition_seconds = time.perf_counter() - t_parts
    from dexnoma.hand.model import load_hand

    hand = load_hand(args.hand)
    result = synthesize(mesh, config, hand=hand, progress=progress, collision_parts=parts)
    sys.stderr.write("\n")
    labels: dict[str, np.ndarray] = {
        "energy": result.energy,
        "contact_idx": result.contact_idx,
        "clearance_shift": result.clearance_shift,
    }
    labels.update({f"energy_{k}": v for k, v in result.terms.items()})
    poses = result.poses
    num_optimised = len(poses)
    if args.task == "grasp":  # the kinematic squeeze filter's scores (docs/sim.md)
        from dexnoma.synthesis.grasp_filter import grasp_scores

        labels.update(grasp_scores(mesh, parts, poses, hand=args.hand))
        if args.grasp_filter:
            keep = labels["predicted_hold"]
            poses = poses[keep]
            labels = {k: v[keep] for k, v in labels.items()}
    cfg = config.to_dict()
    cfg.update(
        mesh_scale=args.scale, object_pose=args.pose, T_obj_input=np.asarray(T_obj_input).tolist()
    )
    out = save_poses(
        args.out,
        PoseFile(
            poses=poses,
            frame="object",
            task=args.task,
            direction=(u[0], u[1]),
            hand=args.hand,
            joint_names=hand.joint_names,
            object=object_reference(args.mesh),
            config=cfg,
            labels=labels,
        ),
    )
    history = np.asarray(result.energy_history[0])
    Path(str(out) + ".json").write_text(
        json.dumps(
            {
                "config": cfg,
                "energy_history_first_batch": history.tolist(),
                "acceptance_history_first_batch": result.acceptance_history[0],
            },
            indent=1,
        )
    )
    summary = {
        "out": str(out),
        "task": args.task,
        "num_poses": int(len(poses)),
        "num_optimised": num_optimised,
        "iterations": args.iters,
        "seconds": round(result.seconds, 3),
        "poses_per_second": round(num_optimised / max(result.seconds, 1e-9), 3),
        "pose_iterations_per_second": round(
            num_optimised * args.iters / max(result.seconds, 1e-9), 1
        ),
        "setup_seconds": round(decomposition_seconds + result.setup_seconds, 3),
        "setup_seconds_decomposition": round(decomposition_seconds, 3),
        "setup_seconds_sdf_and_sampling": round(result.setup_seconds, 3),
        "energy_mean": float(np.mean(result.energy)),
        "energy_median": float(np.median(result.energy)),
        "energy_min": float(np.min(result.energy)),
        "energy_terms_mean": {k: float(np.mean(v)) for k, v in result.terms.items()},
        "energy_initial_mean": float(history[0]),
        "clearance_shift_median": float(np.median(result.clearance_shift)),
    }
    if args.task == "grasp":
        summary["num_predicted_hold"] = int(labels["predicted_hold"].sum())
    if args.task != "grasp":
        summary["palm_alignment_deg_median"] = float(
            np.median(palm_alignment_deg(hand, result.poses, u))
        )
    if args.json:
        print_json(summary)
    else:
        sys.stdout.write(
            f"wrote {summary['num_poses']} {args.task} poses"
            + (f" (of {num_optimised}, filtered)" if args.grasp_filter else "")
            + f" to {out} in "
            f"{summary['seconds']:.1f} s; energy {summary['energy_initial_mean']:.1f}"
            f" → {summary['energy_mean']:.1f} (mean)\n"
        )
    return 0


def _pose_arg(value: str):
    return int(value) if value.lstrip("-").isdigit() else value
