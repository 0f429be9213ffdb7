"""Compare one method of two `dexnoma eval` reports on the trials they share (paired).

    python benchmarks/compare_reports.py runs/eval_new:dexnoma runs/eval_clear_gap:dexnoma \
        --names retrained,shipped
    python benchmarks/compare_reports.py runs/new_s0,runs/new_s1:dexnoma \
        runs/old_s0,runs/old_s1:dexnoma    # several run seeds per side, pooled

Every draw of a protocol run (placement noise, the reality gap's physics, the perceived
mesh) is seeded by (seed, object, direction[, trial]) alone, so two reports with the same
seed, reality, noise, trials and directions ran the same cells: e.g. the same method with
two models (``--model``). The script refuses reports whose draws differ, then prints each
side's success rate with its Wilson interval and the paired difference A − B (bootstrap
over objects, McNemar) from ``dexnoma.eval.stats.paired_difference``. A side may name
several reports (comma-separated folders, e.g. one per ``--seed``): they are pooled, each
trial keyed by its cell's seed, so only the same draws pair; every report of a side
needs its partner of the same run seed on the other.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

# the settings that decide the draws; a report pair must agree on them to be paired
PAIRING_KEYS = ("seed", "reality", "noise", "nominal", "trials", "directions", "push_distance")


def _side(spec: str) -> tuple[list[Path], str]:
    folders, _, method = spec.rpartition(":")
    if not folders or not method:
        raise SystemExit(f"{spec!r}: give REPORT[,REPORT...]:METHOD, e.g. runs/eval:dexnoma")
    return [Path(f) for f in folders.split(",")], method


def _load(folder: Path, method: str, name: str) -> tuple[dict, list[dict]]:
    config_path, results = folder / "config.json", folder / "results.jsonl"
    if not config_path.is_file() or not results.is_file():
        raise SystemExit(f"{folder}: not a dexnoma eval report (config.json, results.jsonl)")
    config = json.loads(config_path.read_text())["config"]
    records = []
    for line in results.read_text().splitlines():
        if not line.strip():
            continue
        try:
            r = json.loads(line)
        except json.JSONDecodeError:  # a torn last line of an interrupted run
            continue
        if r.get("method") == method:
            records.append(r | {"method": name})
    if not records:
        raise SystemExit(f"{folder}: no records of method {method!r}")
    return config, records


def main() -> None:
    from dexnoma.eval.stats import paired_difference, wilson

    ap = argparse.ArgumentParser()
    ap.add_argument("a", help="REPORT:METHOD (the left side of A − B)")
    ap.add_argument("b", help="REPORT:METHOD")
    ap.add_argument("--names", default="A,B", help="labels of the two sides")
    args = ap.parse_args()
    names = args.names.split(",")
    if len(names) != 2 or names[0] == names[1]:
        raise SystemExit("--names takes two different labels, e.g. retrained,shipped")
    (fa, ma), (fb, mb) = _side(args.a), _side(args.b)
    sides = []
    for folders, method, name in ((fa, ma, names[0]), (fb, mb, names[1])):
        configs, records = {}, []
        for folder in folders:
            config, recs = _load(folder, method, name)
            if config.get("seed") in configs:
                raise SystemExit(f"{folder}: a second report of seed {config.get('seed')}")
            configs[config.get("seed")] = config
            records += recs
        sides.append((configs, records))
    (ca, ra), (cb, rb) = sides
    if set(ca) != set(cb):
        raise SystemExit(f"the sides' run seeds differ ({sorted(ca)} vs {sorted(cb)}): not paired")
    for seed in ca:
        differ = [k for k in PAIRING_KEYS if ca[seed].get(k) != cb[seed].get(k)]
        if differ:
            raise SystemExit(f"the reports' draws differ in {', '.join(differ)}: not paired")
    out = {"a": f"{args.a} ({names[0]})", "b": f"{args.b} ({names[1]})"}
    for name, records in ((names[0], ra), (names[1], rb)):
        k = sum(int(r["successes"]) for r in records)
        n = sum(int(r["num_trials"]) for r in records)
        out[name] = {"successes": k, "trials": n, "rate": k / n, "wilson95": wilson(k, n)}
    paired = paired_difference(ra + rb, names[0], names[1])
    if paired is None:
        raise SystemExit("the reports share no trial (different objects?)")
    out["paired"] = paired.to_dict()
    json.dump(out, sys.stdout, indent=1)
    sys.stdout.write("\n")


if __name__ == "__main__":
    main()
