"""Execution backends for work units: in-process, a local process pool, or Ray.

Every backend runs :func:`dexnoma.data.pipeline.run_unit` and hands finished shards back to
the driver *as they complete*; the driver writes each one atomically, so an interruption
loses at most the units in flight.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable, Iterator, Sequence
from contextlib import contextmanager

from dexnoma.data.pipeline import GenerateConfig, run_unit
from dexnoma.data.shards import Shard
from dexnoma.data.units import UnitSpec
from dexnoma.errors import ConfigError

BACKENDS = ("local", "ray")
UnitFn = Callable[[UnitSpec, GenerateConfig], Shard]


def run_local(
    units: Sequence[UnitSpec], config: GenerateConfig, workers: int, fn: UnitFn = run_unit
) -> Iterator[tuple[UnitSpec, Shard]]:
    """A process pool of ``workers`` (in-process when 1); yields in completion order.

    Leaving the iteration early (an exception, an interrupt, ``close()``) terminates the
    workers: none goes on with the remaining units after its driver stopped."""
    if workers <= 1:
        for u in units:
            yield u, fn(u, config)
        return
    import multiprocessing as mp

    # spawn: forking a process that has initialised torch/OpenMP threads can deadlock
    with mp.get_context("spawn").Pool(processes=workers) as pool:  # exit = terminate
        jobs = [(fn, u, config) for u in units]
        yield from pool.imap_unordered(_run_one, jobs, chunksize=1)


def _run_one(job: tuple[UnitFn, UnitSpec, GenerateConfig]) -> tuple[UnitSpec, Shard]:
    fn, unit, config = job
    return unit, fn(unit, config)


def run_ray(
    units: Sequence[UnitSpec],
    config: GenerateConfig,
    workers: int | None,
    address: str | None = None,
    fn: UnitFn = run_unit,
) -> Iterator[tuple[UnitSpec, Shard]]:
    """Ray tasks (one CPU each). Without ``address`` Ray starts locally with ``workers`` CPUs;
    with one it joins that cluster. Shards travel back to the driver, so the workers need
    no shared filesystem (they do need the object meshes at the same paths)."""
    tasks = {i: (u, config) for i, u in enumerate(units)}
    for i, shard in ray_tasks(fn, tasks, workers, address):
        yield units[i], shard


def ray_tasks(
    fn: Callable, tasks: dict[Hashable, tuple], workers: int | None, address: str | None = None
) -> Iterator[tuple[Hashable, object]]:
    """``(key, fn(*args))`` of each task ``{key: args}``, run as a Ray task with one CPU,
    in completion order (``ray_session`` says where Ray runs)."""
    with ray_session(workers, address) as ray:
        remote = ray.remote(num_cpus=1)(fn)
        pending = {remote.remote(*args): key for key, args in tasks.items()}
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            for ref in done:
                yield pending.pop(ref), ray.get(ref)


@contextmanager
def ray_session(workers: int | None, address: str | None = None):
    """The ``ray`` module, initialised: joined to the cluster at ``address``, or a local Ray
    with ``workers`` CPUs (all when ``None``); shut down on exit if this call started it."""
    try:
        import ray
    except ImportError:
        raise ConfigError("--backend ray needs Ray: pip install 'ray>=2.9'") from None
    started = not ray.is_initialized()
    if started:
        if address:
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(
                num_cpus=workers,
                include_dashboard=False,
                log_to_driver=False,
                configure_logging=False,
            )
    try:
        yield ray
    finally:
        if started:
            ray.shutdown()
