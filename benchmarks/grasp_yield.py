"""Grasp yield: synthesise grasps on a few scans, validate them under both grasp protocols.

    python benchmarks/grasp_yield.py --n 32 --iters 500 \
        --objects ../shared/objects/contactdb/contactdb_apple.obj ...

Prints one row per object and protocol: the fraction that passes, the fraction that
passes with DexGraspBench's hand–object penetration ≤ 2 mm, the mean penetration (m) and
the mean Q1 of the passing grasps (``docs/sim.md``, "Grasp yield"), and the same pass rate
among the grasps the squeeze filter keeps (``synthesis/grasp_filter.py``). ``--load`` tests
the grasps of an earlier ``--save`` again. ``--set k=v`` changes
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
    from dexnoma.sim.dexgraspbench import DexGraspBenchConfig
    from dexnoma.sim.validate import ObjectSim, ValidateConfig, validate
    from dexnoma.synthesis.grasp_filter import grasp_scores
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
    ap.add_argument("--load", default=None, help="a --save folder: validate its grasps again")
    ap.add_argument("--dgb", action="append", default=[], help="DexGraspBench setting k=v")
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
    dgb_config = DexGraspBenchConfig()
    for kv in args.dgb:
        k, v = kv.split("=", 1)
        dgb_config = _replace(dgb_config, k, v)
    print(json.dumps({"config": vars(args)}))
    for path in args.objects:
        mesh, _ = load_object(path, scale=args.scale)
        parts = convex_decomposition(mesh).parts
        t0 = time.perf_counter()
        if args.load:
            saved = dict(np.load(Path(args.load) / (Path(path).stem + ".npz")))
            poses, energy = saved["poses"], saved["energy"]
        else:
            result = synthesize(mesh, config, hand=hand, collision_parts=parts)
            poses, energy = result.poses, result.energy
            saved = {"poses": poses, "energy": energy, "fc": result.terms["fc"]}
        t_syn = time.perf_counter() - t0
        t2 = time.perf_counter()
        scores = grasp_scores(mesh, parts, poses, dgb=dgb_config)
        t_filter = time.perf_counter() - t2
        keep = scores["predicted_hold"]
        saved.update(scores)
        for protocol in args.protocols.split(","):
            vcfg = ValidateConfig(grasp_protocol=protocol, dexgraspbench=dgb_config)
            sim = ObjectSim.from_mesh(mesh, parts, vcfg)
            t1 = time.perf_counter()
            report = validate(sim, poses, None, "grasp", workers=1)
            s = report.summary()
            ok = np.array([r.success for r in report.results[: s["num_poses"]]])
            saved[f"success_{protocol}"] = ok
            pene = report.extra["dgb_ho_pene"][: len(ok)]
            q1 = report.extra["dgb_q1"][: len(ok)]
            best = np.argsort(energy)[: max(1, len(ok) // 2)]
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
                "kept_by_filter": int(keep.sum()),
                "pass_kept": round(float(ok[keep].mean()), 3) if keep.any() else None,
                "pass_kept_count": int(ok[keep].sum()),
                "pass_kept_pen_le_2mm_count": int((ok & (pene <= 0.002))[keep].sum()),
                "mean_pen_kept_m": round(float(pene[keep].mean()), 6) if keep.any() else None,
                "q1_pass_kept": round(float(q1[ok & keep].mean()), 5)
                if (ok & keep).any()
                else None,
                "filter_s": round(t_filter, 1),
                "synth_s": None if args.load else round(t_syn, 1),
                "validate_s": round(time.perf_counter() - t1, 1),
            }
            print(json.dumps(row), flush=True)
        if args.save:
            Path(args.save).mkdir(parents=True, exist_ok=True)
            np.savez(Path(args.save) / (Path(path).stem + ".npz"), **saved)


if __name__ == "__main__":
    main()
