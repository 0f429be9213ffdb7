"""``dexnoma demo``: the whole pipeline on one built-in object, in minutes on a laptop CPU.

    from dexnoma.demo import DemoConfig, run_demo
    result = run_demo("dexnoma-demo")                  # the full demo (DemoConfig())
    result = run_demo("out", DemoConfig.quick())       # seconds: tiny counts, no videos
    result.summary()                                    # success, seconds, out, page, ...

Stages, each recorded as a :class:`Stage` (numbers, pictures, videos) and written to
``index.html`` in the output folder:

1. ``object``: a procedural object (a 12 cm puck: the ``cylinder`` family, seed 0), written
   to ``object.obj`` and loaded back as every command loads a mesh;
2. ``synthesis``: a few energy-optimised push poses (few iterations), ``energy.png``;
3. ``validation``: those poses pushed 20 cm in MuJoCo with a floating hand,
   ``synthesis/poses.npz`` (a pose file with the labels), ``poses.png``, the best push as
   ``validation.png`` (four frames) and ``synthesis/push/push.mp4``;
4. ``sampling``: ``num_samples`` poses from the shipped diffusion model, ``joints.png``;
5. ``deployment``: plan every sample with the Franka, rank the feasible ones (Eq. 3),
   execute the best: ``push/`` is what ``dexnoma push`` writes (``candidates.npz``,
   ``plan.json``, ``chosen.png``, ``execution.mp4``, ``summary.json``), plus
   ``candidates.png`` and ``execution.png`` (four frames).

``success`` is the deployment's: the executed push moved the object within 3 cm of its
target, turned by at most 45 degrees.
"""

from dexnoma.demo.page import render_page, write_page
from dexnoma.demo.records import DemoConfig, DemoResult, Stage
from dexnoma.demo.run import run_demo

__all__ = ["DemoConfig", "DemoResult", "Stage", "render_page", "run_demo", "write_page"]
