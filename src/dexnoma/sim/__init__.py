"""MuJoCo physics validation: scene builder, push/pull and grasp tests, Halton
augmentation, parallel trials, offscreen rendering (see ``docs/sim.md``)."""
