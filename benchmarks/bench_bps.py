"""BPS encoding time of one cloud on one core (goal: <= 10 ms for 3000 points).

    OMP_NUM_THREADS=1 python benchmarks/bench_bps.py [--points 3000] [--repeats 200]

Prints the median time of ``bps_encode`` (cKDTree on the cloud, query the 4096 basis
points, workers=1) and, for comparison, of the brute-force torch encoder.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import numpy as np
import torch

from dexnoma.objects.bps import bps_encode, bps_encode_torch


def _median_ms(fn, repeats: int) -> float:
    fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--points", type=int, default=3000)
    ap.add_argument("--repeats", type=int, default=200)
    args = ap.parse_args()
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    torch.set_num_threads(1)
    cloud = np.random.default_rng(0).uniform([-0.1, -0.05, 0], [0.1, 0.05, 0.2], (args.points, 3))
    kd = _median_ms(lambda: bps_encode(cloud, workers=1), args.repeats)
    print(f"bps_encode, {args.points} points, 1 core: {kd:.2f} ms (median of {args.repeats})")
    t = torch.tensor(cloud, dtype=torch.float32)
    bf = _median_ms(lambda: bps_encode_torch(t), max(5, args.repeats // 20))
    print(f"bps_encode_torch (brute force, float32, 1 thread): {bf:.2f} ms")


if __name__ == "__main__":
    main()
