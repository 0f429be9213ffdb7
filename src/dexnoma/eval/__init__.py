"""Evaluation: the paper's protocol under a reality gap (:mod:`.protocol`), its statistics
and report, and sampling latency (:mod:`.latency`). The grasp metrics it reports live in
:mod:`dexnoma.metrics`. See ``docs/eval.md``.
"""
