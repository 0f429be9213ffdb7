"""The flat / volumetric / tall rule of the paper (Fig. 1, Sec. IV), from normalised extents.

The paper names the three kinds without numbers; the rule here compares the height of an
object in the object frame (resting on the table, z up) with its largest horizontal extent:

- ``flat``: height < ``FLAT_RATIO`` (0.4) x the largest horizontal extent (plates, books,
  cookie boxes lying down: the hand risks hitting the table);
- ``tall``: height > ``TALL_RATIO`` (1.5) x the largest horizontal extent (bottles, lamps,
  spray cans standing up: they topple easily);
- ``volumetric``: everything in between.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal

import numpy as np

from dexnoma.errors import MeshError

Category = Literal["flat", "volumetric", "tall"]
CATEGORIES: tuple[Category, ...] = ("flat", "volumetric", "tall")
FLAT_RATIO = 0.4
TALL_RATIO = 1.5


def categorize(extents: Sequence[float] | np.ndarray) -> Category:
    """The kind of an object from its object-frame extents ``(3,)`` = (x, y, z) in metres."""
    ext = np.asarray(extents, dtype=float).reshape(-1)
    if ext.shape != (3,) or not np.all(np.isfinite(ext)) or np.any(ext < 0):
        raise MeshError(f"extents must be three finite non-negative lengths, got {ext.tolist()}")
    horizontal = float(max(ext[0], ext[1]))
    height = float(ext[2])
    if horizontal <= 0.0:
        raise MeshError("extents have no horizontal size; normalise the mesh first")
    if height < FLAT_RATIO * horizontal:
        return "flat"
    if height > TALL_RATIO * horizontal:
        return "tall"
    return "volumetric"
