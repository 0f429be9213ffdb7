"""What relabelling the reference dataset with robust labels costs, and what it finds: the
successful poses of the first ``--units`` units of a packs folder pushed in ``--worlds``
worlds of the gap's prior (``dexnoma validate --worlds``, ``sim/robust_labels.py``).

    OMP_NUM_THREADS=1 python benchmarks/bench_robust_labels.py --units 8 --worlds 8

Prints the trials per second (one thread), the seconds per pose, the projection to the
whole dataset's successes, and how robust a nominal success is: the mean ``p_success``,
the fraction of successes that survive at least half and all of the worlds, and the
failure mix.
"""

from __future__ import annotations

import argparse
import collections
import dataclasses
import time

import numpy as np


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--packs", default="data/reference")
    p.add_argument("--units", type=int, default=8)
    p.add_argument("--worlds", type=int, default=8)
    p.add_argument("--source", default="contactdb", help="object-id prefix of the units")
    p.add_argument("--workers", type=int, default=1)
    args = p.parse_args(argv)

    from conditions import conditions

    from dexnoma.data.packs import packed_shards, read_manifest
    from dexnoma.data.pipeline import canonical_object
    from dexnoma.sim.robust_labels import WorldsConfig, world_labels
    from dexnoma.sim.validate import ValidateConfig

    manifest = read_manifest(args.packs)
    recipe = manifest["recipe"]
    vcfg = dataclasses.replace(
        ValidateConfig(hand=recipe.get("hand", "allegro")), **(recipe.get("validate") or {})
    )
    shards = packed_shards(args.packs)
    units = [s for k, s in sorted(shards.items()) if k.startswith(args.source)]
    units = [s for s in units if s.arrays and s.arrays["success"].any()][: args.units]
    cfg = WorldsConfig(worlds=args.worlds)
    p_all, mix, poses_done, seconds = [], collections.Counter(), 0, 0.0
    for shard in units:
        u = shard.meta["unit"]
        mesh, parts = canonical_object(u["path"], u["scale"], u["direction_angle"])
        poses = shard.arrays["pose"][shard.arrays["success"]].astype(np.float64)
        t0 = time.perf_counter()
        labels = world_labels(mesh, parts, poses, (1.0, 0.0, 0.0), cfg, vcfg, args.workers)
        seconds += time.perf_counter() - t0
        poses_done += len(poses)
        p_all.append(labels["p_success"])
        mix.update(r for r in labels["world_reason"].ravel() if r != "ok")
        print(
            f"{shard.meta['unit_id']}: {len(poses)} successes, mean p_success "
            f"{labels['p_success'].mean():.3f}",
            flush=True,
        )
    p = np.concatenate(p_all)
    trials = poses_done * args.worlds
    total = manifest["totals"]["successful_poses"]
    print(
        f"{len(units)} units, {poses_done} successful poses x {args.worlds} worlds = {trials} "
        f"trials in {seconds:.1f} s: {trials / seconds:.1f} trials/s, "
        f"{seconds / poses_done:.3f} s per pose ({args.workers} thread(s), scene compiles "
        "included)"
    )
    print(
        f"projection: the {total} successful poses of {args.packs} x {args.worlds} worlds "
        f"= {total * seconds / poses_done / 3600:.1f} core-hours"
    )
    print(
        f"a nominal success in the prior's worlds: mean p_success {p.mean():.3f}; "
        f"p >= 0.5: {(p >= 0.5).mean():.1%}; p = 1: {(p == 1).mean():.1%}; failures "
        + ", ".join(f"{k} {v}" for k, v in mix.most_common())
    )
    print(conditions(f"workers={args.workers}"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
