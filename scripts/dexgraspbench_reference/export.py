"""Grasps for the DexGraspBench agreement fixture, and their input files for the reference.

    python scripts/dexgraspbench_reference/export.py --out /tmp/dgb_fixture [--shared ../shared]

Synthesises 8 Allegro grasps (1000 steps) on each of four built-in procedural objects (and,
with ``--shared``, two ContactDB scans), derives dexnoma's pre-grasp and squeeze for each
(``sim.dexgraspbench.grasp_stages``), judges them with dexnoma's DexGraspBench test, and
writes, under ``--out``:

- ``grasps.json``: per grasp its object, the three poses (dexnoma's layout: palm position,
  rot6d, 16 joints, object frame) and dexnoma's verdict;
- ``dgb/objects/<object>/``: the reference's object assets (the very convex parts dexnoma's
  scene uses, ``info/simplified.json`` whose mass is the parts' volume, so that the
  reference's density gives its 0.1 kg);
- ``dgb/graspdata/<object>/<k>.npy``: the reference's grasp files (a dict of arrays:
  ``obj_path``, ``obj_scale``, ``obj_pose``, ``pregrasp_qpos``, ``grasp_qpos``,
  ``squeeze_qpos``: hand root position, root quaternion wxyz, 16 joints).

Then the reference runs in its own environment (``README.md`` beside this file) and
``collect.py`` writes the fixture from both.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

# the Allegro palm's orientation inside DexGraspBench's hand root frame (wxyz)
PALM_IN_ROOT = np.array([0.0, 1.0, 0.0, 1.0]) / np.sqrt(2.0)
SCANS = ("contactdb_apple", "contactdb_mug")


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([
        w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
        w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
        w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
        w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
    ])  # fmt: skip


def reference_qpos(pose: np.ndarray) -> np.ndarray:
    """dexnoma pose ``(25,)`` → the reference's hand qpos ``(23,)`` (root pos, quat, joints)."""
    import mujoco

    from dexnoma.types import pose_matrix

    T = pose_matrix(pose)
    q_palm = np.empty(4)
    mujoco.mju_mat2Quat(q_palm, T[:3, :3].ravel())
    inv = PALM_IN_ROOT * np.array([1.0, -1.0, -1.0, -1.0])
    return np.concatenate([T[:3, 3], _quat_mul(q_palm, inv), pose[9:]])


def _objects(out: Path, shared: Path | None) -> list[tuple[str, Path, str]]:
    """``(object id, mesh file, source)``: four procedural shapes, two scans if shared."""
    from dexnoma.objects.make import ProceduralConfig, make_objects

    folder = out / "meshes"
    entries = make_objects(ProceduralConfig(n=4, seed=0), folder)
    found = [(e["name"], folder / e["file"], "procedural:4:0") for e in entries]
    if shared is not None:
        found += [(s, shared / "objects" / "contactdb" / f"{s}.obj", "shared") for s in SCANS]
    return found


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", required=True)
    ap.add_argument("--shared", default=None, help="the shared folder (for the two scans)")
    ap.add_argument("--n", type=int, default=8)
    args = ap.parse_args()
    from dexnoma.cli import main as cli
    from dexnoma.objects.decompose import convex_decomposition
    from dexnoma.objects.load import load_object
    from dexnoma.posefile import load_poses
    from dexnoma.sim.dexgraspbench import build_dgb_scene, dgb_trial, grasp_stages

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    shared = Path(args.shared) if args.shared else None
    grasps = []
    for name, path, source in _objects(out, shared):
        npz = out / "synth" / f"{name}.npz"
        npz.parent.mkdir(exist_ok=True)
        cli(["synthesize", str(path), "--task", "grasp", "--n", str(args.n), "--iters", "1000",
             "--seed", "0", "--out", str(npz)])  # fmt: skip
        mesh, _ = load_object(path)
        parts = list(convex_decomposition(mesh).parts)
        scene = build_dgb_scene(mesh, parts)
        data = scene.make_data()
        obj_dir = out / "dgb" / "objects" / name
        (obj_dir / "urdf" / "meshes").mkdir(parents=True, exist_ok=True)
        (obj_dir / "mesh").mkdir(exist_ok=True)
        (obj_dir / "info").mkdir(exist_ok=True)
        mesh.export(obj_dir / "mesh" / "simplified.obj")
        mesh.export(obj_dir / "mesh" / "coacd.obj")
        for k, part in enumerate(parts):
            part.export(obj_dir / "urdf" / "meshes" / f"convex_piece_{k:03d}.obj")
        volume = float(sum(p.volume for p in parts))  # the reference's density gives 0.1 kg
        info = {"gravity_center": mesh.center_mass.tolist(), "obb": mesh.extents.tolist(),
                "scale": 1.0, "density": 1.0, "mass": volume}  # fmt: skip
        (obj_dir / "info" / "simplified.json").write_text(json.dumps(info, indent=1))
        gd = out / "dgb" / "graspdata" / name
        gd.mkdir(parents=True, exist_ok=True)
        for k, pose in enumerate(np.asarray(load_poses(npz).poses, dtype=np.float64)):
            pre, grasp, squeeze = grasp_stages(scene, data, pose)
            res = dgb_trial(scene, data, grasp, pregrasp=pre)
            item = {
                "obj_path": str(obj_dir.resolve()), "obj_scale": 1.0,
                "obj_pose": np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]),
                "pregrasp_qpos": reference_qpos(pre), "grasp_qpos": reference_qpos(grasp),
                "squeeze_qpos": reference_qpos(squeeze),
            }  # fmt: skip
            np.save(gd / f"{k}.npy", item, allow_pickle=True)  # the reference reads pickles
            grasps.append({
                "object": name, "source": source, "index": k,
                "pregrasp": pre.tolist(), "grasp": grasp.tolist(), "squeeze": squeeze.tolist(),
                "dexnoma": {"success": bool(res.success), "reason": res.reason,
                            "displacement": round(float(res.displacement), 5),
                            "rotation_deg": round(float(res.rotation_deg), 3)},
            })  # fmt: skip
        print(f"{name}: {sum(g['dexnoma']['success'] for g in grasps if g['object'] == name)}"
              f"/{args.n} pass dexnoma's test")  # fmt: skip
    (out / "grasps.json").write_text(json.dumps(grasps, indent=1))


if __name__ == "__main__":
    main()
