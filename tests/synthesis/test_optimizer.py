"""The annealed optimiser on the real hand and an analytic sphere."""

import dataclasses

import pytest
import torch
from synthesis_fixtures import sphere_object

from dexnoma.hand import load_hand
from dexnoma.synthesis.energy import Energy, EnergyConfig
from dexnoma.synthesis.init import push_init
from dexnoma.synthesis.optimizer import OptimizerConfig, optimize, step_size, temperature

f32 = torch.float32


@pytest.fixture(scope="module")
def setup(menagerie_root):
    hand = load_hand("allegro", dtype=f32)
    sphere = sphere_object(f32)
    u = torch.tensor([1.0, 0, 0], dtype=f32)
    energy = Energy(hand, sphere, u, EnergyConfig(num_hand_points=128, num_object_points=128))
    pose = push_init(hand, sphere.surface_points, u, 12, torch.Generator().manual_seed(0))
    return energy, pose


def test_schedules_table_iv():
    cfg = OptimizerConfig()
    assert temperature(0, cfg) == 18.0
    assert temperature(29, cfg) == 18.0
    assert temperature(30, cfg) == pytest.approx(18.0 * 0.95)
    assert temperature(95, cfg) == pytest.approx(18.0 * 0.95**3)
    assert step_size(49, cfg) == 0.005
    assert step_size(50, cfg) == pytest.approx(0.005 * 0.95)


def test_compressed_schedule_ends_where_2000_steps_end():
    full = OptimizerConfig()
    for n in (200, 500, 1000):
        c = OptimizerConfig(iterations=n).compressed()
        assert c.iterations == n
        assert c.annealing_period == int(30 * n / 2000) and c.step_period == int(50 * n / 2000)
        cold, small = temperature(1999, full), step_size(1999, full)  # 0.6, 0.0001
        assert 0.95**8 * cold < temperature(n - 1, c) <= cold
        assert 0.95**8 * small < step_size(n - 1, c) <= small
    assert OptimizerConfig().compressed() == full  # 2000 steps: the schedule as written
    assert OptimizerConfig(iterations=10).compressed().annealing_period == 1


def test_energy_falls_and_acceptance_anneals(setup):
    energy, pose = setup
    cfg = OptimizerConfig(iterations=150)
    res = optimize(energy, pose, len(energy.candidates), cfg, torch.Generator().manual_seed(1))
    assert res.pose.shape == pose.shape and res.contact_idx.shape == (12, 4)
    assert res.energy_history[-1] < 0.5 * res.energy_history[0]
    early = sum(res.acceptance_history[:40]) / 40
    late = sum(res.acceptance_history[-40:]) / 40
    assert early > late  # colder → fewer uphill moves accepted
    # the reported energy is the energy of the returned poses
    e, _ = energy(res.pose, res.contact_idx)
    assert torch.allclose(e, res.energy, rtol=1e-4, atol=1e-3)


def test_rejected_proposals_are_restored(setup):
    """At (near) zero temperature only improvements are accepted: energies never rise."""
    energy, pose = setup
    cfg = dataclasses.replace(OptimizerConfig(iterations=40), starting_temperature=1e-12)
    seen = []
    optimize(
        energy,
        pose,
        len(energy.candidates),
        cfg,
        torch.Generator().manual_seed(2),
        callback=lambda k, p, e: seen.append(e.clone()),
    )
    stacked = torch.stack(seen)
    assert torch.all(stacked[1:] <= stacked[:-1] + 1e-6)
    assert torch.any(stacked[-1] < stacked[0])


def test_same_seed_same_result(setup):
    energy, pose = setup
    cfg = OptimizerConfig(iterations=20)
    a = optimize(energy, pose, len(energy.candidates), cfg, torch.Generator().manual_seed(3))
    b = optimize(energy, pose, len(energy.candidates), cfg, torch.Generator().manual_seed(3))
    assert torch.equal(a.pose, b.pose) and torch.equal(a.contact_idx, b.contact_idx)


def test_projected_joints_stay_within_the_limits(setup, menagerie_root):
    """With ``project_joints`` every step's joints are clamped into the limits (the start
    too, here pushed 0.5 rad past them); without it the same start stays outside."""
    energy, pose = setup
    hand = load_hand("allegro", dtype=f32)
    lo, hi = hand.joint_lower, hand.joint_upper
    start = pose.clone()
    start[:, 9:] = hi + 0.5
    cfg = OptimizerConfig(iterations=30, project_joints=True)
    poses = []
    res = optimize(
        energy,
        start,
        len(energy.candidates),
        cfg,
        torch.Generator().manual_seed(4),
        callback=lambda k, p, e: poses.append(p.clone()),
        joint_limits=(lo, hi),
    )
    for p in [*poses, res.pose]:
        assert torch.all(p[:, 9:] >= lo - 1e-6) and torch.all(p[:, 9:] <= hi + 1e-6)
    free = optimize(
        energy,
        start,
        len(energy.candidates),
        dataclasses.replace(cfg, project_joints=False, iterations=1),
        torch.Generator().manual_seed(4),
    )
    assert torch.any(free.pose[:, 9:] > hi + 0.1)
    with pytest.raises(ValueError, match="joint_limits"):
        optimize(energy, start, len(energy.candidates), cfg, torch.Generator().manual_seed(4))
