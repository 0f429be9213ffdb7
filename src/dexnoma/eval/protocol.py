"""The paper's evaluation protocol (§IV and the appendix "Experiment Protocol", Table VI),
in simulation with the Franka + Allegro deployment job.

    config = ProtocolConfig(methods=("dexnoma", "fixed"), directions=3, trials=5)
    result = run_protocol("procedural:12:100", "REPORT", config)    # resumable
    write_report(result, "REPORT")                                   # dexnoma.eval.report

For every object, ``directions`` push directions evenly spaced on the circle (world frame,
the first one +x, away from the robot) and every method: sample (or construct) the
candidate poses, plan them with the arm, rank, pick one — **once**, for the nominal
placement — then execute the chosen plan ``trials`` times, each time with the object
re-placed with a small seeded noise around the nominal placement (the paper's human
re-placing the object; the robot re-executes the same motion). A 20 cm push succeeds by
the paper's criteria (``planning/execute.py``). Under the reality gap (the default,
``ProtocolConfig.reality``) sampling, planning and ranking see a perceived mesh and every
trial executes on the true mesh in its own perturbed physics (``eval/cells.py``,
``sim/reality.py``); ``RealityGap("nominal")`` is the protocol without it. A (object,
direction, method) without a feasible plan is a kinematically infeasible cell: all its
trials fail and it is shown "-" as in Table VI.

Results go to ``REPORT/results.jsonl``: one JSON line per finished (object, direction,
method), appended and fsynced, so an interrupted run loses no finished cell; a re-run
with the same settings skips the finished ones.

``backend="ray"`` runs each object's unfinished cells as one Ray task (one CPU, one
roll-out thread) and appends its records as the task returns; planning is seeded per
query, so the records equal a local run's (less wall-clock timings), and resuming works
the same. Without ``address`` Ray starts locally with ``ray_workers`` CPUs.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

from dexnoma.errors import ConfigError, DexnomaError
from dexnoma.eval.cell_parts import warn
from dexnoma.eval.cells import ObjectRun, SharedResources
from dexnoma.eval.config import (  # noqa: F401  (the protocol's public names)
    DEFAULT_METHODS,
    NoiseConfig,
    ProtocolConfig,
    cell_seed,
    direction_vectors,
    trial_placements,
    trial_worlds,
)
from dexnoma.sim.reality import PhysicsGap

EVAL_BACKENDS = ("local", "ray")
RESULTS_NAME = "results.jsonl"
CONFIG_NAME = "config.json"


@dataclass
class ProtocolResult:
    """Records of this run's cells (objects × directions × methods, in that order; done
    ones included), the objects, the methods skipped (name → why) and timings;
    ``ceiling``: the hindsight rows of the same cells, where ``--ceiling`` ran
    (``eval/ceiling.py``)."""

    config: ProtocolConfig
    records: list[dict]
    objects: list[dict]
    methods: list[str]
    skipped_methods: dict[str, str]
    seconds: float
    new_cells: int = 0
    ceiling: list[dict] = field(default_factory=list)


# ------------------------------------------------------------------ the results log


def cell_key(record: dict) -> tuple[str, int, str]:
    return (record["object_id"], int(record["direction_index"]), record["method"])


def _parse_record(line: str) -> dict | None:
    """The record of one log line, or ``None`` if it is not one."""
    try:
        rec = json.loads(line)
        cell_key(rec)
    except (ValueError, KeyError, TypeError, AttributeError):
        return None
    return rec


class ResultLog:
    """``results.jsonl``: one record per line, appended with fsync.

    Opening it never drops a line silently. A torn last line (a crash mid-write: no
    newline) is removed and reported; its cell runs again. A corrupt
    line anywhere else stops the run with its file and line number, unless
    ``recompute_corrupt``: then such lines move to ``results.jsonl.corrupt`` (kept for
    inspection), are reported, and the cells they held run again."""

    def __init__(self, path: str | Path):
        self.path = Path(path)

    def load(self, recompute_corrupt: bool = False) -> dict[tuple[str, int, str], dict]:
        if not self.path.is_file():
            return {}
        text = self.path.read_text()
        lines = text.splitlines(keepends=True)
        records, good, corrupt = {}, [], []
        for number, line in enumerate(lines, 1):
            rec = _parse_record(line)
            torn = number == len(lines) and not line.endswith("\n")  # append writes the newline
            if rec is not None and not torn:
                records[cell_key(rec)] = rec
                good.append(line)
            elif torn:
                warn(f"{self.path}: removed a torn last line ({len(line)} bytes, line "
                     f"{number}: a run stopped mid-write); its cell runs again")  # fmt: skip
            else:
                corrupt.append((number, line))
        if corrupt and not recompute_corrupt:
            number, line = corrupt[0]
            more = f" (and {len(corrupt) - 1} more)" if len(corrupt) > 1 else ""
            raise ConfigError(
                f"{self.path} line {number} is not a valid record{more}: "
                f"{line[:60].strip()!r}; fix or delete it, or pass --recompute-corrupt "
                "to set it aside and run its cell again"
            )
        from dexnoma.atomic import atomic_write_text

        if corrupt:
            side = self.path.with_name(self.path.name + ".corrupt")
            kept = side.read_text() if side.is_file() else ""
            atomic_write_text(side, kept + "".join(line for _, line in corrupt))
            where = ", ".join(str(n) for n, _ in corrupt)
            warn(f"{self.path}: set aside corrupt line(s) {where} in {side.name}; "
                 "their cells run again")  # fmt: skip
        if "".join(good) != text:
            atomic_write_text(self.path, "".join(good))
        return records

    def append(self, record: dict) -> None:
        import os

        self.path.parent.mkdir(parents=True, exist_ok=True)
        with open(self.path, "a") as f:
            f.write(json.dumps(record, sort_keys=True) + "\n")
            f.flush()
            os.fsync(f.fileno())


def _check_resume(out: Path, config: ProtocolConfig, have_records: bool) -> None:
    from dexnoma import __version__
    from dexnoma.atomic import atomic_write_text
    from dexnoma.provenance import versions

    path = out / CONFIG_NAME
    try:
        previous = json.loads(path.read_text()) if path.is_file() else {}
    except ValueError:
        previous = {}
    if have_records:
        old = previous.get("resume_key")
        new = json.loads(json.dumps(config.resume_key()))
        if old is not None:
            old.setdefault("clearance", False)  # reports from before the step used raw samples
            old.setdefault("trial_rules", 1)  # before deterministic planning and safety stops
            if old.get("grasp_model") is None:  # no grasp-model cells yet: they may be added
                old["grasp_model"] = new.get("grasp_model")
            for key in ("loop", "max_pushes", "prob"):  # before those rows: none to differ
                old.setdefault(key, new[key])
            # a prediction's worlds change no choice: earlier rows predicted in sample
            if isinstance(old.get("prob"), dict):
                old["prob"].setdefault("predict_worlds", new["prob"]["predict_worlds"])
            # before the rankers had their own prior, they drew from the default gap's
            old.setdefault("prior", json.loads(json.dumps(asdict(PhysicsGap()))))
            old.setdefault("perception", "mesh")  # before the camera: the perturbed mesh
            old.setdefault("camera", new["camera"])
        if old is not None and old["trial_rules"] != new["trial_rules"]:
            raise ConfigError(
                f"{out} holds trials made under the rules of an earlier dexnoma (trial_rules "
                f"{old['trial_rules']}; now {new['trial_rules']}: planning seeded and bounded by "
                "work, collisions fail a trial, gap worlds keep the object standing); use a new "
                "--out folder"
            )
        if old is not None and old != new:
            diff = ", ".join(
                f"{k} {old.get(k)!r} → {v!r}" for k, v in new.items() if old.get(k) != v
            )
            raise ConfigError(
                f"{out} holds results made with other settings ({diff}); "
                "use a new --out folder or the same options"
            )
    doc = {
        "version": __version__,
        "versions": versions(),
        "config": config.to_dict(),
        "resume_key": config.resume_key(),
    }
    earlier = previous.get("earlier_versions", [])  # a resumed run keeps earlier runs' versions
    if previous.get("versions") and previous["versions"] != doc["versions"]:
        earlier = [*earlier, previous["versions"]]
    if earlier:
        doc["earlier_versions"] = earlier
    atomic_write_text(path, json.dumps(doc, indent=1))


# ------------------------------------------------------------------ the run


def _preflight(config: ProtocolConfig, shared) -> tuple[list[str], dict[str, str]]:
    """Methods to run and methods skipped (missing input), with a warning line each."""
    from dexnoma.hand.model import load_hand

    methods, skipped = [], {}
    shared.hand = load_hand("allegro")
    if any(m.startswith("dexnoma") or m == "noranking" for m in config.methods):
        from dexnoma.generative.checkpoint import load_model

        shared.model = load_model(config.model)  # a bad --model is an error (exit 2)
    if "grasp-model" in config.methods:
        from dexnoma.generative.checkpoint import (
            MODEL_FILE,
            load_model,
            shipped_grasp_model_path,
        )

        shipped = shipped_grasp_model_path()
        if config.grasp_model is None and not (shipped / MODEL_FILE).is_file():
            raise ConfigError(
                "method grasp-model needs --grasp-model RUN: the shipped grasp model is "
                f"missing from {shipped} (reinstall dexnoma)"
            )
        # a bad --grasp-model is an error (exit 2)
        shared.grasp_model = load_model(config.grasp_model or shipped)
    for name in config.methods:
        if name == "nn":
            from dexnoma.baselines.nearest import load_index, read_index_file, shipped_index

            if config.data is None:
                shared.nn_index = shipped_index()
                if shared.nn_index is None:
                    skipped[name] = "needs --data DATASET (no index is shipped with the model)"
                    warn(f"method nn skipped: it {skipped[name]}")
                    continue
            elif str(config.data).endswith(".npz"):
                shared.nn_index = read_index_file(config.data)
            else:
                shared.nn_index = load_index(config.data)  # a bad --data is an error (exit 2)
        methods.append(name)
    return methods, skipped


def run_protocol(
    objects: str,
    out: str | Path,
    config: ProtocolConfig,
    after_object: Callable[[ProtocolResult], None] | None = None,
    compute: bool = True,
    recompute_corrupt: bool = False,
    backend: str = "local",
    address: str | None = None,
    ray_workers: int | None = None,
) -> ProtocolResult:
    """Run (or resume) the protocol on a mesh folder or ``procedural:N[:SEED]``.

    ``after_object(result_so_far)`` is called after each object (e.g. to refresh the
    report). ``compute=False`` runs nothing and returns the finished cells only (a report
    of a run in progress). ``recompute_corrupt``: set corrupt lines of the results log
    aside and re-run their cells (``ResultLog``; by default they stop the run).
    ``backend``: ``local`` (this process) or ``ray`` (an object per task, on the cluster at
    ``address`` or a local Ray of ``ray_workers`` CPUs). Returns the records of every cell
    of this run's objects × directions × methods.
    """
    from dexnoma.data.units import list_objects

    if backend not in EVAL_BACKENDS:
        raise ConfigError(f"unknown backend {backend!r}; valid: {', '.join(EVAL_BACKENDS)}")
    config.validate()
    t0 = time.perf_counter()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    entries = list_objects(objects, out, seed=config.seed)
    log = ResultLog(out / RESULTS_NAME)
    done = log.load(recompute_corrupt=recompute_corrupt)
    _check_resume(out, config, bool(done))
    shared = SharedResources()
    methods, skipped = _preflight(config, shared)
    directions = direction_vectors(config.directions)
    infos: dict[str, dict] = {}  # object id -> info, of the objects the result shows
    new_cells = 0
    total = len(entries) * len(directions) * len(methods)
    counter = [sum(1 for e in entries for k in done if k[0] == e.object_id and k[2] in methods)]

    def snapshot() -> ProtocolResult:
        objects_info = [infos[e.object_id] for e in entries if e.object_id in infos]
        keys = [
            (o["object_id"], d, m)
            for o in objects_info
            for d in range(len(directions))
            for m in methods
        ]
        records = [done[k] for k in keys if k in done]
        return ProtocolResult(
            config,
            records,
            objects_info,
            methods,
            skipped,
            time.perf_counter() - t0,
            new_cells,
        )

    def add(record: dict) -> None:  # a finished cell: logged (fsynced) at once
        nonlocal new_cells
        log.append(record)
        done[cell_key(record)] = record
        new_cells += 1
        counter[0] += 1
        _progress(counter[0], total, record)

    def finish(info: dict) -> None:  # an object with cells to run is done
        infos[info["object_id"]] = info
        if after_object is not None:
            after_object(snapshot())

    work = []  # (entry, info, todo) of the objects with cells to run
    for entry in entries:
        info = {"object_id": entry.object_id, "path": entry.path}
        todo = [
            (d, m)
            for d in range(len(directions))
            for m in methods
            if (entry.object_id, d, m) not in done
        ]
        prior = [r for k, r in done.items() if k[0] == entry.object_id]
        if prior:
            info.update(category=prior[0].get("category"), extents=prior[0].get("extents"))
        if todo and compute:
            work.append((entry, info, todo))
        elif prior or not todo:
            infos[entry.object_id] = info
    if backend == "local":
        for entry, info, todo in work:
            info, records = _object_cells(entry, info, todo, config, shared, methods, out)
            for record in records:
                add(record)
            finish(info)
    elif work:
        from dexnoma.data.backends import ray_tasks

        tasks = {e.object_id: (e, info, todo, config, methods, out) for e, info, todo in work}
        for _, (info, records) in ray_tasks(_object_task, tasks, ray_workers, address):
            for record in records:
                add(record)
            finish(info)
    return snapshot()


def _object_cells(entry, info: dict, todo, config, shared, methods, out):
    """One object's info and its ``todo`` cells ``[(direction, method)]``' records, an
    iterator that runs each cell when it is reached (none if the object cannot load)."""
    directions = direction_vectors(config.directions)
    try:
        runner = ObjectRun(entry, config, shared, methods, out)
    except DexnomaError as exc:
        warn(f"object {entry.object_id} skipped: {exc}")
        return {**info, "error": str(exc)}, iter(())
    info = {**info, "category": runner.category, "extents": runner.extents}
    return info, (runner.cell(d, directions[d], name) for d, name in todo)


def one_cpu(config: ProtocolConfig) -> ProtocolConfig:
    """A Ray task's setting: torch on one thread, one roll-out thread unless ``workers``."""
    from dataclasses import replace

    import torch

    torch.set_num_threads(1)
    return replace(config, workers=1) if config.workers is None else config


def _object_task(entry, info, todo, config: ProtocolConfig, methods, out) -> tuple[dict, list]:
    """A Ray task: one object's cells on one CPU (its own models, one roll-out thread)."""
    from dataclasses import replace

    config = one_cpu(config)
    shared = SharedResources()
    _preflight(replace(config, methods=tuple(methods)), shared)
    info, records = _object_cells(entry, info, todo, config, shared, methods, out)
    return info, list(records)


def _progress(i: int, total: int, r: dict) -> None:
    cell = f"{r['successes']}/{r['num_trials']}" if r["feasible"] else "-"
    extra = f" error: {r['error']}" if r.get("error") else ""
    sys.stderr.write(
        f"[{i}/{total}] {r['object_id']} d{r['direction_index']} {r['method']}: {cell} "
        f"(feasible {r['num_feasible']}/{r['num_candidates']}) {r['seconds']['total']:.1f} s"
        f"{extra}\n"
    )
