"""The squeeze filter on held-out objects: its kept grasps' DexGraspBench pass rate.

    dexnoma dataset unpack data/grasps --out datasets/grasps --partial
    python benchmarks/grasp_filter_heldout.py --data datasets/grasps [--thresholds 20,30,40]

Reads a grasp dataset (``scripts/campaign.sh grasp``: 32 grasps per object, 1000 Table IV
steps, DexGraspBench's test, every grasp labelled with the filter's scores) and reports,
over the optimised grasps (not the augmented ones) of the objects **outside the 23 scans
the filter's threshold and the grasp energy were chosen on** (``DEVELOPMENT``,
``docs/sim.md``): the pass rate of all grasps, of the kept ones (``predicted_hold``), and of
the kept ones with penetration ≤ 2 mm, with Wilson intervals over grasps and a bootstrap
over objects (grasps of one object are not independent); per source; and the kept pass
rate at other force thresholds (for reading only: choosing one here would make these
objects a tuning set). One JSON line per row.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

# the scans the filter's 30 N and fc_form "radius" were chosen on (docs/sim.md)
DEVELOPMENT = frozenset(
    [f"contactdb_{n}" for n in ("apple", "waterbottle", "stanfordbunny", "cup", "mug")]
    + [f"contactdb_{n}" for n in ("banana", "duck", "lightbulb", "coffeemug")]
    + [f"contactdb_{n}" for n in ("alarmclock", "camera", "flashlight", "piggybank")]
    + [f"kit_{n}" for n in ("YellowSaltCube", "Shampoo", "ChickenSoup", "CokePlasticSmall")]
    + [f"kit_{n}" for n in ("Deodorant", "CatSitting", "CoffeeBox", "Curry", "Dog", "BakingSoda")]
)


def _source(object_id: str) -> str:
    for prefix in ("contactdb", "kit", "dexnet", "pybullet"):
        if object_id.startswith(prefix):
            return prefix
    return "procedural"


def _rate(ok: np.ndarray, kept: np.ndarray, obj: np.ndarray, rng) -> dict:
    from dexnoma.eval.stats import wilson

    k, n = int((ok & kept).sum()), int(kept.sum())
    _, index = np.unique(obj, return_inverse=True)
    k_obj = np.bincount(index, weights=ok & kept)  # per object: kept passes, kept
    n_obj = np.bincount(index, weights=kept)
    pick = rng.integers(0, len(k_obj), (2000, len(k_obj)))  # objects drawn with replacement
    kk, nn = k_obj[pick].sum(1), n_obj[pick].sum(1)
    boots = kk[nn > 0] / nn[nn > 0]
    lo, hi = wilson(k, n) if n else (float("nan"), float("nan"))
    return {
        "pass": k,
        "of": n,
        "rate": round(k / n, 4) if n else None,
        "wilson": [round(lo, 4), round(hi, 4)],
        "bootstrap_objects": [round(float(v), 4) for v in np.percentile(boots, [2.5, 97.5])]
        if len(boots)
        else None,
    }


def main() -> None:
    from dataclasses import replace

    from dexnoma.data.store import read_table
    from dexnoma.synthesis.grasp_filter import GraspFilterConfig, predicts_hold

    ap = argparse.ArgumentParser()
    ap.add_argument("--data", required=True, help="an unpacked grasp dataset folder")
    ap.add_argument("--thresholds", default="10,20,30,40,50,60")
    ap.add_argument("--seed", type=int, default=0, help="of the bootstrap")
    args = ap.parse_args()
    units, poses = read_table(args.data, "units"), read_table(args.data, "poses")
    if "predicted_hold" not in poses or np.isnan(poses["squeeze_force"]).all():
        raise SystemExit("grasp_filter_heldout: the dataset has no squeeze labels (grasp v2)")
    orig = ~poses["augmented"]
    obj = np.array([str(o) for o in units["object_id"]])[poses["unit"]][orig]
    ok = poses["success"][orig]
    pen_ok = ok & (poses["dgb_ho_pene"][orig] <= 0.002)
    force, violation = poses["squeeze_force"][orig], poses["joint_violation"][orig]
    kept = poses["predicted_hold"][orig]
    rng = np.random.default_rng(args.seed)
    fresh = ~np.isin(obj, sorted(DEVELOPMENT))
    everything = np.ones_like(fresh)
    for name, sel in (("held_out", fresh), ("development", ~fresh), ("all", everything)):
        if not sel.any():
            continue
        row = {
            "objects": name,
            "num_objects": int(len(np.unique(obj[sel]))),
            "grasps": int(sel.sum()),
            "pass_all": _rate(ok[sel], np.ones(sel.sum(), bool), obj[sel], rng),
            "kept": int(kept[sel].sum()),
            "objects_with_kept": int(len(np.unique(obj[sel & kept]))),
            "pass_kept": _rate(ok[sel], kept[sel], obj[sel], rng),
            "pass_kept_pen_le_2mm": _rate(pen_ok[sel], kept[sel], obj[sel], rng),
        }
        print(json.dumps(row), flush=True)
    sources = np.array([_source(o) for o in obj])
    groups = [(s,) for s in sorted(set(sources[fresh]))] + [("contactdb", "kit")]
    for group in groups:
        sel = fresh & np.isin(sources, group)
        if not sel.any():
            continue
        row = {"objects": f"held_out:{'+'.join(group)}", "num_objects": len(np.unique(obj[sel]))}
        row.update(grasps=int(sel.sum()), pass_all=round(float(ok[sel].mean()), 4))
        row["pass_kept_pen_le_2mm"] = _rate(pen_ok[sel], kept[sel], obj[sel], rng)
        print(json.dumps(row), flush=True)
    for t in (float(v) for v in args.thresholds.split(",")):
        keep_t = predicts_hold(force, violation, replace(GraspFilterConfig(), min_squeeze_force=t))
        row = {"threshold_N": t, "objects": "held_out", "kept": int((fresh & keep_t).sum())}
        row["pass_kept_pen_le_2mm"] = _rate(pen_ok[fresh], keep_t[fresh], obj[fresh], rng)
        print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
