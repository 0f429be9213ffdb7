"""A single depth image to a chosen plan: the time of each stage, and pictures.

    OMP_NUM_THREADS=1 python benchmarks/bench_perception.py [--objects DIR|procedural:N]
        [--count 3] [--n 200] [--out DIR]

For each object: the evaluation's camera (``CameraRig()``, 640×480, 0.6 m, 45° down) renders
a noisy depth image of it at (0.03, -0.02, 20°), which is written as a 16-bit PNG with its
intrinsics and ``T_base_cam``; then ``dexnoma push --depth ... --open-loop`` runs in this
process and the stages are read from its outputs: reading and back-projection,
segmentation, reconstruction, sampling, planning, ranking (execution is reported apart:
it is not needed to choose). The first object also pays the one-time loads (the model,
scikit-learn, the hand), reported as its own row. With ``--out``, it writes per object the
depth image, the seen cloud over the reconstruction and the chosen pose (``chosen.png``).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time
from pathlib import Path

import numpy as np
from conditions import conditions


def _objects(spec: str, count: int) -> list[tuple[str, Path]]:
    import tempfile

    from dexnoma.data.units import list_objects

    entries = list_objects(spec, Path(tempfile.mkdtemp(prefix="bench_perception_")), seed=0)
    return [(e.object_id, Path(e.path)) for e in entries[:count]]


def _pictures(out: Path, depth: np.ndarray, run: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import trimesh

    fig, ax = plt.subplots(1, 3, figsize=(15, 4.6))
    shown = np.where(depth > 0, depth, np.nan)
    im = ax[0].imshow(shown, cmap="viridis")
    ax[0].set_title("depth (m); black: no measurement")
    ax[0].set_facecolor("black")
    fig.colorbar(im, ax=ax[0], fraction=0.035)
    with np.load(run / "seen_points.npz") as z:
        seen = z["points"]
    recon = trimesh.load(run / "reconstruction.obj")
    for k, (i, j, name) in enumerate(((0, 1, "top (x, y)"), (0, 2, "side (x, z)"))):
        a = ax[1 + k]
        edges = recon.vertices[recon.edges_unique]
        for e in edges[:: max(1, len(edges) // 1500)]:
            a.plot(e[:, i], e[:, j], color="0.7", lw=0.4)
        a.scatter(seen[:, i], seen[:, j], s=0.3, c=seen[:, 2], cmap="plasma")
        a.set_aspect("equal")
        a.set_title(f"seen points over the reconstruction, {name}, object frame (m)")
    fig.tight_layout()
    fig.savefig(out / "perception.png", dpi=90)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--objects", default="procedural:3")
    ap.add_argument("--count", type=int, default=3)
    ap.add_argument("--n", type=int, default=200)
    ap.add_argument("--reconstruction", default="hull", choices=("hull", "columns"))
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    os.environ.setdefault("MUJOCO_GL", "egl")
    import tempfile

    from dexnoma.cli import main as cli
    from dexnoma.objects.load import load_object
    from dexnoma.perception.depth_io import save_depth_png
    from dexnoma.perception.noise import DepthNoise
    from dexnoma.perception.pipeline import simulated_views
    from dexnoma.planning.robot import ArmConfig
    from dexnoma.planning.world import ObjectPlacement

    print(conditions())
    placement = ObjectPlacement(0.03, -0.02, math.radians(20.0))
    out_root = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="bench_perc_"))
    rows = []
    for k, (oid, path) in enumerate(_objects(args.objects, args.count)):
        mesh, _ = load_object(str(path))
        views = simulated_views(mesh, placement, noise=DepthNoise(), seed=k)
        folder = out_root / oid
        folder.mkdir(parents=True, exist_ok=True)
        save_depth_png(folder / "depth.png", views.depths[0])
        (folder / "K.json").write_text(json.dumps(views.K.to_dict()))
        T_base_cam = np.linalg.inv(ArmConfig().T_world_base()) @ views.poses[0]
        (folder / "T_base_cam.json").write_text(json.dumps({"T": T_base_cam.tolist()}))
        run = folder / "run"
        t0 = time.perf_counter()
        rc = cli(["push", "--depth", str(folder / "depth.png"), "--intrinsics",
                  str(folder / "K.json"), "--camera-pose", str(folder / "T_base_cam.json"),
                  "--reconstruction", args.reconstruction, "--direction", "1,0",
                  "--n", str(args.n), "--open-loop", "--out", str(run)])  # fmt: skip
        wall = time.perf_counter() - t0
        if rc != 0:
            print(f"{oid}: push failed (exit {rc})")
            continue
        summary = json.loads((run / "summary.json").read_text())
        perc = json.loads((run / "config.json").read_text())["perception"]["perceived"]
        s, p = summary["seconds"], perc["seconds"]
        choose = sum(p.values()) + s["sample"] + s["plan"] + s["rank"]
        rows.append((oid, p["backproject"], p["segment"], p["reconstruct"], s["sample"],
                     s["plan"], s["rank"], choose, s["execute"], wall,
                     summary.get("success")))  # fmt: skip
        if args.out:
            _pictures(folder, views.depths[0], run)
    names = ("read+bp", "segment", "recon", "sample", "plan", "rank", "→chosen", "execute", "wall")
    print(f"{'object':<24} " + " ".join(f"{n:>8}" for n in names) + "  success")
    for r in rows:
        print(f"{r[0]:<24} " + " ".join(f"{v:8.3f}" for v in r[1:10]) + f"  {r[10]}")
    if len(rows) > 1:
        warm = [r[7] for r in rows[1:]]
        print(
            f"depth image → chosen plan, warm objects: median {np.median(warm):.2f} s (goal "
            f"≤ 10 s on 2 cores); first object (one-time loads) {rows[0][7]:.2f} s"
        )
    print(f"outputs: {out_root}")


if __name__ == "__main__":
    main()
