"""``dexnoma generate`` and ``dexnoma dataset stats`` (wiring only)."""

from __future__ import annotations

import contextlib
import signal
import sys
import threading
from typing import Any

from dexnoma.cli import print_json


def register(subparsers: Any) -> None:
    p = subparsers.add_parser("generate", help="resumable dataset generation (local or Ray)")
    p.add_argument(
        "--objects",
        required=True,
        help="folder of meshes, or procedural:N[:SEED] for built-in objects; several "
        "joined by commas (object ids, the file stems, must then be unique)",
    )
    p.add_argument("--out", required=True, help="dataset folder (re-run to resume)")
    p.add_argument("--directions", type=int, default=8, help="directions per object (8)")
    p.add_argument("--scales", default="1", help="comma-separated object scales (1)")
    p.add_argument("--poses", type=int, default=64, help="optimised poses per unit (64)")
    p.add_argument(
        "--iters", type=int, default=200, help="optimiser steps per unit (200, by measurement)"
    )
    p.add_argument(
        "--schedule",
        choices=("table4", "compressed"),
        default="compressed",
        help="annealing: Table IV's decay compressed to --iters (default), or as written",
    )
    p.add_argument(
        "--weights",
        default="",
        help="energy weight overrides NAME=VALUE,... (e.g. dir=200,arm=100)",
    )
    p.add_argument(
        "--ff",
        choices=("hinge", "spread"),
        default="spread",
        help="E_ff: Get a Grip's unbounded spread (default), or a 2 cm hinge",
    )
    p.add_argument(
        "--task",
        choices=("push", "pull", "grasp"),
        default="push",
        help="push (default), pull, or grasp (no direction: use --directions 1)",
    )
    p.add_argument(
        "--protocol",
        choices=("dexnoma", "dexgraspbench"),
        default="dexnoma",
        help="grasp test of a grasp dataset (docs/sim.md)",
    )
    p.add_argument("--no-augment", action="store_true", help="skip Halton augmentation")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--backend", default="local", help="local (process pool) or ray")
    p.add_argument("--workers", type=int, default=None, help="parallel units (all cores)")
    p.add_argument("--ray-address", default=None, help="an existing Ray cluster")
    p.add_argument(
        "--packs",
        default=None,
        metavar="PACKS",
        help="packs folder: its units count as finished; new units are packed into it",
    )
    p.add_argument("--json", action="store_true", help="print one JSON summary line")
    p.set_defaults(func=_generate)

    d = subparsers.add_parser("dataset", help="dataset tools")
    d.set_defaults(func=lambda args: (d.print_help(sys.stderr), 2)[1])
    sub = d.add_subparsers(dest="dataset_command", metavar="SUBCOMMAND")
    s = sub.add_parser("stats", help="joint histograms, per-object counts, success rates")
    s.add_argument("dataset", metavar="DATASET")
    s.add_argument("--out", required=True, help="folder for PNG plots and stats.json")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=_stats)
    k = sub.add_parser("pack", help="finished shards into compact, checksummed packs (git)")
    k.add_argument("dataset", metavar="DATASET")
    k.add_argument("--into", required=True, metavar="PACKS", help="packs folder")
    k.add_argument("--max-units", type=int, default=None, help="pack at most N units")
    k.add_argument("--json", action="store_true")
    k.set_defaults(func=_pack)
    r = sub.add_parser("relabel", help="robust labels (p_success over M worlds) for packs")
    r.add_argument("packs", metavar="PACKS", help="the dataset's packs folder")
    r.add_argument("--out", required=True, metavar="DIR", help="labels folder (re-run to resume)")
    r.add_argument("--worlds", type=int, default=8, help="worlds per pose (8)")
    r.add_argument("--worlds-seed", type=int, default=0, help="seed of the worlds (0)")
    r.add_argument("--max-units", type=int, default=None, help="label at most N new units")
    r.add_argument("--workers", type=int, default=1, help="simulation threads (1)")
    r.add_argument("--json", action="store_true")
    r.set_defaults(func=_relabel)
    w = sub.add_parser("views", help="partial depth-camera views of a dataset's objects")
    w.add_argument("dataset", metavar="DATASET")
    w.add_argument("--out", required=True, metavar="DIR", help="views folder (re-run to resume)")
    w.add_argument("--views", type=int, default=2, help="camera views per object (2)")
    w.add_argument("--seed", type=int, default=0)
    w.add_argument("--splits", default="train,val", help="splits covered (train,val)")
    w.add_argument("--max-chunks", type=int, default=None, help="write at most N chunks")
    w.add_argument("--part", default="0/1", help="I/N: this process's share of the chunks")
    w.add_argument("--json", action="store_true")
    w.set_defaults(func=_views)
    u = sub.add_parser("unpack", help="a dataset (config.json, data.zarr) from packs")
    u.add_argument("packs", metavar="PACKS")
    u.add_argument("--out", required=True, metavar="DATASET", help="dataset folder")
    u.add_argument("--partial", action="store_true", help="accept an unfinished campaign")
    u.add_argument("--json", action="store_true")
    u.set_defaults(func=_unpack)


