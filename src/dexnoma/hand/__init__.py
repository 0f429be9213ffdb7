"""The differentiable hand: FK, joint limits, palm normal, contact candidates, surface points.

Entry point: :func:`load_hand` returns a :class:`HandModel`; per-hand data lives in
:mod:`dexnoma.hand.spec`.
"""

from dexnoma.hand.model import HandModel, load_hand
from dexnoma.hand.spec import HANDS, HandSpec, get_hand_spec

__all__ = ["HANDS", "HandModel", "HandSpec", "get_hand_spec", "load_hand"]
