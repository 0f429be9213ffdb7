"""The versions every output's config.json records."""

from __future__ import annotations

import subprocess
from importlib import metadata
from pathlib import Path

import dexnoma
from dexnoma.provenance import versions


def test_versions_name_the_packages_that_decide_results_and_the_commit():
    v = versions()
    for name in ("mujoco", "torch", "mink", "ompl", "numpy", "dexnoma", "python"):
        assert v[name] and v[name] != "not installed", name
    assert v["mujoco"] == metadata.version("mujoco") and v["dexnoma"] == dexnoma.__version__
    package = Path(dexnoma.__file__).resolve().parent
    git = ["git", "-C", str(package)]
    tracked = subprocess.run([*git, "ls-files", "--error-unmatch", "__init__.py"],
                             capture_output=True).returncode == 0  # fmt: skip
    head = subprocess.run([*git, "rev-parse", "HEAD"], capture_output=True, text=True)
    if tracked:  # running from a checkout's source
        assert v["git_commit"] == head.stdout.strip() and isinstance(v["git_dirty"], bool)
    else:
        assert "git_commit" not in v
