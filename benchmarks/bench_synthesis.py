"""Synthesis throughput: pose-iterations per second of the annealed optimiser.

    python benchmarks/bench_synthesis.py [--batch 256] [--iters 60] [--threads 2] [--profile]

Runs the full push energy (all terms, float32, CPU) on a procedural bottle and prints
pose-iterations/s and the projected time for the issue's goal, 500 poses × 2000 steps.
``--profile`` adds the time of each energy component (forward + backward).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from dexnoma.hand import load_hand
from dexnoma.objects.normalize import normalize_mesh
from dexnoma.objects.procedural import make_object
from dexnoma.synthesis.energy import Energy, sdf_with_normals
from dexnoma.synthesis.init import push_init
from dexnoma.synthesis.optimizer import OptimizerConfig, optimize
from dexnoma.synthesis.run import object_geometry


def _timed(fn, repeats: int = 5) -> float:
    fn()
    t0 = time.perf_counter()
    for _ in range(repeats):
        fn()
    return (time.perf_counter() - t0) / repeats


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--batch", type=int, default=256)
    ap.add_argument("--iters", type=int, default=60)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--profile", action="store_true")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    mesh = normalize_mesh(make_object("bottle", np.random.default_rng(6)), pose="auto").mesh
    hand = load_hand("allegro", dtype=torch.float32)
    geometry = object_geometry(mesh, torch.float32, "cpu")
    u = torch.tensor([1.0, 0.0, 0.0])
    energy = Energy(hand, geometry, u)
    gen = torch.Generator().manual_seed(0)
    pose = push_init(hand, geometry.surface_points, u, args.batch, gen)
    cfg = OptimizerConfig(iterations=args.iters)
    optimize(energy, pose, len(energy.candidates), OptimizerConfig(iterations=3), gen)  # warm-up
    res = optimize(energy, pose, len(energy.candidates), cfg, gen)
    rate = args.batch * args.iters / res.seconds
    print(
        f"batch {args.batch}, {args.iters} iterations, {args.threads} threads: "
        f"{res.seconds:.2f} s, {rate:,.0f} pose-iterations/s, "
        f"{res.seconds / args.iters * 1e3:.1f} ms/iteration"
    )
    print(
        f"projected 500 poses x 2000 iterations: {500 * 2000 / rate / 60:.1f} min (goal <= 5 min)"
    )
    if not args.profile:
        return
    p = pose.detach().requires_grad_(True)
    idx = torch.randint(0, len(energy.candidates), (args.batch, 4), generator=gen)

    def full():
        e, _ = energy(p, idx)
        torch.autograd.grad(e.sum(), p)

    def fk():
        rot, pos = hand.forward_kinematics(p)
        torch.autograd.grad(rot.sum() + pos.sum(), p)

    def object_in_hand():
        rot, pos = hand.forward_kinematics(p)
        torch.autograd.grad(
            hand.penetration_depth(p, energy.object_points, rot, pos).sum() + pos.sum(), p
        )

    def hand_in_object():
        rot, pos = hand.forward_kinematics(p)
        pts = hand.points_to_frame(rot, pos, energy.hand_points.link, energy.hand_points.points)
        torch.autograd.grad(geometry.sdf(pts).sum(), p)

    def contacts():
        rot, pos = hand.forward_kinematics(p)
        b = torch.arange(args.batch)[:, None]
        link = energy.candidates.link[idx]
        x = (rot[b, link] @ energy.candidates.points[idx][..., None]).squeeze(-1) + pos[b, link]
        d, n = sdf_with_normals(geometry.sdf, x)
        torch.autograd.grad(d.sum() + n.sum(), p)

    def self_pen():
        rot, pos = hand.forward_kinematics(p)
        kp = energy.keypoints
        c = hand.points_to_frame(rot, pos, kp.link, kp.centers)
        torch.autograd.grad(c.sum(), p)

    for name, fn in (
        ("energy + gradient", full),
        ("FK", fk),
        ("object-in-hand", object_in_hand),
        ("hand-in-object (SDF)", hand_in_object),
        ("contacts + normals", contacts),
        ("self-penetration keypoints", self_pen),
    ):
        print(f"  {name:28s} {_timed(fn) * 1e3:7.1f} ms")


if __name__ == "__main__":
    main()
