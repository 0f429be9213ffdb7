"""``dexnoma sample MESH_OR_CLOUD --direction X,Y --n 200 [--model RUN] --out F``."""

from __future__ import annotations

import sys
import time
from typing import Any

from dexnoma.cli import DIRECTION_FORMAT, print_json


def register(subparsers: Any) -> None:
    p = subparsers.add_parser("sample", help="sample hand poses from the diffusion model")
    p.add_argument(
        "geometry",
        metavar="MESH_OR_CLOUD",
        help="mesh (normalised to the object "
        "frame) or point cloud (.npy/.npz/.ply/.xyz, already in the object frame)",
    )
    p.add_argument(
        "--direction",
        default="1,0",
        help=f"push direction in the object frame, {DIRECTION_FORMAT} (default 1,0)",
    )
    p.add_argument("--n", type=int, default=200, help="number of poses (default 200)")
    p.add_argument(
        "--model", default=None, help="run folder or model file (default: the shipped small model)"
    )
    p.add_argument("--steps", type=int, default=None, help="denoising steps (DDIM 10, DDPM 100)")
    p.add_argument("--scheduler", default="ddim", help="ddim (default) or ddpm")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--scale", type=float, default=1.0, help="multiply the geometry (0.001: mm)")
    p.add_argument(
        "--pose",
        default="auto",
        help="mesh resting pose: auto, stable, keep or a stable-pose index",
    )
    p.add_argument(
        "--no-clearance",
        action="store_true",
        help="keep the samples as sampled (default: a mesh's samples are moved out of the "
        "table and the object like the dataset's poses; a point cloud's are kept)",
    )
    p.add_argument("--device", default="auto", help="auto, cpu or cuda")
    p.add_argument("--out", required=True, help="output pose file (.npz)")
    p.add_argument("--json", action="store_true", help="print one JSON summary line")
    p.set_defaults(func=run)


def run(args) -> int:
    import numpy as np
    import trimesh

    from dexnoma.errors import ConfigError
    from dexnoma.generative.checkpoint import load_model, resolve_model_path
    from dexnoma.generative.diffusion import SAMPLERS
    from dexnoma.generative.sampling import (
        direction_angle,
        poses_to_object_frame,
        sample_for_cloud,
    )
    from dexnoma.generative.train import resolve_device
    from dexnoma.hand.model import load_hand
    from dexnoma.objects.load import load_object
    from dexnoma.objects.pointcloud import load_geometry, to_point_cloud
    from dexnoma.posefile import PoseFile, object_reference, save_poses
    from dexnoma.types import push_direction

    u = push_direction(args.direction)
    if args.n < 1:
        raise ConfigError(f"--n must be >= 1, got {args.n}")
    if args.scheduler not in SAMPLERS:
        raise ConfigError(f"unknown --scheduler {args.scheduler!r}; valid: {', '.join(SAMPLERS)}")
    device = resolve_device(args.device)
    model_path = resolve_model_path(args.model)
    geom = load_geometry(args.geometry, scale=args.scale)
    T_obj_input = np.eye(4)
    if isinstance(geom, trimesh.Trimesh):
        pose = int(args.pose) if args.pose.lstrip("-").isdigit() else args.pose
        geom, T_obj_input = load_object(args.geometry, scale=args.scale, pose=pose)
    cloud = to_point_cloud(geom, 4096, seed=args.seed)
    t0 = time.perf_counter()
    dm = load_model(model_path, device=str(device))
    t_load = time.perf_counter() - t0
    t0 = time.perf_counter()
    poses, canonical, _ = sample_for_cloud(
        dm, cloud, u, n=args.n, steps=args.steps, scheduler=args.scheduler, seed=args.seed
    )
    cleared = isinstance(geom, trimesh.Trimesh) and not args.no_clearance
    shift = np.zeros(len(poses))
    if cleared:
        from dexnoma.generative.clearance import clear_samples, clearance_geometry
        from dexnoma.objects.decompose import convex_decomposition

        geometry = clearance_geometry(geom, list(convex_decomposition(geom).parts))
        poses, shift = clear_samples(poses, geometry)
        poses = poses.astype(np.float32)
        canonical = poses_to_object_frame(poses, -direction_angle(u)).astype(np.float32)
    seconds = time.perf_counter() - t0
    config = {
        "model": str(model_path),
        "scheduler": args.scheduler,
        "steps": args.steps,
        "clearance": cleared,
        "n": args.n,
        "seed": args.seed,
        "mesh_scale": args.scale,  # the key synthesize writes and validate reads
        "object_pose": args.pose,
        "T_obj_input": np.asarray(T_obj_input).tolist(),
        "geometry": "mesh" if isinstance(geom, trimesh.Trimesh) else "cloud",
        "model_config": dm.config.to_dict(),
    }
    out = save_poses(
        args.out,
        PoseFile(
            poses=poses,
            frame="object",
            task="push",
            direction=(u[0], u[1]),
            hand="allegro",
            joint_names=load_hand("allegro").joint_names,
            object=object_reference(args.geometry),
            config=config,
            labels={"pose_canonical": canonical, "clearance_shift": shift.astype(np.float32)},
        ),
    )
    summary = {
        "out": str(out),
        "num_poses": int(len(poses)),
        "model": str(model_path),
        "scheduler": args.scheduler,
        "steps": args.steps,
        "device": str(device),
        "seconds": round(seconds, 4),
        "load_seconds": round(t_load, 4),
    }
    if args.json:
        print_json(summary)
    else:
        sys.stdout.write(f"wrote {len(poses)} poses to {out} in {seconds:.2f} s\n")
    return 0
