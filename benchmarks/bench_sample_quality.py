"""DDIM step counts against DDPM-100: time and MuJoCo success rate of the samples.

    python benchmarks/bench_sample_quality.py --data DATASET [--model RUN] [--units 10]
        [--samples 200] [--split test]

For the first ``--units`` units of a split (object × direction), samples ``--samples``
poses with DDIM at 5, 10 and 20 steps and with DDPM at 100 steps (same model, same seed),
validates every pose in MuJoCo in the unit's direction-canonical frame, and prints the
sampling time per object and the success rate per sampler, so speed is not bought with
quality.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from dexnoma.data.pipeline import canonical_object
from dexnoma.data.store import read_table
from dexnoma.generative.checkpoint import load_model
from dexnoma.generative.sampling import sample
from dexnoma.sim.validate import ObjectSim, ValidateConfig, validate

SAMPLERS = (("ddim", 5), ("ddim", 10), ("ddim", 20), ("ddpm", 100))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--data", required=True)
    ap.add_argument("--model", default=None, help="run folder or model file (default: shipped)")
    ap.add_argument("--units", type=int, default=10)
    ap.add_argument("--samples", type=int, default=200)
    ap.add_argument("--split", default="test")
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    units = read_table(args.data, "units")
    rows = np.flatnonzero((units["split"] == args.split) & (units["error"] == ""))[: args.units]
    model = load_model(args.model)
    sims = []
    for r in rows:
        mesh, parts = canonical_object(
            str(units["path"][r]), float(units["scale"][r]), float(units["direction_angle"][r])
        )
        sims.append(ObjectSim.from_mesh(mesh, parts, ValidateConfig()))
    print(f"{len(rows)} {args.split} units, {args.samples} samples each")
    for scheduler, steps in SAMPLERS:
        times, ok, solved = [], 0, 0
        for k, r in enumerate(rows):
            t0 = time.perf_counter()
            poses = sample(
                model, units["bps"][r], args.samples, steps=steps, scheduler=scheduler, seed=k
            )
            times.append(time.perf_counter() - t0)
            s = validate(sims[k], poses, (1.0, 0.0, 0.0), "push", workers=2).summary()
            ok += s["num_success"]
            solved += s["num_success"] > 0
        print(
            f"{scheduler.upper()}-{steps:<3d}: {np.median(times):.3f} s per object "
            f"(median), success rate {ok / (len(rows) * args.samples):.3f}, "
            f"units with >= 1 success {solved}/{len(rows)}"
        )


if __name__ == "__main__":
    main()
