"""Before/after a retraining: arm reach and floating-hand push success of a model's samples.

    python benchmarks/model_reach_push.py --packs data/reference [--models shipped,RUN] \
        [--n 200] [--directions 4] [--kinds contactdb,kit,dexnet] [--clearance both] \
        [--json OUT.json]

The objects are the test split's scans of a packs folder (``manifest.json`` ``splits``:
fixed before the campaign ends, so before and after use the same objects), found in
``--shared`` by their id (``contactdb_*``, ``kit_*``, ``dexnet_*``). For every object,
direction (``--directions`` evenly spaced, as the dataset) and model (every model on the
same cells, seed per cell, in one process): ``--n`` samples of the model for that
direction, as sampled (``raw``) and/or after the clearance step that ``dexnoma sample``,
``push`` and ``eval`` apply (``cleared``, ``generative/clearance.py``; the same samples,
so the two are paired), then

- reach: the fraction the Franka can execute (``PushJob.plan_all``: IK, collisions, the
  20 cm push, OMPL approach) with the object at the origin;
- push: the fraction that succeed in the floating-hand MuJoCo push test (``sim.validate``,
  the dataset's test) in that direction;
- both: reachable and successful.

Prints one row per (object, direction, model, variant) and, per model and variant, the
pooled rates with Wilson intervals over samples, the number of cells with at least one
reachable successful sample, and the paired per-cell difference of each later entry to the
first (mean and bootstrap interval over objects). Run it alone on a core (``OMP_NUM_THREADS=1``).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

SOURCES = {"contactdb": "contactdb", "kit": "kit", "dexnet": "dexnet_adversarial"}


def test_scans(packs: Path, shared: Path, kinds: list[str]) -> list[Path]:
    """The test split's scans of ``packs`` that exist under ``shared``, sorted."""
    splits = json.loads((packs / "manifest.json").read_text())["splits"]
    out = []
    for object_id in sorted(splits["test"]):
        kind = object_id.split("_", 1)[0]
        if kind in kinds:
            path = shared / SOURCES[kind] / f"{object_id}.obj"
            if path.is_file():
                out.append(path)
    return out


def paired_over_objects(
    rows: list[dict], first: str, name: str, value, rng: np.random.Generator
) -> list[float]:
    """Model ``name`` minus model ``first`` on the same cells: ``value(row)`` (a rate, or
    NaN to leave the cell out) differenced per cell, averaged per object, then the mean
    over objects and its bootstrap 95 % interval (2,000 resamples of the objects)."""
    per_obj: dict[str, list[float]] = {}
    for a, b in zip(
        [r for r in rows if r["model"] == first],
        [r for r in rows if r["model"] == name],
        strict=True,
    ):
        va, vb = value(a), value(b)
        if not (np.isnan(va) or np.isnan(vb)):
            per_obj.setdefault(a["object"], []).append(vb - va)
    diffs = np.array([np.mean(v) for v in per_obj.values()])
    boot = [rng.choice(diffs, len(diffs)).mean() for _ in range(2000)]
    return [
        round(float(diffs.mean()), 4),
        round(float(np.percentile(boot, 2.5)), 4),
        round(float(np.percentile(boot, 97.5)), 4),
    ]


def _count(reasons) -> dict[str, int]:
    out: dict[str, int] = {}
    for r in reasons:
        out[r] = out.get(r, 0) + 1
    return dict(sorted(out.items(), key=lambda kv: -kv[1]))


