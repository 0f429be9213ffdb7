"""The model's samples from a single partial view against the full cloud, paired.

    OMP_NUM_THREADS=1 python benchmarks/partial_view_samples.py [--objects 20] [--samples 64]
        [--model RUN] [--reconstruction hull]

For the first ``--objects`` test-split objects of the reference dataset (``data/reference``'s
manifest; unit k pushes along the direction-canonical +x after rotating the object by
k · 90°), the same model samples ``--samples`` poses twice with the same seed:

- **full**: conditioned on the BPS of 4,096 points of the true mesh, cleared of it;
- **partial**: conditioned on the BPS of what one camera sees (the evaluation's camera model:
  640×480, depth noise and edge dropout) from a random pose around the table (azimuth
  U[0°, 360°), elevation U[30°, 60°], distance U[0.5, 0.8] m, seeded per object), expressed
  in the reconstruction's frame and cleared of the reconstruction, then moved into the
  true object's frame.

Every pose is validated in MuJoCo on the true mesh (the dataset's push test, floating hand).
Prints per object and in total the successes of each, the ratio partial / full with a
bootstrap interval over objects (the issue's goal: at least 0.9), and the conditions.
"""

from __future__ import annotations

import argparse
import json
import math
import os
from pathlib import Path

import numpy as np
from conditions import conditions

REPO = Path(__file__).resolve().parents[1]


def test_units(count: int) -> list[tuple[str, str, float]]:
    """``[(object_id, path, direction_angle)]`` of the first ``count`` test objects."""
    import tempfile

    from dexnoma.data.units import list_objects

    manifest = json.loads((REPO / "data" / "reference" / "manifest.json").read_text())
    test = set(manifest["splits"]["test"])
    recipe = manifest["recipe"]
    os.chdir(REPO)
    tmp = Path(tempfile.mkdtemp(prefix="partial_view_"))
    entries = [e for e in list_objects(recipe["objects"], tmp, seed=recipe["seed"])
               if e.object_id in test]  # fmt: skip
    entries = sorted(entries, key=lambda e: e.object_id)[:count]
    return [(e.object_id, e.path, (k % 4) * math.pi / 2) for k, e in enumerate(entries)]


def random_rig(rng: np.random.Generator):
    from dexnoma.perception.render import CameraRig

    return CameraRig(
        distance=float(rng.uniform(0.5, 0.8)),
        elevation_deg=float(rng.uniform(30.0, 60.0)),
        azimuth_deg=float(rng.uniform(0.0, 360.0)),
    )


def bootstrap_ratio(a: np.ndarray, b: np.ndarray, reps: int = 4000) -> tuple[float, float]:
    rng = np.random.default_rng(0)
    idx = rng.integers(0, len(a), (reps, len(a)))
    ratios = a[idx].sum(1) / np.maximum(b[idx].sum(1), 1)
    return float(np.quantile(ratios, 0.025)), float(np.quantile(ratios, 0.975))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--objects", type=int, default=20)
    ap.add_argument("--samples", type=int, default=64)
    ap.add_argument("--model", default=None)
    ap.add_argument("--reconstruction", default="hull", choices=("hull", "columns"))
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    os.environ.setdefault("MUJOCO_GL", "egl")
    from dexnoma.baselines.methods import MethodContext, model_candidates
    from dexnoma.data.partial_views import poses_into_view
    from dexnoma.data.pipeline import canonical_object
    from dexnoma.objects.pointcloud import to_point_cloud
    from dexnoma.perception.pipeline import CameraPerception, SimulatedCamera
    from dexnoma.planning.world import ObjectPlacement
    from dexnoma.sim.validate import ObjectSim, ValidateConfig, validate

    print(conditions())
    camera_pipe = CameraPerception(reconstruction=args.reconstruction)
    u = np.array([1.0, 0.0, 0.0])
    shared: dict = {}
    rows = []
    print(f"{'object':<28} {'full':>6} {'partial':>8} {'seen pts':>9} {'offset mm':>10}")
    for k, (oid, path, angle) in enumerate(test_units(args.objects)):
        mesh, parts = canonical_object(path, 1.0, angle)
        rig = random_rig(np.random.default_rng(1000 + k))
        camera = SimulatedCamera(rig=rig, pipeline=camera_pipe)
        here = ObjectPlacement(0.0, 0.0, 0.0)
        seen = camera.perceive(mesh, here, seed=k)
        full = MethodContext(mesh, model_path=args.model, parts=parts, cache=dict(shared))
        poses_full = model_candidates(full, u, args.samples, seed=k)
        shared.update({key: full.cache[key] for key in ("model", "hand")})  # loaded once
        seen_parts = [seen.mesh] if args.reconstruction == "hull" else None  # a hull is convex
        part = MethodContext(seen.mesh, model_path=args.model, parts=seen_parts, cache=dict(shared))
        part.cache["cloud"] = to_point_cloud(seen.cloud_obj, 4096, seed=0)
        u_seen = seen.placement.direction_to_object(u)
        # the reconstruction's frame → the true object's (it stands at the origin)
        sampled = model_candidates(part, u_seen, args.samples, seed=k)
        T_view_true = np.linalg.inv(seen.T_world_obj)[None].repeat(len(sampled), axis=0)
        poses_part = poses_into_view(sampled, T_view_true)
        sim = ObjectSim.from_mesh(mesh, parts, ValidateConfig())
        ok_full = validate(sim, poses_full, u, "push", workers=args.workers).summary()
        ok_part = validate(sim, poses_part, u, "push", workers=args.workers).summary()
        offset = 1e3 * math.hypot(seen.placement.x, seen.placement.y)
        rows.append((oid, ok_full["num_success"], ok_part["num_success"]))
        print(f"{oid:<28} {ok_full['num_success']:>6} {ok_part['num_success']:>8} "
              f"{seen.num_points:>9} {offset:>10.1f}", flush=True)  # fmt: skip
    full_s = np.array([r[1] for r in rows], dtype=float)
    part_s = np.array([r[2] for r in rows], dtype=float)
    n = len(rows) * args.samples
    lo, hi = bootstrap_ratio(part_s, full_s)
    print(f"total: full {int(full_s.sum())}/{n} ({full_s.sum() / n:.1%}), partial "
          f"{int(part_s.sum())}/{n} ({part_s.sum() / n:.1%}); partial / full "
          f"{part_s.sum() / max(full_s.sum(), 1):.2f} [{lo:.2f}, {hi:.2f}] (bootstrap over "
          f"{len(rows)} objects; goal ≥ 0.90)")  # fmt: skip


if __name__ == "__main__":
    main()
