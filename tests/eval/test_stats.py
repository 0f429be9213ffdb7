"""Intervals and paired tests of the report: Wilson against scipy, the bootstrap over
objects, McNemar and the sign test on hand-made paired records."""

import math

import numpy as np
import pytest

from dexnoma.eval.stats import bootstrap_rate, default_pairs, paired_difference, wilson


def _rec(obj, d, method, outcomes):
    return {
        "object_id": obj, "direction_index": d, "method": method,
        "num_trials": len(outcomes), "successes": int(sum(outcomes)),
        "trials": [{"success": bool(x)} for x in outcomes],
    }  # fmt: skip


def test_wilson_matches_scipy_and_known_values():
    from scipy.stats import binomtest

    for s, n in ((0, 10), (5, 10), (10, 10), (3, 45), (133, 180)):
        ci = binomtest(s, n).proportion_ci(0.95, method="wilson")
        assert wilson(s, n) == pytest.approx((ci.low, ci.high), abs=1e-9)
    assert wilson(0, 10)[1] == pytest.approx(0.2775, abs=1e-4)
    assert all(math.isnan(v) for v in wilson(0, 0))


def test_bootstrap_over_objects_is_seeded_and_brackets_the_rate():
    records = [
        _rec(f"o{i}", 0, "m", [1] * k + [0] * (5 - k)) for i, k in enumerate([0, 1, 4, 5, 5, 2])
    ]
    rate, lo, hi = bootstrap_rate(records, "m")
    assert rate == pytest.approx(17 / 30) and lo < rate < hi
    assert (rate, lo, hi) == bootstrap_rate(records, "m")
    # objects that differ a lot give a wider interval than the same trials spread evenly
    even = [_rec(f"o{i}", 0, "m", [1, 1, 1, 0, 0] if i % 2 else [1, 1, 0, 0, 0]) for i in range(6)]
    _, lo2, hi2 = bootstrap_rate(even, "m")
    assert hi2 - lo2 < hi - lo
    # one object: its Wilson interval
    assert bootstrap_rate(records[:1], "m")[1:] == pytest.approx(wilson(0, 5))


def test_paired_difference_counts_discordant_pairs_and_tests_them():
    from scipy.stats import binomtest

    records = []
    for i in range(8):
        records.append(_rec(f"o{i}", 0, "a", [1, 1, 1, 0]))
        records.append(_rec(f"o{i}", 0, "b", [1, 0, 0, 0] if i < 6 else [1, 1, 1, 1]))
    d = paired_difference(records, "a", "b")
    assert d.trials == 32 and d.objects == 8
    assert d.a_only == 12 and d.b_only == 2
    assert d.difference == pytest.approx((24 - 14) / 32)
    assert d.mcnemar_p == pytest.approx(binomtest(2, 14, 0.5).pvalue)
    assert d.objects_better == 6 and d.objects_worse == 2
    assert d.sign_p == pytest.approx(binomtest(2, 8, 0.5).pvalue)
    assert d.lo <= d.difference <= d.hi
    # antisymmetric, and a method against itself is exactly zero
    r = paired_difference(records, "b", "a")
    assert r.difference == pytest.approx(-d.difference) and r.a_only == 2
    same = paired_difference(records, "a", "a")
    assert same.difference == 0 and same.mcnemar_p == 1.0 and same.lo == same.hi == 0
    assert paired_difference(records, "a", "zzz") is None
    assert set(d.to_dict()) >= {"difference", "lo", "hi", "mcnemar_p", "sign_p"}


def test_only_common_trials_are_paired():
    records = [_rec("o1", 0, "a", [1, 1]), _rec("o1", 0, "b", [0, 0]), _rec("o2", 0, "a", [1, 1])]
    d = paired_difference(records, "a", "b")
    assert d.trials == 2 and d.objects == 1 and d.difference == 1.0
    assert math.isnan(d.lo) and d.to_dict()["lo"] is None


def test_default_pairs():
    pairs = default_pairs(["dexnoma", "dexnoma-robust", "noranking", "fixed"])
    assert ("dexnoma", "noranking") in pairs and ("dexnoma-robust", "dexnoma") in pairs
    assert ("dexnoma", "fixed") in pairs and ("dexnoma", "nn") not in pairs
    assert np.all([a != b for a, b in pairs])
    assert ("dexnoma", "dexnoma-raw") not in pairs
    assert ("dexnoma", "dexnoma-raw") in default_pairs(["dexnoma", "dexnoma-raw"])


def test_trials_of_different_cell_seeds_are_not_paired():
    # two run seeds of the same cell: a pools both, b ran only seed 7
    a = [_rec("o1", 0, "a", [1, 1]) | {"seed": s} for s in (7, 8)]
    b = [_rec("o1", 0, "b", [0, 1]) | {"seed": 7}]
    d = paired_difference(a + b, "a", "b")
    assert d.trials == 2 and d.a_only == 1 and d.b_only == 0
    # both seeds on both sides: four trials, each paired with its own draw
    b.append(_rec("o1", 0, "b", [1, 0]) | {"seed": 8})
    d = paired_difference(a + b, "a", "b")
    assert d.trials == 4 and d.a_only == 2 and d.difference == pytest.approx(0.5)
