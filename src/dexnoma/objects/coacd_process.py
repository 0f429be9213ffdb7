"""CoACD in a child process, so that a native abort fails one mesh, not the run.

    parts = run_isolated(vertices (V, 3), faces (F, 3), params)   # [(v, f), ...]

CoACD aborts the whole process on some meshes (``std::logic_error: unexpected code path
was hit`` on pybullet random shape 000 of ``../shared/objects``, a C++ ``terminate`` no
``try`` can catch). The child reads the mesh from an ``.npz``, runs ``coacd.run_coacd``
and writes the parts to another ``.npz`` (no pickling either way); a child that dies
raises :class:`~dexnoma.errors.MeshError` naming the exit status. On Linux the child is
killed when its parent exits (``prctl(PR_SET_PDEATHSIG)``): a dataset worker stopped with
SIGTERM does not leave its CoACD run going on alone.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from dexnoma.errors import MeshError


def run_isolated(vertices: np.ndarray, faces: np.ndarray, params: dict) -> list:
    """``coacd.run_coacd(Mesh(vertices, faces), **params)`` in a fresh interpreter."""
    with tempfile.TemporaryDirectory(prefix="dexnoma-coacd-") as tmp:
        src, dst = Path(tmp) / "mesh.npz", Path(tmp) / "parts.npz"
        np.savez(src, vertices=np.asarray(vertices, np.float64), faces=np.asarray(faces, np.int64))
        proc = subprocess.run(
            [
                sys.executable,
                "-m",
                __name__,
                str(src),
                str(dst),
                json.dumps(params),
                str(os.getpid()),
            ],
            capture_output=True,
            text=True,
        )
        if proc.returncode != 0 or not dst.is_file():
            last = (proc.stderr.strip().splitlines() or ["no message"])[-1]
            raise MeshError(
                f"CoACD failed on this mesh (exit {proc.returncode}: {last}); repair or "
                "simplify the mesh, or pass other CoACD parameters"
            )
        with np.load(dst, allow_pickle=False) as data:
            n = int(data["num_parts"])
            return [(data[f"vertices_{i}"], data[f"faces_{i}"]) for i in range(n)]


def die_with_parent(parent_pid: int) -> None:
    """Have the kernel SIGKILL this process when its parent exits (Linux; elsewhere only
    the check below), and exit now if ``parent_pid`` is already gone."""
    if sys.platform.startswith("linux"):
        import ctypes
        import signal

        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG = 1
    if os.getppid() != parent_pid:
        os._exit(1)


def _main(src: str, dst: str, params: str, parent_pid: str | None = None) -> None:
    if parent_pid is not None:
        die_with_parent(int(parent_pid))
    import coacd

    coacd.set_log_level("error")
    with np.load(src, allow_pickle=False) as data:
        mesh = coacd.Mesh(data["vertices"], data["faces"])
    parts = coacd.run_coacd(mesh, **json.loads(params))
    arrays = {"num_parts": np.array(len(parts))}
    for i, (v, f) in enumerate(parts):
        arrays[f"vertices_{i}"] = np.asarray(v, np.float64)
        arrays[f"faces_{i}"] = np.asarray(f, np.int64)
    np.savez(dst, **arrays)


if __name__ == "__main__":
    _main(*sys.argv[1:5])
