"""What decides a protocol run, and its seeded draws (``dexnoma.eval.protocol`` runs it).

    config = ProtocolConfig(methods=("dexnoma", "noranking"), reality=RealityGap("gap"))
    placements = trial_placements(config, "mug", 1)      # T ObjectPlacements, every method
    worlds = trial_worlds(config, "mug", 1)              # T PhysicsDraws (None: nominal)
    rank_worlds(config, "mug", 1)                        # K (PhysicsDraw, placement, scale)

Every draw is seeded by ``(seed, object, direction[, trial])`` only, never by the method,
so all methods meet the same placements and worlds (paired comparisons). The ranking's own
worlds (``dexnoma-robust``) come from a separate stream, independent of the evaluation's.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import asdict, dataclass, field

import numpy as np

from dexnoma.control.feedback import LoopConfig
from dexnoma.errors import ConfigError
from dexnoma.eval.defaults import DEFAULT_METHODS
from dexnoma.perception.pipeline import SimulatedCamera
from dexnoma.ranking.robust import ProbRankConfig
from dexnoma.sim.reality import PhysicsDraw, PhysicsGap, RealityGap, draw_physics

PERCEPTION_MODES = ("mesh", "depth")


@dataclass(frozen=True)
class NoiseConfig:
    """Placement noise per trial: uniform in ``±xy`` m on x and y and ``±yaw_deg`` about z."""

    xy: float = 0.01
    yaw_deg: float = 5.0


@dataclass(frozen=True)
class ProtocolConfig:
    """Everything that decides a protocol run (saved as ``REPORT/config.json``).

    ``nominal``: the object's placement ``(x, y, yaw_deg)`` the plans are made for; ``n``:
    candidates sampled per cell by the model methods (and the cap of ``nn``); ``clearance``:
    the models' samples pass through the clearance step (``generative/clearance.py``);
    ``data``: the dataset ``nn`` retrieves from (default the shipped index);
    ``grasp_model``: the model of the ``grasp-model`` baseline (default: the shipped one);
    ``frames``: render the first trial of every feasible cell; ``metrics``: survey metrics
    of the chosen pose; ``reality``: the gap between the planning and the executing world
    (``dexnoma.sim.reality``); ``rank``: the score of ``dexnoma`` and ``dexnoma-robust``
    (``eq3`` or ``eq3+fail``); ``rank_worlds``: K, the sampled worlds of ``dexnoma-robust``;
    ``loop`` (the feedback push and its tracker) and ``max_pushes``: the closed-loop rows;
    ``prob``: the two-stage ranking of ``dexnoma-prob`` (``ranking/robust.py``); ``prior``:
    the physics the rankers' sampled worlds are drawn from (the standard gap, also when
    the trials run in a wider one, ``--reality wide``); ``perception``: what sampling,
    planning and ranking see under the gap: ``mesh`` (the perturbed closed mesh,
    ``objects/perceive.py``) or ``depth`` (``camera``'s simulated view of the true object
    at the nominal placement, reconstructed: ``perception/pipeline.py``).
    """

    methods: tuple[str, ...] = DEFAULT_METHODS
    directions: int = 3
    trials: int = 5
    n: int = 200
    push_distance: float = 0.2
    nominal: tuple[float, float, float] = (0.0, 0.0, 0.0)
    noise: NoiseConfig = field(default_factory=NoiseConfig)
    seed: int = 0
    model: str | None = None
    steps: int = 10
    clearance: bool = True
    data: str | None = None
    grasp_model: str | None = None
    workers: int | None = None
    frames: bool = True
    metrics: bool = True
    reality: RealityGap = field(default_factory=RealityGap)
    rank: str = "eq3+fail"
    rank_worlds: int = 4
    loop: LoopConfig = field(default_factory=LoopConfig)
    max_pushes: int = 3
    prob: ProbRankConfig = field(default_factory=ProbRankConfig)
    prior: PhysicsGap = field(default_factory=PhysicsGap)
    perception: str = "mesh"
    camera: SimulatedCamera = field(default_factory=SimulatedCamera)

    def validate(self) -> None:
        from dexnoma.baselines.methods import METHODS, get_method
        from dexnoma.ranking.score import rank_config

        if not self.methods:
            raise ConfigError(f"--methods is empty; valid: {', '.join(METHODS)}")
        for name in self.methods:
            get_method(name)
        if len(set(self.methods)) != len(self.methods):
            raise ConfigError(f"--methods lists a method twice: {','.join(self.methods)}")
        for name, value, low in (
            ("--directions", self.directions, 1),
            ("--trials", self.trials, 1),
            ("--n", self.n, 1),
            ("--steps", self.steps, 1),
            ("--rank-worlds", self.rank_worlds, 1),
            ("--max-pushes", self.max_pushes, 1),
        ):
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise ConfigError(f"{name} must be an integer >= {low}, got {value!r}")
        if not (0.0 < self.push_distance <= 0.5):
            raise ConfigError(f"push distance must be in (0, 0.5] m, got {self.push_distance}")
        if self.noise.xy < 0 or self.noise.yaw_deg < 0 or self.noise.xy > 0.05:
            raise ConfigError("placement noise must be >= 0 (and at most 5 cm in x, y)")
        self.reality.validate()
        self.loop.validate()
        self.prob.validate()
        self.prior.validate()
        self.camera.validate()
        rank_config(self.rank)
        if self.perception not in PERCEPTION_MODES:
            raise ConfigError(f"--perception {self.perception!r}: use mesh or depth")
        if self.perception == "depth":
            if not self.reality.enabled:
                raise ConfigError("--perception depth is part of the gap; drop --reality nominal")
            closed = [m for m in self.methods if get_method(m).closed]
            if closed:
                raise ConfigError(
                    f"--perception depth runs open-loop rows only (not {','.join(closed)}): "
                    "the tracker does not yet follow the reconstruction's frame; add "
                    "--perception mesh"
                )

    def resume_key(self) -> dict:
        """The settings a report folder is bound to (methods and objects may be added),
        and the version of the rules its trials were made under (``TRIAL_RULES``)."""
        d = asdict(self)
        for k in ("methods", "data", "workers", "frames", "metrics"):
            d.pop(k)
        d["nominal"] = list(d["nominal"])
        d["trial_rules"] = TRIAL_RULES
        return d

    def to_dict(self) -> dict:
        d = asdict(self)
        d["methods"] = list(self.methods)
        d["nominal"] = list(self.nominal)
        return d


# 2: planning seeded per query and bounded by work, collisions stop a trial (1: before)
# 3: a gap world's centre-of-mass shift keeps the object standing (sim/reality.py)
TRIAL_RULES = 3


def direction_vectors(k: int) -> list[np.ndarray]:
    """``k`` world push directions ``(3,)`` evenly spaced on the circle, starting at +x."""
    from dexnoma.data.units import direction_angles

    return [np.array([math.cos(a), math.sin(a), 0.0]) for a in direction_angles(k)]


def hash_seed(*parts) -> int:
    """A 31-bit seed from any parts (sha256 of their ``str``, joined by ``:``)."""
    digest = hashlib.sha256(":".join(str(p) for p in parts).encode()).digest()
    return int.from_bytes(digest[:4], "little") & 0x7FFFFFFF


def cell_seed(seed: int, object_id: str, direction_index: int) -> int:
    """The seed of one (object, direction): the same for every method (paired samples)."""
    return hash_seed(seed, object_id, direction_index)


def tracker_seed(seed: int, object_id: str, direction_index: int, trial: int) -> int:
    """The tracker stream of one trial: the same for every closed-loop method (paired)."""
    return hash_seed("tracker", seed, object_id, direction_index, trial)


def rank_tracker_seed(seed: int, object_id: str, direction_index: int) -> int:
    """The tracker stream of the closed-loop ranking's roll-outs of one (object,
    direction), independent of the trials' streams."""
    return hash_seed("rank-tracker", seed, object_id, direction_index)


