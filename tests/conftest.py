"""Shared fixtures. Tests that need the shared folders skip cleanly without them."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
import trimesh

# Offscreen rendering without a display: EGL, chosen before any test imports mujoco (which
# reads MUJOCO_GL once; GLFW without a display aborts the process instead of raising).
if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
    os.environ["MUJOCO_GL"] = "egl"

_REPO = Path(__file__).resolve().parents[1]
_SHARED = _REPO.parent / "shared"


@pytest.fixture(scope="session")
def menagerie_root() -> Path:
    """The local MuJoCo Menagerie copy; sets MENAGERIE_ROOT for the session or skips."""
    env = os.environ.get("MENAGERIE_ROOT")
    root = Path(env) if env else _SHARED / "menagerie"
    if not (root / "wonik_allegro").is_dir():
        pytest.skip("no local MuJoCo Menagerie (set MENAGERIE_ROOT)")
    os.environ["MENAGERIE_ROOT"] = str(root)
    return root


@pytest.fixture(scope="session")
def shared_objects() -> Path:
    """The third-party object meshes beside the project, or skip."""
    root = _SHARED / "objects"
    if not (root / "MANIFEST.csv").is_file():
        pytest.skip("no ../shared/objects folder")
    return root


# ---- the deployment fixtures of tests/planning and tests/control: an 8 × 8 × 12 cm box,
# its arm scene and push job, the Allegro hand and the spatula pose


@pytest.fixture(scope="session")
def box_mesh() -> trimesh.Trimesh:
    box = trimesh.creation.box((0.08, 0.08, 0.12))
    box.apply_translation((0.0, 0.0, 0.06))
    return box


@pytest.fixture(scope="session")
def push_job(menagerie_root, box_mesh):
    from dexnoma.planning.push import PushJob

    return PushJob(box_mesh, [box_mesh])


@pytest.fixture(scope="session")
def allegro(menagerie_root):
    from dexnoma.hand.model import load_hand

    return load_hand("allegro")


@pytest.fixture(scope="session")
def spatula(allegro, box_mesh):
    """``spatula(u) -> (25,)``: the flat-hand pose behind the box for direction ``u``."""
    from dexnoma.baselines.fixed import spatula_pose

    def make(u) -> np.ndarray:
        u = np.array([*u, 0.0][:3], dtype=float)
        return spatula_pose(allegro, np.asarray(box_mesh.vertices), u / np.linalg.norm(u))

    return make


@pytest.fixture(autouse=True)
def _fresh_job_state(request):
    """Each test starts with the job's default config and the object at the origin."""
    yield
    if "push_job" in request.fixturenames:
        from dexnoma.planning.push import PushJobConfig
        from dexnoma.planning.world import ObjectPlacement

        job = request.getfixturevalue("push_job")
        job.set_config(PushJobConfig())
        job.planner.set_placement(ObjectPlacement())
