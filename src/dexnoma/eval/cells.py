"""One object's cells of the protocol (``dexnoma.eval.protocol``): plan and rank once on
the nominal placement in the planning world, execute on every trial's world, measure the
chosen pose, render the first trial.

    run = ObjectRun(entry, config, SharedResources(), methods, out)
    record = run.cell(direction_index, u_world, "dexnoma")     # one JSON-able dict

The planning world is the object as perceived (``objects/perceive.py``) under the reality
gap, the true mesh in nominal mode; every trial executes on the true mesh, at its noisy
placement and, under the gap, in its own perturbed physics (``sim/reality.py``). Methods
with the same pose source share the candidates, the plans and the ranking roll-outs of a
direction (``dexnoma``, ``dexnoma-eq3``, ``noranking`` differ only in the choice), so
their comparison is paired; ``seconds`` charges each method the full cost of what it uses.

A record (one line of ``results.jsonl``) holds the object (id, path, kind, extents), the
direction, the method, ``reality``, the candidates (``num_candidates``, ``num_feasible``,
``infeasible_reasons``), the choice (``chosen``, ``chosen_score``, ``chosen_terms``,
``pose_object_frame``), ``predicted`` (the ranking's roll-out(s) of the chosen plan in the
planning world(s)), ``feasible``, ``trials`` (placement, world, success, reason, distance,
rotation, collisions per trial), ``successes``, ``metrics``, ``frames``,
``sampling_seconds`` and ``seconds`` per stage; ``plans_digest`` (a fingerprint of every
candidate's plan: two runs that planned alike show the same) and ``num_time_capped`` (plans
whose search hit its safety-net time cap: 0 unless a query ran away); ``error`` is the
one-line message when the method could not run.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from dexnoma.errors import ConfigError, DexnomaError
from dexnoma.eval.cell_parts import (
    episode_trial_dict,
    pose_metrics,
    predicted,
    provenance,
    render_frames,
    trial_dict,
    warn,
)
from dexnoma.eval.config import (
    ProtocolConfig,
    cell_seed,
    hash_seed,
    perception_seed,
    rank_scales,
    rank_tracker_seed,
    rank_worlds,
    tracker_seed,
    trial_placements,
    trial_worlds,
)
from dexnoma.sim.reality import standing_draw


@dataclass
class SharedResources:
    """What every object's MethodContext shares: the models, the hand, the nn index."""

    model: object = None
    grasp_model: object = None
    hand: object = None
    nn_index: object = None
    frames_ok: bool = True

    def prime(self, ctx) -> None:
        if self.hand is not None:
            ctx.cache["hand"] = self.hand
        if self.model is not None:
            ctx.cache["model"] = self.model
        if self.grasp_model is not None:
            ctx.cache["grasp_model"] = self.grasp_model
        if self.nn_index is not None:
            from dexnoma.baselines.nearest import attach_dataset

            attach_dataset(ctx, self.nn_index)


