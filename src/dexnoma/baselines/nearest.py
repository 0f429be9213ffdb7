"""The nearest-neighbour baseline (paper §IV, appendix): retrieval instead of generation.

    attach_dataset(ctx, "datasets/ref4")                    # once per MethodContext
    poses = nn_candidates(ctx, u_obj, n=200, seed=0)         # (≤ n, 25), object frame

For the push direction ``u_obj`` the test object's surface cloud is rotated into the
direction-canonical frame (push = +x, as every dataset unit is stored) and encoded as a
BPS; the training unit (an object and a direction) with the closest BPS (Euclidean) among
those with at least one successful pose is the neighbour, and its successful poses are
rotated from its canonical frame into the test object's frame. With more than ``n`` poses a
seeded random subset of ``n`` is kept; with fewer, the next closest units add theirs until
the budget ``n`` is met (the same candidate budget as the model's samples). The job then
picks a random feasible one (paper: "we randomly sample hand poses among the feasible
planned actions").

An index can be written compactly (``export_index``: float16 BPS and poses, one ``.npz``)
and read back (``read_index_file``); an index shipped as ``resources/nn_index.npz`` beside
the shipped model is used when no dataset is given (``shipped_index``).
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from dexnoma.data.torch_dataset import RetrievalIndex, retrieval_index
from dexnoma.errors import ConfigError

_INDEX_KEY = "nn_index"
SHIPPED_INDEX = "nn_index.npz"
_INDEX_FORMAT = "dexnoma-nn-index-v1"


@dataclass
class Neighbour:
    """The retrieved unit: its row in the index, object id, distance and poses (object
    frame of the *test* object)."""

    row: int
    object_id: str
    direction_angle: float
    distance: float
    poses: np.ndarray
    units: int = 1


def load_index(path: str | os.PathLike, split: str = "train") -> RetrievalIndex:
    """The BPS table of ``split`` of a dataset, keeping the units with successful poses."""
    index = retrieval_index(path, split)
    keep = [i for i, p in enumerate(index.poses) if len(p) > 0]
    if not keep:
        raise ConfigError(
            f"--data {path}: the {split!r} split has no successful poses to retrieve; "
            "pass a dataset made by `dexnoma generate`"
        )
    return RetrievalIndex(
        index.object_id[keep],
        index.direction_angle[keep],
        index.bps[keep],
        [index.poses[i] for i in keep],
    )


def export_index(index: RetrievalIndex, path: str | os.PathLike) -> None:
    """Write ``index`` to one ``.npz`` (float16 BPS and poses; poses concatenated with a
    per-unit count), written atomically."""
    from dexnoma.atomic import atomic_path

    counts = np.array([len(p) for p in index.poses], dtype=np.int32)
    poses = np.concatenate([np.asarray(p, np.float32) for p in index.poses])
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        np.savez_compressed(
            f,
            format=np.array(_INDEX_FORMAT),
            object_id=np.array([str(v) for v in index.object_id], dtype="U"),
            direction_angle=np.asarray(index.direction_angle, np.float32),
            bps=np.asarray(index.bps, np.float16),
            poses=poses.astype(np.float16),
            counts=counts,
        )


def read_index_file(path: str | os.PathLike) -> RetrievalIndex:
    """The index written by :func:`export_index` (read without pickle), in float64."""
    try:
        with np.load(path, allow_pickle=False) as z:
            if str(z["format"]) != _INDEX_FORMAT:
                raise KeyError("format")
            counts = z["counts"]
            poses = np.split(z["poses"].astype(np.float64), np.cumsum(counts)[:-1])
            return RetrievalIndex(
                z["object_id"], z["direction_angle"].astype(np.float64),
                z["bps"].astype(np.float64), list(poses) if len(counts) else [],
            )  # fmt: skip
    except (OSError, KeyError, ValueError) as exc:
        raise ConfigError(f"{path} is not a dexnoma nn index ({exc}); re-export it") from None


def shipped_index() -> RetrievalIndex | None:
    """The index shipped in ``dexnoma/resources`` beside the model, or ``None``."""
    from importlib import resources

    path = resources.files("dexnoma").joinpath("resources", SHIPPED_INDEX)
    return read_index_file(path) if path.is_file() else None


def attach_dataset(ctx, data: str | os.PathLike | RetrievalIndex) -> RetrievalIndex:
    """Give ``ctx`` (a :class:`~dexnoma.baselines.methods.MethodContext`) the retrieval
    index of a dataset path (loaded here) or an index already loaded (shared by objects)."""
    if isinstance(data, RetrievalIndex):
        index = data
    elif str(data).endswith(".npz"):
        index = read_index_file(data)
    else:
        index = load_index(data)
    ctx.cache[_INDEX_KEY] = index
    return index


def context_index(ctx) -> RetrievalIndex:
    """The index attached to ``ctx`` (or loaded from a ``data_path`` attribute, or the
    shipped one), else a ``ConfigError`` that names ``--data``."""
    index = ctx.cache.get(_INDEX_KEY)
    if index is None:
        path = ctx.data_path
        if path is None:
            index = shipped_index()
            if index is None:
                raise ConfigError(
                    "method nn needs a dataset to retrieve from; pass --data DATASET "
                    "(a folder made by `dexnoma generate`)"
                )
            ctx.cache[_INDEX_KEY] = index
            return index
        index = attach_dataset(ctx, path)
    return index


def canonical_bps(cloud_obj: np.ndarray, u_obj) -> np.ndarray:
    """BPS ``(4096,)`` of an object-frame cloud in the canonical frame of ``u_obj``."""
    from dexnoma.generative.sampling import cloud_to_canonical, direction_angle
    from dexnoma.objects.bps import bps_encode

    return bps_encode(cloud_to_canonical(cloud_obj, direction_angle(u_obj)))


def nearest_neighbour(
    index: RetrievalIndex, cloud_obj: np.ndarray, u_obj, n: int, seed: int
) -> Neighbour:
    """Retrieve the closest unit of ``index`` for the cloud and direction (module doc);
    with fewer than ``n`` successful poses there, the next closest units fill the budget
    (``units`` counts how many were used)."""
    from dexnoma.generative.sampling import direction_angle, poses_to_object_frame

    query = canonical_bps(cloud_obj, u_obj)
    if query.shape != index.bps.shape[1:]:
        raise ConfigError(
            f"the dataset's BPS has {index.bps.shape[1]} values, this object's {query.shape[0]}; "
            "use a dataset made with the package's BPS basis"
        )
    dist = np.linalg.norm(index.bps - query[None], axis=1)
    order = np.argsort(dist, kind="stable")
    row = int(order[0])
    taken, count = [], 0
    for r in order:
        taken.append(np.asarray(index.poses[r], dtype=np.float64))
        count += len(taken[-1])
        if count >= n:
            break
    canon = np.concatenate(taken)
    if len(canon) > n:
        # all of the nearer units, a seeded subset of the last one (the nearest unit alone
        # when it has n poses or more)
        head = count - len(taken[-1])
        rng = np.random.default_rng(seed)
        last = np.sort(rng.choice(len(taken[-1]), size=n - head, replace=False))
        canon = canon[np.r_[np.arange(head), head + last]]
    poses = poses_to_object_frame(canon, direction_angle(u_obj)).astype(np.float64)
    return Neighbour(
        row=row,
        object_id=str(index.object_id[row]),
        direction_angle=float(index.direction_angle[row]),
        distance=float(dist[row]),
        poses=poses,
        units=len(taken),
    )


def nn_candidates(ctx, u_obj: np.ndarray, n: int, seed: int) -> np.ndarray:
    """The neighbour's successful poses ``(≤ n, 25)`` in the object frame."""
    found = nearest_neighbour(context_index(ctx), ctx.cloud(), u_obj, int(n), int(seed))
    ctx.cache["nn_last"] = found
    return found.poses
