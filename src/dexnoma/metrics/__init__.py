"""The survey's grasp metrics (``dexterous-grasping-survey.txt`` §2): penetration depth and
volume (:mod:`.penetration`), contacts (:mod:`.contacts`), the Q1 / epsilon quality
(:mod:`.wrench`) and pose-set diversity (:mod:`.diversity`). Pure functions of a hand, poses
and an object; below their users (``eval``, ``baselines``, ``sim``), importing none of them.
See ``docs/eval.md``.
"""
