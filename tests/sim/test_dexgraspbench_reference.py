"""dexnoma's DexGraspBench test against the reference's own verdicts.

The fixture (``data/dexgraspbench_reference.json``, made by
``scripts/dexgraspbench_reference/``) holds 48 Allegro grasps with their pre-grasp and
squeeze poses and the verdicts of the public DexGraspBench evaluator, run unmodified in its
own environment (its commit and MuJoCo version are in the file): 32 grasps on four built-in
procedural objects, regenerated here, and 16 on two ContactDB scans of ``../shared``, judged
only when the folder is there. Every verdict must agree, but those the fixture names as
borderline (with why)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

FIXTURE = Path(__file__).parent / "data" / "dexgraspbench_reference.json"
REPO_SHARED = Path(__file__).resolve().parents[2].parent / "shared"


def _meshes(tmp_path, sources: set[str]) -> dict[str, Path]:
    from dexnoma.objects.make import ProceduralConfig, make_objects

    out = {}
    if "procedural:4:0" in sources:
        for e in make_objects(ProceduralConfig(n=4, seed=0), tmp_path):
            out[e["name"]] = tmp_path / e["file"]
    scans = REPO_SHARED / "objects" / "contactdb"
    if "shared" in sources and scans.is_dir():
        for p in scans.glob("contactdb_*.obj"):
            out[p.stem] = p
    return out


def test_verdicts_agree_with_the_reference_evaluator(menagerie_root, tmp_path):
    from dexnoma.objects.decompose import convex_decomposition
    from dexnoma.objects.load import load_object
    from dexnoma.sim.dexgraspbench import build_dgb_scene, dgb_trial

    doc = json.loads(FIXTURE.read_text())
    assert doc["reference"]["repository"] == "JYChen18/DexGraspBench"
    assert doc["reference"]["commit"] and doc["reference"]["mujoco"]
    borderline = {(b["object"], b["index"]): b["why"] for b in doc["borderline"]}
    meshes = _meshes(tmp_path, {g["source"] for g in doc["grasps"]})
    scenes: dict = {}
    judged, disagree = 0, []
    for g in doc["grasps"]:
        if g["object"] not in meshes:
            continue  # a scan without ../shared
        if g["object"] not in scenes:
            mesh, _ = load_object(meshes[g["object"]])
            scene = build_dgb_scene(mesh, list(convex_decomposition(mesh).parts))
            scenes[g["object"]] = (scene, scene.make_data())
        scene, data = scenes[g["object"]]
        res = dgb_trial(scene, data, np.array(g["grasp"]), pregrasp=np.array(g["pregrasp"]))
        # the squeeze is dexnoma's rule of the pre-grasp and grasp, as the fixture's
        np.testing.assert_allclose(
            np.array(g["squeeze"])[9:], 2 * np.array(g["grasp"])[9:] - np.array(g["pregrasp"])[9:]
        )
        judged += 1
        if res.success != g["reference"]["success"] and (g["object"], g["index"]) not in borderline:
            disagree.append((g["object"], g["index"], res.reason, g["reference"]))
    assert judged >= 32  # the procedural grasps at least
    assert not disagree, disagree
    outcomes = {g["reference"]["success"] for g in doc["grasps"]}
    assert outcomes == {True, False}  # the fixture holds grasps that pass and that fail
