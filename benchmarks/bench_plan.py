"""Planning per candidate, a push end to end, and a re-plan on an object already loaded.

    OMP_NUM_THREADS=1 python benchmarks/bench_plan.py [--objects 4] [--n 200] [--model RUN]
        [--workers 2] [--seed 0]

Goals (issue "a push in seconds"): planning <= 5 ms per candidate (median, one core); a
push end to end (200 samples: set-up, sampling, planning, ranking, execution) <= 5 s on 2
cores; re-planning on an object already loaded (sampling, planning, ranking) <= 3 s.

For each built-in procedural object (``objects make``-style, seeds 1000…) the script
times, as ``dexnoma push`` runs them: the set-up stages (mesh, CoACD parts, arm scene, the
method context's cloud/BPS and model on the first sample); ``--n`` samples from the model
(default: the shipped one) for a push along +x; planning every one on one thread
(``CandidatePlanner``: reach check, IK, collision checks, approach); the job (planning,
Eq. 3 roll-outs on ``--workers`` threads, execution). Then a second push along +y on the
same loaded object: what a closed-loop recovery pays. It prints the median planning time
over all candidates and over the feasible ones, the infeasibility reasons, and each
stage. Only public entry points are used, so the same script times an older checkout
(``PYTHONPATH=OLD/src``) for a before/after on one machine.
"""

from __future__ import annotations

import argparse
import collections
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from conditions import conditions


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--objects", type=int, default=4)
    ap.add_argument("--n", type=int, default=200)
    ap.add_argument("--model", default=None)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    torch.set_num_threads(1)
    print(conditions(f"roll-out threads {args.workers}, planning on 1 thread"))

    from dexnoma.baselines.methods import MethodContext, model_candidates
    from dexnoma.objects.decompose import convex_decomposition
    from dexnoma.objects.load import load_object
    from dexnoma.objects.make import ProceduralConfig, make_objects
    from dexnoma.planning.push import PushJob, PushJobConfig
    from dexnoma.planning.world import ObjectPlacement

    u, u2 = np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])
    folder = tempfile.mkdtemp(prefix="bench_plan_")
    objects = make_objects(ProceduralConfig(n=args.objects, seed=1000 + args.seed), folder)
    all_t, feas_t, reasons, e2e, replan = [], [], collections.Counter(), [], []
    for obj in objects:
        stage: dict[str, float] = {}
        t0 = time.perf_counter()
        mesh, _ = load_object(Path(folder) / obj["file"])
        parts = list(convex_decomposition(mesh).parts)
        stage["parts"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        job = PushJob(mesh, parts, PushJobConfig(workers=args.workers))
        stage["scene"] = time.perf_counter() - t0
        ctx = MethodContext(mesh, model_path=args.model)
        t0 = time.perf_counter()
        cands = model_candidates(ctx, u, args.n, args.seed)
        stage["sample (first: model, cloud, BPS)"] = time.perf_counter() - t0
        plans = job.plan_all(cands, u, ObjectPlacement())
        times = np.array([p.seconds for p in plans])
        all_t.append(times)
        feas_t.append(times[[p.feasible for p in plans]])
        reasons.update(p.reason for p in plans)
        t0 = time.perf_counter()
        out = job.run(cands, u, ObjectPlacement())
        stage["job"] = time.perf_counter() - t0
        total = stage["parts"] + stage["scene"] + stage["sample (first: model, cloud, BPS)"]
        total += stage["job"]
        e2e.append(total)
        # a second push on the loaded object: sampling (warm), planning, ranking
        t0 = time.perf_counter()
        cands2 = model_candidates(ctx, u2, args.n, args.seed + 1)
        t_sample2 = time.perf_counter() - t0
        out2 = job.run(cands2, u2, ObjectPlacement())
        again = t_sample2 + out2.timings["plan"] + out2.timings["rank"]
        replan.append(again)
        s = out.summary()
        print(
            f"{obj['name']:>22}: feasible {s['num_feasible']:3d}/{args.n}, plan median "
            f"{1e3 * np.median(times):5.1f} ms, success {s['success']!s:5}, end-to-end "
            f"{total:5.2f} s ({', '.join(f'{k} {v:.2f}' for k, v in stage.items())}: "
            f"{', '.join(f'{k} {v:.2f}' for k, v in out.timings.items())}); re-plan "
            f"{again:.2f} s (sample {t_sample2:.2f}, plan {out2.timings['plan']:.2f}, "
            f"rank {out2.timings['rank']:.2f})"
        )
    all_t, feas_t = np.concatenate(all_t), np.concatenate(feas_t)
    print(
        f"planning per candidate (1 thread): median {1e3 * np.median(all_t):.1f} ms over "
        f"{len(all_t)} candidates (goal <= 5 ms); feasible ones median "
        f"{1e3 * np.median(feas_t):.1f} ms, p90 {1e3 * np.quantile(feas_t, 0.9):.1f} ms "
        f"({len(feas_t)} feasible)"
    )
    print("reasons:", dict(reasons.most_common()))
    print(
        f"push end to end, {args.n} samples ({args.workers} roll-out threads): median "
        f"{np.median(e2e):.2f} s, max {np.max(e2e):.2f} s (goal <= 5 s)"
    )
    print(
        f"re-plan on a loaded object (sample, plan, rank): median {np.median(replan):.2f} s, "
        f"max {np.max(replan):.2f} s (goal <= 3 s)"
    )


if __name__ == "__main__":
    main()
