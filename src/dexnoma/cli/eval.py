"""``dexnoma eval --objects DIR --methods dexnoma,nn,noranking,fixed,grasp-model --out REPORT``.

The paper's protocol (§IV, Table VI) on a folder of meshes or ``procedural:N[:SEED]``: K
directions × T noisy trials of a 20 cm push per object and method; resumable (re-run the
same command to continue). Runs under the reality gap by default (``--reality nominal``:
the world that plans judges). Writes the Table-VI-style table (``table.csv``),
``results.csv``, ``rates.csv``, ``paired.csv``, ``results.jsonl``, bar charts, ``report.md``
and ``report.html`` into REPORT
(``docs/eval.md``, "Protocol").
"""

from __future__ import annotations

import sys
from typing import Any

from dexnoma.cli import print_json
from dexnoma.eval.defaults import DEFAULT_METHODS


def register(subparsers: Any) -> None:
    p = subparsers.add_parser("eval", help="the paper's protocol: success tables and reports")
    p.add_argument(
        "--objects", required=True, help="folder of meshes, or procedural:N[:SEED] (built-in)"
    )
    p.add_argument(
        "--methods",
        default=",".join(DEFAULT_METHODS),
        help="comma-separated: dexnoma, dexnoma-eq3, dexnoma-robust, dexnoma-prob, dexnoma-raw, "
        "nn, "
        f"noranking, fixed, grasp, grasp-model (default: {','.join(DEFAULT_METHODS)})",
    )
    p.add_argument(
        "--reality",
        default="gap",
        choices=("gap", "wide", "nominal"),
        help="gap (default): trials execute in perturbed physics on the true mesh while "
        "planning and ranking see a perceived mesh; wide: the same with a physics gap wider "
        "than the rankers' prior; nominal: the world that plans judges",
    )
    p.add_argument(
        "--perception",
        default="mesh",
        choices=("mesh", "depth"),
        help="what planning sees under the gap: mesh (default: the perturbed closed mesh) or "
        "depth (a simulated RGB-D camera's view of the true object, reconstructed)",
    )
    p.add_argument(
        "--camera-views", type=int, default=1, help="--perception depth: cameras, 1 or 2 (1)"
    )
    p.add_argument(
        "--reconstruction",
        default="hull",
        choices=("hull", "columns"),
        help="--perception depth: how the unseen side is closed (hull)",
    )
    p.add_argument(
        "--rank",
        default="eq3+fail",
        choices=("eq3", "eq3+fail"),
        help="score of dexnoma and dexnoma-robust: eq3 (the paper's) or eq3+fail (default)",
    )
    p.add_argument(
        "--rank-worlds", type=int, default=4, help="sampled worlds of dexnoma-robust (4)"
    )
    p.add_argument("--prob-top-k", type=int, default=8, help="plans dexnoma-prob re-simulates (8)")
    p.add_argument(
        "--prob-worlds", type=int, default=16, help="sampled worlds of dexnoma-prob (16)"
    )
    p.add_argument("--trials", type=int, default=5, help="noisy trials per direction (5)")
    p.add_argument("--directions", type=int, default=3, help="directions per object (3)")
    p.add_argument("--n", type=int, default=200, help="candidate poses per cell (200)")
    p.add_argument(
        "--data",
        default=None,
        help="dataset (or exported index .npz) for nn (default: the index shipped with the model)",
    )
    p.add_argument(
        "--grasp-model",
        default=None,
        help="run folder or model file of the grasp-model baseline (default: shipped)",
    )
    p.add_argument("--model", default=None, help="run folder or model file (default: shipped)")
    p.add_argument("--steps", type=int, default=10, help="DDIM steps (10)")
    p.add_argument(
        "--no-clearance",
        action="store_true",
        help="use the model's samples as sampled, without the clearance step",
    )
    p.add_argument("--noise-xy", type=float, default=0.01, help="placement noise ± m (0.01)")
    p.add_argument("--noise-yaw", type=float, default=5.0, help="yaw noise ± degrees (5)")
    p.add_argument(
        "--position", default="0,0", help="nominal object position X,Y on the table (0,0)"
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--workers", type=int, default=None, help="rollout threads (default: all)")
    p.add_argument(
        "--backend",
        default="local",
        choices=("local", "ray"),
        help="local (this process, default) or ray (one task per object, one CPU each)",
    )
    p.add_argument(
        "--address",
        "--ray-address",
        dest="address",
        default=None,
        help="the Ray cluster to join (default: start a local Ray)",
    )
    p.add_argument(
        "--ray-workers",
        type=int,
        default=None,
        help="CPUs of the local Ray (default: all); ignored with --address",
    )
    p.add_argument("--no-frames", action="store_true", help="do not render frames")
    p.add_argument("--no-metrics", action="store_true", help="skip the survey metrics")
    p.add_argument(
        "--report-only",
        action="store_true",
        help="run nothing: rewrite the report from the finished cells in REPORT",
    )
    p.add_argument(
        "--recompute-corrupt",
        action="store_true",
        help="set corrupt lines of REPORT/results.jsonl aside and run their cells again",
    )
    p.add_argument(
        "--ceiling",
        action="store_true",
        help="also roll out every feasible dexnoma candidate in its cell's trial worlds, in "
        "hindsight: the oracle and the choices' ranks (an analysis, never a method row)",
    )
    p.add_argument("--out", required=True, help="report folder (re-run to resume)")
    p.add_argument("--json", action="store_true", help="print one JSON summary line")
    p.set_defaults(func=run)


def run(args) -> int:
    from dexnoma.errors import ConfigError
    from dexnoma.eval.protocol import NoiseConfig, ProtocolConfig, run_protocol
    from dexnoma.eval.report import write_report
    from dexnoma.perception.pipeline import CameraPerception, CameraRig, SimulatedCamera
    from dexnoma.ranking.robust import ProbRankConfig
    from dexnoma.sim.reality import RealityGap

    if args.backend != "ray" and (args.address or args.ray_workers):
        raise ConfigError("--address and --ray-workers need --backend ray")
    if args.ray_workers is not None and args.ray_workers < 1:
        raise ConfigError(f"--ray-workers {args.ray_workers}: use 1 or more")
    if args.report_only and args.recompute_corrupt:
        raise ConfigError("--recompute-corrupt re-runs cells and --report-only runs none; drop one")
    methods = tuple(m.strip() for m in args.methods.split(",") if m.strip())
    try:
        x, y = (float(v) for v in args.position.split(","))
    except ValueError:
        raise ConfigError(f"--position {args.position!r}: use X,Y in metres, like 0,0") from None
    if abs(x) > 0.3 or abs(y) > 0.3:
        raise ConfigError(f"--position {x},{y} is outside the ±0.3 × ±0.3 m workspace")
    config = ProtocolConfig(
        methods=methods,
        directions=args.directions,
        trials=args.trials,
        n=args.n,
        nominal=(x, y, 0.0),
        noise=NoiseConfig(xy=args.noise_xy, yaw_deg=args.noise_yaw),
        seed=args.seed,
        model=args.model,
        steps=args.steps,
        clearance=not args.no_clearance,
        data=args.data,
        grasp_model=args.grasp_model,
        workers=args.workers,
        frames=not args.no_frames,
        metrics=not args.no_metrics,
        reality=RealityGap.from_mode(args.reality),
        rank=args.rank,
        rank_worlds=args.rank_worlds,
        prob=ProbRankConfig(top_k=args.prob_top_k, worlds=args.prob_worlds),
        perception=args.perception,
        camera=SimulatedCamera(
            rig=CameraRig(views=args.camera_views),
            pipeline=CameraPerception(reconstruction=args.reconstruction),
        ),
    )
    result = run_protocol(
        args.objects,
        args.out,
        config,
        after_object=lambda r: write_report(r, args.out),
        compute=not args.report_only,
        recompute_corrupt=args.recompute_corrupt,
        backend=args.backend,
        address=args.address,
        ray_workers=args.ray_workers,
    )
    if args.ceiling and not args.report_only:
        from dexnoma.eval.ceiling import run_ceiling

        run_ceiling(args.objects, args.out, config, args.backend, args.address, args.ray_workers)
    paths, summary = write_report(result, args.out)
    if args.json:
        print_json(summary)
        return 0
    lines = [
        f"{summary['num_cells']} cells ({summary['new_cells']} new) in {args.out}, "
        f"reality {summary['reality']}"
    ]
    for m, rate in summary["success_rate"].items():
        kinds = ", ".join(f"{k} {_pct(v)}" for k, v in summary["success_rate_by_kind"][m].items())
        lo, hi = summary["success_rate_ci95"].get(m, (None, None))
        lines.append(
            f"  {m}: {_pct(rate)} [{_pct(lo)}, {_pct(hi)}] ({kinds}); "
            f"infeasible cells {summary['infeasible_cells'][m]}"
        )
    for d in summary["paired_differences"]:
        lo, hi = d["lo"], d["hi"]
        ci = "" if lo is None else f" [{100 * lo:+.0f}, {100 * hi:+.0f}]"
        lines.append(
            f"  {d['a']} - {d['b']}: {100 * d['difference']:+.0f} points{ci}, "
            f"McNemar p {d['mcnemar_p']:.3g} ({d['trials']} paired trials)"
        )
    c = summary.get("ceiling")
    if c:
        lines.append(
            f"  ceiling: oracle {_pct(c['oracle'])}, pool mean {_pct(c['pool_mean'])}, "
            f"{_pct(c['robust_candidates'])} of candidates succeed in >= 4 of 5 worlds "
            f"({c['cells']} cells)"
        )
    lines.append(f"report: {paths['html']}")
    sys.stdout.write("\n".join(lines) + "\n")
    return 0


def _pct(v) -> str:
    return "n/a" if v is None else f"{100 * v:.0f}%"
