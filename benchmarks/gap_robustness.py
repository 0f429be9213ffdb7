"""Does the dataset's label see the reality gap? A model's samples on the test split's
scans, push-tested nominal and under the evaluation's gap.

    python benchmarks/gap_robustness.py --packs data/reference --models shipped,RUN \
        [--n 50] [--directions 4] [--worlds 4] [--workers 2] [--json OUT.json]

For every test scan of ``--packs`` (as ``model_reach_push.py``), direction and model, the
same seeds for every model, ``--n`` samples cleared as ``dexnoma sample`` does, each
floating-hand push-tested (``sim.validate``, the dataset's test) three ways:

- ``nominal``: sampled on the true mesh, tested in the nominal world: the dataset's label;
- ``physics``: the same poses in ``--worlds`` worlds of the evaluation's physics gap
  (``PhysicsGap``: friction of object and hand, mass, centre of mass; one draw per world,
  seeded by object and direction), success counted per (pose, world);
- ``gap``: sampled on the perceived mesh (``objects.perceive``, the evaluation's perception
  error, one draw per object) and cleared against it, then tested on the true mesh in the
  same worlds: the samples a robot would execute.

Prints one row per (object, direction, model), then per model the pooled rates with
Wilson intervals over samples and ``physics | nominal``: the fraction of (pose, world)
pairs that succeed among the nominally successful poses, i.e. how far the label predicts a
push in a world that is not the nominal one; later models get their paired per-object
differences to the first (bootstrap over objects). Run it alone (``OMP_NUM_THREADS``
threads of torch, ``--workers`` MuJoCo threads).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from model_reach_push import paired_over_objects, test_scans  # noqa: E402

RATES = ("nominal", "physics", "gap", "physics_given_nominal")


def _rates(row: dict) -> dict[str, float]:
    n, k = row["n"], row["worlds"]
    return {
        "nominal": row["nominal"] / n,
        "physics": row["physics"] / (n * k),
        "gap": row["gap"] / (n * k),
        "physics_given_nominal": (
            row["physics_of_nominal"] / (row["nominal"] * k) if row["nominal"] else math.nan
        ),
    }


def main() -> None:
    from dexnoma.eval.stats import wilson
    from dexnoma.generative.checkpoint import load_model
    from dexnoma.generative.clearance import clear_samples, clearance_geometry
    from dexnoma.generative.sampling import sample_for_cloud
    from dexnoma.objects.decompose import convex_decomposition
    from dexnoma.objects.load import load_object
    from dexnoma.objects.perceive import PerceptionConfig, perceived_mesh
    from dexnoma.objects.pointcloud import to_point_cloud
    from dexnoma.sim.reality import PhysicsGap, draw_physics, perturbed_scene
    from dexnoma.sim.validate import ObjectSim, ValidateConfig, validate

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--packs", required=True, help="packs folder whose test split is used")
    ap.add_argument("--shared", default="../shared/objects")
    ap.add_argument("--models", default="shipped", help="comma-separated: shipped or RUN")
    ap.add_argument("--n", type=int, default=50, help="samples per object, direction, model")
    ap.add_argument("--directions", type=int, default=4)
    ap.add_argument("--worlds", type=int, default=4, help="physics worlds per direction")
    ap.add_argument("--workers", type=int, default=1, help="MuJoCo threads")
    ap.add_argument("--kinds", default="contactdb,kit,dexnet")
    ap.add_argument("--json", default=None, help="write every row and the summary here")
    args = ap.parse_args()
    if args.n < 1 or args.directions < 1 or args.worlds < 1 or args.workers < 1:
        raise SystemExit("--n, --directions, --worlds and --workers must be at least 1")
    model_names = args.models.split(",")
    models = {m: load_model(None if m == "shipped" else m) for m in model_names}
    objects = test_scans(Path(args.packs), Path(args.shared), args.kinds.split(","))
    if not objects:
        raise SystemExit(f"no test scans of {args.packs} found under {args.shared}")
    print(json.dumps({"config": vars(args), "objects": [p.stem for p in objects]}), flush=True)
    config = ValidateConfig()

    def successes(sim: ObjectSim, poses: np.ndarray, u: np.ndarray) -> np.ndarray:
        report = validate(sim, poses.astype(np.float32), u, "push", workers=args.workers)
        return np.array([r.success for r in report.results[: len(poses)]], dtype=bool)

    rows = []
    for k, path in enumerate(objects):
        mesh, _ = load_object(path)
        parts = list(convex_decomposition(mesh).parts)
        seen = perceived_mesh(mesh, PerceptionConfig(), seed=k)
        seen_parts = list(convex_decomposition(seen).parts)
        cloud, seen_cloud = to_point_cloud(mesh, 4096, seed=0), to_point_cloud(seen, 4096, seed=0)
        geometry, seen_geometry = (
            clearance_geometry(mesh, parts),
            clearance_geometry(seen, seen_parts),
        )
        sim = ObjectSim.from_mesh(mesh, parts, config)
        for d in range(args.directions):
            angle = 2 * math.pi * d / args.directions
            u = np.array([math.cos(angle), math.sin(angle), 0.0])
            rng = np.random.default_rng([k, d])
            worlds = [
                ObjectSim(perturbed_scene(sim.scene, draw_physics(PhysicsGap(), rng)), mesh,
                          tuple(parts), config)
                for _ in range(args.worlds)
            ]  # fmt: skip
            for name, model in models.items():
                t0 = time.perf_counter()
                seed = 1000 * k + d
                raw, _, _ = sample_for_cloud(model, cloud, u[:2], n=args.n, seed=seed)
                poses, _ = clear_samples(np.asarray(raw, np.float64), geometry)
                raw_seen, _, _ = sample_for_cloud(model, seen_cloud, u[:2], n=args.n, seed=seed)
                poses_seen, _ = clear_samples(np.asarray(raw_seen, np.float64), seen_geometry)
                nominal = successes(sim, poses, u)
                physics = np.stack([successes(w, poses, u) for w in worlds])  # (K, n)
                gap = np.stack([successes(w, poses_seen, u) for w in worlds])
                row = {
                    "object": path.stem,
                    "direction": d,
                    "model": name,
                    "n": len(poses),
                    "worlds": args.worlds,
                    "nominal": int(nominal.sum()),
                    "physics": int(physics.sum()),
                    "gap": int(gap.sum()),
                    "physics_of_nominal": int(physics[:, nominal].sum()),
                    "seconds": round(time.perf_counter() - t0, 1),
                }
                rows.append(row)
                print(json.dumps(row), flush=True)
    summary: dict[str, dict] = {}
    for name in model_names:
        mine = [r for r in rows if r["model"] == name]
        n = sum(r["n"] for r in mine)
        nk = sum(r["n"] * r["worlds"] for r in mine)
        nom = sum(r["nominal"] for r in mine)
        nom_k = sum(r["nominal"] * r["worlds"] for r in mine)
        s = {"cells": len(mine), "samples": n}
        for key, hits, total in (
            ("nominal", nom, n),
            ("physics", sum(r["physics"] for r in mine), nk),
            ("gap", sum(r["gap"] for r in mine), nk),
            ("physics_given_nominal", sum(r["physics_of_nominal"] for r in mine), nom_k),
        ):
            lo, hi = wilson(hits, total)
            s[key] = [round(hits / max(total, 1), 4), round(lo, 4), round(hi, 4)]
        summary[name] = s
    boot_rng = np.random.default_rng(0)
    first = model_names[0]
    for name in model_names[1:]:
        for key in RATES:
            summary[name][f"{key}_minus_{first}"] = paired_over_objects(
                rows, first, name, lambda r, key=key: _rates(r)[key], boot_rng
            )
    print(json.dumps({"summary": summary}), flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps({"rows": rows, "summary": summary}, indent=1))


if __name__ == "__main__":
    main()
