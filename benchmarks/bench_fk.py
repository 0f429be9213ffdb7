"""FK throughput of the differentiable hand (batch 1024 by default).

    python benchmarks/bench_fk.py [--hand allegro] [--batch 1024] [--threads 2]

Prints poses/s for forward FK, forward + backward, and the contact-candidate transform.
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch

from dexnoma.hand.model import load_hand


def _time(fn, repeats: int) -> float:
    fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--hand", default="allegro")
    ap.add_argument("--batch", type=int, default=1024)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=20)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    for dtype in (torch.float32, torch.float64):
        _bench(args, dtype)


def _bench(args: argparse.Namespace, dtype: torch.dtype) -> None:
    hand = load_hand(args.hand, dtype=dtype)
    cand = hand.contact_candidates()
    pose = hand.identity_pose(args.batch)
    pose[:, :3] += 0.01 * torch.randn(args.batch, 3, dtype=dtype)
    pose.requires_grad_(True)

    def fk():
        with torch.no_grad():
            hand.forward_kinematics(pose)

    def fk_backward():
        rot, pos = hand.forward_kinematics(pose)
        pts = hand.points_to_frame(rot, pos, cand.link, cand.points)
        pts.square().sum().backward()

    def candidates():
        with torch.no_grad():
            rot, pos = hand.forward_kinematics(pose)
            hand.points_to_frame(rot, pos, cand.link, cand.points)

    name = str(dtype).replace("torch.", "")
    for label, fn in (
        ("fk", fk),
        ("fk+candidates", candidates),
        ("fk+candidates+backward", fk_backward),
    ):
        t = _time(fn, args.repeats)
        print(
            f"{args.hand} {name:8s} batch {args.batch:5d} {label:24s} "
            f"{t * 1e3:8.2f} ms  {args.batch / t:12,.0f} poses/s"
        )


if __name__ == "__main__":
    main()
