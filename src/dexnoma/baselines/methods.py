"""The pose sources that ``dexnoma push`` and ``dexnoma eval`` compare (paper §IV).

    ctx = MethodContext(mesh)                                  # object frame
    method = get_method("dexnoma")
    candidates = method.candidates(ctx, u_obj, n=200, seed=0)  # (N, 25), object frame
    PushJobConfig(rank_mode=method.rank_mode)                  # how the job picks one

- ``dexnoma``: ``n`` samples of the diffusion model (DDIM), ranked by Eq. 3 with the
  run's score (``--rank eq3|eq3+fail``); ``dexnoma-eq3``: the same samples ranked by the
  paper's Eq. 3 (δ = 0); ``dexnoma-robust``: the same samples ranked by the Eq. 3 terms
  averaged over K simulated worlds of the reality gap (``--rank-worlds``); ``dexnoma-prob``:
  the same samples, Eq. 3's best ``k`` re-simulated in K sampled worlds and chosen by the
  lower bound of their probability of success (``ranking/robust.py``). The model
  methods' samples pass through the synthesis pipeline's clearance step
  (``generative/clearance.py``) unless ``MethodContext.clearance`` is off;
- ``dexnoma-raw``: the same draws as sampled, ranked like ``dexnoma`` (the clearance
  ablation);
- ``noranking``: the same samples, a random feasible one (the "w/o ranking" ablation);
- ``dexnoma-closed``, ``noranking-closed``: the same samples and choice rule, but ranked
  (``dexnoma-closed``) and executed closed loop: the feedback push with the tracker and
  recovery pushes (``control/feedback.py``, ``control/episode.py``); ``dexnoma-prob-closed``:
  ``dexnoma-prob``'s two stages on closed-loop roll-outs, then the same episodes;
- ``fixed``: the flat "spatula" pose behind the object (one candidate);
- ``nn``: the successful poses of the training unit with the closest BPS, a random
  feasible one (``baselines/nearest.py``; needs a dataset: ``nearest.attach_dataset``);
- ``grasp``: grasps of the synthesis grasp task, those the squeeze filter predicts to hold
  first, each group by energy, the first feasible one; ``grasp-model``: ``n`` samples of a
  grasp model (``--grasp-model``, default the shipped one), ordered by analytic grasp
  quality and the squeeze plan (no roll-out), the first feasible one
  (``baselines/grasp.py``; neither is conditioned on the push direction).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import trimesh

from dexnoma.errors import ConfigError


@dataclass
class MethodContext:
    """What the pose sources need to know about the object (object frame).

    ``data_path``: the dataset the ``nn`` baseline retrieves from. ``cache``: resources
    loaded on first use (``cloud``, ``hand``, ``model``, ``grasp_model``, the ``nn``
    index, the grasp set); pre-fill it to share a loaded model or hand between the
    contexts of many objects. ``grasp_model_path``: the model of ``grasp-model`` (default:
    the shipped ``resources/model_grasp``). ``clearance``: move the models'
    samples (push and grasp) out of table and object as the datasets' poses were
    (``generative/clearance.py``), with the SDF of ``parts`` (default: the convex
    decomposition of ``mesh``).
    """

    mesh: trimesh.Trimesh
    model_path: str | None = None
    steps: int = 10
    clearance: bool = True
    parts: list | None = None
    hand_name: str = "allegro"
    cloud_points: int = 4096
    data_path: str | None = None
    grasp_model_path: str | None = None
    cache: dict = field(default_factory=dict, repr=False)

    def cloud(self) -> np.ndarray:
        if "cloud" not in self.cache:
            from dexnoma.objects.pointcloud import to_point_cloud

            self.cache["cloud"] = to_point_cloud(self.mesh, self.cloud_points, seed=0)
        return self.cache["cloud"]

    def hand(self):
        if "hand" not in self.cache:
            from dexnoma.hand.model import load_hand

            self.cache["hand"] = load_hand(self.hand_name)
        return self.cache["hand"]

    def convex_parts(self) -> list:
        """``parts``, or the convex decomposition of ``mesh`` (made on first use)."""
        if self.parts is None:
            from dexnoma.objects.decompose import convex_decomposition

            self.parts = list(convex_decomposition(self.mesh).parts)
        return self.parts

    def clearance_geometry(self):
        """The clearance step's object geometry (built on first use)."""
        if "clearance_geometry" not in self.cache:
            from dexnoma.generative.clearance import clearance_geometry

            self.cache["clearance_geometry"] = clearance_geometry(self.mesh, self.convex_parts())
        return self.cache["clearance_geometry"]

    def model(self):
        if "model" not in self.cache:
            from dexnoma.generative.checkpoint import load_model

            self.cache["model"] = load_model(self.model_path)
        return self.cache["model"]

    def grasp_model(self):
        if "grasp_model" not in self.cache:
            from dexnoma.generative.checkpoint import load_model, shipped_grasp_model_path

            path = self.grasp_model_path or shipped_grasp_model_path()
            self.cache["grasp_model"] = load_model(path)
        return self.cache["grasp_model"]


CandidatesFn = Callable[[MethodContext, np.ndarray, int, int], np.ndarray]


