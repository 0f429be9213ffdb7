"""Errors of the generative stage (``DexnomaError`` subclasses: the CLI exits 2)."""

from __future__ import annotations

from dexnoma.errors import DexnomaError


class CheckpointError(DexnomaError):
    """A model run or checkpoint is missing, unreadable, corrupt or incompatible."""


class TrainingDataError(DexnomaError):
    """A training data file is missing, unreadable or has the wrong arrays."""
