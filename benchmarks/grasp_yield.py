"""Grasp yield: synthesise grasps on a few scans, validate them under both grasp protocols.

    python benchmarks/grasp_yield.py --n 32 --iters 500 \
        --objects ../shared/objects/contactdb/contactdb_apple.obj ...

Prints one row per object and protocol: the fraction that passes, the fraction that
passes with DexGraspBench's hand–object penetration ≤ 2 mm, the mean penetration (m) and
the mean Q1 of the passing grasps (``docs/sim.md``, "Grasp yield"). ``--set k=v`` changes
a synthesis setting (``clearance.enabled=false``, ``optimizer.iterations=...``).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import numpy as np


def _replace(obj, path: str, value):
    head, _, rest = path.partition(".")
    if not rest:
        field_type = type(getattr(obj, head))
        if value.lower() in ("true", "false"):
            v = value.lower() == "true"
        elif field_type is tuple:
            v = tuple(float(x) for x in value.split(","))
        else:
            v = value.lower() == "true" if field_type is bool else field_type(value)
        return dataclasses.replace(obj, **{head: v})
    return dataclasses.replace(obj, **{head: _replace(getattr(obj, head), rest, value)})


def main() -> None:
    from dexnoma.hand.model import load_hand
    from dexnoma.objects.decompose import convex_decomposition
    from dexnoma.objects.load import load_object
    from dexnoma.sim.validate import ObjectSim, ValidateConfig, validate
    from dexnoma.synthesis.optimizer import OptimizerConfig
    from dexnoma.synthesis.run import SynthesisConfig, synthesize

    ap = argparse.ArgumentParser()
    ap.add_argument("--objects", nargs="+", required=True)
    ap.add_argument("--n", type=int, default=32)
    ap.add_argument("--iters", type=int, default=500)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--scale", type=float, default=1.0, help="object scale (load_object)")
    ap.add_argument("--protocols", default="dexnoma,dexgraspbench", help="comma-separated")
    ap.add_argument("--set", action="append", default=[], help="synthesis setting k=v")
    ap.add_argument("--weights", choices=("dexgraspnet", "table3"), default=None)
    ap.add_argument("--standoff", type=float, default=None, help="E_dis target (m)")
    ap.add_argument("--save", default=None, help="folder for the grasps (npz per object)")
    args = ap.parse_args()
    hand = load_hand("allegro")
    config = SynthesisConfig(
        task="grasp", n=args.n, seed=args.seed, optimizer=OptimizerConfig(iterations=args.iters)
    )
    if args.weights is not None or args.standoff is not None:
        from dexnoma.synthesis.energy import EnergyWeights

        energy = config.resolved_energy()
        if args.weights == "table3":
            energy = dataclasses.replace(energy, weights=EnergyWeights(dir=0.0, arm=0.0))
        if args.standoff is not None:
            energy = dataclasses.replace(energy, standoff=args.standoff)
        config = dataclasses.replace(config, energy=energy)
    if any(kv.startswith("energy.") for kv in args.set) and config.energy is None:
        config = dataclasses.replace(config, energy=config.resolved_energy())
    for kv in args.set:
        k, v = kv.split("=", 1)
        config = _replace(config, k, v)
    print(json.dumps({"config": vars(args)}))
    for path in args.objects:
        mesh, _ = load_object(path, scale=args.scale)
        parts = convex_decomposition(mesh).parts
        t0 = time.perf_counter()
        result = synthesize(mesh, config, hand=hand, collision_parts=parts)
        t_syn = time.perf_counter() - t0
        saved = {"poses": result.poses, "energy": result.energy, "fc": result.terms["fc"]}
        for protocol in args.protocols.split(","):
            sim = ObjectSim.from_mesh(mesh, parts, ValidateConfig(grasp_protocol=protocol))
            t1 = time.perf_counter()
            report = validate(sim, result.poses, None, "grasp", workers=1)
            s = report.summary()
            ok = np.array([r.success for r in report.results[: s["num_poses"]]])
            saved[f"success_{protocol}"] = ok
            best = np.argsort(result.energy)[: max(1, len(ok) // 2)]
            row = {
                "object": Path(path).stem,
                "scale": args.scale,
                "extents_m": np.round(mesh.extents, 3).tolist(),
                "protocol": protocol,
                "n": s["num_poses"],
                "pass": round(s["success_rate"], 3),
                "pass_pen_le_2mm": s["success_rate_penetration_le_2mm"],
                "mean_pen_m": s["mean_penetration"],
                "q1_pass": s["mean_q1_success"],
                "reasons": s["failure_reasons"],
                "contact_num_mean": round(float(report.extra["dgb_contact_num"].mean()), 2),
                "pass_best_half_energy": round(float(ok[best].mean()), 3),
                "synth_s": round(t_syn, 1),
                "validate_s": round(time.perf_counter() - t1, 1),
            }
            print(json.dumps(row), flush=True)
        if args.save:
            Path(args.save).mkdir(parents=True, exist_ok=True)
            np.savez(Path(args.save) / (Path(path).stem + ".npz"), **saved)


if __name__ == "__main__":
    main()
