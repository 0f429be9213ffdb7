"""``dexnoma validate POSES --object MESH [--augment] --out F [--json] [--workers N]``."""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path
from typing import Any

from dexnoma.cli import DIRECTION_FORMAT, print_json


def register(subparsers: Any) -> None:
    p = subparsers.add_parser("validate", help="label poses by MuJoCo simulation (+ augment)")
    p.add_argument("poses", metavar="POSES", help="pose file (.npz) from synthesize or sample")
    p.add_argument(
        "--object", default=None, help="object mesh (default: the mesh the pose file names)"
    )
    p.add_argument("--out", required=True, help="output pose file (.npz) with labels")
    p.add_argument("--augment", action="store_true", help="add 10 Halton perturbations/success")
    p.add_argument("--workers", type=int, default=None, help="threads (default: all CPUs)")
    p.add_argument("--seed", type=int, default=0, help="augmentation seed")
    p.add_argument(
        "--hand", default=None, help="hand the poses must be for (default: the pose file's)"
    )
    p.add_argument(
        "--protocol",
        choices=("dexnoma", "dexgraspbench"),
        default="dexnoma",
        help="grasp test: ours (force + lift) or DexGraspBench's (docs/sim.md)",
    )
    p.add_argument(
        "--pregrasp-rule",
        choices=("dexnoma", "baseline"),
        default="dexnoma",
        help="grasp: how pre-grasp and squeeze are derived from a grasp without a stored "
        "pre-grasp: dexnoma's (fingers back off 1 cm, squeeze 2q - pre) or DexGraspBench's "
        "baseline branch (0.9 q, 1.1 q); docs/sim.md",
    )
    p.add_argument("--scale", type=float, default=None, help="mesh scale (default: pose file's)")
    p.add_argument("--pose", default=None, help="object resting pose (default: pose file's)")
    p.add_argument(
        "--direction",
        default=None,
        help=f"override the pose file's push direction, in the object frame, {DIRECTION_FORMAT}",
    )
    p.add_argument("--timestep", type=float, default=None, help="physics step (s), default 0.004")
    p.add_argument(
        "--max-penetration",
        type=float,
        default=None,
        help="initial penetration (m) above which a pose fails untried (default 0.001)",
    )
    p.add_argument(
        "--worlds",
        type=int,
        default=0,
        help="also push every pose in M worlds drawn from the reality gap's prior (physics, "
        "placement, shape): labels p_success, p_topple, world_success, world_reason (0: off)",
    )
    p.add_argument("--worlds-seed", type=int, default=0, help="seed of the --worlds draws")
    p.add_argument("--render", default=None, help="folder: PNG frames + MP4 of the first pose")
    p.add_argument("--json", action="store_true", help="print one JSON summary line")
    p.set_defaults(func=run)


def _pose_arg(value):
    if value is None:
        return None
    return int(value) if str(value).lstrip("-").isdigit() else value


