"""The squeeze filter's kept grasps on held-out objects, judged again by DexGraspBench's
test: before and after the MuJoCo 4 damping fix, under both pre-grasp rules.

    dexnoma dataset unpack data/grasps --out datasets/grasps --partial
    python benchmarks/grasp_rules_heldout.py --data datasets/grasps --out runs/grasp_rules.jsonl

For the optimised grasps that the filter keeps (``predicted_hold``; ``--grasps all``: every
optimised grasp, ``--objects N``: a seeded sample of the objects) on the objects outside
the 23 development scans (``grasp_filter_heldout.DEVELOPMENT``), runs
``dexnoma validate --protocol dexgraspbench`` three ways on the packed poses (float16):
``bug`` (all three damping terms 0.1, as the dataset's labels were made), ``fixed``
(dexnoma's pre-grasp rule) and ``baseline`` (the fixed damping and DexGraspBench's
baseline-branch rule, 0.9 q / 1.1 q). One JSON line per object is appended to ``--out``
(a rerun skips the objects done), then one summary line per way: the kept grasps' pass
rate with penetration ≤ 2 mm, Wilson over grasps and a bootstrap over objects, beside the
dataset's own label (the "before" of docs/sim.md).
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import numpy as np

WAYS = {
    "bug": {"joint_damping_poly": (0.1, 0.1)},
    "fixed": {},
    "baseline": {"pregrasp_rule": "baseline"},
}


def main() -> None:
    from grasp_filter_heldout import DEVELOPMENT, _rate

    from dexnoma.data.store import read_table
    from dexnoma.data.units import list_objects
    from dexnoma.objects.decompose import convex_decomposition
    from dexnoma.objects.load import load_object
    from dexnoma.sim.dexgraspbench import DexGraspBenchConfig
    from dexnoma.sim.validate import ObjectSim, ValidateConfig, validate

    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--data", required=True, help="an unpacked grasp dataset folder")
    ap.add_argument("--out", required=True, help="per-object JSON lines (resumable)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--grasps", choices=("kept", "all"), default="kept",
                    help="the filter's kept grasps (default) or every optimised grasp")  # fmt: skip
    ap.add_argument("--objects", type=int, default=None,
                    help="a seeded sample of so many held-out objects (default: all)")  # fmt: skip
    args = ap.parse_args()
    units, poses = read_table(args.data, "units"), read_table(args.data, "poses")
    recipe = json.loads((Path(args.data) / "config.json").read_text())
    assert (units["direction_angle"] == 0).all()  # grasps: the canonical frame is the object's
    objects = np.array([str(o) for o in units["object_id"]])
    keep = ~poses["augmented"] & (poses["predicted_hold"] if args.grasps == "kept" else True)
    keep &= ~np.isin(objects[poses["unit"]], sorted(DEVELOPMENT))
    if args.objects is not None:
        held = np.unique(objects[poses["unit"][keep]])
        sample = np.random.default_rng(0).choice(held, min(args.objects, len(held)), False)
        keep &= np.isin(objects[poses["unit"]], sample)
    out = Path(args.out)
    done = (
        {json.loads(x)["object"] for x in out.read_text().splitlines()} if out.is_file() else set()
    )
    generated = Path(tempfile.mkdtemp(prefix="grasp_rules_"))
    spec = [s for s in recipe["objects"].split(",") if s.startswith("procedural:")]
    entries = [e for s in spec for e in list_objects(s, generated, recipe["seed"])]
    regenerated = {Path(e.path).name: e.path for e in entries}
    for unit in np.unique(poses["unit"][keep]):
        name = objects[unit]
        if name in done:
            continue
        path = Path(str(units["path"][unit]))
        if not path.is_file():
            path = Path(regenerated[path.name])
        mesh, _ = load_object(path, scale=float(units["scale"][unit]))
        parts = list(convex_decomposition(mesh).parts)
        sel = keep & (poses["unit"] == unit)
        grasps = np.asarray(poses["pose"][sel], dtype=np.float64)
        row = {"object": name, "grasps": int(sel.sum()),
               "label_success": poses["success"][sel].tolist(),
               "label_pen": np.round(poses["dgb_ho_pene"][sel], 5).tolist()}  # fmt: skip
        for way, change in WAYS.items():
            cfg = ValidateConfig(grasp_protocol="dexgraspbench",
                                 dexgraspbench=DexGraspBenchConfig(**change))  # fmt: skip
            labels = validate(
                ObjectSim.from_mesh(mesh, parts, cfg), grasps, None, "grasp",
                workers=args.workers,
            ).labels()  # fmt: skip
            row[f"{way}_success"] = np.asarray(labels["success"], bool).tolist()
            row[f"{way}_pen"] = np.round(np.asarray(labels["dgb_ho_pene"], float), 5).tolist()
            row[f"{way}_reasons"] = np.asarray(labels["reason"], str).tolist()
        with open(out, "a") as f:
            f.write(json.dumps(row) + "\n")
        print(f"{name}: {row['grasps']} kept; pass " + ", ".join(
            f"{w} {sum(row[f'{w}_success'])}" for w in WAYS), flush=True)  # fmt: skip
    rows = [json.loads(x) for x in out.read_text().splitlines()]
    obj = np.concatenate([[r["object"]] * r["grasps"] for r in rows])
    rng = np.random.default_rng(0)
    kept = np.ones(len(obj), bool)
    for way in ("label", *WAYS):
        ok = np.concatenate([r[f"{way}_success"] for r in rows]).astype(bool)
        ok &= np.concatenate([r[f"{way}_pen"] for r in rows]) <= 0.002
        print(json.dumps({"way": way, "grasps": args.grasps, "objects": len(rows),
                          "pass_pen_le_2mm": _rate(ok, kept, obj, rng)}))  # fmt: skip
    nan = {w: sum(x == "numerical_nan" for r in rows for x in r[f"{w}_reasons"]) for w in WAYS}
    print(json.dumps({"numerical_nan": nan}))


if __name__ == "__main__":
    main()
