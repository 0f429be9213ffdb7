"""``dexnoma push``'s camera inputs: ``--cloud`` or ``--depth`` instead of a mesh.

    dexnoma push --cloud scene.ply --direction 1,0 --out run               # base frame
    dexnoma push --cloud cam.pcd --camera-pose T_base_cam.json ...          # camera frame
    dexnoma push --depth d.png --intrinsics K.json --camera-pose 0.1,0,0.6,qw,qx,qy,qz \\
        [--mask m.png] ...

Points are in the robot's base frame (``link0``; ``--frame world``: the table frame of
``docs/frames.md``), or in the camera's (OpenCV axes) when ``--camera-pose`` gives
``T_base_cam``. The perception pipeline (``dexnoma.perception.pipeline``) finds the table
and the object, reconstructs it and places it; the push then plans on the reconstruction
and samples from the seen points' BPS.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from dexnoma.errors import ConfigError


def add_arguments(p: Any) -> None:
    g = p.add_argument_group("camera input (instead of MESH)")
    g.add_argument("--cloud", default=None, help="point cloud (.ply, .pcd, .npz, .npy, .xyz)")
    g.add_argument("--depth", default=None, help="depth image: 16-bit PNG in mm or .npy in m")
    g.add_argument(
        "--intrinsics", default=None, help="--depth's camera: fx,fy,cx,cy (px) or a .json file"
    )
    g.add_argument(
        "--camera-pose",
        default=None,
        help="T_base_cam (OpenCV camera axes): x,y,z,qw,qx,qy,qz, 16 values, or .json/.npy",
    )
    g.add_argument("--mask", default=None, help="--depth's object pixels (PNG or .npy, non-zero)")
    g.add_argument(
        "--frame",
        default="base",
        choices=("base", "world"),
        help="the frame of the cloud or of --camera-pose: the arm's base (default) or the "
        "table's world frame",
    )
    g.add_argument(
        "--reconstruction",
        default="hull",
        choices=("hull", "columns"),
        help="how the unseen side is closed: the swept hull (default) or height-map columns",
    )


def wants_perception(args) -> bool:
    return args.cloud is not None or args.depth is not None


def check_inputs(args) -> None:
    """Exactly one of MESH, ``--cloud``, ``--depth``, and the options each needs."""
    given = [n for n in ("mesh", "cloud", "depth") if getattr(args, n) is not None]
    if len(given) != 1:
        raise ConfigError(
            "give one object: MESH, --cloud CLOUD or --depth DEPTH (got "
            f"{', '.join(given) or 'none'})"
        )
    if args.depth is not None and (args.intrinsics is None or args.camera_pose is None):
        raise ConfigError("--depth needs --intrinsics K and --camera-pose T_base_cam")
    if args.depth is None and (args.intrinsics is not None or args.mask is not None):
        raise ConfigError("--intrinsics and --mask go with --depth")
    if wants_perception(args) and (args.position is not None or args.yaw is not None):
        raise ConfigError("--position and --yaw come from the camera with --cloud or --depth")
    if wants_perception(args) and args.reality != "nominal":
        raise ConfigError(
            "--reality gap needs the true mesh to execute on; with --cloud or --depth the "
            "push executes on the reconstruction (--reality nominal)"
        )


def _cloud_file(path: str, scale: float) -> np.ndarray:
    from dexnoma.objects.pointcloud import read_point_cloud

    if Path(path).suffix.lower() == ".pcd":
        return read_pcd(path) * scale
    return read_point_cloud(path, scale=scale, drop_invalid=True)


def read_pcd(path: str) -> np.ndarray:
    """``(N, 3)`` x, y, z of an ASCII or binary (uncompressed) PCD file."""
    from dexnoma.perception.segment import PerceptionError

    raw = Path(path).read_bytes()
    header, kind, offset = {}, None, 0
    for line in raw.split(b"\n"):
        offset += len(line) + 1
        words = line.decode("ascii", "replace").strip().split()
        if not words or words[0].startswith("#"):
            continue
        header[words[0].upper()] = words[1:]
        if words[0].upper() == "DATA":
            kind = words[1].lower()
            break
    try:
        fields = header["FIELDS"]
        sizes = [int(v) for v in header["SIZE"]]
        types = header["TYPE"]
        counts = [int(v) for v in header.get("COUNT", ["1"] * len(fields))]
        points = int(header["POINTS"][0])
        idx = [fields.index(a) for a in "xyz"]
    except (KeyError, ValueError):
        raise PerceptionError(f"{path}: not a PCD file with x, y, z fields") from None
    if kind == "ascii":
        rows = np.loadtxt(raw[offset:].decode("ascii").splitlines(), ndmin=2)
        col = np.cumsum([0, *counts])[:-1]
        xyz = rows[:, [col[i] for i in idx]]
    elif kind == "binary":
        codes = {("F", 4): "<f4", ("F", 8): "<f8", ("I", 4): "<i4", ("U", 4): "<u4",
                 ("I", 2): "<i2", ("U", 2): "<u2", ("I", 1): "i1", ("U", 1): "u1"}  # fmt: skip
        try:
            dtype = np.dtype(
                [
                    (f, codes[(t, s)], (c,))
                    for f, s, t, c in zip(fields, sizes, types, counts, strict=True)
                ]  # fmt: skip
            )
        except (KeyError, ValueError):
            raise PerceptionError(f"{path}: PCD field types {types} {sizes} not readable") from None
        rec = np.frombuffer(raw, dtype=dtype, count=points, offset=offset)
        xyz = np.column_stack([rec[a][:, 0] for a in "xyz"]).astype(np.float64)
    else:
        raise PerceptionError(f"{path}: PCD data {kind!r} is not supported; save ascii or binary")
    return xyz[np.isfinite(xyz).all(axis=1)]


def perceive_from_args(args, arm_config) -> tuple:
    """``(Perceived, doc)``: the object from ``--cloud`` / ``--depth`` and what went in."""
    from dexnoma.perception.camera import parse_intrinsics, parse_pose
    from dexnoma.perception.depth_io import load_depth, load_mask
    from dexnoma.perception.pipeline import CameraPerception, perceive_depth, perceive_points

    config = CameraPerception(reconstruction=args.reconstruction)
    T_world_frame = arm_config.T_world_base() if args.frame == "base" else np.eye(4)
    T_cam = np.eye(4) if args.camera_pose is None else parse_pose(args.camera_pose)
    T_world_cam = T_world_frame @ T_cam
    doc = {"frame": args.frame, "T_world_cam": T_world_cam.tolist(), "config": config.to_dict()}
    if args.cloud is not None:
        points = _cloud_file(args.cloud, args.scale)
        points = points @ T_world_cam[:3, :3].T + T_world_cam[:3, 3]
        seen = perceive_points(points, config, seed=args.seed)
        doc["cloud"] = str(args.cloud)
    else:
        depth = load_depth(args.depth)
        K = parse_intrinsics(args.intrinsics, depth.shape)
        mask = None if args.mask is None else [load_mask(args.mask, depth.shape)]
        seen = perceive_depth([depth], K, [T_world_cam], mask, config, seed=args.seed)
        doc.update(depth=str(args.depth), intrinsics=K.to_dict(), mask=args.mask)
    doc["perceived"] = seen.summary()
    return seen, doc


def write_perception(out: Path, seen) -> None:
    """``reconstruction.obj`` (object frame) and ``seen_points.npz`` (object frame)."""
    seen.mesh.export(out / "reconstruction.obj")
    np.savez_compressed(out / "seen_points.npz", points=seen.cloud_obj.astype(np.float32))
