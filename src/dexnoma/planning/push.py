"""The deployment job of §III-C: plan every candidate, rank the feasible ones, execute one.

    job = PushJob(mesh, parts, PushJobConfig())
    outcome = job.run(candidates_obj, u_world, placement)    # candidates (N, 25), object frame
    outcome.summary()                                         # feasible count, score, success

1. Plan each candidate with the arm (``CandidatePlanner``: IK, collision checks, OMPL);
   infeasible ones keep their reason.
2. Rank (``rank="eq3"``): simulate every feasible plan with the full arm and hand
   (threads, one ``MjData`` each) and score it with Eq. 3; the lowest V wins
   (``score`` averages the terms over several simulated worlds when given several).
   ``rank="random"`` picks a feasible plan uniformly (the "w/o ranking" ablation) and
   ``rank="first"`` the first feasible one (a single fixed pose).
3. Execute the chosen plan on ``actual`` (the object's true placement; default the
   nominal one the plans were made for) and judge it by the paper's criteria.

With a ``ranker`` (``planning/robust_rank.py``, ``dexnoma push --method dexnoma-prob``)
Eq. 3's best ``k`` are re-simulated in the ranker's K worlds and the highest lower bound
of the probability of success wins (``ranking/robust.py``).

How a plan is run is an ``Executor`` (``open_loop``, the paper's replay, by default);
``dexnoma.control`` passes the feedback push to ``rollouts``, ``decide`` and
``execute_chosen`` instead.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass, field, replace

import mujoco
import numpy as np

from dexnoma.errors import ConfigError
from dexnoma.planning.execute import ExecuteConfig, ExecutionResult, execute
from dexnoma.planning.plan import CandidatePlan, CandidatePlanner, PlanConfig
from dexnoma.planning.robot import ArmConfig
from dexnoma.planning.trajectory import JointTrajectory, TimingConfig, time_plan
from dexnoma.planning.world import ObjectPlacement, table_direction
from dexnoma.ranking.score import RankConfig, mean_terms, select
from dexnoma.sim.parallel import default_workers
from dexnoma.sim.scene import Scene, SceneConfig

RANK_MODES = ("eq3", "random", "first")

# how a plan runs: (scene, plan, its timed trajectory, the object's placement, the
# execute config, an MjData to continue or None, a recorder or None) -> ExecutionResult
Executor = Callable[..., ExecutionResult]


def open_loop(scene, plan, traj, placement, config, data=None, recorder=None):
    """The paper's execution: ``traj`` replayed blind (``planning/execute.py``)."""
    return execute(scene, traj, placement, plan.u_world, config, recorder=recorder, data=data)


@dataclass(frozen=True)
class PushJobConfig:
    """Everything the deployment decides with; saved as ``config.json`` beside outputs."""

    arm: ArmConfig = field(default_factory=ArmConfig)
    plan: PlanConfig = field(default_factory=PlanConfig)
    timing: TimingConfig = field(default_factory=TimingConfig)
    execute: ExecuteConfig = field(default_factory=ExecuteConfig)
    rank: RankConfig = field(default_factory=RankConfig)
    scene: SceneConfig = field(default_factory=SceneConfig)
    rank_mode: str = "eq3"
    workers: int | None = None
    seed: int = 0
    rollout_stop_early: bool = True  # a ranking roll-out ends once its verdict is settled

    def validate(self) -> None:
        if self.rank_mode not in RANK_MODES:
            raise ConfigError(f"unknown ranking {self.rank_mode!r}; valid: {', '.join(RANK_MODES)}")
        self.rank.validate()
        self.arm.validate()

    def with_push_distance(self, distance: float) -> PushJobConfig:
        """The same job for a push of ``distance`` m (multi-step segments)."""
        return replace(
            self,
            plan=replace(self.plan, push_distance=distance),
            execute=replace(self.execute, push_distance=distance),
        )

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class PushOutcome:
    """Plans, Eq. 3 terms and scores (NaN where not simulated), the choice and its run."""

    plans: list[CandidatePlan]
    terms: list[dict | None]
    scores: np.ndarray
    chosen: int | None
    trajectory: JointTrajectory | None
    execution: ExecutionResult | None
    timings: dict[str, float]
    robust: dict | None = None  # the two-stage ranking's second stage (``ranker``)

    @property
    def feasible(self) -> np.ndarray:
        return np.array([p.feasible for p in self.plans], dtype=bool)

    def reasons(self) -> dict[str, int]:
        out: dict[str, int] = {}
        for p in self.plans:
            out[p.reason] = out.get(p.reason, 0) + 1
        return out

    def summary(self) -> dict:
        ex = self.execution
        return {
            "num_candidates": len(self.plans),
            "num_feasible": int(self.feasible.sum()),
            "infeasible_reasons": {k: v for k, v in self.reasons().items() if k != "ok"},
            "chosen": self.chosen,
            "chosen_score": None if self.chosen is None else _finite(self.scores[self.chosen]),
            "chosen_terms": None if self.chosen is None else self.terms[self.chosen],
            "success": bool(ex.success) if ex is not None else False,
            "reason": ex.reason if ex is not None else "infeasible",
            "distance_to_target": None if ex is None else round(ex.distance_to_target, 4),
            "rotation_deg": None if ex is None else round(ex.rotation_deg, 2),
            "collision": None if ex is None else ex.collision,
            "seconds": {k: round(v, 3) for k, v in self.timings.items()},
            **({"robust": self.robust} if self.robust is not None else {}),
        }


