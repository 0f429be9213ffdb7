"""The two-stage ranking on the probability of success for a deployment (``dexnoma push
--method dexnoma-prob``): the ranker's own K worlds around the placement it plans for.

    ranker = WorldRanker(mesh, parts, job.config, ProbRankConfig(), RankPrior(), seed=0)
    job.ranker = ranker                   # PushJob.decide then re-scores Eq. 3's top k

A world is a physics draw of ``prior.physics``, the object displaced from the planned
placement by the placement noise, and one of ``prior.scenes`` copies of the (perceived)
mesh scaled per axis in ``prior.scale``: what the robot does not know about the object in
front of it. The draws are made once from ``seed``; the scaled scenes are compiled on the
first choice. ``dexnoma eval``'s ``dexnoma-prob`` row draws the same kind of worlds on its
own stream (``eval.config.rank_worlds``) and calls the same ``robust_choice``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

from dexnoma.planning.world import ObjectPlacement
from dexnoma.ranking.robust import ProbRankConfig, robust_choice
from dexnoma.sim.reality import PhysicsGap, draw_physics


def scaled_arm_scenes(mesh, parts, scales, job_config) -> list:
    """One arm scene (``job_config``'s arm and scene) per per-axis scale ``(3,)`` of
    ``scales``, of ``mesh`` and its convex ``parts`` scaled alike (parts stay convex: no
    new decomposition)."""
    from dexnoma.objects.perceive import scale_axes
    from dexnoma.planning.robot import build_arm_scene

    return [
        build_arm_scene(
            scale_axes(mesh, s), [scale_axes(p, s) for p in parts], job_config.arm, job_config.scene
        )  # fmt: skip
        for s in scales
    ]


@dataclass(frozen=True)
class RankPrior:
    """The ranker's assumption about the world: physics ranges, placement noise (m,
    degrees), the per-axis scale range of the shape and how many scaled scenes carry it."""

    physics: PhysicsGap = field(default_factory=PhysicsGap)
    noise_xy: float = 0.01
    noise_yaw_deg: float = 5.0
    scale: tuple[float, float] = (0.93, 1.07)
    scenes: int = 4

    def to_dict(self) -> dict:
        return asdict(self)


class WorldRanker:
    """``dexnoma-prob``'s second stage for one object (see the module docstring)."""

    def __init__(self, mesh, parts, job_config, config: ProbRankConfig, prior: RankPrior,
                 seed: int):  # fmt: skip
        config.validate()
        prior.physics.validate()
        self.mesh, self.parts, self.job_config = mesh, list(parts), job_config
        self.config, self.prior = config, prior
        rng = np.random.default_rng([seed, 29])
        self.scales = [tuple(rng.uniform(*prior.scale, 3)) for _ in range(prior.scenes)]
        self.draws = []  # the first K choose, the rest predict
        for _ in range(config.worlds + config.predict_worlds):
            physics = draw_physics(prior.physics, rng)
            nx, ny, nyaw = rng.uniform(-1.0, 1.0, 3)
            offset = (prior.noise_xy * nx, prior.noise_xy * ny, prior.noise_yaw_deg * nyaw)
            self.draws.append((physics, offset))
        self._scenes: list | None = None

    def _scaled_scenes(self) -> list:
        if self._scenes is None:
            self._scenes = scaled_arm_scenes(self.mesh, self.parts, self.scales, self.job_config)
        return self._scenes

    def worlds(self, placement: ObjectPlacement) -> list[tuple]:
        """The K choosing then the ``predict_worlds`` predicting worlds ``[(scene,
        placement)]`` around ``placement``."""
        from dexnoma.sim.reality import perturbed_scene

        scenes = self._scaled_scenes()
        out = []
        for k, (physics, (dx, dy, dyaw)) in enumerate(self.draws):
            moved = ObjectPlacement(
                placement.x + dx, placement.y + dy, placement.yaw + math.radians(dyaw)
            )
            out.append((perturbed_scene(scenes[k % len(scenes)], physics), moved))
        return out

    def choose(self, job, plans, scores: np.ndarray, placement: ObjectPlacement,
               executor=None) -> tuple[int | None, dict]:  # fmt: skip
        """The plan both stages choose and the second stage's summary (``robust_entry``)."""
        worlds = self.worlds(placement)
        k = self.config.worlds
        chosen, entry, _ = robust_choice(
            job, plans, scores, worlds[:k], self.config, executor, worlds[k:]
        )
        return chosen, entry

    def to_dict(self) -> dict:
        return {"prob": self.config.to_dict(), "prior": self.prior.to_dict()}
