"""DexGraspBench's grasp metrics from MuJoCo contact distances, at the grasp pose.

    metrics = dgb_metrics(scene, data, pose, length=rho)   # dict of floats / ints

As ``DexGraspBench/src/task/eval_func/base.py`` computes them (``eval.yaml`` settings):

- contacts are MuJoCo's, found with the object geoms' margin (and gap) raised to
  ``contact_margin`` (1 cm), so pairs up to 1 cm apart are reported but not enforced;
- ``ho_pene`` / ``self_pene``: the deepest hand–object / hand–hand contact (m, ≥ 0);
- ``contact_dist``: per finger (the bodies from the palm's child to the tip), the smallest
  hand–object distance (``contact_margin`` if none), clipped at 0, averaged over fingers;
  ``contact_consis``: largest minus smallest of the per-finger distances (m);
- ``contact_num``: hand bodies with a hand–object contact with ``|d| < contact_threshold``
  (2 mm);
- ``q1``: Ferrari–Canny Q1 (``metrics.wrench.q1_quality``) of the tip bodies' contacts with
  ``|d| ≤ q1_threshold`` (5 mm), one per tip (mean position and normal), with 8-edge
  pyramids at ``mu`` = 0.3 (DexGraspBench: half its 0.6 sliding friction). Ours about the
  object's centre of mass with ``ρ = length`` (DexGraspBench normalises about the contacts'
  centroid; its number differs by that scale).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import mujoco
import numpy as np

from dexnoma.sim.grasp import finger_chains, scene_contacts
from dexnoma.sim.scene import HAND_PREFIX, Scene


@dataclass(frozen=True)
class DgbMetricConfig:
    contact_margin: float = 0.01
    contact_threshold: float = 0.002
    q1_threshold: float = 0.005
    mu: float = 0.3
    num_edges: int = 8

    def to_dict(self) -> dict:
        return asdict(self)


def dgb_metrics(
    scene: Scene,
    data: mujoco.MjData,
    pose: np.ndarray,
    config: DgbMetricConfig = DgbMetricConfig(),
    length: float | None = None,
) -> dict[str, float]:
    """The module docstring's metrics of the grasp ``pose (D,)`` (hand at rest, no steps).

    ``length``: ρ of Q1 (m; default the largest contact distance from the centre of mass).
    """
    from dexnoma.metrics.wrench import q1_quality

    scene.reset(data, pose)
    ho, hh = scene_contacts(scene, data, config.contact_margin)
    fingers = [set(chain.tolist()) for chain in finger_chains(scene)]
    per_finger = [
        min([c.dist for c in ho if c.hand_body in f], default=config.contact_margin)
        for f in fingers
    ]
    out = {
        "ho_pene": max(0.0, -min([c.dist for c in ho], default=0.0)),
        "self_pene": max(0.0, -min([c.dist for c in hh], default=0.0)),
        "contact_num": len({c.hand_body for c in ho if abs(c.dist) < config.contact_threshold}),
        "contact_dist": float(np.mean([max(d, 0.0) for d in per_finger])),
        "contact_consis": float(max(per_finger) - min(per_finger)),
    }
    tips = {
        mujoco.mj_name2id(scene.model, mujoco.mjtObj.mjOBJ_BODY, HAND_PREFIX + t)
        for t in scene.hand.tip_bodies
    }
    points, normals = [], []
    for tip in sorted(tips):
        near = [c for c in ho if c.hand_body == tip and abs(c.dist) <= config.q1_threshold]
        if near:
            points.append(np.mean([c.pos for c in near], axis=0))
            n = np.mean([c.normal for c in near], axis=0)
            normals.append(-n / max(np.linalg.norm(n), 1e-12))  # outward object normal
    center = scene.object_center(data)
    q1 = 0.0
    if points:
        q1 = q1_quality(
            np.array(points), np.array(normals), config.mu, num_edges=config.num_edges,
            center=center, length=length,
        )  # fmt: skip
    out["q1"] = float(q1)
    out["num_tip_contacts"] = len(points)
    return out
