"""The DexGraspBench agreement fixture from the reference's verdicts (run it in the
reference's environment, where its output format can be read).

    /path/to/dgb-venv/bin/python scripts/dexgraspbench_reference/collect.py \
        --export /tmp/dgb_fixture --evaluation SAVE_ROOT/EXP_allegro/evaluation \
        --commit 1e7a5a6... --out tests/sim/data/dexgraspbench_reference.json

The reference writes one pickled dict per grasp (``evaluation/<object>/<k>.npy``:
``succ_flag``, ``delta_pos``, ``delta_angle``, ``ho_pene``, ...). This script is the only
place a pickle is read, in the reference's own environment, and it writes JSON: dexnoma
itself never unpickles. A grasp whose verdicts differ, or whose figures on either side lie
within a margin of the 5 cm / 15° thresholds, is listed under ``borderline`` with why.
"""

from __future__ import annotations

import argparse
import json
from importlib import metadata
from pathlib import Path

import numpy as np

TRANSLATION, ROTATION = 0.05, 15.0  # the reference's trans_thre (m) and angle_thre (deg)
MARGIN_M, MARGIN_DEG = 0.005, 1.5


def _near(shift: float, angle: float) -> bool:
    return abs(shift - TRANSLATION) < MARGIN_M or abs(angle - ROTATION) < MARGIN_DEG


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--export", required=True, help="export.py's --out folder")
    ap.add_argument("--evaluation", required=True, help="the reference's evaluation folder")
    ap.add_argument("--commit", required=True, help="the reference's git commit")
    ap.add_argument("--out", required=True)
    args = ap.parse_args()
    grasps = json.loads((Path(args.export) / "grasps.json").read_text())
    rows, borderline = [], []
    for g in grasps:
        path = Path(args.evaluation) / g["object"] / f"{g['index']}.npy"
        ref = np.load(path, allow_pickle=True).item()  # the reference's own format
        verdict = {
            "success": bool(ref["succ_flag"]),
            "delta_pos": round(float(np.asarray(ref["delta_pos"]).max()), 5),
            "delta_angle": round(float(np.asarray(ref["delta_angle"]).max()), 3),
            "ho_pene": round(float(ref["ho_pene"]), 5),
        }
        row = {k: g[k] for k in ("object", "source", "index", "pregrasp", "grasp", "squeeze")}
        row["reference"], row["dexnoma_at_export"] = verdict, g["dexnoma"]
        rows.append(row)
        ours = g["dexnoma"]
        why = []
        if ours["success"] != verdict["success"]:
            why.append("the verdicts differ")
        if verdict["success"] and _near(verdict["delta_pos"], verdict["delta_angle"]):
            why.append(f"the reference's last check {verdict['delta_pos']} m, "
                       f"{verdict['delta_angle']}° is within the margin")  # fmt: skip
        if ours["success"] and _near(ours["displacement"], ours["rotation_deg"]):
            why.append(f"dexnoma's worst check {ours['displacement']} m, "
                       f"{ours['rotation_deg']}° is within the margin")  # fmt: skip
        if why:
            borderline.append({"object": g["object"], "index": g["index"], "why": "; ".join(why)})
    doc = {
        "reference": {
            "repository": "JYChen18/DexGraspBench", "branch": "main", "commit": args.commit,
            "mujoco": metadata.version("mujoco"), "numpy": metadata.version("numpy"),
        },
        "margins": {"translation_m": MARGIN_M, "rotation_deg": MARGIN_DEG},
        "grasps": rows,
        "borderline": borderline,
    }  # fmt: skip
    Path(args.out).write_text(json.dumps(doc, indent=1) + "\n")
    agree = sum(r["reference"]["success"] == r["dexnoma_at_export"]["success"] for r in rows)
    print(f"{len(rows)} grasps, verdicts agree on {agree}; {len(borderline)} borderline")


if __name__ == "__main__":
    main()
