"""Synthesis settings by measurement (dataset issue §1): one table, one row per setting.

    python benchmarks/synthesis_settings.py --out runs/settings [--poses 32] [--only NAME,...]

Every setting generates the same units with ``dexnoma generate``'s own pipeline
(synthesis, MuJoCo validation, Halton augmentation) into ``OUT/<setting>/`` (resumable: a
finished setting is read back, not rerun). The fixed object set is 24 objects, 3 push
directions each (0°, 120°, 240°, as ``dexnoma eval`` uses): 6 procedural (one per family
of the first six, seed 123) and 18 of ``../shared/objects`` (every k-th file: 6 ContactDB,
6 KIT, 3 Dex-Net adversarial, 3 pybullet random). Per setting it prints and writes to
``OUT/table.md`` and ``OUT/table.json``:

- yield: successful optimised poses / optimised poses (floating hand, MuJoCo);
- after aug.: all successful poses (augmentation included) / optimised poses;
- diversity of the successful optimised poses (direction-canonical frame, pooled): k-means
  cluster entropy (bits, 8 clusters) and the mean per-joint standard deviation (rad;
  the paper's Fig. 12 histograms span most of each joint's range);
- reach: of up to ``--reach-sample`` successful optimised poses (seeded draw), the
  fraction the Franka can execute (``PushJob`` planning: IK, collisions, the 20 cm push,
  OMPL approach) with the object at the origin and the push along the unit's direction;
- pose-it per success: optimiser pose-iterations spent per successful pose (after aug.).

Wall time per setting is printed; run it alone on a core (``OMP_NUM_THREADS=1``).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from dexnoma.data.pipeline import GenerateConfig, canonical_object
from dexnoma.data.runner import generate
from dexnoma.data.store import read_table

SHARED = Path(__file__).resolve().parents[2] / "shared" / "objects"
SCANS = {"contactdb": 6, "kit": 6, "dexnet_adversarial": 3, "pybullet_random": 3}
PROCEDURAL = "procedural:6:123"


@dataclass(frozen=True)
class Setting:
    name: str
    iterations: int
    schedule: str = "table4"
    weights: dict = field(default_factory=dict)
    ff_form: str = "hinge"


SETTINGS = [
    *(Setting(f"it{n}", n) for n in (200, 500, 1000, 2000)),
    *(Setting(f"it{n}c", n, "compressed") for n in (200, 500, 1000)),
    *(
        Setting(f"it{n}c_w200_100", n, "compressed", {"dir": 200.0, "arm": 100.0})
        for n in (200, 1000)
    ),
    *(Setting(f"it{n}c_spread", n, "compressed", ff_form="spread") for n in (200, 1000)),
]


def object_folder(out: Path) -> str:
    """Links to the 18 scans in ``OUT/objects`` plus the procedural spec."""
    folder = out / "objects"
    folder.mkdir(parents=True, exist_ok=True)
    for group, k in SCANS.items():
        files = sorted((SHARED / group).glob("*.obj"))
        step = max(1, len(files) // k)
        for f in files[::step][:k]:
            link = folder / (f.name if group != "pybullet_random" else f"pybullet_{f.name}")
            if not link.exists():
                link.symlink_to(f)
    return f"{folder},{PROCEDURAL}"


def reach_fraction(folder: Path, rows: np.ndarray, units: dict, poses: dict, sample: int):
    """Franka-feasible fraction of ``sample`` successful optimised poses (seeded draw)."""
    from dexnoma.generative.sampling import poses_to_object_frame
    from dexnoma.planning.push import PushJob, PushJobConfig
    from dexnoma.planning.world import ObjectPlacement

    rng = np.random.default_rng(0)
    pick = np.sort(rng.choice(rows, size=min(sample, len(rows)), replace=False))
    feasible, reasons, jobs = 0, {}, {}
    for r in pick:
        u = int(poses["unit"][r])
        path, angle = str(units["path"][u]), float(units["direction_angle"][u])
        if path not in jobs:
            mesh, parts = canonical_object(path, float(units["scale"][u]), 0.0)
            jobs = {path: PushJob(mesh, parts, PushJobConfig(workers=1), ObjectPlacement())}
        pose_obj = poses_to_object_frame(poses["pose"][r][None], angle)[0]
        u_world = np.array([math.cos(angle), math.sin(angle), 0.0])
        plan = jobs[path].plan_all(pose_obj[None], u_world, ObjectPlacement())[0]
        feasible += plan.feasible
        reasons[plan.reason] = reasons.get(plan.reason, 0) + 1
    return feasible / max(1, len(pick)), len(pick), reasons


def measure(out: Path, objects: str, s: Setting, poses_per_unit: int, reach_sample: int):
    from dexnoma.metrics.diversity import DiversityConfig, pose_diversity

    config = GenerateConfig(
        directions=3,
        poses_per_unit=poses_per_unit,
        iterations=s.iterations,
        schedule=s.schedule,
        weights=s.weights,
        ff_form=s.ff_form,
        seed=0,
    )
    t0 = time.perf_counter()
    summary = generate(objects, out / s.name, config, workers=1, show_progress=False)
    wall = time.perf_counter() - t0
    units = read_table(out / s.name, "units")
    poses = read_table(out / s.name, "poses")
    seconds = float(units["seconds"].sum())
    optimised = ~poses["augmented"]
    ok_opt = np.flatnonzero(optimised & poses["success"])
    n_opt, n_ok = int(optimised.sum()), int(poses["success"].sum())
    div = pose_diversity(poses["pose"][ok_opt], DiversityConfig(num_clusters=8, seed=0))
    reach, n_reach, reasons = reach_fraction(out, ok_opt, units, poses, reach_sample)
    fails = {}
    for r in poses["reason"][optimised & ~poses["success"]]:
        fails[str(r)] = fails.get(str(r), 0) + 1
    return {
        "setting": s.name,
        "iterations": s.iterations,
        "schedule": s.schedule,
        "weights": s.weights,
        "ff_form": s.ff_form,
        "units": int(summary["num_units"]),
        "optimised": n_opt,
        "yield": len(ok_opt) / n_opt,
        "successful_after_aug": n_ok,
        "yield_after_aug": n_ok / n_opt,
        "cluster_entropy_bits": div.cluster_entropy,
        "joint_std_rad": div.joint_std,
        "reach": reach,
        "reach_sample": n_reach,
        "reach_reasons": reasons,
        "pose_iterations_per_success": n_opt * s.iterations / max(1, n_ok),
        "unit_seconds": seconds,
        "wall_seconds_this_call": wall,
        "failures": fails,
    }


def unit_yields(folder: Path) -> dict[str, tuple[int, int]]:
    """unit id → (successful optimised poses, optimised poses)."""
    units, poses = read_table(folder, "units"), read_table(folder, "poses")
    opt = ~poses["augmented"]
    ok = np.bincount(poses["unit"][opt & poses["success"]], minlength=len(units["unit_id"]))
    n = np.bincount(poses["unit"][opt], minlength=len(units["unit_id"]))
    return {str(u): (int(a), int(b)) for u, a, b in zip(units["unit_id"], ok, n, strict=True)}


def paired_yield_difference(a: dict, b: dict, reps: int = 2000) -> tuple[float, float, float]:
    """Yield of a − yield of b (points) with a 95 % bootstrap interval over the units."""
    ids = sorted(set(a) & set(b))
    ka, na = np.array([a[i] for i in ids]).T
    kb, nb = np.array([b[i] for i in ids]).T
    idx = np.random.default_rng(0).integers(0, len(ids), (reps, len(ids)))
    diff = ka[idx].sum(1) / na[idx].sum(1) - kb[idx].sum(1) / nb[idx].sum(1)
    lo, hi = np.percentile(diff, [2.5, 97.5])
    return 100 * (ka.sum() / na.sum() - kb.sum() / nb.sum()), 100 * lo, 100 * hi


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    p, d = k / n, 1 + z * z / n
    c, h = (p + z * z / (2 * n)) / d, z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return 100 * (c - h), 100 * (c + h)


def table(rows: list[dict], out: Path, reference: str) -> str:
    head = (
        f"| setting | iters | schedule | w_dir, w_arm | E_ff | yield [Wilson 95 %] | "
        f"Δ yield vs {reference} [95 %, units] | after aug. | "
        "entropy (bits) | joint std (rad) | reach | pose-it / success | unit time (s) |\n"
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|\n"
    )
    ref = unit_yields(out / reference) if (out / reference / "data.zarr").exists() else None
    lines = []
    for r in rows:
        w = r["weights"]
        k = round(r["yield"] * r["optimised"])
        lo, hi = wilson(k, r["optimised"])
        delta = "–"
        if ref is not None and r["setting"] != reference:
            d, dlo, dhi = paired_yield_difference(unit_yields(out / r["setting"]), ref)
            delta = f"{d:+.1f} [{dlo:+.1f}, {dhi:+.1f}]"
        lines.append(
            f"| {r['setting']} | {r['iterations']} | {r['schedule']} | "
            f"{w.get('dir', 20):g}, {w.get('arm', 20):g} | {r['ff_form']} | "
            f"{100 * r['yield']:.1f} % [{lo:.1f}, {hi:.1f}] | {delta} | "
            f"{100 * r['yield_after_aug']:.0f} % | "
            f"{r['cluster_entropy_bits']:.2f} | {r['joint_std_rad']:.3f} | "
            f"{100 * r['reach']:.0f} % (n {r['reach_sample']}) | "
            f"{r['pose_iterations_per_success']:,.0f} | {r['unit_seconds']:.0f} |"
        )
    return head + "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", default="runs/settings")
    ap.add_argument("--poses", type=int, default=32, help="optimised poses per unit")
    ap.add_argument("--reach-sample", type=int, default=150)
    ap.add_argument("--only", default="", help="comma-separated setting names")
    ap.add_argument("--reference", default="it200", help="setting the others are compared to")
    args = ap.parse_args()
    out = Path(args.out)
    objects = object_folder(out)
    only = set(filter(None, args.only.split(",")))
    results_path = out / "table.json"
    done = json.loads(results_path.read_text()) if results_path.is_file() else {}
    for s in SETTINGS:
        if only and s.name not in only:
            continue
        if s.name not in done:
            done[s.name] = measure(out, objects, s, args.poses, args.reach_sample)
            results_path.write_text(json.dumps(done, indent=1))
        r = done[s.name]
        print(
            f"{s.name}: yield {100 * r['yield']:.1f} %,"
            f" after aug {100 * r['yield_after_aug']:.0f} %,"
            f" reach {100 * r['reach']:.0f} %, {r['unit_seconds']:.0f} s"
            f" (OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', 'unset')})",
            flush=True,
        )
    rows = [done[s.name] for s in SETTINGS if s.name in done]
    text = table(rows, out, args.reference)
    (out / "table.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
