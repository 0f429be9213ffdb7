"""``dexnoma objects make`` and ``dexnoma objects inspect`` (wiring only)."""

from __future__ import annotations

import argparse
import sys
import time
from collections import Counter
from typing import Any

from dexnoma.cli import print_json


def register(subparsers: Any) -> None:
    """Add the ``objects`` command and its sub-commands."""
    from dexnoma.objects.families import FAMILY_NAMES

    parser = subparsers.add_parser("objects", help="procedural objects and mesh inspection")
    parser.set_defaults(func=lambda args: _help(parser))
    sub = parser.add_subparsers(dest="objects_command", metavar="SUBCOMMAND")

    make = sub.add_parser("make", help="write procedural objects (OBJ + manifest.json)")
    make.add_argument("--n", type=int, default=12, help="number of objects (default 12)")
    make.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    make.add_argument("--out", required=True, help="output folder")
    make.add_argument(
        "--families",
        nargs="+",
        choices=FAMILY_NAMES,
        default=list(FAMILY_NAMES),
        metavar="FAMILY",
        help=f"families to cycle through (default all: {' '.join(FAMILY_NAMES)})",
    )
    make.add_argument("--min-extent", type=float, default=0.03, help="metres (default 0.03)")
    make.add_argument("--max-extent", type=float, default=0.30, help="metres (default 0.30)")
    make.add_argument("--json", action="store_true", help="print one JSON summary line")
    make.set_defaults(func=_make)

    inspect = sub.add_parser("inspect", help="extents, watertight, volume, category, poses")
    inspect.add_argument("mesh", metavar="MESH", help="OBJ/STL/PLY/OFF/GLB file, in metres")
    inspect.add_argument(
        "--scale", type=float, default=1.0, help="multiply coordinates first (0.001: mm to m)"
    )
    inspect.add_argument(
        "--pose",
        default="stable",
        help="'stable' (most probable stable pose), 'keep' (input orientation), "
        "or a stable pose index",
    )
    inspect.add_argument(
        "--decompose", action="store_true", help="also run (cached) CoACD convex decomposition"
    )
    inspect.add_argument("--json", action="store_true", help="print one JSON summary line")
    inspect.set_defaults(func=_inspect)


def _help(parser: argparse.ArgumentParser) -> int:
    parser.print_help(sys.stderr)
    return 2


def _make(args: argparse.Namespace) -> int:
    from dexnoma.objects.make import ProceduralConfig, make_objects

    start = time.perf_counter()
    config = ProceduralConfig(
        n=args.n,
        seed=args.seed,
        families=tuple(dict.fromkeys(args.families)),
        min_extent=args.min_extent,
        max_extent=args.max_extent,
    )
    entries = make_objects(config, args.out)
    summary = {
        "out": str(args.out),
        "num_objects": len(entries),
        "families": dict(Counter(e["family"] for e in entries)),
        "categories": dict(Counter(e["category"] for e in entries)),
        "seconds": round(time.perf_counter() - start, 3),
    }
    if args.json:
        print_json(summary)
    else:
        cats = ", ".join(f"{k} {v}" for k, v in sorted(summary["categories"].items()))
        print(f"wrote {len(entries)} objects to {args.out} ({cats})")
    return 0


def _parse_pose(text: str) -> str | int:
    from dexnoma.errors import ConfigError

    if text in ("stable", "keep"):
        return text
    try:
        return int(text)
    except ValueError:
        raise ConfigError(
            f"--pose must be 'stable', 'keep' or a stable pose index, got {text!r}"
        ) from None


def _inspect(args: argparse.Namespace) -> int:
    from dexnoma.objects.report import inspect_file

    start = time.perf_counter()
    report = inspect_file(
        args.mesh, scale=args.scale, pose=_parse_pose(args.pose), decompose=args.decompose
    )
    if args.json:
        print_json(
            {"mesh": str(args.mesh), "scale": args.scale, "pose": args.pose}
            | report.to_dict()
            | {"seconds": round(time.perf_counter() - start, 3)}
        )
        return 0
    ex = " x ".join(f"{x:.4f}" for x in report.extents)
    lines = [
        f"mesh:          {args.mesh}" + (f" (scaled by {args.scale:g})" if args.scale != 1 else ""),
        f"extents:       {ex} m (object frame, pose {args.pose})",
        f"watertight:    {'yes' if report.watertight else 'no'}",
        f"volume:        {report.volume:.4e} m^3"
        + ("" if report.volume_method == "mesh" else " (convex hull: the mesh is open)"),
        f"faces:         {report.num_faces}",
        f"vertices:      {report.num_vertices}",
        f"components:    {report.num_components}"
        + (
            ""
            if report.num_components == 1
            else " (faces: "
            + ", ".join(str(c["num_faces"]) for c in report.components[:8])
            + (", ..." if report.num_components > 8 else "")
            + ")"
        ),
        f"category:      {report.category}",
        f"stable poses:  {report.num_stable_poses}",
    ]
    if report.repair is not None:
        r = report.repair
        fixes = [
            f"{r.merged_vertices} vertices merged" if r.merged_vertices else "",
            f"{r.removed_degenerate_faces} degenerate faces removed"
            if r.removed_degenerate_faces
            else "",
            f"{r.removed_duplicate_faces} duplicate faces removed"
            if r.removed_duplicate_faces
            else "",
            "holes filled" if r.holes_filled else "",
        ]
        lines.append(f"repairs:       {', '.join(f for f in fixes if f) or 'none'}")
    if report.num_convex_parts is not None:
        lines.append(f"convex parts:  {report.num_convex_parts}")
    print("\n".join(lines))
    return 0
