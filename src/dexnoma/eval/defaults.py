"""The default methods of ``dexnoma eval`` (no imports: the command-line parser reads it)."""

DEFAULT_METHODS = ("dexnoma", "nn", "noranking", "fixed", "grasp-model")
