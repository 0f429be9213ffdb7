"""Partial views of a dataset's objects: what one depth camera sees, for training.

    build_partial_views("datasets/reference", "datasets/reference/partial_views",
                        PartialViewsConfig(views=2))          # resumable, chunk by chunk
    views = PartialViews.load("datasets/reference/partial_views", num_units)
    views.bps[u, v]   # (4096,) BPS of view v of unit u, in that view's reconstruction frame
    views.T[u, v]     # (4, 4) T_canon_view: the view's canonical frame in the unit's

Each object (of the splits in ``config.splits``) stands at the table's centre and is seen by
``views`` cameras of the evaluation's model (``perception.pipeline.SimulatedCamera``: 640×480,
the depth noise and edge dropout) from random poses around the table (azimuth U[0°, 360°),
elevation U[30°, 60°], distance U[0.5, 0.8] m, seeded per object). The pipeline segments and
reconstructs as it would in deployment; the object frame of a view is its reconstruction's
(bounding-box centre, table plane), so a pose sampled from that view's BPS is in the frame
the robot would plan it in. For each unit (object × push direction θ) a view gives the BPS
of the seen points in the view's direction-canonical frame and the transform between that
frame and the unit's canonical frame, so that a training pose can be moved into the view's
frame (``PartialViewDataset``). A view in which the pipeline finds no object is left out
(``valid`` false).

Chunks of ``chunk`` objects are written atomically to ``OUT/views_NNNNN.npz`` (BPS as
float16: the distances are below 0.5 m, stored to 0.1 mm) with ``OUT/config.json``; a
re-run skips the finished chunks.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from dexnoma.errors import ConfigError


@dataclass(frozen=True)
class PartialViewsConfig:
    """``views`` per object, the camera ranges, the ``seed``, the ``splits`` covered, the
    objects per ``chunk`` and the ``reconstruction`` that defines a view's frame."""

    views: int = 2
    distance: tuple[float, float] = (0.5, 0.8)
    elevation_deg: tuple[float, float] = (30.0, 60.0)
    seed: int = 0
    splits: tuple[str, ...] = ("train", "val")
    chunk: int = 50
    reconstruction: str = "hull"

    def validate(self) -> None:
        if self.views < 1 or self.chunk < 1:
            raise ConfigError("partial views: views and chunk must be at least 1")

    def to_dict(self) -> dict:
        return asdict(self)


def object_views(mesh, config: PartialViewsConfig, seed: int) -> list:
    """``[(cloud_view (4096, 3), T_obj_view (4, 4)) or None]``: each view's seen points (as
    the model is given them: 4,096, ``to_point_cloud``) in its reconstruction's frame and
    that frame in the object's (``mesh``, object frame)."""
    from dexnoma.objects.pointcloud import to_point_cloud
    from dexnoma.perception.pipeline import CameraPerception, SimulatedCamera
    from dexnoma.perception.render import CameraRig
    from dexnoma.perception.segment import PerceptionError
    from dexnoma.planning.world import ObjectPlacement

    rng = np.random.default_rng(seed)
    pipeline = CameraPerception(reconstruction=config.reconstruction)
    out = []
    for k in range(config.views):
        rig = CameraRig(
            distance=float(rng.uniform(*config.distance)),
            elevation_deg=float(rng.uniform(*config.elevation_deg)),
            azimuth_deg=float(rng.uniform(0.0, 360.0)),
        )
        camera = SimulatedCamera(rig=rig, pipeline=pipeline)
        try:
            seen = camera.perceive(mesh, ObjectPlacement(), seed=seed * 16 + k)
        except PerceptionError:
            out.append(None)
            continue
        cloud = to_point_cloud(seen.cloud_obj, 4096, seed=0)
        out.append((cloud, seen.T_world_obj))  # the object stands at the origin
    return out


def unit_view(cloud_view: np.ndarray, T_obj_view: np.ndarray, angle: float):
    """``(bps (4096,), T_canon_view (4, 4))`` of one view for the unit of direction
    ``angle``: the BPS of the seen points in the view's canonical frame (rotated by
    −angle, as ``sample_for_cloud`` does) and that frame in the unit's canonical frame."""
    from dexnoma.data.pipeline import rotate_about_z
    from dexnoma.generative.sampling import cloud_to_canonical
    from dexnoma.objects.bps import bps_encode

    bps = bps_encode(cloud_to_canonical(cloud_view, angle))
    return bps, rotate_about_z(-angle) @ T_obj_view @ rotate_about_z(angle)


def _ensure_objects(dataset: Path, paths: list[str]) -> None:
    """Write the recipe's procedural objects again where an unpacked dataset lacks them."""
    if all(Path(p).is_file() for p in paths):
        return
    from dexnoma.data.units import list_objects

    recipe = json.loads((dataset / "config.json").read_text())
    list_objects(recipe["objects"], dataset, seed=recipe["seed"])
    missing = [p for p in paths if not Path(p).is_file()]
    if missing:
        raise ConfigError(f"{missing[0]} (and {len(missing) - 1} more) not found; run from "
                          "the folder the dataset was generated in")  # fmt: skip


def _chunk_path(out: Path, k: int) -> Path:
    return out / f"views_{k:05d}.npz"


