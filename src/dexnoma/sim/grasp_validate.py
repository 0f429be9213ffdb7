"""The grasp branch of ``sim.validate``: the two protocols and the grasp metric labels.

    trial = grasp_trial(sim)                  # for run_trials: (scene, data, item) -> result
    labels = grasp_metric_labels(sim, poses)  # DexGraspBench's metrics per pose

Protocols (``ValidateConfig.grasp_protocol``):

- ``dexnoma``: our force test in a table-less, gravity-free scene, then (if it passes) the
  lift test on the table (``sim/grasp.py``); both scenes have DexGraspBench's hand and
  contact physics (``ours_physics``: with the push scene's soft contacts, Menagerie's
  joint damping and 10 solver iterations, no synthesised grasp held, measured in
  ``docs/sim.md``) and the mass from the object's volume;
- ``dexgraspbench``: DexGraspBench's six-direction test in its own scene
  (``sim/dexgraspbench.py``); an item may carry its pre-grasp: ``(pose, pregrasp)``.
"""

from __future__ import annotations

import dataclasses
import threading

import numpy as np

from dexnoma.errors import ConfigError
from dexnoma.sim.dexgraspbench import DexGraspBenchConfig, build_dgb_scene, dgb_trial
from dexnoma.sim.grasp import force_trial, lift_trial
from dexnoma.sim.scene import Scene
from dexnoma.sim.trial import TrialResult

PROTOCOLS = ("dexnoma", "dexgraspbench")


def check_protocol(protocol: str) -> str:
    if protocol not in PROTOCOLS:
        raise ConfigError(f"unknown grasp protocol {protocol!r}; valid: {', '.join(PROTOCOLS)}")
    return protocol


def ours_physics(config: DexGraspBenchConfig, kind: str) -> DexGraspBenchConfig:
    """The physics of our ``"force"`` / ``"lift"`` scene: DexGraspBench's hand and contact
    model (hard contacts, noslip, condim 4, kp 5) with the mass from the object's volume;
    the lift scene adds gravity and the table."""
    lift = kind == "lift"
    return dataclasses.replace(config, gravity=lift, table=lift, object_mass=None)


def _build(sim, kind: str) -> Scene:
    cfg, hand = sim.config, sim.config.hand
    physics = (
        cfg.dexgraspbench if kind == "dexgraspbench" else ours_physics(cfg.dexgraspbench, kind)
    )
    return build_dgb_scene(sim.mesh, sim.parts, physics, hand=hand, density=cfg.scene.density)


def grasp_scene(sim, kind: str) -> Scene:
    """The object's ``"force"``, ``"lift"`` or ``"dexgraspbench"`` scene, built on first use
    and cached on ``sim`` (an ``ObjectSim``)."""
    cache = sim.__dict__.setdefault("_grasp_scenes", {})
    if kind not in cache:
        cache[kind] = _build(sim, kind)
    return cache[kind]


def _per_thread(sim, kind: str):
    """``() -> (scene, data)`` of this thread: the grasp trials change a scene's object
    margins for a moment (``sim.grasp.scene_contacts``), so threads do not share one. Kept
    on ``sim`` like :func:`grasp_scene`, so a thread builds each scene once per object."""
    local = sim.__dict__.setdefault("_grasp_thread_scenes", {}).setdefault(kind, threading.local())

    def get():
        if getattr(local, "scene", None) is None:
            local.scene = _build(sim, kind)
            local.data = local.scene.make_data()
        return local.scene, local.data

    return get


def grasp_trial(sim):
    """A ``run_trials`` trial ``(scene, data, item) -> TrialResult`` of the configured
    protocol; ``item`` is a pose ``(D,)`` or ``(pose, pregrasp)``. The scene ``run_trials``
    passes is not used (each protocol has its own, one per thread)."""
    protocol = check_protocol(sim.config.grasp_protocol)
    if protocol == "dexgraspbench":
        dgb_scene = _per_thread(sim, "dexgraspbench")

        def dgb(_scene, _data, item) -> TrialResult:
            pose, pre = item if isinstance(item, tuple) else (item, None)
            scene, data = dgb_scene()
            return dgb_trial(scene, data, pose, sim.config.dexgraspbench, pre)

        return dgb
    force_scene, lift_scene = _per_thread(sim, "force"), _per_thread(sim, "lift")

    def ours(_scene, _data, item) -> TrialResult:
        pose = item[0] if isinstance(item, tuple) else item
        force = force_trial(*force_scene(), pose, sim.config.grasp)
        if not force.success:
            return force
        lift = lift_trial(*lift_scene(), pose, sim.config.grasp)
        lift.wall_time += force.wall_time
        lift.sim_time += force.sim_time
        lift.steps += force.steps
        return lift

    return ours


def grasp_items(poses: np.ndarray, pregrasp: np.ndarray | None) -> list:
    """``run_trials`` items: poses, or ``(pose, pregrasp)`` pairs when pre-grasps are given."""
    if pregrasp is None:
        return list(poses)
    pregrasp = np.asarray(pregrasp, dtype=np.float64)
    if pregrasp.shape != poses.shape:
        raise ConfigError(
            f"pregrasp poses must match the poses' shape {poses.shape}, got {pregrasp.shape}"
        )
    return list(zip(poses, pregrasp, strict=True))


METRIC_LABELS = (
    "ho_pene",
    "self_pene",
    "contact_num",
    "contact_dist",
    "contact_consis",
    "q1",
    "num_tip_contacts",
)


def grasp_metric_labels(sim, poses: np.ndarray) -> dict[str, np.ndarray]:
    """DexGraspBench's metrics (``sim/dexgraspbench_metrics.py``) per pose ``(N, D)`` in
    its scene, as labels ``dgb_<name> (N,)``; Q1's ρ is the largest distance from the
    mesh's centre of mass to its vertices (as ``metrics.wrench``)."""
    from dexnoma.sim.dexgraspbench_metrics import dgb_metrics

    scene = grasp_scene(sim, "dexgraspbench")
    data = scene.make_data()
    verts = np.asarray(sim.mesh.vertices)
    rho = float(np.linalg.norm(verts - np.asarray(sim.mesh.center_mass), axis=1).max())
    rows = [dgb_metrics(scene, data, p, length=rho) for p in np.asarray(poses, np.float64)]
    return {
        f"dgb_{k}": np.array([r[k] for r in rows], dtype=np.int64 if "num" in k else np.float64)
        for k in METRIC_LABELS
    }


def grasp_summary(extra: dict[str, np.ndarray], results: list[TrialResult]) -> dict:
    """Summary figures of a grasp report's originals: mean hand–object penetration (m),
    the fraction within 2 mm, mean Q1 of the successes (``{}`` for a push report)."""
    if "dgb_ho_pene" not in extra:
        return {}
    n = len(results)
    pene = extra["dgb_ho_pene"][:n]
    ok = np.array([r.success for r in results], dtype=bool)
    q1 = extra["dgb_q1"][:n]
    return {
        "mean_penetration": round(float(pene.mean()), 6) if n else 0.0,
        "fraction_penetration_le_2mm": round(float((pene <= 0.002).mean()), 4) if n else 0.0,
        "mean_q1_success": round(float(q1[ok].mean()), 5) if ok.any() else None,
        "success_rate_penetration_le_2mm": round(float((ok & (pene <= 0.002)).mean()), 4)
        if n
        else 0.0,
    }
