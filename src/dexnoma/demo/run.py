"""The demo's driver (``run_demo``): the stages are ``demo/stages.py`` and
``demo/deployment.py``, the page is ``demo/page.py``."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

from dexnoma.demo.deployment import deployment_stage
from dexnoma.demo.page import machine, write_page
from dexnoma.demo.records import VALIDATION_VIDEO, DemoConfig, DemoResult, Progress, Stage
from dexnoma.demo.stages import object_stage, sampling_stage, synthesis_stage, validation_stage

# what a run writes (a rerun into the same folder removes them first: no stale pictures)
OUTPUTS = (
    *("index.html", "summary.json", "config.json", "object.obj", "energy.png", "poses.png"),
    *("validation.png", "joints.png", "candidates.png", "execution.png"),
    *("synthesis/poses.npz", VALIDATION_VIDEO, "push/candidates.npz", "push/plan.json"),
    *("push/chosen.png", "push/execution.mp4", "push/summary.json", "push/config.json"),
)


def run_demo(
    out: str | Path = "dexnoma-demo",
    config: DemoConfig | None = None,
    progress: Progress | None = None,
) -> DemoResult:
    """Run every stage, write the pictures, ``index.html``, ``summary.json`` and
    ``config.json`` into ``out``; ``progress(line)`` hears about each stage."""
    from dexnoma import __version__
    from dexnoma.atomic import atomic_write_text
    from dexnoma.provenance import versions

    config = DemoConfig() if config is None else config
    config.validate()
    say = progress or (lambda line: None)
    out = Path(out)
    for name in OUTPUTS:
        (out / name).unlink(missing_ok=True)
    (out / "synthesis").mkdir(parents=True, exist_ok=True)
    t_all = time.perf_counter()
    state: dict[str, Any] = {}
    stages: list[Stage] = []
    steps = (object_stage, synthesis_stage, validation_stage, sampling_stage, deployment_stage)
    for k, step in enumerate(steps, 1):
        t0 = time.perf_counter()
        stage = step(out, config, state, lambda line, k=k: say(f"[{k}/{len(steps)}] {line}"))
        stage.seconds = time.perf_counter() - t0
        say(f"[{k}/{len(steps)}] {stage.title}: done in {stage.seconds:.1f} s")
        stages.append(stage)
    seconds = time.perf_counter() - t_all
    result = DemoResult(out, config, stages, state["success"], seconds, state["numbers"])
    meta = {
        "version": __version__,
        "versions": versions(),
        "demo": config.to_dict(),
        "machine": machine(),
    }
    atomic_write_text(out / "config.json", json.dumps(meta, indent=1))
    atomic_write_text(out / "summary.json", json.dumps(result.summary(), indent=1))
    write_page(result)
    return result