class ObjectRun:
    """One object's worlds (planning, executing, the ranking's), job and context."""

    def __init__(self, entry, config: ProtocolConfig, shared: SharedResources, methods, out: Path):
        from dexnoma.baselines.methods import MethodContext
        from dexnoma.objects.category import categorize
        from dexnoma.objects.decompose import convex_decomposition
        from dexnoma.objects.load import load_object
        from dexnoma.planning.push import PushJob, PushJobConfig
        from dexnoma.planning.world import ObjectPlacement

        self.entry, self.config, self.out, self.shared = entry, config, out, shared
        self.mesh, _ = load_object(entry.path)
        self.parts = list(convex_decomposition(self.mesh).parts)
        self.extents = [round(float(e), 5) for e in self.mesh.extents]
        self.category = categorize(self.mesh.extents)
        x, y, yaw_deg = config.nominal
        self.nominal = ObjectPlacement(float(x), float(y), math.radians(yaw_deg))
        self.seen, self.seen_parts = self.mesh, self.parts
        self.seen_cloud = self.camera = None
        if config.reality.enabled:
            self._perceive()
        self.ctx = MethodContext(
            self.seen,
            model_path=config.model,
            steps=config.steps,
            clearance=config.clearance,
            parts=self.seen_parts,
        )
        shared.prime(self.ctx)
        if self.seen_cloud is not None:  # the model conditions on what the camera saw
            self.ctx.cache["cloud"] = self.seen_cloud
        self.base = replace(
            PushJobConfig().with_push_distance(config.push_distance), workers=config.workers
        )
        self.job = PushJob(self.seen, self.seen_parts, self.base, self.nominal)
        self.true_scene = self.job.scene
        if config.reality.enabled:
            from dexnoma.planning.robot import build_arm_scene

            self.true_scene = build_arm_scene(self.mesh, self.parts, self.base.arm, self.base.scene)
        self._cache: dict = {}
        self._rank_scenes: list | None = None
        self._sdf: dict = {}

    def _perceive(self) -> None:
        """The planning world's object under the gap: the perturbed mesh (``--perception
        mesh``), or the camera's reconstruction of the true object at the nominal
        placement, planned where the camera sees it (``depth``: ``self.nominal`` becomes
        the perceived placement; the trials still stand around the true one)."""
        from dexnoma.objects.decompose import convex_decomposition
        from dexnoma.objects.perceive import perceived_mesh, surface_deviation

        config = self.config
        seed = perception_seed(config.seed, self.entry.object_id)
        if config.perception == "depth":
            from dexnoma.objects.pointcloud import to_point_cloud
            from dexnoma.perception.pipeline import seen_in_true_frame

            true = self.nominal
            seen = config.camera.perceive(self.mesh, true, seed)
            self.seen, self.nominal = seen.mesh, seen.placement
            self.seen_cloud = to_point_cloud(seen.cloud_obj, 4096, seed=0)
            self.perception_rms = surface_deviation(seen_in_true_frame(seen, true), self.mesh)
            self.camera = {
                "offset_mm": round(1e3 * math.hypot(seen.placement.x - true.x,
                                                    seen.placement.y - true.y), 3),
                "seen_points": seen.num_points,
                "seconds": {k: round(v, 4) for k, v in seen.seconds.items()},
            }  # fmt: skip
        else:
            self.seen = perceived_mesh(self.mesh, config.reality.perception, seed)
            self.perception_rms = surface_deviation(self.seen, self.mesh)
        self.seen_parts = list(convex_decomposition(self.seen).parts)

    def _cached(self, key, fn):
        """``(value, seconds)`` of ``fn()``, computed once per key."""
        if key not in self._cache:
            t0 = time.perf_counter()
            value = fn()
            self._cache[key] = (value, time.perf_counter() - t0)
        return self._cache[key]

    def _sample(self, method, d: int, u_obj: np.ndarray, seed: int):
        """Candidates of ``method`` (shared by methods with the same source) and latency."""
        from dexnoma.eval.latency import time_callable

        def make():
            box = {}

            def call():
                box["poses"] = method.candidates(self.ctx, u_obj, self.config.n, seed)

            lat = time_callable(call, repeats=1, warmup=0)
            return np.asarray(box["poses"], dtype=np.float64), lat.mean_s

        return self._cached(("sample", method.candidates, d), make)[0]

    def _plans(self, method, d: int, candidates: np.ndarray, u: np.ndarray):
        return self._cached(
            ("plan", method.candidates, d),
            lambda: self.job.plan_all(candidates, u, self.nominal),
        )

    def _rank_world_scenes(self) -> list:
        """K scenes of the perceived mesh scaled per axis (the ranking's geometry draws)."""
        if self._rank_scenes is None:
            from dexnoma.planning.robust_rank import scaled_arm_scenes

            scales = rank_scales(self.config, self.entry.object_id)
            self._rank_scenes = scaled_arm_scenes(self.seen, self.seen_parts, scales, self.base)
        return self._rank_scenes

    def _rollouts(self, method, d: int, plans) -> tuple[list[list], float]:
        """The ranking roll-outs of every feasible plan: one list per world (closed loop:
        the feedback push with the ranking's own tracker stream)."""
        if method.closed:
            return self._cached(
                ("rollout-closed", method.candidates, d),
                lambda: [self.job.rollouts(plans, self.nominal, executor=self._ranking(d))],
            )
        if not method.worlds:
            return self._cached(
                ("rollout", method.candidates, d),
                lambda: [self.job.rollouts(plans, self.nominal)],
            )

        def run_worlds():
            return [
                self.job.rollouts(plans, placement, scene=scene)
                for scene, placement in self.rank_world_pairs(d, self.config.rank_worlds)
            ]

        return self._cached(("rollout-worlds", method.candidates, d), run_worlds)

    def rank_world_pairs(self, d: int, count: int) -> list[tuple]:
        """The rankers' first ``count`` worlds of direction ``d`` (``rank_worlds``) as
        ``[(scene, placement)]``: a scaled perceived mesh's scene with the world's physics."""
        from dexnoma.sim.reality import perturbed_scene

        scenes = self._rank_world_scenes()
        return [
            (perturbed_scene(scenes[k % len(scenes)], w.physics), w.placement)
            for k, w in enumerate(
                rank_worlds(self.config, self.entry.object_id, d, count, self._centre())
            )
        ]

    def _centre(self) -> tuple[float, float, float] | None:
        """Where the planning world has the object, ``(x, y, yaw_deg)``, when it is not the
        nominal placement (``--perception depth``); else None."""
        if self.camera is None:
            return None
        return (self.nominal.x, self.nominal.y, math.degrees(self.nominal.yaw))

    def _stage_two(self, method, d: int, plans, scores: np.ndarray):
        """``dexnoma-prob``'s second stage (``ranking.robust.robust_choice``) in the
        ``prob.worlds`` sampled worlds of this direction (``dexnoma-prob-closed``: closed-
        loop roll-outs, as its first stage's), and its seconds."""
        from dexnoma.ranking.robust import robust_choice

        prob = self.config.prob

        def run():
            # the first K choose, the rest predict
            worlds = self.rank_world_pairs(d, prob.worlds + prob.predict_worlds)
            executor = self._ranking(d) if method.closed else None  # closed: the feedback push
            choosing, heldout = worlds[: prob.worlds], worlds[prob.worlds :]
            return robust_choice(self.job, plans, scores, choosing, prob, executor, heldout)

        kind = "rollout-prob-closed" if method.closed else "rollout-prob"
        return self._cached((kind, method.candidates, d), run)

    def source_plans(self, method, d: int, u_world: np.ndarray):
        """``(candidates, sampling seconds, plans, planning seconds)`` of ``method``'s pose
        source in cell ``d`` (cached: shared by the rows of one source, the ceiling's
        hindsight and the benchmarks); the job is left configured for ``method``."""
        from dexnoma.planning.world import table_direction
        from dexnoma.ranking.score import rank_config

        cfg = self.config
        seed = cell_seed(cfg.seed, self.entry.object_id, d)
        u_obj = self.nominal.direction_to_object(u_world)
        candidates, latency = self._sample(method, d, u_obj, seed)
        if candidates.ndim != 2 or candidates.shape[0] == 0:
            raise ConfigError("push needs at least one candidate pose (N, 25)")
        score = rank_config(method.score or cfg.rank, self.base.rank)
        self.job.set_config(replace(self.base, rank_mode=method.rank_mode, seed=seed, rank=score))
        plans, seconds = self._plans(method, d, candidates, table_direction(u_world))
        return candidates, latency, plans, seconds

    def _trial_scenes(self, d: int, worlds: list):
        from dexnoma.sim.reality import perturbed_scene

        return self._cached(
            ("trial-scenes", d),
            lambda: [
                self.true_scene if w is None else perturbed_scene(self.true_scene, w)
                for w in worlds
            ],
        )[0]

    def cell(self, d: int, u_world: np.ndarray, name: str) -> dict:
        from dexnoma.baselines.methods import get_method
        from dexnoma.planning.execute import execute
        from dexnoma.planning.plan import plans_digest
        from dexnoma.planning.push import PushOutcome
        from dexnoma.planning.world import table_direction

        cfg = self.config
        method = get_method(name)
        t0 = time.perf_counter()
        seed = cell_seed(cfg.seed, self.entry.object_id, d)
        placements = trial_placements(cfg, self.entry.object_id, d)
        worlds = [  # as applied: a centre-of-mass shift that keeps the object standing
            w if w is None else standing_draw(self.true_scene, w)
            for w in trial_worlds(cfg, self.entry.object_id, d)
        ]
        record = {
            "object_id": self.entry.object_id,
            "path": self.entry.path,
            "category": self.category,
            "extents": self.extents,
            "direction_index": d,
            "direction_deg": round(math.degrees(math.atan2(u_world[1], u_world[0])) % 360, 3),
            "u_world": [round(float(v), 6) for v in u_world],
            "method": name,
            "rank_mode": method.rank_mode,
            "reality": cfg.reality.mode,
            "seed": seed,
            "num_trials": cfg.trials,
            "num_candidates": 0,
            "num_feasible": 0,
            "feasible": False,
            "successes": 0,
            "trials": [],
            "error": None,
        }
        if cfg.reality.enabled:
            record["perception_rms_mm"] = round(1e3 * self.perception_rms, 3)
            record["perception"] = cfg.perception
            if self.camera is not None:
                record["camera"] = self.camera
        timings: dict[str, float] = {}
        try:
            u = table_direction(u_world)
            candidates, latency, plans, timings["plan"] = self.source_plans(method, d, u_world)
            record["sampling_seconds"] = round(latency, 4)
            record["sampling_seconds_per_pose"] = round(latency / max(len(candidates), 1), 6)
            record.update(provenance(name, cfg, self.ctx))
            record["plans_digest"] = plans_digest(plans)
            record["num_time_capped"] = sum(p.time_capped for p in plans)
            terms: list = [None] * len(plans)
            scores = np.full(len(plans), np.nan)
            rolls = prediction = None  # prediction: dexnoma-prob's, from its held-out worlds
            if method.rank_mode == "eq3":
                rolls, timings["rank"] = self._rollouts(method, d, plans)
                terms, scores = self.job.score(plans, rolls, u)
            chosen = self.job.choose(plans, scores)
            if method.prob:
                (chosen, record["robust"], predicting), seconds = self._stage_two(
                    method, d, plans, scores
                )
                prediction = predicted(predicting)  # the held-out worlds' roll-outs
                timings["rank"] += seconds
        except DexnomaError as exc:
            record["error"] = str(exc)
            record["seconds"] = {"total": round(time.perf_counter() - t0, 3)}
            return record
        results: list = [None] * len(placements)
        traj = None
        outcome = PushOutcome(plans, terms, scores, chosen, None, None, timings)
        if chosen is not None:
            t1 = time.perf_counter()
            traj = self.job.timed(plans[chosen])
            scenes = self._trial_scenes(d, worlds)
            if method.closed:
                results = self._episodes(
                    method, d, u, outcome, candidates, placements, scenes, seed
                )
            else:
                results = [
                    execute(scenes[i], traj, pl, u, self.job.config.execute)
                    for i, pl in enumerate(placements)
                ]
            timings["execute"] = time.perf_counter() - t1
            record["predicted"] = (
                prediction if method.prob else self._predicted(method, d, plans, chosen, rolls)
            )
        summary = outcome.summary()
        keys = ("num_candidates", "num_feasible", "infeasible_reasons", "chosen")
        record.update({k: summary[k] for k in (*keys, "chosen_score", "chosen_terms")})
        record["feasible"] = chosen is not None
        as_dict = episode_trial_dict if method.closed else trial_dict
        record["trials"] = [
            as_dict(i, pl, r, w)
            for i, (pl, r, w) in enumerate(zip(placements, results, worlds, strict=True))
        ]
        record["successes"] = int(sum(t["success"] for t in record["trials"]))
        if chosen is not None:
            record["pose_object_frame"] = [round(float(v), 6) for v in candidates[chosen]]
            if cfg.metrics:
                hand = self.ctx.hand()
                record["metrics"] = pose_metrics(hand, self.seen, self._sdf, candidates, chosen)
            if cfg.frames and self.shared.frames_ok:
                first = results[0].pushes[-1] if method.closed else results[0]
                record["frames"] = self._frames(record, plans[chosen], traj, first,
                                                placements[0], u_world)  # fmt: skip
        record["seconds"] = {k: round(v, 3) for k, v in timings.items()}
        record["seconds"]["sample"] = round(latency, 3)
        record["seconds"]["total"] = round(time.perf_counter() - t0, 3)
        return record

    def _predicted(self, method, d: int, plans, chosen: int, rolls) -> dict | None:
        """The ranking's prediction for the chosen plan: its roll-out(s) in the planning
        world(s); for a method that does not rank, the shared roll-outs of its source or
        one roll-out of the chosen plan."""
        if rolls is None:
            kind = "rollout-closed" if method.closed else "rollout"
            shared = self._cache.get((kind, method.candidates, d))
            if shared is None:
                executor = self._ranking(d) if method.closed else None
                one = self.job.rollouts([plans[chosen]], self.nominal, executor=executor)
                return predicted(one)
            rolls = shared[0]
        return predicted([w[chosen] for w in rolls])

    def _ranking(self, d: int):
        """The closed-loop ranking's executor: the feedback push, every roll-out of the
        direction with the same tracker draw (its own stream, not a trial's)."""
        from dexnoma.control.feedback import controller_for, feedback_executor
        from dexnoma.control.tracker import PoseTracker

        stream = rank_tracker_seed(self.config.seed, self.entry.object_id, d)
        tracker = self.config.loop.tracker
        controller = controller_for(self.job, self.config.loop)
        return feedback_executor(controller, lambda: PoseTracker(tracker, stream), self.nominal)

    def _episodes(self, method, d, u, outcome, candidates, placements, scenes, seed) -> list:
        """One closed-loop episode per trial (``control/episode.py``): the cell's chosen
        plan first, then recovery pushes sampled by ``method`` at the tracked pose; the
        tracker streams are the trial's, the same for every closed-loop method."""
        from dexnoma.control.episode import EpisodeConfig, run_episode
        from dexnoma.control.tracker import PoseTracker

        cfg, oid = self.config, self.entry.object_id
        episodes = []
        for i, pl in enumerate(placements):

            def recover(placement, u_obj, k, i=i):
                return method.candidates(self.ctx, u_obj, cfg.n, hash_seed("recover", seed, i, k))

            tracker = PoseTracker(cfg.loop.tracker, tracker_seed(cfg.seed, oid, d, i))
            episodes.append(
                run_episode(
                    self.job,
                    cfg.loop,
                    recover,
                    scenes[i],
                    self.nominal,
                    pl,
                    u,
                    tracker,
                    EpisodeConfig(max_pushes=cfg.max_pushes),
                    first=outcome,
                )  # fmt: skip
            )
        return episodes

    def _frames(self, record, plan, traj, ex, placement, u_world) -> dict:
        try:
            return render_frames(
                self.true_scene, record, plan, traj, ex, placement, u_world, self.out
            )
        except (DexnomaError, RuntimeError) as exc:  # no OpenGL: results still count
            warn(f"no frames rendered ({exc}); continuing without them")
            self.shared.frames_ok = False
            return {}
