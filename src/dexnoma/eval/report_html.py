"""The HTML report of a protocol run (``dexnoma.eval.report``): the same tables as the
Markdown report, the plots and rendered frames of a few successes and failures.

    text = html_report(result, plots)        # a self-contained page (images beside it)
"""

from __future__ import annotations

import html
from pathlib import Path

from dexnoma.eval.tables import fmt_number, intro_lines, sections

FRAMES_PER_GROUP = 6


def pick_frames(result, per_group: int = FRAMES_PER_GROUP) -> dict[str, list[dict]]:
    """A few rendered first trials: ``{"successes": [...], "failures": [...]}``, taken in
    turn from each method so that every method shows up."""
    out = {}
    for label, want in (("successes", True), ("failures", False)):
        queues = {
            m: [
                r
                for r in result.records
                if r["method"] == m
                and r.get("frames")
                and r["trials"]
                and r["trials"][0]["success"] == want
            ]
            for m in result.methods
        }
        chosen: list[dict] = []
        while len(chosen) < per_group and any(queues.values()):
            for m in result.methods:
                if queues[m] and len(chosen) < per_group:
                    chosen.append(queues[m].pop(0))
        out[label] = chosen
    return out


def _html_table(header: list[str], rows: list[list[str]]) -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    body = "".join(
        "<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in row) + "</tr>" for row in rows
    )
    return f"<table><tr>{head}</tr>{body}</table>"


def html_report(result, plots: list[Path]) -> str:
    parts = [
        "<!doctype html><html><head><meta charset='utf-8'><title>DexNoMa evaluation</title>",
        "<style>body{font-family:sans-serif;max-width:1100px;margin:auto}"
        "table{border-collapse:collapse;margin:8px 0}td,th{border:1px solid #ccc;"
        "padding:2px 6px;font-size:13px}figure{display:inline-block;margin:4px}"
        "img.f{width:300px}figcaption{font-size:12px}</style></head><body>",
        "<h1>DexNoMa evaluation</h1>",
        *(f"<p>{html.escape(x)}</p>" for x in intro_lines(result)),
        *(f"<img src='{html.escape(p.name)}' alt='{html.escape(p.stem)}'>" for p in plots),
    ]
    for title, header, rows in sections(result):
        parts += [f"<h2>{html.escape(title)}</h2>", _html_table(header, rows)]
    frames = pick_frames(result)
    for label, recs in frames.items():
        if not recs:
            continue
        parts.append(f"<h2>Rendered {label} (first trial: pre-contact, final state)</h2>")
        for r in recs:
            t = r["trials"][0]
            cap = (
                f"{r['object_id']} ({r.get('category')}), {r['direction_deg']:g}°, "
                f"{r['method']}: {t['reason']}, {fmt_number(t.get('distance_to_target'))} m from "
                f"target, {r['successes']}/{r['num_trials']} trials"
            )
            imgs = "".join(
                f"<img class='f' src='{html.escape(r['frames'][k])}' alt='{k}'>"
                for k in ("pre_contact", "final")
                if k in r["frames"]
            )
            parts.append(f"<figure>{imgs}<figcaption>{html.escape(cap)}</figcaption></figure>")
    parts.append("</body></html>")
    return "\n".join(parts)
