"""Intervals and paired tests for the protocol's success rates.

    wilson(7, 15)                                   # (lo, hi), 95 % Wilson score interval
    bootstrap_rate(records, "dexnoma")              # (rate, lo, hi) over objects
    paired_difference(records, "dexnoma", "noranking")   # PairedDifference

A rate over several objects is not a binomial of independent trials (the T trials of a
cell re-run one plan, objects differ), so an aggregate's interval resamples **objects**
with replacement (percentile bootstrap, ``B`` resamples, seeded). A single method × kind
rate gets the Wilson interval of its trials. A paired difference ``a − b`` pairs each
trial of ``a`` with the same (object, direction, trial) of ``b`` (the same placement and
world, by construction of the protocol): the difference of the two rates over the common
trials, a bootstrap interval over objects, the exact McNemar test on the discordant trial
pairs (binomial, p = ½) and the sign test over objects (per-object rate differences).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

Z95 = 1.959963984540054
BOOTSTRAP = 2000


def wilson(successes: int, trials: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval of ``successes / trials`` (``(nan, nan)`` for 0 trials)."""
    if trials <= 0:
        return (math.nan, math.nan)
    p = successes / trials
    denom = 1 + z * z / trials
    centre = (p + z * z / (2 * trials)) / denom
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / denom
    return (max(0.0, centre - half), min(1.0, centre + half))


def _per_object(records: list[dict], method: str) -> dict[str, tuple[int, int]]:
    out: dict[str, list[int]] = {}
    for r in records:
        if r["method"] == method:
            acc = out.setdefault(r["object_id"], [0, 0])
            acc[0] += int(r["successes"])
            acc[1] += int(r["num_trials"])
    return {k: (v[0], v[1]) for k, v in out.items()}


def bootstrap_rate(
    records: list[dict], method: str, resamples: int = BOOTSTRAP, seed: int = 0
) -> tuple[float, float, float]:
    """``(rate, lo, hi)``: successes / trials of ``method`` and the 95 % percentile
    bootstrap interval over its objects (one object: its Wilson interval)."""
    per = _per_object(records, method)
    if not per:
        return (math.nan, math.nan, math.nan)
    s = np.array([v[0] for v in per.values()], dtype=float)
    n = np.array([v[1] for v in per.values()], dtype=float)
    rate = float(s.sum() / n.sum()) if n.sum() else math.nan
    if len(per) == 1:
        return (rate, *wilson(int(s[0]), int(n[0])))
    idx = np.random.default_rng(seed).integers(0, len(s), size=(resamples, len(s)))
    rates = s[idx].sum(axis=1) / np.maximum(n[idx].sum(axis=1), 1)
    lo, hi = np.percentile(rates, [2.5, 97.5])
    return (rate, float(lo), float(hi))


@dataclass(frozen=True)
class PairedDifference:
    """``a − b`` over the trials both ran: rates, difference, its 95 % bootstrap interval
    over objects, discordant pairs (``a_only``: a succeeded and b failed), the exact
    McNemar p-value, the objects where a did better / worse and the sign test's p."""

    a: str
    b: str
    trials: int
    objects: int
    rate_a: float
    rate_b: float
    difference: float
    lo: float
    hi: float
    a_only: int
    b_only: int
    mcnemar_p: float
    objects_better: int
    objects_worse: int
    sign_p: float

    def to_dict(self) -> dict:
        def num(v):
            if not isinstance(v, float):
                return v
            return round(v, 4) if math.isfinite(v) else None

        return {k: num(v) for k, v in asdict(self).items()}


def _binomial_two_sided(k: int, n: int) -> float:
    """Exact two-sided p of ``k`` of ``n`` under p = ½ (1 when n = 0)."""
    if n == 0:
        return 1.0
    from scipy.stats import binomtest

    return float(binomtest(k, n, 0.5).pvalue)


def _trial_outcomes(records: list[dict], method: str) -> dict[tuple, bool]:
    """Outcome of each of ``method``'s trials, keyed by (object, direction, the cell's
    seed, trial): the record's ``seed`` is ``cell_seed(run seed, object, direction)``, the
    same for every method and model of a run, so reports of several run seeds pool without
    two different draws being paired (a record without ``seed`` counts as 0)."""
    out = {}
    for r in records:
        if r["method"] != method:
            continue
        trials = r.get("trials") or []
        for t in range(int(r["num_trials"])):
            ok = bool(trials[t]["success"]) if t < len(trials) else False
            out[(r["object_id"], int(r["direction_index"]), int(r.get("seed", 0)), t)] = ok
    return out


