"""dexnoma: geometry-aware pre-contact hand poses for dexterous nonprehensile manipulation.

Nothing happens at import time: subpackages are imported on use.
"""

__version__ = "0.1.0"
__all__ = ["__version__"]
