"""Paper Table I: held-out objects with ≥ 1 successful pose among N samples, vs data scale.

    python benchmarks/table1_data_scale.py --data DATASET --out runs/table1 \\
        [--fractions 0.02,0.2,0.5,1] [--seeds 0,1,2] [--samples 200] [--steps 10] \\
        [--epochs 30 | --train-steps 1500] [--one-per-object] [--max-test-units 40]

For each seed and fraction: train the ``small`` preset on that fraction of the *training
objects* (a seeded subset, all their successful poses), sample ``--samples`` poses per
test unit (test-split object × direction; DDIM, ``--steps``), clear them of table and
object as ``dexnoma sample`` does (``generative/clearance.py``; ``--no-clearance``: as
sampled), validate them in MuJoCo in the unit's direction-canonical frame, and count the
test objects with at least one successful pose (the paper's count) and the fraction of
all samples that succeed (which does not saturate). Prints mean ± std over seeds per
fraction and writes ``table1.json``. Runs are resumable (each training run resumes from its folder
and a finished run's count is kept in its ``table1_run.json``).

``--train-steps N`` gives every fraction the same number of optimiser steps (the epochs
are ``ceil(N / steps per epoch)``) instead of the same ``--epochs``: equal compute, so the
curve shows what more data buys and not what more steps buy. ``--one-per-object`` keeps
one test unit (the first direction) per test object; ``--max-test-units K`` keeps a fixed
random subset of K of the test units (seed 0, the same for every run). ``--model RUN``
evaluates one trained model on the same units and seeds instead (a reference row,
``table1_model.json``).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from dexnoma.data.pipeline import canonical_object
from dexnoma.data.store import open_store, read_table
from dexnoma.generative.checkpoint import load_model
from dexnoma.generative.clearance import clear_samples, clearance_geometry
from dexnoma.generative.config import preset
from dexnoma.generative.data import TensorPoseDataset
from dexnoma.generative.sampling import sample
from dexnoma.generative.train import train
from dexnoma.sim.validate import ObjectSim, ValidateConfig, validate


def training_subset(units, poses, objects: list[str]) -> TensorPoseDataset:
    """Successful poses of ``objects`` with one BPS row per used unit."""
    keep_units = np.isin(units["object_id"], objects)
    mask = poses["success"] & keep_units[poses["unit"]]
    rows = np.unique(poses["unit"][mask])
    return TensorPoseDataset(
        torch.as_tensor(poses["pose"][mask]),
        torch.as_tensor(units["bps"][rows]),
        torch.as_tensor(np.searchsorted(rows, poses["unit"][mask]).astype(np.int64)),
    )


def unit_sim(path: str, scale: float, angle: float, clearance: bool):
    """The unit's simulator and (with ``clearance``) its clearance geometry, canonical frame."""
    mesh, parts = canonical_object(path, scale, angle)
    geometry = clearance_geometry(mesh, parts) if clearance else None
    return ObjectSim.from_mesh(mesh, parts, ValidateConfig()), geometry


