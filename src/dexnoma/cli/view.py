"""``dexnoma view PATH [--object MESH] [--host 127.0.0.1] [--port 8080]``: interactive viewer."""

from __future__ import annotations

import sys
from typing import Any

from dexnoma.cli import print_json


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "view",
        help="interactive 3D viewer (browser) of objects, poses, datasets and push results",
    )
    p.add_argument(
        "path",
        metavar="PATH",
        help="mesh, pose file (.npz), dataset shard (.npz), dataset folder, or a push "
        "result folder from dexnoma push / demo (e.g. dexnoma-demo/push; a multi-step "
        "result: pick the push with --unit K)",
    )
    p.add_argument(
        "--object", default=None, help="object mesh (default: the one the pose file names)"
    )
    p.add_argument(
        "--unit",
        default=None,
        help="dataset unit: row or unit id (default: first); for a multi-step push result, "
        "the push K",
    )
    p.add_argument("--index", type=int, default=0, help="pose shown first (default 0)")
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=8080, help="port (default 8080; next free if busy)")
    p.add_argument(
        "--no-block",
        action="store_true",
        help="load, start the server, report and stop (a check that PATH can be viewed)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON summary line")
    p.set_defaults(func=run)


def run(args) -> int:
    import time

    from dexnoma.errors import ConfigError
    from dexnoma.viz.viewer import launch, stop_server, url
    from dexnoma.viz.viewer_inputs import describe

    if not 0 <= args.port <= 65535:
        raise ConfigError(f"--port must be 0..65535, got {args.port}")
    viewer = launch(
        args.path,
        object_path=args.object,
        unit=args.unit,
        index=args.index,
        host=args.host,
        port=args.port,
    )
    address = url(viewer.server)
    summary = describe(viewer.data) | {"url": address, "num_items": len(viewer.handles)}
    if args.host not in ("127.0.0.1", "localhost", "::1"):
        sys.stderr.write(f"view: serving on {args.host}: reachable from other machines\n")
    if args.json:
        print_json(summary)
    else:
        what = f"{viewer.data.kind} {viewer.data.source}"
        tail = "" if args.no_block else " (Ctrl-C to stop)"
        sys.stdout.write(f"viewer of {what} at {address}{tail}\n")
    sys.stdout.flush()
    try:
        while not args.no_block:
            time.sleep(1.0)
    except KeyboardInterrupt:
        pass
    finally:
        stop_server(viewer.server)
    return 0
