"""The golden records of the nominal protocol: what they hold and how they are compared.

    python tests/eval/eval_golden.py      # re-record tests/eval/data/golden_nominal_fixed.json

The case: ``fixed`` (one fixed pose: it plans and rolls out, samples no model) on three
built-in objects, two directions, three trials each, under ``--reality nominal``. The file
names the versions it was recorded with. A test compares the *decisions* exactly (the
chosen candidate, feasibility, the infeasibility reasons, the trial placements) and each
trial's verdict only where the recorded figures are clear of the verdict's thresholds: a
rotation within ``ROTATION_MARGIN_DEG`` of its 45° bound or a distance within
``DISTANCE_MARGIN`` of its 3 cm bound flips between physics builds (MuJoCo 4.1 → 4.2 moved
one such trial from 44.9° to past 45°), and such trials are reported, not compared. The
figures (distance, rotation) are compared, within 5 mm and 3°, for the trials that slid;
those of a toppled or spun object are not (MuJoCo 4.1 and 4.2 agree on the topple and put
the object 1–4 cm apart).
"""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

GOLDEN = Path(__file__).parent / "data" / "golden_nominal_fixed.json"
OBJECTS = "procedural:3:100"
ROTATION_MARGIN_DEG = 3.0
DISTANCE_MARGIN = 0.005
TILT_MARGIN_DEG = 3.0
DECISION_KEYS = (
    "object_id", "direction_index", "method", "chosen", "feasible", "num_feasible",
    "num_candidates", "infeasible_reasons", "seed",
)  # fmt: skip
TRIAL_KEYS = ("placement", "success", "reason", "distance_to_target", "rotation_deg", "tilt_deg")
# verdicts whose figures are chaotic: where a toppled or spun object ends differs by
# centimetres between MuJoCo 4.1 and 4.2 (the verdict does not)
CHAOTIC = ("toppled", "rotated")


def golden_config():
    from dexnoma.eval.protocol import ProtocolConfig
    from dexnoma.sim.reality import RealityGap

    return ProtocolConfig(
        methods=("fixed",), directions=2, trials=3, n=16, workers=1,
        frames=False, metrics=False, reality=RealityGap("nominal"), clearance=False,
    )  # fmt: skip


def decisions(records: list[dict]) -> list[dict]:
    """The decisions of each record and its trials' figures, in a stable order."""
    out = []
    for r in sorted(records, key=lambda r: (r["object_id"], r["direction_index"], r["method"])):
        d = {k: r.get(k) for k in DECISION_KEYS}
        d["trials"] = [{k: t.get(k) for k in TRIAL_KEYS} for t in r["trials"]]
        out.append(d)
    return out


def borderline(trial: dict, execute_config) -> bool:
    """A verdict a physics build may flip: a figure near the threshold that decides it."""
    c = execute_config
    near = abs(trial["rotation_deg"] - c.max_rotation_deg) < ROTATION_MARGIN_DEG
    near |= abs(trial["distance_to_target"] - c.success_distance) < DISTANCE_MARGIN
    near |= abs(trial.get("tilt_deg", 0.0) - c.topple_tilt_deg) < TILT_MARGIN_DEG
    return bool(near)


def record() -> None:
    from dexnoma.eval.protocol import run_protocol
    from dexnoma.provenance import versions

    with tempfile.TemporaryDirectory() as tmp:
        result = run_protocol(OBJECTS, Path(tmp), golden_config())
    doc = {"recorded_with": versions(), "objects": OBJECTS, "records": decisions(result.records)}
    GOLDEN.write_text(json.dumps(doc, indent=1, sort_keys=True) + "\n")
    sys.stdout.write(f"wrote {GOLDEN} ({len(doc['records'])} records)\n")


if __name__ == "__main__":
    record()
