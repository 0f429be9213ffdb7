"""Synthesis throughput: pose-iterations per second of the whole energy and the optimiser.

    python benchmarks/bench_synthesis.py [--hand allegro|leap|shadow] [--batch 500]
        [--iters 20] [--threads 2] [--mesh PATH] [--compile] [--no-optimizer]

Builds the push energy (all terms, float32, CPU) of one hand against an object (a
procedural bottle, or ``--mesh``, e.g. a scan from the shared object folder) and prints:

- the whole energy, forward + backward, at ``--batch`` fixed push-init poses (median of
  ``--repeats`` calls): pose-iterations/s and ms/call;
- the profile split of that call: the SDF read of the hand-in-object term, the
  object-in-hand term, and the rest (FK, contacts, self-penetration, ...), each measured
  as the time of a call with the part minus the time of the same call without it;
- the annealed optimiser for ``--iters`` steps at the same batch (pose-iterations/s);
- with ``--compile``, the same energy under ``torch.compile`` beside the eager one.

It prints the torch thread count and ``os.getloadavg()`` with every figure: the machine
is shared, so a figure means little without the load it was taken under.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import numpy as np
import torch

from dexnoma.hand import load_hand
from dexnoma.objects.normalize import normalize_mesh
from dexnoma.objects.procedural import make_object
from dexnoma.synthesis import penetration
from dexnoma.synthesis.energy import Energy
from dexnoma.synthesis.init import push_init
from dexnoma.synthesis.optimizer import OptimizerConfig, optimize
from dexnoma.synthesis.run import object_geometry


def _median_time(fn, repeats: int) -> tuple[float, float]:
    """Median wall-clock and process CPU seconds of ``fn()`` (after one warm-up call)."""
    fn()
    wall, cpu = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return statistics.median(wall), statistics.median(cpu)


def _load() -> str:
    return "load " + "/".join(f"{x:.2f}" for x in os.getloadavg())


def _mesh(path):
    if path:
        from dexnoma.objects.load import load_object

        return load_object(path)[0]
    return normalize_mesh(make_object("bottle", np.random.default_rng(6)), pose="auto").mesh


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--hand", default="allegro", choices=("allegro", "leap", "shadow"))
    ap.add_argument("--batch", type=int, default=500)
    ap.add_argument("--iters", type=int, default=20)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--mesh", default=None, help="object mesh (default: a procedural bottle)")
    ap.add_argument("--compile", action="store_true", help="also time torch.compile(energy)")
    ap.add_argument("--no-optimizer", action="store_true", help="skip the optimiser run")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    mesh = _mesh(args.mesh)
    t0 = time.perf_counter()
    geometry = object_geometry(mesh, torch.float32, "cpu")
    setup = time.perf_counter() - t0
    hand = load_hand(args.hand, dtype=torch.float32)
    u = torch.tensor([1.0, 0.0, 0.0])
    energy = Energy(hand, geometry, u)
    gen = torch.Generator().manual_seed(0)
    pose = push_init(hand, geometry.surface_points, u, args.batch, gen)
    idx = torch.randint(0, len(energy.candidates), (args.batch, 4), generator=gen)
    p = pose.detach().requires_grad_(True)
    print(
        f"torch {torch.__version__}, {args.threads} threads, hand {args.hand}, batch "
        f"{args.batch}, object {len(mesh.faces)} faces, geometry setup {setup:.2f} s"
        " (SDF grid, cache allowed; surface samples)"
    )

    def full(fn=energy):
        e, _ = fn(p, idx)
        torch.autograd.grad(e.sum(), p)

    t_full, c_full = _median_time(full, args.repeats)
    print(
        f"energy fwd+bwd: {t_full * 1e3:.1f} ms/call wall, {args.batch / t_full:,.0f} "
        f"pose-iterations/s; CPU {c_full * 1e3:.1f} ms/call, "
        f"{args.batch / c_full:,.0f} pose-iterations per CPU-second ({_load()})"
    )
    for name, with_part, without in _parts(energy, hand, geometry, p):
        (w1, c1), (w0, c0) = (
            _median_time(with_part, args.repeats),
            _median_time(without, args.repeats),
        )
        print(f"  {name:22s} {(w1 - w0) * 1e3:7.1f} ms wall {(c1 - c0) * 1e3:7.1f} ms CPU")
        t_full, c_full = t_full - (w1 - w0), c_full - (c1 - c0)
    print(f"  {'rest':22s} {t_full * 1e3:7.1f} ms wall {c_full * 1e3:7.1f} ms CPU")
    if args.compile:
        t0 = time.perf_counter()
        compiled = torch.compile(energy)
        full(compiled)
        print(f"torch.compile: first call {time.perf_counter() - t0:.1f} s")
        t_c, c_c = _median_time(lambda: full(compiled), args.repeats)
        t_e, c_e = _median_time(full, args.repeats)
        print(
            f"compiled energy fwd+bwd: {t_c * 1e3:.1f} ms wall, {c_c * 1e3:.1f} ms CPU; "
            f"eager beside it: {t_e * 1e3:.1f} ms wall, {c_e * 1e3:.1f} ms CPU ({_load()})"
        )
    if args.no_optimizer:
        return
    optimize(energy, pose, len(energy.candidates), OptimizerConfig(iterations=2), gen)
    c0 = time.process_time()
    res = optimize(
        energy, pose, len(energy.candidates), OptimizerConfig(iterations=args.iters), gen
    )
    cpu = time.process_time() - c0
    rate = args.batch * args.iters / res.seconds
    print(
        f"optimiser, {args.iters} iterations: {res.seconds:.2f} s wall ({cpu:.2f} s CPU), "
        f"{rate:,.0f} pose-iterations/s; 500 x 2000 would take "
        f"{500 * 2000 / rate / 60:.1f} min ({_load()})"
    )


def _parts(energy: Energy, hand, geometry, p):
    """``(name, call with the part, the same call without it)`` per profiled part."""

    def frames():
        return hand.forward_kinematics(p)

    def sdf_with():  # the hand points that can be inside, their transform and SDF read
        rot, pos = frames()
        torch.autograd.grad(energy.hand_in_object(rot, pos).sum() + pos.sum(), p)

    def sdf_without():
        torch.autograd.grad(frames()[1].sum(), p)

    def oih_with():
        rot, pos = frames()
        depth = penetration.object_in_hand(
            hand.geom_set, energy.link_spheres, rot, pos, energy.object_points
        )
        torch.autograd.grad(depth.sum() + rot.sum() + pos.sum(), p)

    def oih_without():
        rot, pos = frames()
        torch.autograd.grad(rot.sum() + pos.sum(), p)

    return [
        ("SDF hand-in-object", sdf_with, sdf_without),
        ("object-in-hand", oih_with, oih_without),
    ]


if __name__ == "__main__":
    main()
