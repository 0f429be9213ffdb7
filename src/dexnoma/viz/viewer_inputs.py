"""What ``dexnoma view`` can open: one loader per input kind, each giving a ``ViewData``.

Kinds: ``mesh`` (a mesh file, shown in the object frame),
``poses`` (a pose file from ``synthesize`` / ``sample`` / ``validate``, with the object it
names), ``shard`` (one dataset shard ``.npz``: its unit's object and poses, in the
direction-canonical frame), ``dataset`` (a dataset folder or its ``data.zarr``: one unit),
``push_result`` (a ``dexnoma push`` output folder: candidates, the executed pose, the
palm path, in the world frame).

The kinds accept disjoint paths. A new kind is one function decorated with
:func:`dexnoma.viz.viewer_kinds.input_kind`, in a module imported here.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from dexnoma.errors import MeshError
from dexnoma.viz import viewer_push  # noqa: F401  (registers the push_result kind)
from dexnoma.viz.viewer_kinds import (
    HINT,
    KINDS,
    ViewerInputError,
    ViewOptions,
    input_kind,
    load_view_object,
    mesh_path_for,
    npz_keys,
    per_pose_arrays,
    pose_mode,
)
from dexnoma.viz.viewer_scene import ViewData


def detect_kind(path: str | Path) -> str:
    """The name of the first kind whose ``detect`` accepts ``path``."""
    p = Path(path)
    if not p.exists():
        raise ViewerInputError(f"{p} does not exist; {HINT}")
    for kind in KINDS.values():
        if kind.detect(p):
            return kind.name
    raise ViewerInputError(f"cannot view {p}: not a known input kind; {HINT}")


def load_view(
    path: str | Path, *, object_path: str | None = None, unit: str | int | None = None
) -> ViewData:
    """Detect the kind of ``path`` and load it."""
    p = Path(path)
    kind = detect_kind(p)
    options = ViewOptions(object_path, None if unit is None else str(unit))
    if options.object_path is not None and not Path(options.object_path).is_file():
        raise MeshError(f"--object {options.object_path} does not exist; pass a mesh file")
    return KINDS[kind].load(p, options)


# ------------------------------------------------------------------------ the kinds


def _is_mesh(p: Path) -> bool:
    from dexnoma.objects.mesh import SUPPORTED_SUFFIXES

    return p.is_file() and p.suffix.lower() in SUPPORTED_SUFFIXES


@input_kind("mesh", _is_mesh)
def load_mesh_view(path: Path, options: ViewOptions) -> ViewData:
    """A mesh file, normalised to the object frame as the pipeline sees it."""
    if options.object_path is not None:
        raise ViewerInputError("--object applies to pose files and datasets, not to a mesh")
    mesh = load_view_object(str(path))
    return ViewData(
        kind="mesh",
        source=path,
        mesh=mesh,
        poses=np.zeros((0, 0)),
        info={
            "object": path.name,
            "extents (m)": ", ".join(f"{x:.3f}" for x in mesh.extents),
            "watertight": bool(mesh.is_watertight),
            "faces": len(mesh.faces),
        },
    )


@input_kind("poses", lambda p: {"poses", "meta"} <= npz_keys(p))
def load_pose_view(path: Path, options: ViewOptions) -> ViewData:
    """A pose file and the object it references (or ``--object``), normalised the way
    the writer normalised it (its config's scale and resting pose)."""
    from dexnoma.posefile import file_sha256, load_poses

    pf = load_poses(path)
    ref = pf.object or {}
    mesh_path = mesh_path_for(
        ref.get("path"),
        options,
        (path.parent / Path(ref.get("path", "")).name,),
        f"pose file {path}",
    )
    cfg = pf.config or {}
    scale = float(cfg.get("mesh_scale", cfg.get("scale", 1.0)) or 1.0)
    mesh = load_view_object(mesh_path, scale, pose_mode(cfg.get("object_pose", "auto")))
    info = {
        "poses": path.name,
        "object": Path(mesh_path).name,
        "task": pf.task,
        "hand": pf.hand,
        "frame": pf.frame,
    }
    if pf.frame != "object":
        info["note"] = f"{pf.frame}-frame poses; the object is drawn in its own frame"
    if (
        ref.get("sha256")
        and options.object_path is None
        and file_sha256(mesh_path) != ref["sha256"]
    ):
        info["warning"] = "the object file changed since the poses were written"
    direction = None
    if pf.direction is not None:
        direction = np.array([pf.direction[0], pf.direction[1], 0.0])
        info["direction"] = f"{pf.direction[0]:.3f}, {pf.direction[1]:.3f}"
    contact = pf.labels.get("contact_idx")
    return ViewData(
        kind="poses",
        source=path,
        mesh=mesh,
        poses=np.asarray(pf.poses, np.float64),
        hand=pf.hand,
        direction=direction,
        task=pf.task,
        frame=pf.frame,
        labels=per_pose_arrays(pf.labels, len(pf), skip=("contact_idx", "pose_canonical")),
        contact_idx=None if contact is None else np.asarray(contact),
        info=info,
    )


def _unit_view(
    kind: str, path: Path, options: ViewOptions, unit: dict, poses, labels, info, fallback_dirs
) -> ViewData:
    """One dataset unit in the direction-canonical frame (push = +x)."""
    from dexnoma.data.pipeline import rotate_about_z

    named = unit.get("path")
    name = Path(named).name if named else ""
    mesh_path = mesh_path_for(
        named, options, [d / name for d in fallback_dirs], f"unit {unit.get('unit_id', '')}"
    )
    mesh = load_view_object(mesh_path, float(unit.get("scale", 1.0)))
    angle = float(unit.get("direction_angle", 0.0))
    mesh.apply_transform(rotate_about_z(-angle))
    info = {
        "object": Path(mesh_path).name,
        "unit": unit.get("unit_id", ""),
        "frame": "direction-canonical (push = +x)",
        "direction (object frame)": f"{math.cos(angle):.3f}, {math.sin(angle):.3f}",
        **info,
    }
    return ViewData(
        kind=kind,
        source=path,
        mesh=mesh,
        poses=np.asarray(poses, np.float64) if len(poses) else np.zeros((0, 0)),
        hand=unit.get("hand", "allegro"),
        direction=np.array([1.0, 0.0, 0.0]),
        task=unit.get("task", "push"),
        frame="canonical",
        labels=labels,
        info=info,
    )


def _is_shard(p: Path) -> bool:
    keys = npz_keys(p)
    return "meta" in keys and any(k.startswith("a_") for k in keys)


@input_kind("shard", _is_shard)
def load_shard_view(path: Path, options: ViewOptions) -> ViewData:
    """One dataset shard (a finished work unit)."""
    from dexnoma.data.shards import read_shard

    shard = read_shard(path)
    if shard is None:
        raise ViewerInputError(
            f"{path} is not a readable dataset shard (partial, corrupt or another version); "
            "rerun `dexnoma generate` to redo it"
        )
    unit = dict(shard.meta.get("unit", {}), unit_id=shard.meta.get("unit_id", path.stem))
    poses = shard.arrays.get("pose", np.zeros((0, 0)))
    labels = per_pose_arrays(shard.arrays, len(poses), skip=("pose", "bps"))
    info = {"shard": path.name, "poses in unit": len(poses)}
    if shard.error:
        info["error"] = shard.error
    dataset = path.parent.parent
    return _unit_view(
        "shard", path, options, unit, poses, labels, info, [dataset / "objects", path.parent]
    )


def _store_root(p: Path) -> Path | None:
    from dexnoma.data.store import STORE_NAME

    if p.is_dir() and (p / STORE_NAME).is_dir():
        return p / STORE_NAME
    if p.is_dir() and p.suffix == ".zarr":
        return p
    return None


@input_kind("dataset", lambda p: _store_root(p) is not None)
def load_dataset_view(path: Path, options: ViewOptions) -> ViewData:
    """One unit of a consolidated dataset (``--unit``: row or unit id)."""
    from dexnoma.data.store import open_store

    store = _store_root(path)
    root = open_store(store)
    units = root["units"]
    ids = [str(u) for u in np.asarray(units["unit_id"][...])]
    counts = np.asarray(units["num_poses"][...])
    if not ids:
        raise ViewerInputError(f"{path} holds no units; generate some with `dexnoma generate`")
    if options.unit is None:
        with_poses = np.flatnonzero(counts > 0)
        row = int(with_poses[0]) if len(with_poses) else 0
    elif options.unit in ids:
        row = ids.index(options.unit)
    elif options.unit.isdigit() and int(options.unit) < len(ids):
        row = int(options.unit)
    else:
        raise ViewerInputError(
            f"--unit {options.unit}: the dataset has {len(ids)} units; pass a row "
            f"0..{len(ids) - 1} or a unit id such as {ids[0]}"
        )
    pg = root["poses"]
    rows = np.flatnonzero(np.asarray(pg["unit"][...]) == row)
    lo, hi = (int(rows[0]), int(rows[-1]) + 1) if len(rows) else (0, 0)
    columns = {
        name: np.asarray(pg[name][lo:hi]) for name in sorted(pg.array_keys()) if name != "unit"
    }
    poses = columns.pop("pose", np.zeros((0, 0)))
    config = dict(root.attrs.get("config", {}))
    unit = {
        "unit_id": ids[row],
        "path": str(units["path"][row]),
        "scale": float(units["scale"][row]),
        "direction_angle": float(units["direction_angle"][row]),
        "hand": config.get("hand", "allegro"),
        "task": config.get("task", "push"),
    }
    info = {
        "dataset": path.name,
        "unit row": f"{row} of {len(ids)}",
        "split": str(units["split"][row]),
        "poses in unit": int(hi - lo),
    }
    error = str(units["error"][row])
    if error:
        info["error"] = error
    return _unit_view(
        "dataset",
        path,
        options,
        unit,
        poses,
        per_pose_arrays(columns, hi - lo),
        info,
        [store.parent / "objects"],
    )


def describe(data: ViewData) -> dict:
    """A JSON-ready summary of a loaded input."""
    return {
        "kind": data.kind,
        "source": str(data.source),
        "num_poses": data.num_poses,
        "hand": data.hand,
        "task": data.task,
        "frame": data.frame,
        "direction": None if data.direction is None else [float(x) for x in data.direction],
        "info": json.loads(json.dumps(data.info, default=str)),
    }