def build_partial_views(
    dataset,
    out,
    config: PartialViewsConfig | None = None,
    max_chunks: int | None = None,
    part: tuple[int, int] = (0, 1),
) -> dict:
    """Write the views of ``dataset``'s objects (module docstring); returns a summary.
    ``part (i, n)``: only the chunks ``k`` with ``k % n == i`` (n processes or machines
    share the work; every chunk is the same whichever makes it)."""
    i_part, n_parts = part
    if not 0 <= i_part < n_parts:
        raise ConfigError(f"--part {i_part}/{n_parts}: use I/N with 0 <= I < N")
    from dexnoma.atomic import atomic_savez, atomic_write_text
    from dexnoma.data.store import read_table
    from dexnoma.eval.config import hash_seed
    from dexnoma.objects.load import load_object

    config = PartialViewsConfig() if config is None else config
    config.validate()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cfg_path = out / "config.json"
    if cfg_path.is_file() and json.loads(cfg_path.read_text()) != json.loads(
        json.dumps(config.to_dict())
    ):
        raise ConfigError(f"{out} holds views made with other settings; use a new folder")
    atomic_write_text(cfg_path, json.dumps(config.to_dict(), indent=1))
    units = read_table(dataset, "units")
    rows = np.flatnonzero(np.isin(units["split"], config.splits) & (units["error"] == ""))
    # by object id (not path: the same views wherever the dataset and the meshes lie)
    keys = sorted({(str(units["object_id"][r]), str(units["path"][r]), float(units["scale"][r]))
                   for r in rows})  # fmt: skip
    _ensure_objects(Path(dataset), [k[1] for k in keys])
    chunks = [keys[i : i + config.chunk] for i in range(0, len(keys), config.chunk)]
    t0, made, failed = time.perf_counter(), 0, 0
    for k, chunk in enumerate(chunks):
        if k % n_parts != i_part or _chunk_path(out, k).is_file():
            continue
        if max_chunks is not None and made >= max_chunks:
            break
        unit_idx, view_idx, bps, T = [], [], [], []
        for object_id, path, scale in chunk:
            mesh, _ = load_object(path, scale=scale)
            views = object_views(mesh, config, hash_seed("partial", config.seed, object_id, scale))
            failed += sum(v is None for v in views)
            mine = rows[(units["path"][rows] == path) & (units["scale"][rows] == scale)]
            for r in mine:
                for v, view in enumerate(views):
                    if view is None:
                        continue
                    b, t = unit_view(*view, float(units["direction_angle"][r]))
                    unit_idx.append(r)
                    view_idx.append(v)
                    bps.append(b)
                    T.append(t)
        atomic_savez(
            _chunk_path(out, k),
            unit=np.asarray(unit_idx, np.int64),
            view=np.asarray(view_idx, np.int64),
            bps=np.asarray(bps, np.float32).reshape(-1, 4096).astype(np.float16),
            T=np.asarray(T, np.float64).reshape(-1, 4, 4),
        )
        made += 1
    done = sum(_chunk_path(out, k).is_file() for k in range(len(chunks)))
    return {"out": str(out), "chunks": done, "chunks_total": len(chunks),
            "objects": len(keys), "new_chunks": made, "failed_views": failed,
            "seconds": round(time.perf_counter() - t0, 1)}  # fmt: skip


@dataclass
class PartialViews:
    """The views of a dataset's units: ``bps (U, V, 4096)`` float32, ``T (U, V, 4, 4)``,
    ``valid (U, V)`` bool (no view made, or none found: false)."""

    bps: np.ndarray
    T: np.ndarray
    valid: np.ndarray

    @staticmethod
    def load(folder, num_units: int) -> PartialViews:
        folder = Path(folder)
        cfg_path = folder / "config.json"
        if not cfg_path.is_file():
            raise ConfigError(f"{folder}: no partial views; make them with `dexnoma dataset views`")
        views = int(json.loads(cfg_path.read_text())["views"])
        bps = np.zeros((num_units, views, 4096), np.float32)
        T = np.tile(np.eye(4), (num_units, views, 1, 1))
        valid = np.zeros((num_units, views), bool)
        for path in sorted(folder.glob("views_*.npz")):
            with np.load(path, allow_pickle=False) as z:
                u, v = z["unit"], z["view"]
                if len(u) and u.max() >= num_units:
                    raise ConfigError(f"{path}: made for another dataset (unit {u.max()})")
                bps[u, v] = z["bps"].astype(np.float32)
                T[u, v] = z["T"]
                valid[u, v] = True
        return PartialViews(bps, T, valid)


def poses_into_view(poses: np.ndarray, T_canon_view: np.ndarray) -> np.ndarray:
    """Poses ``(n, 25)`` in the unit's canonical frame → the view's canonical frame, with
    ``T_canon_view (n, 4, 4)`` (one per pose)."""
    R, p = T_canon_view[:, :3, :3], T_canon_view[:, :3, 3]
    out = np.array(poses, dtype=np.float64, copy=True)
    # p_view = R^T (p_canon − t)
    out[:, 0:3] = np.einsum("nji,nj->ni", R, out[:, 0:3] - p)
    out[:, 3:6] = np.einsum("nji,nj->ni", R, out[:, 3:6])
    out[:, 6:9] = np.einsum("nji,nj->ni", R, out[:, 6:9])
    return out
