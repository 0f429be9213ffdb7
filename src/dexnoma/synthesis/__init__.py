"""Pose synthesis: contact-guided energy (paper Eq. 1–2) and the annealed optimiser."""