def paired_difference(
    records: list[dict], a: str, b: str, resamples: int = BOOTSTRAP, seed: int = 0
) -> PairedDifference | None:
    """The paired comparison of methods ``a`` and ``b`` (module docstring), or ``None``
    when they share no trial."""
    ta, tb = _trial_outcomes(records, a), _trial_outcomes(records, b)
    keys = sorted(set(ta) & set(tb))
    if not keys:
        return None
    objects = sorted({k[0] for k in keys})
    col = {o: i for i, o in enumerate(objects)}
    sa, sb, cnt = (np.zeros(len(objects)) for _ in range(3))
    a_only = b_only = 0
    for k in keys:
        i = col[k[0]]
        sa[i] += ta[k]
        sb[i] += tb[k]
        cnt[i] += 1
        a_only += ta[k] and not tb[k]
        b_only += tb[k] and not ta[k]
    diff = float((sa.sum() - sb.sum()) / cnt.sum())
    if len(objects) > 1:
        idx = np.random.default_rng(seed).integers(0, len(objects), size=(resamples, len(objects)))
        d = (sa[idx].sum(1) - sb[idx].sum(1)) / cnt[idx].sum(1)
        lo, hi = (float(v) for v in np.percentile(d, [2.5, 97.5]))
    else:
        lo = hi = math.nan
    per = (sa - sb) / cnt
    better, worse = int((per > 0).sum()), int((per < 0).sum())
    return PairedDifference(
        a=a,
        b=b,
        trials=len(keys),
        objects=len(objects),
        rate_a=float(sa.sum() / cnt.sum()),
        rate_b=float(sb.sum() / cnt.sum()),
        difference=diff,
        lo=lo,
        hi=hi,
        a_only=int(a_only),
        b_only=int(b_only),
        mcnemar_p=_binomial_two_sided(min(a_only, b_only), a_only + b_only),
        objects_better=better,
        objects_worse=worse,
        sign_p=_binomial_two_sided(min(better, worse), better + worse),
    )


def default_pairs(methods: list[str]) -> list[tuple[str, str]]:
    """The comparisons a report shows: every ranked row against ``noranking`` (what the
    ranking is worth), ``dexnoma-prob``, ``dexnoma-robust``, ``dexnoma-eq3`` and
    ``dexnoma-raw`` against ``dexnoma`` (``dexnoma`` first for the last: what the clearance
    step is worth), and
    ``dexnoma`` against each baseline, each closed-loop row against its open-loop row and
    ``dexnoma-closed`` against ``noranking-closed`` (the ranking's worth in closed loop)."""
    have = set(methods)
    pairs = []
    for a in ("dexnoma", "dexnoma-prob", "dexnoma-eq3", "dexnoma-robust"):
        if a in have and "noranking" in have:
            pairs.append((a, "noranking"))
    for a in ("dexnoma-prob", "dexnoma-robust", "dexnoma-eq3"):
        if a in have and "dexnoma" in have:
            pairs.append((a, "dexnoma"))
    if "dexnoma-raw" in have and "dexnoma" in have:
        pairs.append(("dexnoma", "dexnoma-raw"))
    for b in ("nn", "fixed", "grasp", "grasp-model"):
        if b in have and "dexnoma" in have:
            pairs.append(("dexnoma", b))
    for a in ("dexnoma", "noranking"):  # what closing the loop is worth, per row
        if f"{a}-closed" in have and a in have:
            pairs.append((f"{a}-closed", a))
    if "dexnoma-prob-closed" in have and "dexnoma-closed" in have:
        pairs.append(("dexnoma-prob-closed", "dexnoma-closed"))  # the bound, in closed loop
    if "dexnoma-prob-closed" in have and "dexnoma-prob" in have:
        pairs.append(("dexnoma-prob-closed", "dexnoma-prob"))
    if "dexnoma-closed" in have and "noranking-closed" in have:
        pairs.append(("dexnoma-closed", "noranking-closed"))  # the ranking, in closed loop
    return pairs
