"""SDF grid build time, accuracy against exact distances, and query throughput.

    python benchmarks/bench_sdf.py [--mesh PATH] [--resolution 96] [--points 1000000]
                                   [--threads 2] [--device cpu]

Without ``--mesh`` it uses an icosphere with 5120 faces (radius 5 cm) and, when the shared
object folder is beside the project, a 5000-face ContactDB scan and the 17k-face Dex-Net
vase. Prints the build time (no cache; wall and process CPU, with the load average), the
grid's error against exact libigl distances at uniform random points in the box (max,
99th percentile, median; all points and those within 5 mm of the surface), the exact-query
rate, and grid queries/s for value, value + backward and ``query_with_grad`` in float32,
beside torch's ``grid_sample`` + autograd on the same grid (the former read).
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from pathlib import Path

import numpy as np
import torch
import trimesh

from dexnoma.objects.sdf import ObjectSDF

_SHARED = Path(__file__).resolve().parents[2] / "shared/objects"
_SCANS = ("contactdb/contactdb_airplane.obj", "dexnet_adversarial/dexnet_vase.obj")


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


def _grid_sample_read(sdf: ObjectSDF):
    """The former read: ``grid_sample`` on the clamped point plus the outside distance."""
    vol = sdf.grid.permute(2, 1, 0).contiguous()[None, None]
    lo, hi = (torch.tensor(b, dtype=torch.float32) for b in sdf.bounds)

    def read(p):
        pc = torch.clamp(p, lo, hi)
        u = (2 * (pc - lo) / (hi - lo) - 1).reshape(1, -1, 1, 1, 3)
        inner = torch.nn.functional.grid_sample(vol, u, align_corners=True).reshape(-1)
        return inner + torch.linalg.vector_norm(p - pc, dim=-1)

    return read


def _bench(name: str, mesh: trimesh.Trimesh, args) -> None:
    c0, t0 = time.process_time(), time.perf_counter()
    sdf = ObjectSDF.from_mesh(mesh, resolution=args.resolution, cache=False)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    load = "/".join(f"{x:.2f}" for x in os.getloadavg())
    print(f"{name}: {len(mesh.faces)} faces, grid {sdf.shape}, spacing {sdf.spacing * 1e3:.2f} mm")
    print(f"  build (no cache): {wall:.2f} s wall, {cpu:.2f} s CPU (load {load})")
    gen = np.random.default_rng(0)
    lo, hi = sdf.bounds
    near = gen.uniform(lo, hi, (20000, 3))
    t0 = time.perf_counter()
    exact = sdf.exact(near)
    rate = len(near) / (time.perf_counter() - t0)
    err = np.abs(sdf.query(torch.from_numpy(near)).numpy() - exact) * 1e3
    close = np.abs(exact) < 0.005
    for label, e in (("all points", err), ("|d| < 5 mm", err[close])):
        print(
            f"  error vs exact, {label} ({len(e)}): max {e.max():.3f} mm, "
            f"99% {np.percentile(e, 99):.3f} mm, median {np.median(e):.4f} mm"
        )
    print(f"  exact signed distance (libigl): {rate / 1e3:.0f} k points/s")
    pts = torch.tensor(gen.uniform(lo, hi, (args.points, 3)), dtype=torch.float32)
    pts = pts.to(args.device)
    sdf = sdf.to(args.device)
    former = _grid_sample_read(sdf)

    def fwd_bwd(read):
        p = pts.detach().requires_grad_(True)
        read(p).sum().backward()

    def fwd():
        with torch.no_grad():
            sdf.query(pts)

    for label, fn in [
        ("query (no grad)", fwd),
        ("query + backward", lambda: fwd_bwd(sdf.query)),
        ("query_with_grad", lambda: sdf.query_with_grad(pts)),
        ("grid_sample + backward", lambda: fwd_bwd(former)),
    ]:
        t = _time(fn, args.repeats)
        print(f"  {label:22s}: {args.points / t / 1e6:6.1f} M points/s ({t * 1e3:.1f} ms)")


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
    for rel in _SCANS:
        if (_SHARED / rel).is_file():
            _bench(Path(rel).stem, trimesh.load(_SHARED / rel, force="mesh"), args)


if __name__ == "__main__":
    main()
