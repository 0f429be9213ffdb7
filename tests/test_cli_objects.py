"""``dexnoma objects make`` and ``dexnoma objects inspect`` through ``dexnoma.cli.main``."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import trimesh

from dexnoma.cli import main

INSPECT_KEYS = {
    "extents",
    "watertight",
    "volume",
    "num_faces",
    "num_vertices",
    "num_components",
    "category",
    "num_stable_poses",
}


def _bad_inputs(tmp_path: Path) -> dict[str, tuple[Path, str]]:
    """name -> (file, a phrase the error must contain)."""
    text = tmp_path / "notes.obj"
    text.write_text("these are my notes, not a mesh\n")
    empty = tmp_path / "empty.stl"
    empty.write_bytes(b"")
    nan = tmp_path / "nan.obj"
    nan.write_text("v 0 0 0\nv nan 0 0\nv 0 0.1 0\nv 0 0 0.1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n")
    flat = tmp_path / "flat.obj"
    flat.write_text("v 0 0 0\nv 0.1 0 0\nv 0.1 0.1 0\nv 0 0.1 0\nf 1 2 3\nf 1 3 4\n")
    mm = tmp_path / "mm.stl"
    trimesh.creation.box(extents=(152.3, 80.0, 40.0)).export(mm)
    return {
        "missing": (tmp_path / "missing.obj", "not found"),
        "empty": (empty, "empty"),
        "text": (text, "no triangles"),
        "nan": (nan, "NaN/inf"),
        "millimetres": (mm, "looks like millimetres; pass --scale 0.001"),
        "zero_volume": (flat, "zero volume"),
    }


@pytest.mark.parametrize("case", ["missing", "empty", "text", "nan", "millimetres", "zero_volume"])
@pytest.mark.parametrize("as_json", [False, True])
def test_bad_input_exits_2_with_one_line(
    case: str, as_json: bool, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path, phrase = _bad_inputs(tmp_path)[case]
    argv = ["objects", "inspect", str(path)] + (["--json"] if as_json else [])
    assert main(argv) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    lines = captured.err.splitlines()
    assert len(lines) == 1, captured.err
    assert lines[0].startswith("dexnoma: error: ")
    assert phrase in lines[0]
    assert "Traceback" not in captured.err


def test_millimetres_pass_with_the_suggested_scale(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path, _ = _bad_inputs(tmp_path)["millimetres"]
    assert main(["objects", "inspect", str(path), "--scale", "0.001", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["extents"] == pytest.approx([0.1523, 0.08, 0.04])
    assert summary["category"] == "flat"


def test_bad_pose_and_scale_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "box.obj"
    trimesh.creation.box(extents=(0.1, 0.06, 0.04)).export(path)
    assert main(["objects", "inspect", str(path), "--pose", "upside"]) == 2
    assert "--pose must be" in capsys.readouterr().err
    assert main(["objects", "inspect", str(path), "--scale", "-1"]) == 2
    assert "scale must be a positive" in capsys.readouterr().err


def test_inspect_json_contract(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "box.stl"
    trimesh.creation.box(extents=(0.06, 0.1, 0.05)).export(path)
    assert main(["objects", "inspect", str(path), "--json"]) == 0
    out = capsys.readouterr().out
    assert out.count("\n") == 1
    summary = json.loads(out)
    assert INSPECT_KEYS <= set(summary)
    assert all(k == k.lower() and " " not in k for k in summary)
    assert summary["extents"] == pytest.approx([0.1, 0.06, 0.05])
    assert summary["watertight"] is True
    assert summary["volume"] == pytest.approx(0.1 * 0.06 * 0.05)
    assert (summary["num_faces"], summary["num_vertices"], summary["num_components"]) == (12, 8, 1)
    assert summary["category"] == "volumetric"
    assert summary["num_stable_poses"] == 6
    assert "num_convex_parts" not in summary


def test_inspect_human_readable(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    a = trimesh.creation.box(extents=(0.05, 0.05, 0.05))
    b = trimesh.creation.box(extents=(0.05, 0.05, 0.05))
    b.apply_translation([0.1, 0.0, 0.0])
    path = tmp_path / "two.ply"
    trimesh.util.concatenate([a, b]).export(path)
    assert main(["objects", "inspect", str(path)]) == 0
    out = capsys.readouterr().out
    assert "watertight:    yes" in out
    assert "components:    2 (faces: 12, 12)" in out
    assert "stable poses:" in out and "category:" in out
    assert not out.lstrip().startswith("{")


def test_inspect_decompose_uses_the_cache_dir(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("DEXNOMA_CACHE_DIR", str(tmp_path / "cache"))
    assert (
        main(["objects", "make", "--n", "1", "--families", "t_shape", "--out", str(tmp_path)]) == 0
    )
    capsys.readouterr()
    argv = ["objects", "inspect", str(tmp_path / "t_shape_000.obj"), "--decompose", "--json"]
    assert main(argv) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["num_convex_parts"] >= 2
    assert len(list((tmp_path / "cache" / "coacd").glob("*.npz"))) == 1


def test_make_json_and_files(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "objs"
    argv = ["objects", "make", "--n", "4", "--seed", "3", "--out", str(out), "--json"]
    argv += ["--families", "box", "bottle"]
    assert main(argv) == 0
    stdout = capsys.readouterr().out
    assert stdout.count("\n") == 1
    summary = json.loads(stdout)
    assert summary["num_objects"] == 4
    assert summary["families"] == {"box": 2, "bottle": 2}
    assert summary["categories"]["tall"] >= 2  # bottles stand
    names = sorted(p.name for p in out.glob("*.obj"))
    assert names == ["bottle_001.obj", "bottle_003.obj", "box_000.obj", "box_002.obj"]
    manifest = json.loads((out / "manifest.json").read_text())["objects"]
    assert [m["name"] for m in manifest] == ["box_000", "bottle_001", "box_002", "bottle_003"]
    assert {"name", "family", "seed", "category", "extents", "volume"} <= set(manifest[0])
    config = json.loads((out / "config.json").read_text())
    assert config["config"]["seed"] == 3 and config["config"]["n"] == 4
    assert "dexnoma_version" in config


def test_make_same_seed_same_files(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    for sub in ("a", "b"):
        assert (
            main(["objects", "make", "--n", "3", "--seed", "9", "--out", str(tmp_path / sub)]) == 0
        )
    for name in ("box_000.obj", "cylinder_001.obj", "sphere_002.obj", "manifest.json"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()
    assert "wrote 3 objects" in capsys.readouterr().out


def test_make_bad_values_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["objects", "make", "--n", "0", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--n must be >= 1" in err
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert main(["objects", "make", "--n", "1", "--out", str(blocker)]) == 2
    assert "is not a folder" in capsys.readouterr().err


def test_objects_without_subcommand_prints_help(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["objects"]) == 2
    assert "inspect" in capsys.readouterr().err


def test_importing_the_package_and_cli_is_light() -> None:
    import subprocess
    import sys

    code = (
        "import sys, dexnoma.objects, dexnoma.cli.objects; "
        "print(sorted(m for m in ('trimesh', 'coacd', 'torch') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