def main() -> None:
    from dexnoma.eval.stats import wilson
    from dexnoma.generative.checkpoint import load_model
    from dexnoma.generative.clearance import clear_samples, clearance_geometry
    from dexnoma.generative.sampling import sample_for_cloud
    from dexnoma.objects.decompose import convex_decomposition
    from dexnoma.objects.load import load_object
    from dexnoma.objects.pointcloud import to_point_cloud
    from dexnoma.planning.push import PushJob, PushJobConfig
    from dexnoma.planning.world import ObjectPlacement
    from dexnoma.sim.validate import ObjectSim, ValidateConfig, validate

    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--packs", required=True, help="packs folder whose test split is used")
    ap.add_argument("--shared", default="../shared/objects")
    ap.add_argument("--models", default="shipped", help="comma-separated: shipped or RUN")
    ap.add_argument("--n", type=int, default=200)
    ap.add_argument("--directions", type=int, default=4)
    ap.add_argument("--kinds", default="contactdb,kit,dexnet")
    ap.add_argument("--clearance", choices=("raw", "cleared", "both"), default="both")
    ap.add_argument("--json", default=None, help="write every row and the summary here")
    args = ap.parse_args()
    variants = ("raw", "cleared") if args.clearance == "both" else (args.clearance,)
    names = [f"{m}:{v}" for m in args.models.split(",") for v in variants]
    models = {m: load_model(None if m == "shipped" else m) for m in args.models.split(",")}
    objects = test_scans(Path(args.packs), Path(args.shared), args.kinds.split(","))
    print(json.dumps({"config": vars(args), "objects": [p.stem for p in objects]}), flush=True)
    rows = []
    for k, path in enumerate(objects):
        mesh, _ = load_object(path)
        parts = list(convex_decomposition(mesh).parts)
        cloud = to_point_cloud(mesh, 4096, seed=0)
        job = PushJob(mesh, parts, PushJobConfig(workers=1), ObjectPlacement())
        sim = ObjectSim.from_mesh(mesh, parts, ValidateConfig())
        geometry = clearance_geometry(mesh, parts) if "cleared" in variants else None
        for d in range(args.directions):
            angle = 2 * math.pi * d / args.directions
            u = np.array([math.cos(angle), math.sin(angle), 0.0])
            for model_name, model in models.items():
                raw, _, _ = sample_for_cloud(model, cloud, u[:2], n=args.n, seed=1000 * k + d)
                for variant in variants:
                    t0 = time.perf_counter()
                    poses = np.asarray(raw, np.float64)
                    if variant == "cleared":
                        poses, _ = clear_samples(poses, geometry)
                    plans = job.plan_all(poses, u, ObjectPlacement())
                    reach = np.array([p.feasible for p in plans])
                    report = validate(sim, poses.astype(np.float32), u, "push", workers=1)
                    push = np.array([r.success for r in report.results[: len(poses)]])
                    row = {
                        "object": path.stem,
                        "direction": d,
                        "model": f"{model_name}:{variant}",
                        "n": len(poses),
                        "reach": int(reach.sum()),
                        "push": int(push.sum()),
                        "both": int((reach & push).sum()),
                        "reach_failures": _count(p.reason for p in plans if not p.feasible),
                        "seconds": round(time.perf_counter() - t0, 1),
                    }
                    rows.append(row)
                    print(json.dumps(row), flush=True)
    summary = {}
    for name in names:
        mine = [r for r in rows if r["model"] == name]
        n = sum(r["n"] for r in mine)
        summary[name] = {"cells": len(mine), "samples": n}
        for key in ("reach", "push", "both"):
            hits = sum(r[key] for r in mine)
            lo, hi = wilson(hits, n)
            summary[name][key] = [round(hits / max(n, 1), 4), round(lo, 4), round(hi, 4)]
        summary[name]["cells_with_both"] = sum(r["both"] > 0 for r in mine)
        summary[name]["reach_failures"] = _count(
            k for r in mine for k, v in r["reach_failures"].items() for _ in range(v)
        )
    first = names[0]
    rng = np.random.default_rng(0)
    for name in names[1:]:
        for key in ("reach", "push", "both"):
            summary[name][f"{key}_minus_{first}"] = paired_over_objects(
                rows, first, name, lambda r, key=key: r[key] / r["n"], rng
            )
    print(json.dumps({"summary": summary}), flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps({"rows": rows, "summary": summary}, indent=1))


if __name__ == "__main__":
    main()
