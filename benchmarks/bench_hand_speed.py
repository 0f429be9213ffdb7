"""Synthesis energy speed per hand, side by side in one process.

    python benchmarks/bench_hand_speed.py [--hands allegro,leap,shadow] [--batch 500]
        [--threads 2] [--repeats 5] [--profile]

For each hand: the whole push energy (all terms, float32, CPU) forward and backward at
``--batch`` poses on the same procedural bottle, reported as pose-iterations/s and as a
fraction of the first hand's rate; the hand's load time; the sizes that drive the cost
(energy primitives, hand surface points, self-penetration keypoint pairs). ``--profile``
adds the forward + backward time of each hand-dependent part.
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


def _timed(fn, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def _parts(hand, energy: Energy, geometry, p: torch.Tensor):
    """The hand-dependent parts of the energy, each forward + backward."""

    def fk():
        rot, pos = hand.forward_kinematics(p)
        torch.autograd.grad(rot.sum() + pos.sum(), p)

    def object_in_hand():
        rot, pos = hand.forward_kinematics(p)
        depth = hand.penetration_depth(p, energy.object_points, rot, pos)
        torch.autograd.grad(depth.sum() + pos.sum(), p)

    def hand_in_object():
        rot, pos = hand.forward_kinematics(p)
        pts = hand.points_to_frame(rot, pos, energy.hand_points.link, energy.hand_points.points)
        torch.autograd.grad(geometry.sdf(pts).sum(), p)

    def self_pen():
        from dexnoma.synthesis import terms

        rot, pos = hand.forward_kinematics(p)
        kp = energy.keypoints
        c = hand.points_to_frame(rot, pos, kp.link, kp.centers)
        torch.autograd.grad(terms.self_penetration(c, kp.radii, kp.pairs).sum() + c.sum(), p)

    return (
        ("FK", fk),
        ("object-in-hand", object_in_hand),
        ("hand-in-object (SDF)", hand_in_object),
        ("self-penetration", self_pen),
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--hands", default="allegro,leap,shadow")
    ap.add_argument("--batch", type=int, default=500)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--profile", action="store_true")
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
        setups[name] = (hand, energy, p, full, load_s)
    # Rounds over the hands, best per hand: a load spike hits every hand alike.
    best = dict.fromkeys(names, float("inf"))
    for _ in range(args.repeats):
        for name in names:
            best[name] = min(best[name], _timed(setups[name][3], 1))
    print(
        f"batch {args.batch}, {torch.get_num_threads()} threads, float32, best of "
        f"{args.repeats} rounds, load average {os.getloadavg()[0]:.1f}"
    )
    reference = args.batch / best[names[0]]
    for name in names:
        hand, energy, p, _, load_s = setups[name]
        rate = args.batch / best[name]
        print(
            f"{name:8s} {rate:9,.0f} pose-iterations/s ({rate / reference:4.0%} of "
            f"{names[0]}), {best[name] * 1e3:6.1f} ms/iteration, load + energy setup "
            f"{load_s:.2f} s; {len(hand.geom_set.link)} energy primitives, "
            f"{len(energy.hand_points.link)} hand points, {len(energy.keypoints.radii)} "
            f"keypoints in {len(energy.keypoints.pairs)} pairs"
        )
        if args.profile:
            for label, fn in _parts(hand, energy, geometry, p):
                print(f"    {label:24s} {_timed(fn, args.repeats) * 1e3:7.1f} ms")


if __name__ == "__main__":
    main()
