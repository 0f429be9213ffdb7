"""CoACD convex decomposition and its on-disk cache (dexnoma.objects.decompose)."""

from __future__ import annotations

import csv
import os
from pathlib import Path

import numpy as np
import pytest
import trimesh

from dexnoma.errors import ConfigError
from dexnoma.objects import decompose as decompose_module
from dexnoma.objects import shapes
from dexnoma.objects.decompose import (
    CoacdConfig,
    cache_key,
    convex_decomposition,
    default_cache_dir,
    is_convex,
)
from dexnoma.objects.mesh import load_mesh
from dexnoma.objects.normalize import normalize_mesh
from dexnoma.objects.procedural import make_object


@pytest.fixture(scope="module")
def l_shape() -> trimesh.Trimesh:
    """Two 10 x 2 x 2 cm bars joined at a corner."""
    a = shapes.box((0.1, 0.02, 0.02))
    a.apply_translation([0.05, 0.01, 0.01])
    b = shapes.box((0.02, 0.1, 0.02))
    b.apply_translation([0.01, 0.05, 0.01])
    return shapes.union([a, b])


def _union_volume(parts: tuple[trimesh.Trimesh, ...]) -> float:
    return float(trimesh.boolean.union(list(parts), engine="manifold").volume)


def test_convex_mesh_short_circuits_to_its_hull(tmp_path: Path) -> None:
    box = trimesh.creation.box(extents=(0.1, 0.05, 0.03))
    result = convex_decomposition(box, cache_dir=tmp_path)
    assert result.convex and len(result.parts) == 1
    assert result.parts[0].volume == pytest.approx(box.volume)
    assert not list(tmp_path.iterdir())  # nothing cached, CoACD not run


def test_is_convex() -> None:
    assert is_convex(trimesh.creation.icosphere(subdivisions=2, radius=0.05))
    assert not is_convex(make_object("t_shape", np.random.default_rng(1)))


def test_l_shape_gives_parts_that_cover_it(l_shape: trimesh.Trimesh, tmp_path: Path) -> None:
    result = convex_decomposition(l_shape, cache_dir=tmp_path)
    assert not result.convex and len(result.parts) >= 2
    assert len(result.parts) <= CoacdConfig().max_convex_hull
    for part in result.parts:
        assert part.is_watertight and is_convex(part)
    covered = _union_volume(result.parts)
    assert covered >= 0.97 * l_shape.volume
    assert covered <= 1.3 * l_shape.volume  # a tight cover, not the hull of the L
    assert l_shape.convex_hull.volume > 1.5 * l_shape.volume