def _generate(args) -> int:
    from dexnoma.data.pipeline import GenerateConfig
    from dexnoma.data.runner import generate
    from dexnoma.errors import ConfigError

    try:
        scales = tuple(float(x) for x in args.scales.split(","))
    except ValueError:
        raise ConfigError(f"--scales {args.scales!r}: use comma-separated numbers") from None
    if args.poses < 1 or args.iters < 0:
        raise ConfigError("--poses must be >= 1 and --iters >= 0")
    config = GenerateConfig(
        directions=args.directions,
        scales=scales,
        seed=args.seed,
        poses_per_unit=args.poses,
        iterations=args.iters,
        schedule=args.schedule,
        weights=_weights(args.weights),
        ff_form=args.ff,
        augment=not args.no_augment,
        task=args.task,
        validate={"grasp_protocol": args.protocol} if args.protocol != "dexnoma" else {},
    )
    if args.protocol != "dexnoma" and args.task != "grasp":
        raise ConfigError("--protocol applies to --task grasp; drop it for push and pull")
    kwargs = dict(backend=args.backend, workers=args.workers, ray_address=args.ray_address)
    try:
        with _sigterm_interrupts():
            if args.packs:
                from dexnoma.data.packs import generate_packed

                summary = generate_packed(args.objects, args.out, config, args.packs, **kwargs)
            else:
                summary = generate(args.objects, args.out, config, **kwargs)
    except KeyboardInterrupt:
        sys.stderr.write(
            "\ngenerate: interrupted; the finished units are on disk: run the same command "
            "to resume\n"
        )
        return 130
    text = (
        f"{summary['num_poses']} successful poses from {summary['num_units']} "
        f"units in {summary['out']} ({summary['seconds']:.0f} s)"
    )
    return _emit(args, summary, text)


@contextlib.contextmanager
def _sigterm_interrupts():
    """SIGTERM (``kill``, a scheduler's stop) raises ``KeyboardInterrupt`` like Ctrl-C, so
    the worker pool is terminated on the way out instead of running on orphaned."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def interrupt(signum, frame):
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _weights(text: str) -> dict:
    """``"dir=200,arm=100"`` → ``{"dir": 200.0, "arm": 100.0}``."""
    from dexnoma.errors import ConfigError

    out = {}
    for item in filter(None, (x.strip() for x in text.split(","))):
        name, _, value = item.partition("=")
        try:
            out[name.strip()] = float(value)
        except ValueError:
            raise ConfigError(
                f"--weights {text!r}: use NAME=VALUE pairs joined by commas, e.g. dir=200,arm=100"
            ) from None
    return out


def _stats(args) -> int:
    from dexnoma.data.stats import dataset_stats

    summary = dataset_stats(args.dataset, args.out)
    n_poses, n_objects = summary["num_poses"], summary["num_objects"]
    text = f"{n_poses} poses over {n_objects} objects; plots in {args.out}"
    return _emit(args, summary, text)


def _pack(args) -> int:
    from dexnoma.data.packs import pack_units, read_manifest

    new = pack_units(args.dataset, args.into, max_units=args.max_units)
    totals = read_manifest(args.into)["totals"]
    summary = {"packs": args.into, "new": [p.name for p in new], **totals}
    return _emit(
        args,
        summary,
        f"{len(new)} new pack(s); {args.into} holds {totals['units']} units, "
        f"{totals['successful_poses']} successful poses, {totals['bytes'] / 1e6:.1f} MB",
    )


def _views(args) -> int:
    from dexnoma.data.partial_views import PartialViewsConfig, build_partial_views
    from dexnoma.errors import ConfigError

    config = PartialViewsConfig(
        views=args.views, seed=args.seed, splits=tuple(args.splits.split(","))
    )
    try:
        part = tuple(int(v) for v in args.part.split("/"))
    except ValueError:
        part = ()
    if len(part) != 2:
        raise ConfigError(f"--part {args.part!r}: use I/N, like 0/2")
    summary = build_partial_views(
        args.dataset, args.out, config, max_chunks=args.max_chunks, part=part
    )
    if args.json:
        print_json(summary)
    else:
        sys.stdout.write(
            f"views: {summary['chunks']}/{summary['chunks_total']} chunks of "
            f"{summary['objects']} objects in {summary['out']} ({summary['seconds']} s)\n"
        )
    return 0


def _relabel(args) -> int:
    from dexnoma.data.relabel import relabel
    from dexnoma.errors import ConfigError
    from dexnoma.sim.robust_labels import WorldsConfig

    if args.max_units is not None and args.max_units < 1:
        raise ConfigError(f"--max-units {args.max_units}: use 1 or more")

    def progress(totals: dict, seconds: float) -> None:
        sys.stderr.write(f"relabel: {totals['units']} units, {totals['poses']} poses "
                         f"({seconds:.0f} s)\n")  # fmt: skip

    worlds = WorldsConfig(worlds=args.worlds, seed=args.worlds_seed)
    summary = relabel(args.packs, args.out, worlds, max_units=args.max_units,
                      workers=args.workers, progress=progress)  # fmt: skip
    text = (
        f"{summary['new_units']} new units; {args.out} holds {summary['units']} units, "
        f"{summary['poses']} poses ({summary['robust']} succeed in at least half the worlds); "
        f"{summary['remaining_units']} units to go"
    )
    return _emit(args, summary, text)


def _unpack(args) -> int:
    from dexnoma.data.packs import unpack

    s = unpack(args.packs, args.out, partial=args.partial)
    text = f"{s['num_poses']} successful poses from {s['num_units']} units in {s['store']}"
    return _emit(args, s, text)


def _emit(args, summary: dict, text: str) -> int:
    """The summary as one JSON line with ``--json``, else ``text``."""
    if args.json:
        print_json(summary)
    else:
        sys.stdout.write(text + "\n")
    return 0
