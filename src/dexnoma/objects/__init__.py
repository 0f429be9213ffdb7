"""Objects: mesh loading, validation, repair and units; normalisation to the object frame;
stable poses; the flat / volumetric / tall category; CoACD convex decomposition;
procedural object families.

Importing this package is light: the names below are loaded from their modules on first
use (``from dexnoma.objects import load_mesh`` works as usual).
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS: dict[str, str] = {
    # mesh.py
    "RepairReport": "mesh",
    "read_mesh": "mesh",
    "validate_mesh": "mesh",
    "check_units": "mesh",
    "repair_mesh": "mesh",
    "prepare_mesh": "mesh",
    "load_mesh": "mesh",
    "load_mesh_with_report": "mesh",
    "component_summary": "mesh",
    # normalize.py
    "Normalized": "normalize",
    "normalize_mesh": "normalize",
    "stable_poses": "normalize",
    "num_stable_poses": "normalize",
    "rests_stably": "normalize",
    # category.py
    "categorize": "category",
    "CATEGORIES": "category",
    # decompose.py
    "CoacdConfig": "decompose",
    "Decomposition": "decompose",
    "convex_decomposition": "decompose",
    # procedural.py / families.py / make.py
    "FAMILY_NAMES": "families",
    "make_object": "procedural",
    "ProceduralConfig": "make",
    "make_objects": "make",
    # report.py
    "MeshReport": "report",
    "report_mesh": "report",
    "inspect_file": "report",
}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'dexnoma.objects' has no attribute {name!r}")
    return getattr(importlib.import_module(f"dexnoma.objects.{module}"), name)


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