def test_cache_hit_returns_identical_parts_without_rerunning(
    l_shape: trimesh.Trimesh, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    first = convex_decomposition(l_shape, cache_dir=tmp_path)
    assert not first.from_cache
    assert first.cache_path is not None and first.cache_path.is_file()
    assert first.cache_path.parent == tmp_path
    lock = first.cache_path.with_suffix(".lock").name
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == sorted([first.cache_path.name, lock])  # no temp left
    stamp = first.cache_path.stat().st_mtime_ns

    def no_coacd(*args: object, **kwargs: object) -> None:
        raise AssertionError("CoACD ran although the result was cached")

    monkeypatch.setattr(decompose_module, "_run_coacd", no_coacd)
    second = convex_decomposition(l_shape.copy(), cache_dir=tmp_path)
    assert second.from_cache
    assert second.cache_path.stat().st_mtime_ns == stamp
    assert len(second.parts) == len(first.parts)
    for a, b in zip(first.parts, second.parts, strict=True):
        np.testing.assert_array_equal(a.vertices, b.vertices)
        np.testing.assert_array_equal(a.faces, b.faces)
    with np.load(first.cache_path, allow_pickle=False) as data:
        assert int(data["num_parts"]) == len(first.parts)


def test_key_depends_on_mesh_and_parameters(l_shape: trimesh.Trimesh) -> None:
    base = cache_key(l_shape, CoacdConfig())
    assert base == cache_key(l_shape.copy(), CoacdConfig())
    assert base != cache_key(l_shape, CoacdConfig(threshold=0.05))
    moved = l_shape.copy()
    moved.apply_translation([0.001, 0.0, 0.0])
    assert base != cache_key(moved, CoacdConfig())


def test_corrupt_cache_file_is_recomputed(l_shape: trimesh.Trimesh, tmp_path: Path) -> None:
    path = tmp_path / f"{cache_key(l_shape, CoacdConfig())}.npz"
    path.write_bytes(b"not an npz")
    result = convex_decomposition(l_shape, cache_dir=tmp_path)
    assert not result.from_cache and len(result.parts) >= 2
    assert convex_decomposition(l_shape, cache_dir=tmp_path).from_cache


def test_use_cache_false_writes_nothing(l_shape: trimesh.Trimesh, tmp_path: Path) -> None:
    result = convex_decomposition(l_shape, cache_dir=tmp_path, use_cache=False)
    assert result.cache_path is None and len(result.parts) >= 2
    assert not list(tmp_path.iterdir())


def test_default_cache_dir_follows_the_environment(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("DEXNOMA_CACHE_DIR", str(tmp_path))
    assert default_cache_dir() == tmp_path / "coacd"
    monkeypatch.delenv("DEXNOMA_CACHE_DIR")
    assert default_cache_dir() == Path.home() / ".cache" / "dexnoma" / "coacd"


def test_config_validation() -> None:
    with pytest.raises(ConfigError, match="threshold"):
        CoacdConfig(threshold=0.0)
    with pytest.raises(ConfigError, match="max_convex_hull"):
        CoacdConfig(max_convex_hull=0)
    with pytest.raises(ConfigError, match="preprocess_mode"):
        CoacdConfig(preprocess_mode="sometimes")


def test_real_scans_decompose(shared_objects: Path, tmp_path: Path) -> None:
    with open(shared_objects / "MANIFEST.csv", newline="") as fh:
        rows = {r["name"]: r for r in csv.DictReader(fh)}
    for name in ("kit_Amicelli", "contactdb_knife"):
        if name not in rows:
            pytest.skip(f"{name} not in the shared objects")
        mesh = normalize_mesh(load_mesh(shared_objects / rows[name]["file"])).mesh
        result = convex_decomposition(mesh, cache_dir=tmp_path)
        assert 1 <= len(result.parts) <= CoacdConfig().max_convex_hull
        assert _union_volume(result.parts) >= 0.95 * mesh.volume
        lo, hi = mesh.bounds
        pad = 0.05 * float(np.max(mesh.extents))
        for part in result.parts:
            assert np.all(part.bounds[0] >= lo - pad) and np.all(part.bounds[1] <= hi + pad)
    assert len(os.listdir(tmp_path)) >= 1


def test_a_native_coacd_abort_fails_the_mesh_not_the_process(shared_objects: Path) -> None:
    """pybullet random shape 000 makes CoACD 1.0 call std::terminate with preprocessing
    "auto"; the child dies, the caller gets a MeshError, the retry with the manifold
    preprocessing on decomposes it."""
    from dataclasses import asdict

    from dexnoma.errors import MeshError
    from dexnoma.objects.coacd_process import run_isolated
    from dexnoma.objects.load import load_object

    mesh, _ = load_object(shared_objects / "pybullet_random" / "000.obj")
    try:
        run_isolated(mesh.vertices, mesh.faces, asdict(CoacdConfig()))
    except MeshError as exc:
        assert "CoACD failed" in str(exc) and "\n" not in str(exc)
    else:
        pytest.skip("this CoACD build no longer aborts on the mesh")
    parts = convex_decomposition(mesh, use_cache=False).parts
    assert len(parts) >= 1 and all(is_convex(p) for p in parts)


def _decompose_in_child(mesh: trimesh.Trimesh, cache_dir: str, started, result) -> None:
    started.set()
    result.put(convex_decomposition(mesh, cache_dir=cache_dir).from_cache)


def test_a_process_waiting_on_the_key_lock_reads_the_cache(
    l_shape: trimesh.Trimesh, tmp_path: Path
) -> None:
    """While one process holds a mesh's lock (running CoACD), another that needs the same
    mesh waits and then reads the cache instead of decomposing it a second time."""
    import multiprocessing
    import time

    pytest.importorskip("fcntl")
    key = cache_key(l_shape, CoacdConfig())
    path = tmp_path / f"{key}.npz"
    raw = [
        (np.asarray(p.vertices), np.asarray(p.faces))
        for p in convex_decomposition(l_shape, use_cache=False).parts
    ]
    ctx = multiprocessing.get_context("fork")
    started, result = ctx.Event(), ctx.Queue()
    with decompose_module.key_lock(path):
        child = ctx.Process(
            target=_decompose_in_child, args=(l_shape, str(tmp_path), started, result)
        )
        child.start()
        assert started.wait(30)
        time.sleep(0.5)  # the child found no cache and now waits on the lock
        assert child.is_alive()
        decompose_module._save_parts(path, key, raw)
    assert result.get(timeout=60) is True  # it read what this process wrote
    child.join(10)


def test_coacd_child_dies_with_its_parent(tmp_path: Path) -> None:
    """A CoACD child outlives no parent: kill the parent, the child is gone (Linux)."""
    import signal
    import subprocess
    import sys
    import time

    if not sys.platform.startswith("linux"):
        pytest.skip("PR_SET_PDEATHSIG is Linux-only")
    pid_file = tmp_path / "child.pid"
    child_code = (
        "import os, sys, time; from dexnoma.objects.coacd_process import die_with_parent; "
        f"die_with_parent(int(sys.argv[1])); open({str(pid_file)!r}, 'w').write(str(os.getpid())); "
        "time.sleep(60)"
    )
    parent_code = (
        "import os, subprocess, sys, time; "
        f"subprocess.Popen([sys.executable, '-c', {child_code!r}, str(os.getpid())]); "
        "time.sleep(60)"
    )
    parent = subprocess.Popen([sys.executable, "-c", parent_code])
    deadline = time.monotonic() + 60
    while not pid_file.exists() or not pid_file.read_text():
        assert time.monotonic() < deadline, "the child never started"
        time.sleep(0.1)
    child_pid = int(pid_file.read_text())
    os.kill(child_pid, 0)  # alive while the parent is
    parent.send_signal(signal.SIGKILL)
    parent.wait(10)
    for _ in range(100):
        try:
            os.kill(child_pid, 0)
        except ProcessLookupError:
            return
        # a zombie is reaped by init; /proc shows its state until then
        status = Path(f"/proc/{child_pid}/status")
        if status.exists() and "State:\tZ" in status.read_text():
            return
        time.sleep(0.1)
    pytest.fail("the CoACD child outlived its parent")
