"""The demo's records: what it runs (``DemoConfig``), what each stage shows (``Stage``),
the run (``DemoResult``), and the small formatters the stages share."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from dexnoma.errors import ConfigError


@dataclass(frozen=True)
class DemoConfig:
    """What the demo runs; the defaults take about a minute on a 2-core laptop CPU.

    ``direction``: push direction X,Y in the world, which is also the object frame (the
    object stands at the workspace centre, unrotated; +x is away from the robot).
    """

    family: str = "cylinder"
    object_seed: int = 0
    extent: tuple[float, float] = (0.10, 0.14)
    direction: tuple[float, float] = (1.0, 0.0)
    synth_poses: int = 32
    synth_iters: int = 200
    num_samples: int = 200
    steps: int = 10
    seed: int = 0
    video: bool = True
    image_size: tuple[int, int] = (640, 480)
    workers: int | None = None

    @classmethod
    def quick(cls, **changes: Any) -> DemoConfig:
        """Tiny counts and no videos: the same stages in seconds (for tests)."""
        small = {"synth_poses": 4, "synth_iters": 10, "num_samples": 8, "video": False}
        return cls(**(small | {"image_size": (320, 240)} | changes))

    def validate(self) -> None:
        if min(self.synth_poses, self.num_samples, self.steps) < 1 or self.synth_iters < 0:
            raise ConfigError("synth_poses, num_samples and steps must be >= 1, iterations >= 0")
        if self.workers is not None and self.workers < 1:
            raise ConfigError(f"workers must be >= 1, got {self.workers}")

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class Stage:
    """One stage as the page shows it: ``facts`` (label → value), ``images`` and
    ``videos`` (file relative to the output folder, caption), ``notes`` (sentences)."""

    key: str
    title: str
    what: str
    seconds: float = 0.0
    facts: dict[str, Any] = field(default_factory=dict)
    images: list[tuple[str, str]] = field(default_factory=list)
    videos: list[tuple[str, str]] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


@dataclass
class DemoResult:
    """The stages as run, the outcome (``success``: the executed push's) and the numbers
    the summary reports; ``page`` is the written ``index.html``."""

    out: Path
    config: DemoConfig
    stages: list[Stage]
    success: bool
    seconds: float
    numbers: dict[str, Any]

    @property
    def page(self) -> Path:
        return self.out / "index.html"

    def summary(self) -> dict:
        return {
            "success": self.success,
            "seconds": round(self.seconds, 1),
            "out": str(self.out),
            "page": str(self.page),
            "stage_seconds": {s.key: round(s.seconds, 1) for s in self.stages},
            **self.numbers,
        }


Progress = Callable[[str], None]
VALIDATION_VIDEO = "synthesis/push/push.mp4"


def strip_image(path: Path, frames: list[np.ndarray]) -> None:
    """Frames side by side at half resolution, as one PNG."""
    import imageio.v3 as iio

    iio.imwrite(path, np.hstack([np.asarray(f)[::2, ::2] for f in frames]))


def reasons_text(counts: dict) -> str:
    if not counts:
        return "none"
    return ", ".join(
        f"{k.replace('_', ' ')} {v}" for k, v in sorted(counts.items(), key=lambda kv: -kv[1])
    )


def terms_text(terms: dict | None) -> str:
    if not terms:
        return "–"
    return ", ".join(f"{k} {v:.3g}" for k, v in terms.items() if isinstance(v, int | float))


def cm_text(x) -> str:
    return "–" if x is None else f"{100 * x:.1f} cm"
