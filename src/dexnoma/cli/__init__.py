"""The ``dexnoma`` command line: one module per command, wiring only.

Each command module exposes ``register(subparsers)`` which adds its sub-parser and sets
``func`` (a callable ``(args) -> int``) as the parser default.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from typing import Any

from dexnoma import __version__
from dexnoma.errors import DexnomaError

# how every --direction is written (dexnoma.types.PushDirection parses it)
DIRECTION_FORMAT = "X,Y or X,Y,0: a direction in the table plane (z = 0), normalised"

_COMMAND_MODULES = (
    "dexnoma.cli.objects",
    "dexnoma.cli.synthesize",
    "dexnoma.cli.validate",
    "dexnoma.cli.generate",
    "dexnoma.cli.train",
    "dexnoma.cli.sample",
    "dexnoma.cli.push",
    "dexnoma.cli.view",
    "dexnoma.cli.demo",
    "dexnoma.cli.eval",
)


def build_parser() -> argparse.ArgumentParser:
    import importlib

    parser = argparse.ArgumentParser(
        prog="dexnoma",
        description="Geometry-aware pre-contact hand poses for dexterous pushing, pulling "
        "and grasping.",
    )
    parser.add_argument("--version", action="version", version=f"dexnoma {__version__}")
    parser.add_argument(
        "--threads",
        type=int,
        default=None,
        metavar="N",
        help="torch threads (default: OMP_NUM_THREADS if set, else the cores not busy "
        "with other work: the cores less the 1-minute load average, at least 1)",
    )
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in _COMMAND_MODULES:
        importlib.import_module(name).register(subparsers)
    return parser


def print_json(summary: dict[str, Any]) -> None:
    """Print one machine-readable summary line on stdout (the ``--json`` contract)."""
    sys.stdout.write(json.dumps(summary, sort_keys=True) + "\n")


def main(argv: Sequence[str] | None = None) -> int:
    import os

    # Offscreen rendering without a display: EGL (Mesa's works without a GPU). Set before
    # the command modules import mujoco, which reads MUJOCO_GL once.
    if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
        os.environ["MUJOCO_GL"] = "egl"
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "func", None) is None:
        parser.print_help(sys.stderr)
        return 2
    try:
        from dexnoma.threads import configure_threads

        configure_threads(args.threads)
        return int(args.func(args) or 0)
    except DexnomaError as exc:
        sys.stderr.write(f"dexnoma: error: {exc}\n")
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
