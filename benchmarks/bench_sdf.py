"""SDF grid build time and query throughput (CPU by default).

    python benchmarks/bench_sdf.py [--mesh PATH] [--resolution 96] [--points 1000000]
                                   [--threads 2] [--device cpu]

Without ``--mesh`` it uses an icosphere with 5120 faces (radius 5 cm) and, when the shared
object folder is beside the project, also a 5000-face ContactDB scan. Prints the build time
(no cache), exact-query rate, and grid queries/s for value, value + autograd backward and the
closed-form value + gradient, in float32.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np
import torch
import trimesh

from dexnoma.objects.sdf import ObjectSDF

_SCAN = Path(__file__).resolve().parents[2] / "shared/objects/contactdb/contactdb_airplane.obj"


def _time(fn, repeats: int) -> float:
    fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        if torch.cuda.is_available():
            torch.cuda.synchronize()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def _bench(name: str, mesh: trimesh.Trimesh, args) -> None:
    build = _time(lambda: ObjectSDF.from_mesh(mesh, resolution=args.resolution, cache=False), 2)
    sdf = ObjectSDF.from_mesh(mesh, resolution=args.resolution, cache=False).to(args.device)
    print(f"{name}: {len(mesh.faces)} faces, grid {sdf.shape}, spacing {sdf.spacing * 1e3:.2f} mm")
    print(f"  build (no cache): {build:.2f} s (median of 2)")
    gen = np.random.default_rng(0)
    lo, hi = sdf.bounds
    near = gen.uniform(lo, hi, (20000, 3))
    exact = _time(lambda: sdf.exact(near), 3)
    print(f"  exact signed distance: {len(near) / exact / 1e3:.0f} k points/s")
    pts = torch.tensor(gen.uniform(lo, hi, (args.points, 3)), dtype=torch.float32)
    pts = pts.to(args.device)

    def fwd():
        with torch.no_grad():
            sdf.query(pts)

    def fwd_bwd():
        p = pts.detach().requires_grad_(True)
        sdf.query(p).sum().backward()

    for label, fn in [
        ("query (no grad)", fwd),
        ("query + backward", fwd_bwd),
        ("query_with_grad", lambda: sdf.query_with_grad(pts)),
    ]:
        t = _time(fn, args.repeats)
        print(f"  {label:18s}: {args.points / t / 1e6:6.1f} M points/s ({t * 1e3:.1f} ms)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--mesh", type=Path)
    ap.add_argument("--resolution", type=int, default=96)
    ap.add_argument("--points", type=int, default=1_000_000)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=10)
    ap.add_argument("--device", default="cpu")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    print(f"torch {torch.__version__}, {args.threads} threads, device {args.device}")
    if args.mesh:
        _bench(args.mesh.name, trimesh.load(args.mesh, force="mesh"), args)
        return
    _bench("icosphere(4), r = 5 cm", trimesh.creation.icosphere(4, 0.05), args)
    if _SCAN.is_file():
        _bench(_SCAN.stem, trimesh.load(_SCAN, force="mesh"), args)


if __name__ == "__main__":
    main()