@dataclass(frozen=True)
class Method:
    """A pose source and how the job picks one. ``score``: the Eq. 3 weights of an
    ``eq3`` method (``None``: the run's ``--rank``); ``worlds``: rank over the K sampled
    worlds of the reality gap instead of one nominal roll-out; ``prob``: the two-stage
    ranking on the probability of success (``ranking/robust.py``)."""

    name: str
    candidates: CandidatesFn
    rank_mode: str
    description: str
    score: str | None = None
    worlds: bool = False
    closed: bool = False  # the feedback push and recovery (control/episode.py)
    prob: bool = False


def raw_model_candidates(ctx: MethodContext, u_obj: np.ndarray, n: int, seed: int) -> np.ndarray:
    """``n`` diffusion samples ``(n, 25)`` for the push direction ``u_obj`` (object frame),
    as sampled."""
    from dexnoma.generative.sampling import sample_for_cloud

    poses, _, _ = sample_for_cloud(ctx.model(), ctx.cloud(), u_obj, n=n, steps=ctx.steps, seed=seed)
    return np.asarray(poses, dtype=np.float64)


def model_candidates(ctx: MethodContext, u_obj: np.ndarray, n: int, seed: int) -> np.ndarray:
    """The same samples ``(n, 25)`` cleared of table and object (unless ``ctx.clearance``
    is off)."""
    poses = raw_model_candidates(ctx, u_obj, n, seed)
    if ctx.clearance:
        from dexnoma.generative.clearance import clear_samples

        poses, _ = clear_samples(poses, ctx.clearance_geometry(), ctx.hand())
    return poses


def fixed_candidates(ctx: MethodContext, u_obj: np.ndarray, n: int, seed: int) -> np.ndarray:
    """The one spatula pose ``(1, 25)`` (``n`` and ``seed`` are ignored)."""
    from dexnoma.baselines.fixed import spatula_pose

    return spatula_pose(ctx.hand(), np.asarray(ctx.mesh.vertices), u_obj)[None]


def nn_candidates(ctx: MethodContext, u_obj: np.ndarray, n: int, seed: int) -> np.ndarray:
    """The nearest training unit's successful poses ``(<= n, 25)`` (object frame)."""
    from dexnoma.baselines.nearest import nn_candidates as retrieve

    return retrieve(ctx, u_obj, n, seed)


def grasp_candidates(ctx: MethodContext, u_obj: np.ndarray, n: int, seed: int) -> np.ndarray:
    """Synthesised grasps ``(B, 25)``, lowest energy first (``u_obj``, ``n``, ``seed`` unused)."""
    from dexnoma.baselines.grasp import grasp_candidates as grasps

    return grasps(ctx, u_obj, n, seed)


def grasp_model_candidates(ctx: MethodContext, u_obj: np.ndarray, n: int, seed: int):
    """``n`` grasp-model samples ``(n, 25)``, best analytic grasp quality first."""
    from dexnoma.baselines.grasp import learned_grasp_candidates

    return learned_grasp_candidates(ctx, u_obj, n, seed)


METHODS: dict[str, Method] = {
    "dexnoma": Method("dexnoma", model_candidates, "eq3", "diffusion samples, Eq. 3 ranking"),
    "dexnoma-eq3": Method(
        "dexnoma-eq3", model_candidates, "eq3", "diffusion samples, the paper's Eq. 3", "eq3"
    ),
    "dexnoma-robust": Method(
        "dexnoma-robust",
        model_candidates,
        "eq3",
        "diffusion samples, Eq. 3 averaged over K sampled worlds",
        worlds=True,
    ),
    "dexnoma-prob": Method(
        "dexnoma-prob",
        model_candidates,
        "eq3",
        "diffusion samples, Eq. 3's top k re-scored by the bound on P(success) over K worlds",
        prob=True,
    ),
    "dexnoma-raw": Method(
        "dexnoma-raw",
        raw_model_candidates,
        "eq3",
        "diffusion samples as sampled (no clearance step), Eq. 3 ranking",
    ),
    "noranking": Method(
        "noranking", model_candidates, "random", "diffusion samples, a random feasible one"
    ),
    "dexnoma-closed": Method(
        "dexnoma-closed",
        model_candidates,
        "eq3",
        "diffusion samples, Eq. 3 ranking of closed-loop roll-outs, feedback push and recovery",
        closed=True,
    ),
    "dexnoma-prob-closed": Method(
        "dexnoma-prob-closed",
        model_candidates,
        "eq3",
        "diffusion samples, the two-stage P(success) ranking of closed-loop roll-outs, "
        "feedback push and recovery",
        closed=True,
        prob=True,
    ),
    "noranking-closed": Method(
        "noranking-closed",
        model_candidates,
        "random",
        "diffusion samples, a random feasible one, feedback push and recovery",
        closed=True,
    ),
    "fixed": Method("fixed", fixed_candidates, "first", "a flat spatula hand behind the object"),
    "nn": Method(
        "nn", nn_candidates, "random", "poses of the nearest training object (BPS), random feasible"
    ),
    "grasp": Method(
        "grasp",
        grasp_candidates,
        "first",
        "synthesised grasps, predicted to hold first, by energy, the best feasible",
    ),
    "grasp-model": Method(
        "grasp-model",
        grasp_model_candidates,
        "first",
        "grasp-model samples by analytic grasp quality, the first feasible",
    ),
}


def get_method(name: str) -> Method:
    if name not in METHODS:
        raise ConfigError(f"unknown method {name!r}; valid: {', '.join(METHODS)}")
    return METHODS[name]
