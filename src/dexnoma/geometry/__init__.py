"""Rotations, rigid transforms and point operations, in torch only."""