def perception_seed(seed: int, object_id: str) -> int:
    """The seed of an object's perceived mesh (one view per object, every method)."""
    return hash_seed("perceive", seed, object_id)


def _placements(config: ProtocolConfig, rng: np.random.Generator, count: int, centre=None) -> list:
    """``count`` placements, uniform noise around ``centre`` ``(x, y, yaw_deg)`` (default
    the nominal placement)."""
    from dexnoma.planning.world import ObjectPlacement

    x, y, yaw_deg = config.nominal if centre is None else centre
    noise = rng.uniform(-1.0, 1.0, size=(count, 3))
    return [
        ObjectPlacement(
            float(x + config.noise.xy * nx),
            float(y + config.noise.xy * ny),
            float(math.radians(yaw_deg + config.noise.yaw_deg * nyaw)),
        )
        for nx, ny, nyaw in noise
    ]


def trial_placements(config: ProtocolConfig, object_id: str, direction_index: int) -> list:
    """The ``trials`` noisy placements of one (object, direction), the same for every
    method: nominal + uniform noise, seeded by (seed, object, direction)."""
    rng = np.random.default_rng(hash_seed("placement", config.seed, object_id, direction_index))
    return _placements(config, rng, config.trials)


def trial_worlds(
    config: ProtocolConfig, object_id: str, direction_index: int
) -> list[PhysicsDraw | None]:
    """The physics of each trial of one (object, direction) under the gap (``None`` for
    every trial in nominal mode); seeded per trial, the same for every method."""
    if not config.reality.enabled:
        return [None] * config.trials
    return [
        draw_physics(
            config.reality.physics,
            np.random.default_rng(hash_seed("world", config.seed, object_id, direction_index, t)),
        )
        for t in range(config.trials)
    ]


