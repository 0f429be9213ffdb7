"""Diffusion = model + scheduler + normaliser: loss, training loop, sampling, checkpoints.

Importing this package is light; import the modules (``dexnoma.generative.sampling``,
``dexnoma.generative.train``, ...) for the functions. See ``docs/generative.md``.
"""
