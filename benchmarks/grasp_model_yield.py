"""Grasp-model yield: sample a grasp model on scans, order the samples, validate them.

    python benchmarks/grasp_model_yield.py --objects ../shared/objects/contactdb/*.obj \
        [--model RUN] [--n 200] [--top 32] [--protocol dexgraspbench]

For each object: ``--n`` samples of the grasp model (default: the shipped one,
``resources/model_grasp``; the ``grasp`` baseline of ``dexnoma eval``), put in the analytic
order of that baseline (``baselines/grasp.py``: penetration ≤ 2 mm first, then the squeeze
filter's prediction and planned force, then Q1), and
validated with the grasp test ``--protocol`` (MuJoCo, one thread). One JSON row per object:
the pass rate of all samples, of the first ``--top`` in the order, whether the first passes
(what the baseline would execute on a floating hand), the mean penetration and the mean Q1
of the passing ones, failure reasons, and the time of sampling with ordering and of
validation. A last row pools the objects (pass rates with Wilson intervals over the grasps).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np


def main() -> None:
    from dexnoma.baselines.grasp import learned_grasp_candidates
    from dexnoma.baselines.methods import MethodContext
    from dexnoma.eval.stats import wilson
    from dexnoma.generative.checkpoint import load_model, shipped_grasp_model_path
    from dexnoma.hand.model import load_hand
    from dexnoma.objects.decompose import convex_decomposition
    from dexnoma.objects.load import load_object
    from dexnoma.sim.validate import ObjectSim, ValidateConfig, validate

    ap = argparse.ArgumentParser()
    ap.add_argument("--objects", nargs="+", required=True)
    ap.add_argument("--model", default=None, help="grasp model run or file (default: shipped)")
    ap.add_argument("--n", type=int, default=200)
    ap.add_argument("--top", type=int, default=32)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--protocol", choices=("dexnoma", "dexgraspbench"), default="dexgraspbench")
    args = ap.parse_args()
    hand = load_hand("allegro")
    model = load_model(args.model or shipped_grasp_model_path())
    print(json.dumps({"config": vars(args)}), flush=True)
    pooled = {"all": [], "top": [], "first": []}
    for path in args.objects:
        mesh, _ = load_object(path)
        parts = convex_decomposition(mesh).parts
        t0 = time.perf_counter()
        # exactly what the grasp-model baseline executes: its samples in its order
        ctx = MethodContext(mesh, cache={"hand": hand, "grasp_model": model})
        poses = learned_grasp_candidates(ctx, np.array([1.0, 0.0, 0.0]), args.n, args.seed)
        t2 = time.perf_counter()
        sim = ObjectSim.from_mesh(mesh, parts, ValidateConfig(grasp_protocol=args.protocol))
        report = validate(sim, poses.astype(np.float32), None, "grasp", workers=1)
        s = report.summary()
        ok = np.array([r.success for r in report.results[: len(poses)]])
        pooled["all"].append(ok)
        pooled["top"].append(ok[: args.top])
        pooled["first"].append(ok[:1])
        print(
            json.dumps(
                {
                    "object": Path(path).stem,
                    "n": len(ok),
                    "pass": round(float(ok.mean()), 3),
                    f"pass_top{args.top}": round(float(ok[: args.top].mean()), 3),
                    "first_passes": bool(ok[0]),
                    "pass_pen_le_2mm": s["success_rate_penetration_le_2mm"],
                    "mean_pen_m": s["mean_penetration"],
                    "q1_pass": s["mean_q1_success"],
                    "reasons": s["failure_reasons"],
                    "sample_and_order_s": round(t2 - t0, 2),
                    "validate_s": round(time.perf_counter() - t2, 1),
                }
            ),
            flush=True,
        )
    row = {"object": "pooled", "objects": len(args.objects)}
    for key, parts_ok in pooled.items():
        ok = np.concatenate(parts_ok)
        lo, hi = wilson(int(ok.sum()), len(ok))
        row[key] = {"pass": round(float(ok.mean()), 3), "ci95": [round(lo, 3), round(hi, 3)]}
        row[key]["trials"] = len(ok)
    print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
