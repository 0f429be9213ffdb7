"""The report's bar charts with asymmetric 95 % interval whiskers (paper Fig. 6 style) and
its reliability diagram.

interval_bars({"dexnoma": {"flat": (0.6, 0.4, 0.77)}}, "bars.png", title="...")
reliability_diagram(tables.reliability(result), "reliability.png")
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path

import numpy as np


def interval_bars(
    table: Mapping[str, Mapping[str, tuple[float, float, float]]],
    path: str | Path,
    *,
    title: str = "",
    figsize: tuple[float, float] = (7.5, 3.6),
) -> Path:
    """One group per inner key, one bar per method; each cell ``(rate, lo, hi)`` in
    [0, 1], drawn in percent with a whisker from ``lo`` to ``hi``."""
    from dexnoma.viz.plots import PALETTE, figure, save

    methods = list(table)
    groups = list(dict.fromkeys(g for m in methods for g in table[m]))
    width = 0.8 / max(len(methods), 1)
    x = np.arange(len(groups))
    with figure(figsize) as fig:
        ax = fig.add_subplot()
        for k, m in enumerate(methods):
            cells = [table[m].get(g, (math.nan, math.nan, math.nan)) for g in groups]
            rate = np.array([c[0] for c in cells], dtype=float) * 100
            lo = np.array([c[1] for c in cells], dtype=float) * 100
            hi = np.array([c[2] for c in cells], dtype=float) * 100
            yerr = np.vstack([np.clip(rate - lo, 0, None), np.clip(hi - rate, 0, None)])
            ax.bar(
                x + (k - (len(methods) - 1) / 2) * width,
                rate,
                width * 0.92,
                yerr=np.nan_to_num(yerr),
                capsize=2.5,
                color=PALETTE[k % len(PALETTE)],
                label=m,
                error_kw={"elinewidth": 0.8},
            )
        ax.set_xticks(x, groups)
        ax.set_ylim(0, 105)
        ax.set_ylabel("success rate (%)")
        if title:
            ax.set_title(title)
        ax.legend(ncols=min(len(methods), 4), loc="upper center", bbox_to_anchor=(0.5, -0.12))
        return save(fig, path)


def reliability_diagram(bins: Mapping[str, list[dict]], path: str | Path) -> Path:
    """Realised against predicted success per method: one point per decile bin
    (``tables.reliability``) at its mean prediction, Wilson 95 % whiskers, marker area by
    its cells; the diagonal is a calibrated ranking."""
    from dexnoma.viz.plots import PALETTE, figure, save

    with figure((4.8, 4.4)) as fig:
        ax = fig.add_subplot()
        ax.plot([0, 100], [0, 100], color="0.6", lw=0.8, ls="--", label="calibrated")
        for k, (m, rows) in enumerate(bins.items()):
            x = np.array([b["predicted"] for b in rows]) * 100
            y = np.array([b["rate"] for b in rows]) * 100
            lo = np.array([b["ci95"][0] for b in rows]) * 100
            hi = np.array([b["ci95"][1] for b in rows]) * 100
            color = PALETTE[k % len(PALETTE)]
            err = np.clip(np.vstack([y - lo, hi - y]), 0, None)  # rounding: never below 0
            ax.errorbar(x, y, yerr=err, fmt="none", ecolor=color,
                        elinewidth=0.8, capsize=2)  # fmt: skip
            size = 12 + 4 * np.array([b["cells"] for b in rows])
            ax.scatter(x, y, s=size, color=color, label=m, alpha=0.85, zorder=3)
        ax.set_xlim(-3, 103)
        ax.set_ylim(-3, 103)
        ax.set_xlabel("predicted success (%, mean of the bin)")
        ax.set_ylabel("realised success (%)")
        ax.set_title("reliability (deciles of the prediction)")
        ax.legend(loc="upper left", fontsize=8)
        return save(fig, path)
