"""The DexnomaError tree.

Every error a user can cause by bad input is a ``DexnomaError`` with a one-line message
that says what was wrong and what would have been valid. The CLI prints the message and
exits with status 2, without a traceback.
"""

from __future__ import annotations


class DexnomaError(Exception):
    """Base class of every error caused by input the user can fix."""


class AssetError(DexnomaError):
    """A robot model or packaged asset could not be found or compiled."""


class MeshError(DexnomaError):
    """A mesh or point cloud file is missing, unreadable or geometrically invalid."""


class UnitsError(MeshError):
    """A mesh whose size suggests it is not in metres."""


class ConfigError(DexnomaError):
    """An invalid option or parameter value (unknown hand, bad direction, ...)."""
