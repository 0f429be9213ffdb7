"""How ``dexnoma-prob``'s choice depends on its settings, in hindsight: for each cell with a
``--ceiling`` row, the shortlist's K-world counts from the report (``robust``) are re-ranked
under other settings (shortlist length k, bound confidence, topple weight, the plain
mean) and each choice is scored by its hindsight success in the cell's trial worlds
(``ceiling.jsonl``). An analysis of settings chosen beforehand, never a way to pick them:
it reads the trials' worlds.

    python benchmarks/prob_sensitivity.py --report R      # R has ceiling.jsonl

Prints, per rule, the hindsight success over the cells, next to the nominal ranking's
choice (the shortlist's first) and the oracle.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--report", required=True)
    p.add_argument("--method", default="dexnoma-prob")
    args = p.parse_args(argv)

    from scipy.stats import norm

    from dexnoma.eval.ceiling import ceiling_rows
    from dexnoma.ranking.robust import wilson_lower

    report = Path(args.report)
    records = [json.loads(x) for x in (report / "results.jsonl").read_text().splitlines()]
    mine = {(r["object_id"], r["direction_index"]): r for r in records
            if r["method"] == args.method and r.get("robust")}  # fmt: skip
    rows = {(r["object_id"], r["direction_index"]): r for r in ceiling_rows(report, records)}
    cells = [k for k in mine if k in rows and mine[k]["plans_digest"] == rows[k]["plans_digest"]]
    if not cells:
        raise SystemExit(f"{report}: no {args.method} cell with a ceiling row")

    def rule(k: int, confidence: float | None, topple: float):
        z = None if confidence is None else float(norm.ppf(confidence))

        def pick(robust: dict) -> int:
            top = robust["shortlist"][:k]
            n = robust["worlds"]
            best = None
            for j, i in enumerate(top):
                s, t = robust["shortlist_successes"][j], robust["shortlist_topples"][j]
                centre = s / n if z is None else wilson_lower(s, n, z)
                key = (centre - topple * t / n, -j)
                if best is None or key > best[0]:
                    best = (key, i)
            return best[1]

        return pick

    rules = {"nominal (shortlist's first)": rule(1, 0.9, 0.5)}
    for k in (2, 4, 8):
        for conf in (None, 0.75, 0.9, 0.97):
            for topple in (0.0, 0.5, 1.0):
                name = f"k={k} {'mean' if conf is None else f'bound {conf}'} topple×{topple}"
                rules[name] = rule(k, conf, topple)
    T = rows[cells[0]]["num_trials"]
    oracle = sum(max(s for s in rows[c]["successes"] if s is not None) for c in cells)
    n = len(cells) * T
    print(f"{len(cells)} cells, {n} hindsight trials; oracle {oracle / n:.3f}")
    results = []
    for name, pick in rules.items():
        got = sum(rows[c]["successes"][pick(mine[c]["robust"])] for c in cells)
        results.append((got / len(cells) / T, name))
    for rate, name in sorted(results, reverse=True):
        print(f"  {rate:.3f}  {name}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