def _finite(x: float) -> float | None:
    return round(float(x), 4) if np.isfinite(x) else None


class PushJob:
    """Plans and executes pushes of one object (its arm scene is compiled once)."""

    def __init__(
        self,
        mesh,
        parts,
        config: PushJobConfig | None = None,
        placement: ObjectPlacement | None = None,
    ):
        self.config = PushJobConfig() if config is None else config
        self.config.validate()
        self.planner = CandidatePlanner(
            mesh,
            parts,
            placement or ObjectPlacement(),
            self.config.arm,
            self.config.plan,
            self.config.scene,
        )
        self.scene = self.planner.scene
        self.ranker = None  # a second ranking stage (planning/robust_rank.py), or None

    def set_config(self, config: PushJobConfig) -> None:
        """Use ``config`` from now on (same arm and scene; e.g. another push distance)."""
        if config.arm != self.config.arm or config.scene != self.config.scene:
            raise ConfigError("set_config cannot change the arm or the scene; make a new job")
        config.validate()
        self.config = config
        self.planner.config = config.plan

    def plan_all(
        self,
        candidates: np.ndarray,
        u_world,
        placement: ObjectPlacement,
        q_start: np.ndarray | None = None,
    ) -> list[CandidatePlan]:
        """Plan each candidate ``(N, 9 + J)`` for ``placement`` (approach from ``q_start``),
        each seeded from this job's ``seed`` and the candidate itself."""
        self.planner.set_placement(placement)
        seed = self.config.seed
        return [self.planner.plan(p, u_world, q_start=q_start, seed=seed) for p in candidates]

    def timed(self, plan: CandidatePlan) -> JointTrajectory:
        c = self.config.plan
        steps = {"descend": c.descend_step, "push": c.push_step}
        return time_plan(plan, steps, self.config.timing)

    def rollouts(
        self,
        plans: list[CandidatePlan],
        placement: ObjectPlacement,
        scene: Scene | None = None,
        executor: Executor | None = None,
    ) -> list[ExecutionResult | None]:
        """Simulate every feasible plan with the arm (threads); ``None`` for infeasible.

        A roll-out starts at the approach pose (the free-space approach is checked by the
        planner, and skipping it halves the simulated time), and with
        ``rollout_stop_early`` ends once its verdict is settled (``ExecuteConfig``).
        ``scene``: the world to simulate in (default this job's; a perturbed copy for
        ranking under a gap); ``executor``: how a plan runs (default ``open_loop``)."""
        idx = [i for i, p in enumerate(plans) if p.feasible]
        workers = default_workers() if self.config.workers is None else self.config.workers
        scene = self.scene if scene is None else scene
        config = replace(self.config.execute, stop_early=self.config.rollout_stop_early)
        run = open_loop if executor is None else executor

        def one(i: int) -> ExecutionResult:
            p = plans[i]
            traj = self.timed(p).starting_at("descend")  # the approach is checked already
            return run(scene, p, traj, placement, config)

        out: list[ExecutionResult | None] = [None] * len(plans)
        if workers <= 1 or len(idx) <= 1:
            results = [one(i) for i in idx]
        else:
            with ThreadPoolExecutor(max_workers=workers) as pool:
                results = list(pool.map(one, idx))
        for i, r in zip(idx, results, strict=True):
            out[i] = r
        return out

    def score(
        self, plans: list[CandidatePlan], worlds: list[list], u_world: np.ndarray
    ) -> tuple[list, np.ndarray]:
        """Eq. 3 terms of every plan averaged over the roll-outs ``worlds`` (one list of
        :meth:`rollouts` results per world) and their scores ``(N,)`` (NaN: infeasible)."""
        palms = [p.T_world_palm for p in plans]
        terms = mean_terms(worlds, palms, u_world, self.scene.hand.palm_normal)
        scores = np.array([np.nan if t is None else self.config.rank.score(t) for t in terms])
        return terms, scores

    def choose(self, plans: list[CandidatePlan], scores: np.ndarray | None) -> int | None:
        """The plan this job's ``rank_mode`` picks: the lowest score (``eq3``), a seeded
        random feasible one (``random``) or the first feasible (``first``)."""
        feasible = np.array([p.feasible for p in plans], dtype=bool)
        if self.config.rank_mode == "eq3":
            return select(scores, feasible)
        if not feasible.any():
            return None
        ids = np.flatnonzero(feasible)
        rng = np.random.default_rng(self.config.seed)
        return int(ids[0] if self.config.rank_mode == "first" else rng.choice(ids))

    def run(
        self,
        candidates: np.ndarray,
        u_world,
        placement: ObjectPlacement | None = None,
        actual: ObjectPlacement | None = None,
        q_start: np.ndarray | None = None,
        data: mujoco.MjData | None = None,
        recorder=None,
        execute_scene: Scene | None = None,
    ) -> PushOutcome:
        """Plan, rank and execute a push of ``placement``'s object along ``u_world``.

        ``actual``: where the object really is at execution (noise trials). ``data``: an
        ``MjData`` of this job's scene to continue (multi-step); the execution then starts
        from its state instead of a reset. ``execute_scene``: the world that executes
        (the true mesh, perturbed physics: ``dexnoma.sim.reality``); default this job's.
        """
        outcome = self.decide(candidates, u_world, placement or ObjectPlacement(), q_start)
        return self.execute_chosen(
            outcome, actual or placement or ObjectPlacement(), data=data, recorder=recorder,
            scene=execute_scene,
        )  # fmt: skip

    def decide(
        self,
        candidates: np.ndarray,
        u_world,
        placement: ObjectPlacement,
        q_start: np.ndarray | None = None,
        executor: Executor | None = None,
    ) -> PushOutcome:
        """Plan ``candidates (N, 9 + J)`` for ``placement`` and rank them (roll-outs run by
        ``executor``): the outcome without its execution (``execute_chosen`` runs it)."""
        cfg = self.config
        u = table_direction(u_world)
        candidates = np.asarray(candidates, dtype=np.float64)
        if candidates.ndim != 2 or candidates.shape[0] == 0:
            raise ConfigError("push needs at least one candidate pose (N, 25)")
        timings: dict[str, float] = {}
        t0 = time.perf_counter()
        plans = self.plan_all(candidates, u, placement, q_start)
        timings["plan"] = time.perf_counter() - t0
        terms: list[dict | None] = [None] * len(plans)
        scores = np.full(len(plans), np.nan)
        t0 = time.perf_counter()
        robust = None
        if cfg.rank_mode == "eq3":
            rolls = self.rollouts(plans, placement, executor=executor)
            terms, scores = self.score(plans, [rolls], u)
        chosen = self.choose(plans, scores)
        if cfg.rank_mode == "eq3" and self.ranker is not None:
            chosen, robust = self.ranker.choose(self, plans, scores, placement, executor)
        timings["rank"] = time.perf_counter() - t0
        return PushOutcome(plans, terms, scores, chosen, None, None, timings, robust)

    def execute_chosen(
        self,
        outcome: PushOutcome,
        actual: ObjectPlacement,
        data: mujoco.MjData | None = None,
        recorder=None,
        scene: Scene | None = None,
        executor: Executor | None = None,
    ) -> PushOutcome:
        """``outcome`` with its chosen plan executed by ``executor`` (default
        ``open_loop``; ``run``'s other arguments); unchanged when nothing was feasible."""
        if outcome.chosen is None:
            return outcome
        t0 = time.perf_counter()
        plan = outcome.plans[outcome.chosen]
        traj = self.timed(plan)
        run = open_loop if executor is None else executor
        scene = self.scene if scene is None else scene
        result = run(scene, plan, traj, actual, self.config.execute, data, recorder)
        timings = dict(outcome.timings, execute=time.perf_counter() - t0)
        return replace(outcome, trajectory=traj, execution=result, timings=timings)
