"""The demo's first four stages: the object, synthesis, validation in MuJoCo and
sampling from the shipped model. Each is ``stage(out, config, state, say) -> Stage`` and
leaves what later stages need in ``state``."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from dexnoma.demo.records import (
    VALIDATION_VIDEO,
    DemoConfig,
    Progress,
    Stage,
    reasons_text,
    strip_image,
)
from dexnoma.errors import ConfigError


def object_stage(out: Path, config: DemoConfig, state: dict, say: Progress) -> Stage:
    from dexnoma.objects import make_object
    from dexnoma.objects.decompose import convex_decomposition
    from dexnoma.objects.load import load_object
    from dexnoma.objects.report import report_mesh

    say(f"object: a procedural {config.family} (seed {config.object_seed})")
    rng = np.random.default_rng(config.object_seed)
    make_object(config.family, rng, *config.extent).export(out / "object.obj")
    mesh, _ = load_object(out / "object.obj")  # as every command loads a mesh
    parts = list(convex_decomposition(mesh).parts)
    report = report_mesh(mesh, num_convex_parts=len(parts))
    state.update(mesh=mesh, parts=parts, mesh_path=out / "object.obj")
    state["numbers"] = {
        "object": config.family,
        "extents_m": [round(float(x), 4) for x in mesh.extents],
    }
    return Stage(
        "object",
        "1. Object",
        "A built-in procedural object, written as a mesh file and loaded back into the "
        "object frame (bounding-box centre at the origin in xy, resting on z = 0), as "
        "every command loads a mesh; its convex parts are what MuJoCo collides with.",
        facts={
            "family": f"{config.family} (seed {config.object_seed})",
            "extents": " × ".join(f"{100 * x:.1f}" for x in mesh.extents) + " cm",
            "category": report.category,
            "volume": f"{1e6 * report.volume:.0f} cm³",
            "watertight": report.watertight,
            "faces": report.num_faces,
            "convex parts": len(parts),
            "file": "object.obj",
        },
    )


def synthesis_stage(out: Path, config: DemoConfig, state: dict, say: Progress) -> Stage:
    from dexnoma.hand import load_hand
    from dexnoma.synthesis.optimizer import OptimizerConfig
    from dexnoma.synthesis.run import SynthesisConfig, palm_alignment_deg, synthesize
    from dexnoma.viz.plots import plot_energy_curve

    n, iters = config.synth_poses, config.synth_iters
    say(f"synthesis: {n} push poses, {iters} optimiser iterations")
    hand = load_hand("allegro")
    cfg = SynthesisConfig(
        direction=config.direction,
        n=n,
        seed=config.seed,
        optimizer=OptimizerConfig(iterations=iters),
    )
    result = synthesize(state["mesh"], cfg, hand=hand, collision_parts=state["parts"])
    plot_energy_curve(result.energy_history, out / "energy.png")
    align = palm_alignment_deg(hand, result.poses, config.direction)
    state.update(hand=hand, synthesis=result, synthesis_config=cfg)
    history = result.energy_history[0]
    return Stage(
        "synthesis",
        "2. Synthesis",
        "Energy optimisation of pre-contact push poses (paper Eq. 1–2): force closure, "
        "hand–object distance, penetration, joint limits, palm direction and arm terms, "
        "minimised by annealed RMSProp with contact switching (Table IV), from hands "
        "placed behind the object. A real run uses 2,000 iterations.",
        facts={
            "poses": n,
            "iterations": iters,
            "direction (object frame)": f"{config.direction[0]:g}, {config.direction[1]:g}",
            "energy (mean)": f"{history[0]:.1f} → {float(np.mean(result.energy)):.2f}",
            "palm normal vs. push direction (median)": f"{np.median(align):.1f}°",
            "optimiser time": f"{result.seconds:.1f} s",
        },
        images=[("energy.png", "Mean energy per optimiser iteration")],
    )


def validation_stage(out: Path, config: DemoConfig, state: dict, say: Progress) -> Stage:
    from dexnoma.posefile import PoseFile, object_reference, save_poses
    from dexnoma.sim.validate import ObjectSim, ValidateConfig, validate
    from dexnoma.viz.pose_render import render_poses

    result, hand = state["synthesis"], state["hand"]
    u = np.array([*config.direction, 0.0])
    say(f"validation: pushing each of the {len(result.poses)} poses 20 cm in MuJoCo")
    sim = ObjectSim.from_mesh(state["mesh"], state["parts"], ValidateConfig())
    report = validate(sim, result.poses, u, "push", workers=config.workers)
    labels = report.labels()
    summary = report.summary()
    labels.update(energy=result.energy, contact_idx=result.contact_idx)
    cfg = state["synthesis_config"].to_dict() | {"mesh_scale": 1.0, "object_pose": "auto"}
    save_poses(
        out / "synthesis" / "poses.npz",
        PoseFile(
            result.poses,
            "object",
            "push",
            config.direction,
            hand.name,
            hand.joint_names,
            object_reference(state["mesh_path"]),
            cfg,
            labels,
        ),
    )
    success, dist = labels["success"], labels["distance_to_target"]
    order = np.lexsort((dist, ~success))  # successes first, then the closest to the target
    shown = order[:4]
    titles = [
        f"pose {i}: {'success' if success[i] else labels['reason'][i]}, {100 * dist[i]:.1f} cm off"
        for i in shown
    ]
    render_poses(
        out / "poses.png", hand, state["mesh"], result.poses[shown], config.direction, titles
    )
    stage = Stage(
        "validation",
        "3. Validation in MuJoCo",
        "Each pose is placed with a floating hand (no arm) and pushes the object 20 cm "
        "along the push direction; a success ends with the object's centre within 3 cm of "
        "the target and turned by at most 45° (paper §III-A).",
        facts={
            "successes": f"{summary['num_success']} of {summary['num_poses']}",
            "failure reasons": reasons_text(summary["failure_reasons"]),
            "trials per second": summary["trials_per_second"],
            "pose file": "synthesis/poses.npz",
        },
        images=[("poses.png", "Synthesised poses, successes first (hand collision geometry)")],
    )
    best = int(order[0])
    say(f"validation: rendering the push of pose {best}")
    if _render_validation(out, config, sim, result.poses[best], u, stage):
        word = "successful" if success[best] else f"best (it failed: {labels['reason'][best]})"
        stage.images.append(("validation.png", f"The {word} push of pose {best}, four frames"))
        if (out / VALIDATION_VIDEO).is_file():
            stage.videos.append((VALIDATION_VIDEO, f"The push of pose {best}"))
    state["numbers"].update(
        num_synthesized=int(summary["num_poses"]), num_validated_success=summary["num_success"]
    )
    return stage


def _render_validation(out, config, sim, pose, u, stage) -> bool:
    """Render one push: ``validation.png`` (four frames) and, with videos, the MP4."""
    import imageio.v3 as iio

    from dexnoma.sim.render import render_push

    width, height = config.image_size
    folder = out / "synthesis" / "push"
    try:
        info = render_push(
            sim.scene,
            pose,
            u,
            folder,
            sim.config.push,
            width=width,
            height=height,
            video=config.video,
        )
    except ConfigError as exc:  # no OpenGL here
        stage.notes.append(f"No push rendering: {exc}")
        return False
    frames = sorted(folder.glob("frame_*.png"))
    pick = [frames[round(k * (len(frames) - 1) / 3)] for k in range(4)]
    strip_image(out / "validation.png", [iio.imread(p) for p in pick])
    for p in frames:  # the MP4 holds them all
        p.unlink()
    if not any(folder.iterdir()):
        folder.rmdir()
    return bool(info["frames"])


def sampling_stage(out: Path, config: DemoConfig, state: dict, say: Progress) -> Stage:
    from dexnoma.baselines.methods import MethodContext, get_method
    from dexnoma.generative.checkpoint import shipped_model_path
    from dexnoma.planning.world import ObjectPlacement
    from dexnoma.synthesis.run import palm_alignment_deg
    from dexnoma.viz.plots import plot_joint_histograms

    n = config.num_samples
    say(f"sampling: {n} poses from the shipped diffusion model ({config.steps} DDIM steps)")
    method = get_method("dexnoma")
    ctx = MethodContext(state["mesh"], model_path=None, steps=config.steps)
    placement = ObjectPlacement()
    u = np.array([*config.direction, 0.0])
    t0 = time.perf_counter()
    candidates = method.candidates(ctx, placement.direction_to_object(u), n, config.seed)
    t_sample = time.perf_counter() - t0
    hand = state["hand"]
    limits = (hand.joint_lower.numpy(), hand.joint_upper.numpy())
    plot_joint_histograms(candidates, limits, out / "joints.png", joint_names=hand.joint_names)
    align = palm_alignment_deg(hand, candidates, config.direction)
    state.update(
        method=method, ctx=ctx, placement=placement, candidates=candidates, t_sample=t_sample
    )
    state["numbers"]["num_samples"] = n
    return Stage(
        "sampling",
        "4. Sampling from the diffusion model",
        "The shipped small model (a BPS-conditioned 1D U-Net, paper Table V) samples poses "
        "for the object's point cloud, rotated so that the push is +x; DDIM denoising.",
        facts={
            "model": shipped_model_path().name,
            "samples": n,
            "denoising steps": config.steps,
            "sampling time": f"{t_sample:.1f} s",
            "palm normal within 30° of the push": f"{100 * np.mean(align < 30):.0f} %",
        },
        images=[("joints.png", "Joint angles of the samples, joint limits in red")],
    )
