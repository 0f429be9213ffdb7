"""The demo's HTML page: a header with the outcome, one section per stage, next steps."""

from __future__ import annotations

import html
import platform
from pathlib import Path

from dexnoma.demo.records import DemoResult, Stage


def machine() -> dict:
    """Where the demo ran (the page and config.json say)."""
    import os

    import torch

    return {
        "platform": platform.platform(),
        "python": platform.python_version(),
        "cpus": os.cpu_count(),
        "torch_threads": torch.get_num_threads(),
    }


# ------------------------------------------------------------------------ the page

_CSS = """
body{font-family:system-ui,sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;
color:#222;line-height:1.45}
h1{margin-bottom:.2em} section{border-top:1px solid #ddd;margin-top:1.5em;padding-top:.5em}
table{border-collapse:collapse;margin:.5em 0} td{padding:.15em .8em;border-bottom:1px solid #eee;
vertical-align:top} td:first-child{color:#555;white-space:nowrap}
figure{display:inline-block;margin:.5em 1em .5em 0;vertical-align:top}
img,video{max-width:100%;border:1px solid #ccc} figcaption{font-size:.9em;color:#555}
.ok{color:#1a7f37;font-weight:bold} .bad{color:#b3261e;font-weight:bold}
.note{background:#fff6d6;padding:.3em .6em} code{background:#f3f3f3;padding:0 .2em}
"""


def _section(stage: Stage) -> str:
    e = html.escape
    rows = "".join(
        f"<tr><td>{e(str(k))}</td><td>{e(str(v))}</td></tr>" for k, v in stage.facts.items()
    )
    parts = [
        f'<section id="{stage.key}">',
        f"<h2>{e(stage.title)} <small>({stage.seconds:.1f} s)</small></h2>",
        f"<p>{e(stage.what)}</p>",
        f"<table>{rows}</table>",
    ]
    parts += [f'<p class="note">{e(n)}</p>' for n in stage.notes]
    for src, caption in stage.images:
        parts.append(
            f'<figure><img src="{e(src)}" alt="{e(caption)}">'
            f"<figcaption>{e(caption)}</figcaption></figure>"
        )
    for src, caption in stage.videos:
        parts.append(
            f'<figure><video controls muted loop preload="metadata" width="640">'
            f'<source src="{e(src)}" type="video/mp4"></video>'
            f'<figcaption>{e(caption)} (<a href="{e(src)}">MP4</a>)</figcaption></figure>'
        )
    return "\n".join(parts + ["</section>"])


def render_page(result: DemoResult) -> str:
    """The HTML page: a header with the outcome, one section per stage, next steps."""
    e = html.escape
    ok = result.success
    verdict = (
        '<span class="ok">the push succeeded</span>'
        if ok
        else '<span class="bad">the push did not succeed</span>'
    )
    m = machine()
    head = (
        f"<h1>dexnoma demo</h1><p>{verdict}: the whole pipeline on one built-in object in "
        f"<b>{result.seconds:.0f} s</b> on {e(m['platform'])} ({m['cpus']} CPUs, "
        f"{m['torch_threads']} torch threads). Stages: "
        + ", ".join(f'<a href="#{s.key}">{e(s.title)}</a>' for s in result.stages)
        + ".</p>"
    )
    steps = [
        ("look at the validated poses in 3D", "dexnoma view synthesis/poses.npz"),
        ("look at the push result (candidates, executed pose, palm path)", "dexnoma view push"),
        ("push it again, another way", "dexnoma push object.obj --direction 0,1 --out push2"),
        ("synthesise properly", "dexnoma synthesize object.obj --n 256 --iters 2000 --out p.npz"),
    ]
    items = "".join(f"<li>{e(w)}: <code>{e(c)}</code></li>" for w, c in steps)
    nxt = f'<section id="next"><h2>Next</h2><p>From this folder:</p><ul>{items}</ul></section>'
    body = "\n".join([head, *(_section(s) for s in result.stages), nxt])
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f"<title>dexnoma demo</title><style>{_CSS}</style></head><body>\n{body}\n</body></html>\n"
    )


def write_page(result: DemoResult) -> Path:
    """Write ``index.html`` into the result's folder (atomically)."""
    from dexnoma.atomic import atomic_write_text

    atomic_write_text(result.page, render_page(result))
    return result.page
