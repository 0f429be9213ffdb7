"""Dataset generation throughput: successful poses per CPU-hour, 1 vs 2 workers.

    python benchmarks/bench_generate.py [--objects 4] [--directions 2] [--poses 32] [--iters 200]

Generates the same procedural units twice into fresh temporary folders, with 1 and with 2
local workers, and prints wall time, units/s, successful poses per CPU-hour and the
speed-up (goal ≥ 1.7×). The two datasets are compared for equality.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from dexnoma.data.pipeline import GenerateConfig
from dexnoma.data.runner import generate
from dexnoma.data.store import read_table


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--objects", type=int, default=4)
    ap.add_argument("--directions", type=int, default=2)
    ap.add_argument("--poses", type=int, default=32)
    ap.add_argument("--iters", type=int, default=200)
    args = ap.parse_args()
    config = GenerateConfig(
        directions=args.directions, poses_per_unit=args.poses, iterations=args.iters
    )
    with tempfile.TemporaryDirectory() as tmp:
        objects = Path(tmp) / "objects"
        # make the objects (and warm the decomposition/SDF caches) outside the timing
        generate(
            f"procedural:{args.objects}", Path(tmp) / "warm", config, workers=1, show_progress=False
        )
        (Path(tmp) / "warm" / "objects").rename(objects)
        times = {}
        for workers in (1, 2):
            out = Path(tmp) / f"w{workers}"
            t0 = time.perf_counter()
            summary = generate(str(objects), out, config, workers=workers, show_progress=False)
            times[workers] = time.perf_counter() - t0
            cpu_hours = times[workers] * workers / 3600
            print(
                f"{workers} worker(s): {times[workers]:.1f} s for {summary['num_units']} units, "
                f"{summary['num_poses']} successful poses "
                f"({summary['num_poses'] / cpu_hours:,.0f} per CPU-hour), "
                f"optimised success rate {summary['optimised_success_rate']:.3f}"
            )
        a, b = (read_table(Path(tmp) / f"w{w}", "poses")["pose"] for w in (1, 2))
        print(
            f"speed-up 1 → 2 workers: {times[1] / times[2]:.2f}× (goal ≥ 1.7×); "
            f"datasets identical: {bool(np.array_equal(a, b))}"
        )


if __name__ == "__main__":
    main()
