"""Synthesis energy speed per hand, side by side in one process.

    python benchmarks/bench_hand_speed.py [--hands allegro,leap,shadow] [--batch 500]
        [--threads 2] [--repeats 5]

For each hand: the whole push energy (all terms, float32, CPU) forward and backward at
``--batch`` push-init poses on the same procedural bottle, reported as pose-iterations/s
and as a fraction of the first hand's rate; the hand's load + energy setup time; the sizes
that drive the cost (energy primitives, hand surface points, self-penetration keypoints
and pairs). The hands are timed in rounds (one call each per round, best per hand), so a
load spike on the shared machine hits every hand alike. The per-term profile of one hand
is ``benchmarks/bench_synthesis.py --hand NAME``.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
import torch

from dexnoma.hand import load_hand
from dexnoma.objects.normalize import normalize_mesh
from dexnoma.objects.procedural import make_object
from dexnoma.synthesis.energy import Energy
from dexnoma.synthesis.init import push_init
from dexnoma.synthesis.run import object_geometry


def _seconds(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--hands", default="allegro,leap,shadow")
    ap.add_argument("--batch", type=int, default=500)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    mesh = normalize_mesh(make_object("bottle", np.random.default_rng(6)), pose="auto").mesh
    geometry = object_geometry(mesh, torch.float32, "cpu")
    u = torch.tensor([1.0, 0.0, 0.0])
    names = args.hands.split(",")
    setups = {}
    for name in names:
        t0 = time.perf_counter()
        hand = load_hand(name, dtype=torch.float32)
        energy = Energy(hand, geometry, u)
        load_s = time.perf_counter() - t0
        gen = torch.Generator().manual_seed(0)
        pose = push_init(hand, geometry.surface_points, u, args.batch, gen)
        p = pose.detach().requires_grad_(True)
        idx = torch.randint(0, len(energy.candidates), (args.batch, 4), generator=gen)

        def full(p=p, idx=idx, energy=energy):
            e, _ = energy(p, idx)
            torch.autograd.grad(e.sum(), p)

        full()  # warm-up
        setups[name] = (hand, energy, full, load_s)
    # Rounds over the hands, best per hand: a load spike hits every hand alike.
    best = dict.fromkeys(names, float("inf"))
    for _ in range(args.repeats):
        for name in names:
            best[name] = min(best[name], _seconds(setups[name][2]))
    print(
        f"batch {args.batch}, {torch.get_num_threads()} threads, float32, best of "
        f"{args.repeats} rounds, load average {os.getloadavg()[0]:.1f}"
    )
    reference = args.batch / best[names[0]]
    for name in names:
        hand, energy, _, load_s = setups[name]
        rate = args.batch / best[name]
        print(
            f"{name:8s} {rate:9,.0f} pose-iterations/s ({rate / reference:4.0%} of "
            f"{names[0]}), {best[name] * 1e3:6.1f} ms/iteration, load + energy setup "
            f"{load_s:.2f} s; {len(hand.geom_set.link)} energy primitives, "
            f"{len(energy.hand_points.link)} hand points, {len(energy.keypoints.radii)} "
            f"keypoints in {len(energy.keypoints.pairs)} pairs"
        )


if __name__ == "__main__":
    main()