@dataclass(frozen=True)
class RankWorld:
    """One world the gap-aware ranking simulates in: physics, placement, mesh scale (3,)."""

    physics: PhysicsDraw
    placement: object
    scale: tuple[float, float, float]


def rank_scales(config: ProtocolConfig, object_id: str) -> list[tuple[float, float, float]]:
    """K per-axis scales of the perceived mesh for the ranking's worlds (one scene each,
    compiled once per object), from the perception range."""
    rng = np.random.default_rng(hash_seed("rank-scale", config.seed, object_id))
    lo, hi = config.reality.perception.scale
    return [tuple(float(v) for v in rng.uniform(lo, hi, 3)) for _ in range(config.rank_worlds)]


def rank_worlds(
    config: ProtocolConfig,
    object_id: str,
    direction_index: int,
    count: int | None = None,
    centre=None,
) -> list[RankWorld]:
    """The rankers' ``count`` (default ``rank_worlds``, K) worlds for one (object,
    direction): physics drawn from ``config.prior`` (also in nominal mode: the ranking
    expects a gap), a noisy placement and one of the ``rank_scales`` (cyclically), on a
    stream independent of the evaluation's (``trial_worlds``, ``trial_placements``); the
    first K of a longer list are the K of a shorter one. ``centre`` ``(x, y, yaw_deg)``: where
    the rankers believe the object stands (default the nominal placement; under
    ``--perception depth`` the perceived one)."""
    rng = np.random.default_rng(hash_seed("rank-world", config.seed, object_id, direction_index))
    scales = rank_scales(config, object_id)
    out = []
    for k in range(config.rank_worlds if count is None else count):
        physics = draw_physics(config.prior, rng)
        (placement,) = _placements(config, rng, 1, centre)
        out.append(RankWorld(physics, placement, scales[k % len(scales)]))
    return out
