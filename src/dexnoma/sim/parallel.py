"""Many trials across cores: a thread pool, one ``MjData`` per thread (the grasp tests;
the push/pull test batches its trials through ``mujoco.rollout``, ``sim/push.py``).

MuJoCo releases the GIL inside ``mj_step``, so threads scale with cores while the model
is shared read-only. Every trial starts from ``mj_resetData`` (warm-start and warning
counters cleared), so a trial's result does not depend on which thread ran it or on what
ran before: labels agree across thread counts.
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import mujoco

from dexnoma.sim.scene import Scene
from dexnoma.sim.trial import TrialResult

TrialFn = Callable[[Scene, mujoco.MjData, Any], TrialResult]


def default_workers() -> int:
    """The CPUs this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def run_trials(
    scene: Scene,
    trial: TrialFn,
    items: Sequence[Any],
    workers: int | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> list[TrialResult]:
    """``[trial(scene, data, item) for item in items]`` on ``workers`` threads, in order.

    A MuJoCo error inside one trial becomes that trial's failure (``sim_error``); it never
    stops the batch.
    """
    workers = default_workers() if workers is None else max(1, int(workers))
    local = threading.local()
    done = 0
    lock = threading.Lock()

    def one(item: Any) -> TrialResult:
        nonlocal done
        data = getattr(local, "data", None)
        if data is None:
            data = local.data = scene.make_data()
        t0 = time.perf_counter()
        try:
            res = trial(scene, data, item)
        except (mujoco.FatalError, ValueError, FloatingPointError, OverflowError) as exc:
            res = TrialResult(success=False, reason="sim_error", detail=str(exc).splitlines()[0])
            res.wall_time = time.perf_counter() - t0
        if progress is not None:
            with lock:
                done += 1
                progress(done, len(items))
        return res

    if workers == 1 or len(items) <= 1:
        return [one(it) for it in items]
    with ThreadPoolExecutor(max_workers=workers, thread_name_prefix="dexnoma-sim") as pool:
        return list(pool.map(one, items))