def evaluate(model, units, test_rows, sims, args, seed: int) -> dict:
    """Sample, clear and validate every test unit: ``solved`` (object ids with ≥ 1
    success) and ``successes`` (successful samples per test unit)."""
    samples = sample(model, units["bps"][test_rows], args.samples, steps=args.steps, seed=seed)
    solved: set[str] = set()
    successes: list[int] = []
    for k, r in enumerate(test_rows):
        sim, geometry = sims[int(r)]
        candidates = samples[k]
        if geometry is not None:
            candidates = clear_samples(candidates, geometry)[0].astype(np.float32)
        report = validate(sim, candidates, (1.0, 0.0, 0.0), "push", workers=1)
        successes.append(int(report.summary()["num_success"]))
        if successes[-1] > 0:
            solved.add(str(units["object_id"][r]))
    return {"solved": sorted(solved), "successes": successes}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--data", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--fractions", default="0.02,0.2,0.5,1")
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--samples", type=int, default=200)
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--epochs", type=int, default=30)
    ap.add_argument("--train-steps", type=int, default=None, help="same steps per run")
    ap.add_argument("--one-per-object", action="store_true")
    ap.add_argument("--max-test-units", type=int, default=None)
    ap.add_argument("--no-clearance", action="store_true", help="validate the raw samples")
    ap.add_argument("--model", default=None, help="evaluate this trained model instead")
    args = ap.parse_args()
    torch.set_num_threads(1)
    root = open_store(args.data)
    units, poses = read_table(args.data, "units"), read_table(args.data, "poses")
    train_objects = sorted(dict(root.attrs["splits"])["train"])
    test_rows = np.flatnonzero((units["split"] == "test") & (units["error"] == ""))
    if args.one_per_object:
        test_rows = test_rows[np.unique(units["object_id"][test_rows], return_index=True)[1]]
    if args.max_test_units and args.max_test_units < len(test_rows):  # a fixed random subset
        keep = np.random.default_rng(0).permutation(len(test_rows))[: args.max_test_units]
        test_rows = test_rows[np.sort(keep)]
    sims = {
        int(r): unit_sim(
            str(units["path"][r]),
            float(units["scale"][r]),
            float(units["direction_angle"][r]),
            not args.no_clearance,
        )
        for r in test_rows
    }
    results: dict[str, list[int]] = {}
    rates: dict[str, list[float]] = {}
    out = Path(args.out)
    if args.model:  # a reference row: one trained model, the same test units and seeds
        rows, model = {}, load_model(args.model)
        for seed in (int(s) for s in args.seeds.split(",")):
            rows[seed] = evaluate(model, units, test_rows, sims, args, seed)
            rate = float(np.mean(rows[seed]["successes"])) / args.samples
            print(f"seed {seed}: {len(rows[seed]['solved'])} solved, {100 * rate:.1f} %")
        out.mkdir(parents=True, exist_ok=True)
        (out / "table1_model.json").write_text(json.dumps({"args": vars(args), "runs": rows}))
        return
    for seed in (int(s) for s in args.seeds.split(",")):
        order = list(np.random.default_rng(seed).permutation(train_objects))
        for frac in (float(f) for f in args.fractions.split(",")):
            subset = order[: max(1, round(frac * len(order)))]
            run = out / f"f{frac:g}_s{seed}"
            done = run / "table1_run.json"
            kept = json.loads(done.read_text()) if done.exists() else {}
            if "successes" in kept:
                row = kept
            else:  # train (or resume), then sample and validate
                data = training_subset(units, poses, subset)
                config = preset("small").with_train(seed=seed)
                epochs = args.epochs
                if args.train_steps:
                    per_epoch = -(-len(data) // config.train.batch_size)
                    epochs = max(1, -(-args.train_steps // per_epoch))
                config = config.with_train(epochs=epochs)
                train(config, data, None, run, device="cpu", progress=False, tensorboard=False)
                row = {
                    **evaluate(load_model(run), units, test_rows, sims, args, seed),
                    "objects": len(subset),
                    "poses": len(data),
                    "epochs": epochs,
                    "test_units": len(test_rows),
                }
                done.write_text(json.dumps(row))
            results.setdefault(f"{frac:g}", []).append(len(row["solved"]))
            rate = float(np.mean(row["successes"])) / args.samples
            rates.setdefault(f"{frac:g}", []).append(rate)
            print(
                f"seed {seed} fraction {frac:g} ({len(subset)} objects): "
                f"{len(row['solved'])} of {len(set(units['object_id'][test_rows]))} test "
                f"objects solved, {100 * rate:.1f} % of the samples succeed",
                flush=True,
            )
    table = {
        f: {
            "mean": float(np.mean(v)),
            "std": float(np.std(v)),
            "runs": v,
            "sample_success_mean": float(np.mean(rates[f])),
            "sample_success_std": float(np.std(rates[f])),
            "sample_success_runs": rates[f],
        }
        for f, v in results.items()
    }
    for f, row in table.items():
        print(
            f"fraction {f}: {row['mean']:.1f} ± {row['std']:.1f} objects; samples "
            f"{100 * row['sample_success_mean']:.1f} ± {100 * row['sample_success_std']:.1f} %"
        )
    (out / "table1.json").write_text(json.dumps({"args": vars(args), "table": table}, indent=1))


if __name__ == "__main__":
    main()
