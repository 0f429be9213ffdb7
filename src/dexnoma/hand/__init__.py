"""The differentiable hand: FK, joint limits, palm normal, contact candidates, surface points.

Entry point: :func:`dexnoma.hand.model.load_hand` returns a :class:`HandModel`.
"""
