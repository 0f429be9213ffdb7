"""Names of the procedural object families, importable without trimesh (for the CLI).

The builders live in :mod:`dexnoma.objects.procedural`, whose registry has exactly
these names in this order.
"""

from __future__ import annotations

FAMILY_NAMES: tuple[str, ...] = (
    "box",
    "cylinder",
    "sphere",
    "capsule",
    "cone",
    "superellipsoid",
    "bottle",
    "vase",
    "l_shape",
    "t_shape",
    "convex_hull",
    "composite",
)