def run(args) -> int:
    import dataclasses

    import mujoco
    import numpy as np

    from dexnoma.errors import ConfigError, DexnomaError, MeshError
    from dexnoma.hand.model import load_hand
    from dexnoma.objects.decompose import convex_decomposition
    from dexnoma.objects.load import load_object
    from dexnoma.posefile import PoseFile, load_poses, object_reference, save_poses
    from dexnoma.sim.augment import AugmentConfig
    from dexnoma.sim.dexgraspbench import DexGraspBenchConfig
    from dexnoma.sim.grasp import GraspConfig
    from dexnoma.sim.parallel import default_workers
    from dexnoma.sim.push import PushConfig
    from dexnoma.sim.scene import SceneConfig
    from dexnoma.sim.validate import ObjectSim, ValidateConfig, validate
    from dexnoma.types import push_direction

    t0 = time.perf_counter()
    # MuJoCo warnings go to stderr, not to MUJOCO_LOG.TXT in the working directory;
    # the trial that caused one is failed with the reason (data.warning counters).
    mujoco.set_mju_user_warning(lambda msg: sys.stderr.write(f"mujoco: {msg}\n"))
    pf = load_poses(args.poses)
    hand_name = pf.hand if args.hand is None else args.hand
    if pf.hand != hand_name:
        raise DexnomaError(
            f"{args.poses} holds poses for the {pf.hand!r} hand, not {hand_name!r}; "
            f"pass --hand {pf.hand} or a pose file for {hand_name}"
        )
    hand = load_hand(hand_name)
    if pf.poses.shape[1] != hand.pose_dim or tuple(pf.joint_names) != tuple(hand.joint_names):
        raise DexnomaError(
            f"{args.poses}: poses are {pf.poses.shape[1]}-D with joints {list(pf.joint_names)[:3]}"
            f"...; the {hand_name} hand needs {hand.pose_dim}-D poses in its joint order"
        )
    if pf.frame != "object":
        raise DexnomaError(f"{args.poses} is in the {pf.frame!r} frame; validate needs 'object'")
    if pf.task not in ("push", "pull", "grasp"):
        raise ConfigError(f"pose file task {pf.task!r} is not push, pull or grasp")
    if args.protocol != "dexnoma" and pf.task != "grasp":
        raise ConfigError(f"--protocol {args.protocol} is a grasp test; the pose file is {pf.task}")
    mesh_path = args.object or (pf.object or {}).get("path")
    if mesh_path is None:
        raise MeshError("the pose file names no object; pass --object MESH")
    if not Path(mesh_path).is_file():
        raise MeshError(f"mesh file not found: {mesh_path}; check the path (--object MESH)")
    scfg = pf.config or {}
    scale = args.scale if args.scale is not None else float(scfg.get("mesh_scale", 1.0))
    pose_mode = _pose_arg(args.pose if args.pose is not None else scfg.get("object_pose", "auto"))
    if args.direction is not None:
        u = push_direction(args.direction)
    elif pf.direction is not None:
        u = push_direction(pf.direction)
    else:
        u = None
    if pf.task != "grasp" and u is None:
        raise ConfigError("the pose file has no direction; pass --direction X,Y")
    if args.worlds < 0:
        raise ConfigError(f"--worlds {args.worlds}: use 0 (off) or a count >= 1")
    if args.worlds and pf.task == "grasp":
        raise ConfigError("--worlds labels push and pull poses; the pose file holds grasps")
    worlds_cfg = None
    if args.worlds:
        from dexnoma.sim.robust_labels import WorldsConfig

        worlds_cfg = WorldsConfig(worlds=args.worlds, seed=args.worlds_seed)
        worlds_cfg.validate()
    scene_cfg = SceneConfig()
    if args.timestep is not None:
        scene_cfg = dataclasses.replace(
            scene_cfg, timestep=args.timestep, weld_timeconst=max(0.01, 2.5 * args.timestep)
        )
    push_cfg, grasp_cfg = PushConfig(), GraspConfig()
    if args.max_penetration is not None:
        if not args.max_penetration >= 0:
            raise ConfigError("--max-penetration must be >= 0 (metres)")
        push_cfg = dataclasses.replace(push_cfg, max_initial_penetration=args.max_penetration)
        grasp_cfg = dataclasses.replace(grasp_cfg, max_initial_penetration=args.max_penetration)
    config = ValidateConfig(
        scene=scene_cfg,
        push=push_cfg,
        grasp=grasp_cfg,
        augment=AugmentConfig(seed=args.seed),
        hand=hand_name,
        grasp_protocol=args.protocol,
        dexgraspbench=DexGraspBenchConfig(pregrasp_rule=args.pregrasp_rule),
    )
    mesh, _ = load_object(mesh_path, scale=scale, pose=pose_mode)
    parts = convex_decomposition(mesh).parts
    sim = ObjectSim.from_mesh(mesh, parts, config)
    sys.stderr.write(
        f"validate: {len(pf)} {pf.task} poses, object {Path(mesh_path).name} "
        f"({len(parts)} parts, {sim.scene.object_mass:.3f} kg)\n"
    )

    def progress(done: int, total: int) -> None:
        if done == total or done % 16 == 0:
            sys.stderr.write(f"\rvalidate: {done}/{total} trials")
            sys.stderr.flush()

    pregrasp = pf.labels.get("pregrasp") if pf.task == "grasp" else None
    report = validate(
        sim,
        pf.poses,
        u,
        pf.task,
        workers=args.workers,
        augment=args.augment,
        progress=progress,
        pregrasp=pregrasp,
    )
    sys.stderr.write("\n")
    labels = report.labels()
    # input labels (energies, ...) carry over; a kept perturbation inherits its source's
    rows = np.where(report.source >= 0, report.source, np.arange(len(report.source)))
    for name, arr in pf.labels.items():
        if name not in labels and len(arr) == len(pf):
            labels[name] = np.asarray(arr)[rows]
    cfg = {"validate": config.to_dict(), "source": pf.config, "poses": str(Path(args.poses))}
    worlds_summary = None
    if worlds_cfg is not None:
        from dexnoma.sim.robust_labels import label_worlds, world_labels, worlds_summary_of

        t1 = time.perf_counter()
        robust = world_labels(mesh, parts, report.poses, u, worlds_cfg, config, args.workers)
        labels.update(robust)
        worlds_summary = worlds_summary_of(robust, report.num_original)
        worlds_summary["seconds"] = round(time.perf_counter() - t1, 3)
        draws = [w.to_dict() for w in label_worlds(worlds_cfg)]
        cfg["worlds"] = {"config": worlds_cfg.to_dict(), "draws": draws}
    cfg.update(mesh_scale=scale, object_pose=pose_mode)
    out = save_poses(
        args.out,
        PoseFile(
            poses=report.poses.astype(np.float32),
            frame="object",
            task=pf.task,
            direction=None if u is None else (u[0], u[1]),
            hand=hand_name,
            joint_names=hand.joint_names,
            object=object_reference(mesh_path),
            config=cfg,
            labels=labels,
        ),
    )
    summary = report.summary()
    summary.update(out=str(out), task=pf.task, workers=args.workers or default_workers())
    if worlds_summary is not None:
        summary["worlds"] = worlds_summary
    if pf.task == "grasp":
        summary["protocol"] = args.protocol
        # report.summary() names the pre-grasp rule: "given" (the pose file's pregrasp
        # label), "dexnoma" or "baseline"
    if args.render:
        from dexnoma.sim.render import render_push

        if pf.task == "grasp":
            raise ConfigError("--render supports push/pull pose files")
        rendered = render_push(sim.scene, report.poses[0], u, args.render, config.push)
        summary["render"] = rendered
    Path(str(out) + ".json").write_text(json.dumps({"config": cfg, "summary": summary}, indent=1))
    summary["seconds_total"] = round(time.perf_counter() - t0, 3)
    if args.json:
        print_json(summary)
    else:
        reasons = ", ".join(f"{k} {v}" for k, v in sorted(summary["failure_reasons"].items()))
        sys.stdout.write(
            f"{summary['num_success']}/{summary['num_poses']} poses succeed "
            f"({100 * summary['success_rate']:.1f} %); failures: {reasons or 'none'}; "
            f"{summary['num_augmented_kept']} augmented kept; "
            f"{summary['trials_per_second']:.1f} trials/s; wrote {out}\n"
        )
        if worlds_summary is not None:
            w = worlds_summary
            mix = ", ".join(f"{k} {v}" for k, v in sorted(w["failure_mix"].items()))
            sys.stdout.write(
                f"in {args.worlds} worlds: mean p_success {w['mean_p_success']:.3f}, "
                f"{w['robust']}/{w['num_poses']} poses succeed in at least half; "
                f"failures: {mix or 'none'}\n"
            )
    return 0
