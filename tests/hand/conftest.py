"""Makes ``mujoco_probe`` (the MuJoCo ground truth helper beside these tests) importable."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
