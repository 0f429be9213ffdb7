"""Convex decomposition for MuJoCo collision with CoACD, cached on disk.

MuJoCo collides convex hulls only, so a non-convex object is represented by a set of
convex parts. :func:`convex_decomposition` runs CoACD (``coacd.run_coacd``) once per
(mesh, parameters) and caches the parts in ``$DEXNOMA_CACHE_DIR/coacd`` (default
``~/.cache/dexnoma/coacd``) as ``<sha256>.npz`` (read with ``allow_pickle=False``),
written atomically (temporary file, then rename). Where ``fcntl`` exists (POSIX), a
per-key lock file (``<sha256>.lock``, left in place) makes processes that need the same
new mesh at once run CoACD once: the others wait and read the cache. The key hashes the
mesh's vertices and faces, the CoACD parameters and the CoACD version. A convex mesh
short-circuits to its hull (one part) without CoACD.

The default :class:`CoacdConfig` is modest: a concavity threshold of 0.1 and at most 12
parts, with reduced sampling and search (``resolution`` 1000, ``preprocess_resolution`` 30,
MCTS 12 nodes x 60 iterations, depth 2). On two cores an L-shape takes ~0.1 s, a KIT scan
0.1-2 s, a thin-walled ContactDB cup ~7 s. For higher fidelity lower ``threshold``
(CoACD's default is 0.05) and raise the search parameters.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import trimesh

from dexnoma.atomic import atomic_savez
from dexnoma.errors import ConfigError

_CACHE_FORMAT = "dexnoma-coacd-v1"
# A watertight mesh within this fraction of its hull's volume is treated as convex.
_CONVEX_TOLERANCE = 1e-5


@dataclass(frozen=True)
class CoacdConfig:
    """Parameters passed to ``coacd.run_coacd`` (same names and meanings)."""

    threshold: float = 0.1
    max_convex_hull: int = 12
    preprocess_mode: str = "auto"
    preprocess_resolution: int = 30
    resolution: int = 1000
    mcts_nodes: int = 12
    mcts_iterations: int = 60
    mcts_max_depth: int = 2
    merge: bool = True
    max_ch_vertex: int = 128
    seed: int = 0

    def __post_init__(self) -> None:
        if not 0.01 <= self.threshold <= 1.0:
            raise ConfigError(f"CoACD threshold must be in [0.01, 1], got {self.threshold}")
        if self.max_convex_hull != -1 and self.max_convex_hull < 1:
            raise ConfigError(
                f"max_convex_hull must be >= 1 (or -1: no limit), got {self.max_convex_hull}"
            )
        if self.preprocess_mode not in ("auto", "on", "off"):
            raise ConfigError(
                f"preprocess_mode must be 'auto', 'on' or 'off', got {self.preprocess_mode!r}"
            )
        for name in ("preprocess_resolution", "resolution", "mcts_nodes", "mcts_iterations"):
            if getattr(self, name) < 1:
                raise ConfigError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.mcts_max_depth < 1 or self.max_ch_vertex < 4:
            raise ConfigError("mcts_max_depth must be >= 1 and max_ch_vertex >= 4")


@dataclass(frozen=True)
class Decomposition:
    """Convex parts of a mesh (in the mesh's frame) and where they came from."""

    parts: tuple[trimesh.Trimesh, ...]
    from_cache: bool
    convex: bool
    cache_path: Path | None


def default_cache_dir() -> Path:
    """``$DEXNOMA_CACHE_DIR/coacd``, else ``~/.cache/dexnoma/coacd`` (read at call time)."""
    root = os.environ.get("DEXNOMA_CACHE_DIR")
    base = Path(root) if root else Path.home() / ".cache" / "dexnoma"
    return base / "coacd"


def _coacd_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("coacd")
    except PackageNotFoundError:  # pragma: no cover - coacd is a dependency
        return "unknown"


def cache_key(mesh: trimesh.Trimesh, config: CoacdConfig) -> str:
    """SHA-256 over the mesh's vertices and faces, the parameters and the CoACD version."""
    h = hashlib.sha256()
    h.update(_CACHE_FORMAT.encode())
    h.update(_coacd_version().encode())
    h.update(json.dumps(asdict(config), sort_keys=True).encode())
    h.update(np.ascontiguousarray(mesh.vertices, dtype="<f8").tobytes())
    h.update(np.ascontiguousarray(mesh.faces, dtype="<i8").tobytes())
    return h.hexdigest()


def is_convex(mesh: trimesh.Trimesh) -> bool:
    """A watertight mesh whose volume equals its convex hull's (to 1e-5 relative)."""
    if not mesh.is_watertight:
        return False
    hull = mesh.convex_hull.volume
    return hull > 0 and (hull - abs(mesh.volume)) <= _CONVEX_TOLERANCE * hull


def _run_coacd(mesh: trimesh.Trimesh, config: CoacdConfig) -> list[tuple[np.ndarray, np.ndarray]]:
    """CoACD in a child process (``coacd_process``: a native abort fails this mesh only);
    if it dies with preprocessing ``auto``, once more with the manifold preprocessing on."""
    from dexnoma.errors import MeshError
    from dexnoma.objects.coacd_process import run_isolated

    v, f = np.asarray(mesh.vertices), np.asarray(mesh.faces)
    try:
        return run_isolated(v, f, asdict(config))
    except MeshError:
        if config.preprocess_mode != "auto":
            raise
        return run_isolated(v, f, {**asdict(config), "preprocess_mode": "on"})


def _save_parts(path: Path, key: str, parts: list[tuple[np.ndarray, np.ndarray]]) -> None:
    arrays: dict[str, np.ndarray] = {
        "format": np.array(_CACHE_FORMAT),
        "key": np.array(key),
        "num_parts": np.array(len(parts), dtype=np.int64),
    }
    for i, (v, f) in enumerate(parts):
        arrays[f"vertices_{i}"] = v
        arrays[f"faces_{i}"] = f
    atomic_savez(path, **arrays)


def _load_parts(path: Path, key: str) -> list[tuple[np.ndarray, np.ndarray]] | None:
    """The cached parts, or ``None`` when the file is absent, corrupt or for another key."""
    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as data:
            if str(data["format"]) != _CACHE_FORMAT or str(data["key"]) != key:
                return None
            n = int(data["num_parts"])
            return [(data[f"vertices_{i}"], data[f"faces_{i}"]) for i in range(n)]
    except Exception:  # a truncated or foreign file: recompute and overwrite
        return None


@contextmanager
def key_lock(cache_path: Path) -> Iterator[None]:
    """Hold an exclusive ``flock`` on ``cache_path`` with suffix ``.lock`` (a no-op
    without ``fcntl``)."""
    try:
        import fcntl
    except ImportError:  # Windows: no cross-process lock, at worst CoACD runs twice
        yield
        return
    cache_path.parent.mkdir(parents=True, exist_ok=True)
    with open(cache_path.with_suffix(".lock"), "a") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def _decompose_once(path: Path, key: str, mesh: trimesh.Trimesh, config: CoacdConfig):
    """Under the key's lock: the parts another process cached meanwhile (``from_cache``
    True), else CoACD's, cached. Returns ``(raw parts, from_cache)``."""
    with key_lock(path):
        raw = _load_parts(path, key)
        if raw is not None:
            return raw, True
        raw = _run_coacd(mesh, config)
        _save_parts(path, key, raw)
        return raw, False


def convex_decomposition(
    mesh: trimesh.Trimesh,
    config: CoacdConfig | None = None,
    *,
    cache_dir: str | Path | None = None,
    use_cache: bool = True,
) -> Decomposition:
    """Convex parts of ``mesh`` for collision; cached by :func:`cache_key`.

    Returns a :class:`Decomposition`; each part is a closed convex ``Trimesh`` in the
    mesh's frame.
    """
    config = CoacdConfig() if config is None else config
    if is_convex(mesh):
        return Decomposition(
            parts=(mesh.convex_hull,), from_cache=False, convex=True, cache_path=None
        )
    key = cache_key(mesh, config)
    path = (Path(cache_dir) if cache_dir is not None else default_cache_dir()) / f"{key}.npz"
    raw = _load_parts(path, key) if use_cache else None
    from_cache = raw is not None
    if raw is None and not use_cache:
        raw = _run_coacd(mesh, config)
    elif raw is None:
        raw, from_cache = _decompose_once(path, key, mesh, config)
    parts = tuple(trimesh.Trimesh(v, f, process=True).convex_hull for v, f in raw)
    return Decomposition(
        parts=parts, from_cache=from_cache, convex=False, cache_path=path if use_cache else None
    )
