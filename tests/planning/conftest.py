"""Fixtures for the deployment tests (the box, its push job and the spatula pose are in
``tests/conftest.py``, shared with ``tests/control``)."""

from __future__ import annotations

import pytest
import trimesh


@pytest.fixture(scope="session")
def cylinder_mesh() -> trimesh.Trimesh:
    """A 4 cm radius, 12 cm tall cylinder: it looks the same from every push direction."""
    cyl = trimesh.creation.cylinder(radius=0.04, height=0.12, sections=48)
    cyl.apply_translation((0.0, 0.0, 0.06))
    return cyl
