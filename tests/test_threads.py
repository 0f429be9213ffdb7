"""The command line's torch thread count: free cores by default, an explicit choice wins."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from dexnoma.cli import main
from dexnoma.errors import ConfigError
from dexnoma.threads import configure_threads, free_cores


@pytest.mark.parametrize(
    ("cores", "load", "expected"),
    [
        (2, 0.0, 2),
        (2, 0.4, 2),
        (2, 0.6, 1),
        (2, 1.4, 1),
        (2, 5.0, 1),
        (16, 3.2, 13),
        (8, float("nan"), 8),
    ],
)
def test_free_cores(cores, load, expected):
    assert free_cores(cores, load) == expected


def test_explicit_threads_win(monkeypatch):
    import torch

    before = torch.get_num_threads()
    monkeypatch.setenv("OMP_NUM_THREADS", "3")
    try:
        assert configure_threads(1) == (1, "--threads")
        assert torch.get_num_threads() == 1
    finally:
        torch.set_num_threads(before)


def test_omp_num_threads_is_respected(monkeypatch):
    monkeypatch.setenv("OMP_NUM_THREADS", "3")
    assert configure_threads(None) == (3, "OMP_NUM_THREADS")
    monkeypatch.setenv("OMP_NUM_THREADS", "many")
    with pytest.raises(ConfigError, match="OMP_NUM_THREADS"):
        configure_threads(None)


def test_bad_threads_flag_is_a_one_line_error(capsys):
    assert main(["--threads", "0", "objects", "inspect", "missing.obj"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["dexnoma: error: --threads must be >= 1, got 0"]


def _threads_in_fresh_process(env_extra: dict[str, str]) -> tuple[int, str]:
    code = (
        "from dexnoma.threads import configure_threads\n"
        "n, why = configure_threads(None)\n"
        "import torch\n"
        "print(n, why, torch.get_num_threads())\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "OMP_NUM_THREADS"} | env_extra
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True
    ).stdout.split()
    assert int(out[0]) == int(out[-1]), out  # torch, imported afterwards, uses the choice
    return int(out[0]), out[1]


def test_free_cores_before_torch_is_imported():
    n, why = _threads_in_fresh_process({})
    assert why == "free" and 1 <= n <= (os.cpu_count() or 1)
    n, why = _threads_in_fresh_process({"OMP_NUM_THREADS": "1"})
    assert (n, why) == (1, "OMP_NUM_THREADS")


def test_idle_threads_wait_passively_unless_told_otherwise():
    code = (
        "import os\n"
        "from dexnoma.threads import configure_threads\n"
        "configure_threads(None)\n"
        "print(os.environ['OMP_WAIT_POLICY'])\n"
    )
    base = {k: v for k, v in os.environ.items() if k != "OMP_WAIT_POLICY"}
    for extra, expected in (({}, "PASSIVE"), ({"OMP_WAIT_POLICY": "ACTIVE"}, "ACTIVE")):
        out = subprocess.run(
            [sys.executable, "-c", code],
            capture_output=True,
            text=True,
            env=base | extra,
            check=True,
        ).stdout.strip()
        assert out == expected
