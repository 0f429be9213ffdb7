"""``dexnoma push MESH --direction X,Y [--method dexnoma] [--n 200] --out DIR [--video]``.

Sample (or construct) candidate hand poses, plan them with the Franka, rank them with
Eq. 3, execute the best in MuJoCo and write the plan. With ``--goal X,Y`` (and
``--obstacle X,Y`` …) it plans an RRT* path on the table and pushes leg by leg.

A single push runs closed loop by default (``control/episode.py``): the arm looks at the
object through a simulated pose tracker (``control/tracker.py``) before it plans, the ranking
and the execution run the feedback push (``control/feedback.py``), and a push that
ends short of the goal is followed by a new one from where the tracker sees the object,
up to ``--max-pushes``; recovery pushes write ``candidates_NN.npz``, ``plan_NN.json`` and
``chosen_NN.png``. ``--open-loop`` runs the paper's single push, replayed blind.

Outputs in DIR: ``config.json``, ``summary.json``, ``candidates.npz`` (a pose file with
per-candidate labels ``feasible``, ``reason``, ``score``), ``plan.json`` (the executed
joint trajectory, ``docs/deploy.md``; ``plan_NN.json`` per push when multi-step),
``chosen.png`` and, with ``--video``, ``execution.mp4``.

Instead of MESH, ``--depth DEPTH --intrinsics K --camera-pose T_base_cam [--mask M]`` or
``--cloud CLOUD`` (``cli/perception_input.py``, ``docs/perception.md``): the object is
segmented from the table and reconstructed, placed where the camera sees it, sampled from
the seen points' BPS and planned on the reconstruction (``reconstruction.obj`` and
``seen_points.npz`` in DIR, ``config.json`` ``perception``).

``--reality gap`` (single pushes): sampling, planning and ranking see a perceived copy of
the mesh (``objects/perceive.py``) and the push executes on the true mesh, displaced by a
placement error (±1 cm, ±5°) and in perturbed physics (``sim/reality.py``), all drawn from
``--seed``; ``config.json`` records the draw. ``nominal`` (default): no gap, so the push
executes in the very world and placement that ranked it: the result is the planning
world's own prediction, not a test, and the summary says so (``execution_world``).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Any

from dexnoma.cli import DIRECTION_FORMAT, perception_input, print_json


def register(subparsers: Any) -> None:
    p = subparsers.add_parser("push", help="sample → plan → rank → execute a push with the arm")
    p.add_argument(
        "mesh",
        metavar="MESH",
        nargs="?",
        default=None,
        help="object mesh (normalised to the object frame); or --cloud / --depth",
    )
    p.add_argument(
        "--direction",
        default="1,0",
        help="push direction in the world (table) frame, +x away from the robot, "
        f"{DIRECTION_FORMAT} (default 1,0)",
    )
    p.add_argument(
        "--method",
        default="dexnoma",
        help="dexnoma (default), dexnoma-prob (Eq. 3's best re-scored by the bound on "
        "P(success) over 16 sampled worlds), noranking, fixed, nn, grasp or grasp-model",
    )
    p.add_argument("--n", type=int, default=200, help="candidate poses to sample (default 200)")
    p.add_argument("--model", default=None, help="run folder or model file (default: shipped)")
    p.add_argument("--data", default=None, help="dataset for --method nn (its training poses)")
    p.add_argument("--steps", type=int, default=10, help="DDIM steps (default 10)")
    p.add_argument(
        "--no-clearance",
        action="store_true",
        help="plan the model's samples as sampled, without the clearance step",
    )
    p.add_argument(
        "--position",
        default=None,
        help="object position X,Y on the table (m; workspace ±0.3, default 0,0)",
    )
    p.add_argument(
        "--yaw", type=float, default=None, help="object yaw on the table (degrees, default 0)"
    )
    p.add_argument("--scale", type=float, default=1.0, help="multiply the mesh (0.001: mm)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--reality",
        default="nominal",
        choices=("nominal", "gap", "wide"),
        help="gap: plan on a perceived mesh, execute on the true one in perturbed physics; "
        "wide: a wider physics gap than the rankers assume",
    )
    p.add_argument(
        "--perception",
        default="mesh",
        choices=("mesh", "depth"),
        help="with --reality gap: plan on the perturbed mesh (default) or on a simulated "
        "depth camera's reconstruction of the true object, where the camera sees it",
    )
    p.add_argument(
        "--open-loop",
        action="store_true",
        help="the paper's single push, replayed blind (default: closed loop: the feedback "
        "push steered by a tracker, and recovery pushes)",
    )
    p.add_argument(
        "--max-pushes",
        type=int,
        default=3,
        help="closed loop: pushes per episode, the first included (default 3)",
    )
    p.add_argument(
        "--time-budget",
        type=float,
        default=None,
        help="closed loop: no new push after this many seconds of the episode (simulated "
        "time, so the same command gives the same run; default: none)",
    )
    p.add_argument("--workers", type=int, default=None, help="rollout threads (default: all)")
    p.add_argument("--goal", default=None, help="multi-step: goal position X,Y (m)")
    p.add_argument(
        "--obstacle",
        action="append",
        default=[],
        help="multi-step: obstacle centre X,Y (repeat; discs of --obstacle-radius)",
    )
    p.add_argument("--obstacle-radius", type=float, default=0.2, help="obstacle radius (m)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--video", action="store_true", help="also write execution.mp4")
    p.add_argument("--json", action="store_true", help="print one JSON summary line")
    perception_input.add_arguments(p)
    p.set_defaults(func=run)


def _xy(text: str, what: str):
    from dexnoma.errors import ConfigError

    try:
        vals = [float(v) for v in text.split(",")]
    except ValueError:
        raise ConfigError(f"{what} {text!r} is not numbers; use X,Y like 0.1,0") from None
    if len(vals) != 2:
        raise ConfigError(f"{what} needs two values X,Y, got {text!r}")
    return vals


def run(args) -> int:
    import numpy as np

    from dexnoma import __version__
    from dexnoma.baselines.methods import MethodContext, get_method
    from dexnoma.errors import ConfigError
    from dexnoma.objects.decompose import convex_decomposition
    from dexnoma.objects.load import load_object
    from dexnoma.planning.multistep import MultiStepConfig
    from dexnoma.planning.push import PushJob, PushJobConfig
    from dexnoma.planning.world import ObjectPlacement
    from dexnoma.provenance import versions
    from dexnoma.push_result import PoseSource, push_video, write_json, write_push_result
    from dexnoma.sim.reality import RealityGap
    from dexnoma.types import push_direction

    method = get_method(args.method)
    perception_input.check_inputs(args)
    if args.perception == "depth" and args.reality == "nominal":
        raise ConfigError("--perception depth is part of the gap; add --reality gap")
    if args.perception == "depth" and not args.open_loop:
        raise ConfigError(
            "--perception depth runs the single push (add --open-loop): the tracker does "
            "not yet follow the reconstruction's frame"
        )
    if args.n < 1:
        raise ConfigError(f"--n must be at least 1, got {args.n}")
    u = np.asarray(push_direction(args.direction))
    x, y = _xy(args.position or "0,0", "--position")
    placement = ObjectPlacement(x, y, float(np.radians(args.yaw or 0.0)))
    if args.max_pushes < 1:
        raise ConfigError(f"--max-pushes must be at least 1, got {args.max_pushes}")
    closed = not args.open_loop
    config = PushJobConfig(rank_mode=method.rank_mode, workers=args.workers, seed=args.seed)
    bx, by = config.arm.workspace
    if abs(x) > bx or abs(y) > by:
        raise ConfigError(f"--position {x},{y} is outside the ±{bx} × ±{by} m workspace")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t_all = time.perf_counter()
    gap = RealityGap.from_mode(args.reality)
    if gap.enabled and args.goal is not None and args.open_loop:
        raise ConfigError(
            "an open-loop multi-step push reads the simulation between pushes; run --goal "
            "--reality gap closed loop (without --open-loop)"
        )
    perceived = None
    if perception_input.wants_perception(args):  # the camera's object and where it stands
        perceived, perception_doc = perception_input.perceive_from_args(args, config.arm)
        perception_input.write_perception(out, perceived)
        mesh, T_obj_input, placement = perceived.mesh, np.eye(4), perceived.placement
        x, y = placement.x, placement.y
        if abs(x) > bx or abs(y) > by:
            raise ConfigError(
                f"the object is at {x:.3f},{y:.3f} on the table, outside the ±{bx} × ±{by} m "
                "workspace; check --camera-pose and --frame"
            )
    else:
        mesh, T_obj_input = load_object(args.mesh, scale=args.scale)
    parts = list(convex_decomposition(mesh).parts)
    seen, seen_parts = mesh, parts
    drawn = None  # the gap's true placement and world, drawn before a camera looks
    if gap.enabled and args.perception == "depth":  # the camera sees where it truly stands
        from dexnoma.perception.pipeline import SimulatedCamera

        camera = SimulatedCamera()
        drawn = _gap_world(gap, mesh, parts, config, placement, args.seed)
        perceived = camera.perceive(mesh, drawn[0], seed=args.seed)
        perception_doc = {"simulated_camera": camera.to_dict(), "perceived": perceived.summary()}
        perception_input.write_perception(out, perceived)
        seen, placement = perceived.mesh, perceived.placement
        seen_parts = list(convex_decomposition(seen).parts)
    elif gap.enabled:
        from dexnoma.objects.perceive import perceived_mesh

        seen = perceived_mesh(mesh, gap.perception, seed=args.seed)
        seen_parts = list(convex_decomposition(seen).parts)
    ctx = MethodContext(
        seen,
        model_path=args.model,
        steps=args.steps,
        data_path=args.data,
        clearance=not args.no_clearance,
        parts=seen_parts,
    )
    if perceived is not None:  # the model conditions on the seen points' BPS
        from dexnoma.objects.pointcloud import to_point_cloud

        ctx.cache["cloud"] = to_point_cloud(perceived.cloud_obj, ctx.cloud_points, seed=0)
    camera_only = perceived is not None and args.mesh is None  # no true mesh at all
    mesh_name = str(out / "reconstruction.obj") if camera_only else str(args.mesh)
    mesh_scale = 1.0 if camera_only else args.scale  # a reconstruction is in m
    source = PoseSource(mesh_name, mesh_scale, "allegro", tuple(ctx.hand().joint_names))
    job = PushJob(seen, seen_parts, config, placement)
    if method.prob:  # Eq. 3's best re-scored over the ranker's own sampled worlds
        from dexnoma.eval.config import hash_seed
        from dexnoma.planning.robust_rank import RankPrior, WorldRanker
        from dexnoma.ranking.robust import ProbRankConfig

        job.ranker = WorldRanker(seen, seen_parts, config, ProbRankConfig(), RankPrior(),
                                 seed=hash_seed("push-rank", args.seed))  # fmt: skip
    doc = {
        "version": __version__,
        "versions": versions(),
        "mesh": mesh_name,
        "perception": None if perceived is None else perception_doc,
        "scale": args.scale,
        "method": method.name,
        "n": args.n,
        "model": args.model,
        "steps": args.steps,
        "clearance": not args.no_clearance,
        "seed": args.seed,
        "placement": placement.to_dict(),
        "direction": u.tolist(),
        "T_obj_input": np.asarray(T_obj_input).tolist(),
        "job": config.to_dict(),
        "closed_loop": closed,
        "reality": gap.to_dict(),
        "ranker": None if job.ranker is None else job.ranker.to_dict(),
    }
    actual, world = placement, job
    if gap.enabled:
        actual, world = drawn or _gap_world(gap, mesh, parts, config, placement, args.seed)
        doc["reality_draw"] = {"placement": actual.to_dict(), "physics": world.draw.to_dict()}
    if args.goal is not None:
        goal = np.array(_xy(args.goal, "--goal"))
        obstacles = np.array([_xy(o, "--obstacle") for o in args.obstacle]).reshape(-1, 2)
        ms_config = MultiStepConfig(obstacle_radius=args.obstacle_radius, seed=args.seed)
        doc.update(goal=goal.tolist(), obstacles=obstacles.tolist(), multistep=ms_config.to_dict())
        write_json(out / "config.json", doc)
        return _multistep(
            args, job, method, ctx, source, placement, goal, obstacles, ms_config, out, t_all,
            actual=actual, world=world.scene,
        )  # fmt: skip
    if not args.open_loop:
        return _closed(args, job, method, ctx, source, placement, actual, world, u, doc, t_all)
    write_json(out / "config.json", doc)
    t0 = time.perf_counter()
    candidates = method.candidates(ctx, placement.direction_to_object(u), args.n, args.seed)
    t_sample = time.perf_counter() - t0
    video = push_video(job, placement, u, enabled=args.video, scene=world.scene)
    outcome = job.run(
        candidates, u, placement, actual=actual, recorder=video, execute_scene=world.scene
    )
    outcome.timings["sample"] = t_sample
    write_push_result(out, job, outcome, candidates, placement, u, source, video=video)
    summary = outcome.summary()
    summary.update(
        out=str(out), method=method.name, seconds_total=round(time.perf_counter() - t_all, 3)
    )
    # nominal executes in the world that ranked the plan: a prediction, not a test
    summary["execution_world"] = "gap" if gap.enabled else "planning"
    write_json(out / "summary.json", summary)
    _report(args, summary)
    return 0


def _closed(args, job, method, ctx, source, placement, actual, world, u, doc, t_all) -> int:
    """The closed-loop episode (module docstring): look, plan, rank, push with feedback,
    recover; the summary adds the pushes, the time and the tracked against the true end."""
    from dexnoma.control.episode import EpisodeConfig, run_episode
    from dexnoma.control.feedback import LoopConfig
    from dexnoma.control.tracker import PoseTracker
    from dexnoma.eval.config import hash_seed
    from dexnoma.push_result import push_video, write_json, write_push_result

    out = Path(args.out)
    loop = LoopConfig()
    episode_config = EpisodeConfig(max_pushes=args.max_pushes, sim_time_budget=args.time_budget)
    episode_config.validate()
    tracker_seed = hash_seed("push-tracker", args.seed)
    doc.update(loop=loop.to_dict(), episode=episode_config.to_dict(), tracker_seed=tracker_seed)
    write_json(out / "config.json", doc)
    samples: dict[int, tuple] = {}
    sample_seconds = 0.0

    def candidates_fn(pl, u_obj, k):
        nonlocal sample_seconds
        t0 = time.perf_counter()
        poses = method.candidates(ctx, u_obj, args.n, args.seed + k)
        sample_seconds += time.perf_counter() - t0
        samples[k] = (pl, poses)
        return poses

    video = push_video(job, placement, u, enabled=args.video, scene=world.scene)
    tracker = PoseTracker(loop.tracker, tracker_seed)
    result = run_episode(job, loop, candidates_fn, world.scene, placement, actual, u, tracker,
                         episode_config, recorder=video)  # fmt: skip
    for k, outcome in enumerate(result.outcomes):
        pl, cands = samples[k]
        if k == 0:
            outcome.timings["sample"] = sample_seconds
        u_k = outcome.plans[0].u_world
        write_push_result(out, job, outcome, cands, pl, u_k, source,
                          suffix="" if k == 0 else f"_{k:02d}", loop=loop)  # fmt: skip
    if video is not None:
        video.save(out / "execution.mp4")
    summary = {k: v for k, v in result.outcomes[0].summary().items() if k != "seconds"}
    episode = result.summary()
    summary.update(
        success=episode["success"],
        reason=episode["reason"],
        distance_to_target=episode["distance_to_target"],
        rotation_deg=episode["rotation_deg"],
        collision=bool(episode["collisions"]),
        closed_loop=True,
        num_pushes=episode["num_pushes"],
        end=episode["end"],
        tracked_distance_to_target=episode["tracked_distance_to_target"],
        sim_time=episode["sim_time"],
        pushes=episode["pushes"],
        seconds={
            "sample": round(sample_seconds, 3),
            **{
                stage: round(sum(o.timings.get(stage, 0.0) for o in result.outcomes), 3)
                for stage in ("plan", "rank", "execute")
            },
        },
        out=str(out),
        method=method.name,
        seconds_total=round(time.perf_counter() - t_all, 3),
        execution_world="gap" if world.scene is not job.scene else "planning",
    )
    write_json(out / "summary.json", summary)
    _report(args, summary)
    return 0


def _gap_world(gap, mesh, parts, config, placement, seed: int):
    """The true placement (nominal + the protocol's placement error) and the executing
    world (true mesh, one physics draw), both from ``seed``."""
    from types import SimpleNamespace

    import numpy as np

    from dexnoma.eval.config import NoiseConfig
    from dexnoma.planning.robot import build_arm_scene
    from dexnoma.planning.world import ObjectPlacement
    from dexnoma.sim.reality import draw_physics, perturbed_scene

    rng = np.random.default_rng([seed, 13])
    draw = draw_physics(gap.physics, rng)
    noise, (nx, ny, nyaw) = NoiseConfig(), rng.uniform(-1.0, 1.0, 3)
    actual = ObjectPlacement(
        placement.x + noise.xy * nx,
        placement.y + noise.xy * ny,
        placement.yaw + float(np.radians(noise.yaw_deg * nyaw)),
    )
    scene = perturbed_scene(build_arm_scene(mesh, parts, config.arm, config.scene), draw)
    return actual, SimpleNamespace(scene=scene, draw=draw)


def _multistep(
    args, job, method, ctx, source, placement, goal, obstacles, ms_config, out, t_all,
    actual, world,
) -> int:  # fmt: skip
    import numpy as np

    from dexnoma.planning.multistep import run_multistep
    from dexnoma.push_result import push_video, write_json, write_push_result

    discs = [(o, ms_config.obstacle_radius, (0.8, 0.25, 0.2, 0.5)) for o in obstacles]
    discs.append((goal, ms_config.goal_tolerance, (0.2, 0.8, 0.3, 0.6)))
    video = push_video(job, placement, np.array([1.0, 0.0, 0.0]), enabled=args.video,
                       discs=discs, scene=world)  # fmt: skip
    samples = {}

    def candidates_fn(pl, u_obj, step):
        samples[step] = (pl, method.candidates(ctx, u_obj, args.n, args.seed + step))
        return samples[step][1]

    loop = None
    if args.open_loop:
        result = run_multistep(job, candidates_fn, placement, goal, obstacles, ms_config, video)
    else:
        from dexnoma.control.feedback import LoopConfig
        from dexnoma.control.multistep import run_multistep_closed
        from dexnoma.control.tracker import PoseTracker
        from dexnoma.eval.config import hash_seed

        loop = LoopConfig()
        tracker = PoseTracker(loop.tracker, hash_seed("push-tracker", args.seed))
        result = run_multistep_closed(job, loop, candidates_fn, actual, goal, obstacles,
                                      ms_config, tracker, world, video)  # fmt: skip
    for k, outcome in enumerate(result.pushes):
        pl, cands = samples[k]
        u_k = outcome.plans[0].u_world
        write_push_result(out, job, outcome, cands, pl, u_k, source, suffix=f"_{k:02d}",
                          loop=loop)  # fmt: skip
    if video is not None:
        video.save(out / "execution.mp4")
    summary = result.summary()
    summary.update(
        out=str(out),
        method=method.name,
        goal=goal.tolist(),
        obstacles=obstacles.tolist(),
        closed_loop=not args.open_loop,
        seconds_total=round(time.perf_counter() - t_all, 3),
    )
    write_json(out / "summary.json", summary)
    if args.json:
        print_json(summary)
    else:
        sys.stdout.write(
            f"multi-step: {len(result.pushes)} pushes, goal "
            f"{'reached' if result.reached else 'not reached'} ({result.reason}), final distance "
            f"{result.final_distance:.3f} m; wrote {out}\n"
        )
    return 0


def _report(args, summary: dict) -> None:
    if args.json:
        print_json(summary)
        return
    s = summary
    lines = [
        f"candidates {s['num_candidates']}, feasible {s['num_feasible']}"
        + (f" (infeasible: {s['infeasible_reasons']})" if s["infeasible_reasons"] else ""),
        f"chosen pose {s['chosen']} score {s['chosen_score']}"
        if s["chosen"] is not None
        else "no feasible pose: nothing executed",
        (
            "execution in a gap world (true mesh, drawn physics and placement): "
            if s.get("execution_world") == "gap"
            else "execution in the planning world (the ranking's own prediction, not a test; "
            "--reality gap tests it): "
        )  # fmt: skip
        + f"{'success' if s['success'] else 'failure'} ({s['reason']}), "
        f"distance to target {s['distance_to_target']} m, rotation {s['rotation_deg']} deg",
        *(
            [
                f"closed loop: {s['num_pushes']} push(es), ended {s['end']}; the tracker saw "
                f"{s['tracked_distance_to_target']} m to the target (true "
                f"{s['distance_to_target']} m), {s['sim_time']} s simulated"
            ]
            if s.get("closed_loop")
            else []
        ),
        "timings (s): " + ", ".join(f"{k} {v}" for k, v in s["seconds"].items()),
        f"wrote {s['out']}",
    ]
    sys.stdout.write("\n".join(lines) + "\n")
