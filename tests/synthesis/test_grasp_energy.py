"""One contact per fingertip: slot j indexes tip j's candidates; terms are the base
energy's at the mapped indices; a grasp synthesis returns tip contacts only."""

import torch
from synthesis_fixtures import sphere_object

from dexnoma.hand import load_hand
from dexnoma.hand.contacts import REGION_TIP
from dexnoma.synthesis.energy import Energy, EnergyConfig
from dexnoma.synthesis.grasp_energy import TipContactEnergy
from dexnoma.synthesis.init import grasp_init


def test_slots_map_to_their_fingertips_and_terms_match(menagerie_root):
    hand = load_hand("allegro")
    ball = sphere_object()
    cfg = EnergyConfig(use_direction=False)
    tips = TipContactEnergy(hand, ball, cfg, seed=0)
    base = Energy(hand, ball, None, cfg, seed=0)
    assert tips.num_tips == 4 and tips.num_local == 96  # Table II: 96 per fingertip
    local = torch.tensor([[0, 5, 95, 200], [1, 1, 1, 1]])  # 200 wraps to 200 % 96
    glob = tips.global_index(local)
    cand = hand.contact_candidates()
    links = cand.link[glob]
    tip_links = [hand.tree.link_index(t) for t in hand.spec.tip_bodies]
    assert (links == torch.tensor(tip_links)).all()  # slot j on tip j, in spec order
    assert (cand.region[glob] == REGION_TIP).all()
    assert glob[0, 3] == tips.tip_index[3, 200 % 96]
    pose = grasp_init(hand, ball.surface_points, 2, torch.Generator().manual_seed(0))
    a, b = tips.terms(pose, local), base.terms(pose, glob)
    assert all(torch.equal(a[k], b[k]) for k in a)


def test_grasp_synthesis_selects_one_contact_per_tip(menagerie_root):
    import trimesh

    from dexnoma.synthesis.optimizer import OptimizerConfig
    from dexnoma.synthesis.run import SynthesisConfig, synthesize

    hand = load_hand("allegro")
    mesh = trimesh.creation.icosphere(subdivisions=2, radius=0.04)
    mesh.apply_translation([0, 0, 0.04])
    cfg = SynthesisConfig(task="grasp", n=4, optimizer=OptimizerConfig(iterations=5))
    res = synthesize(mesh, cfg, hand=hand)
    cand = hand.contact_candidates()
    tip_links = torch.tensor([hand.tree.link_index(t) for t in hand.spec.tip_bodies])
    assert res.contact_idx.shape == (4, 4)
    assert (cand.link[torch.as_tensor(res.contact_idx)] == tip_links).all()


def test_squeeze_closure_energy_gradient_float64(menagerie_root):
    """E with fc_form squeeze (levers from the hand's Jacobian) against finite differences."""
    from dataclasses import replace

    from dexnoma.synthesis.run import GRASP_WEIGHTS

    hand = load_hand("allegro")
    ball = sphere_object(torch.float64)
    cfg = EnergyConfig(
        weights=replace(GRASP_WEIGHTS, dis=0.0, pen=0.0, spen=0.0, tpen=0.0, joints=0.0),
        use_direction=False,
        fc_form="squeeze",
        num_hand_points=64,
        num_object_points=64,
    )
    energy = TipContactEnergy(hand, ball, cfg, seed=0)
    pose = grasp_init(hand, ball.surface_points, 2, torch.Generator().manual_seed(1))
    idx = torch.tensor([[3, 10, 40, 7], [0, 20, 5, 60]])
    unit = TipContactEnergy(hand, ball, replace(cfg, fc_form="unit"), seed=0)
    assert not torch.allclose(energy(pose, idx)[0], unit(pose, idx)[0])
    pose.requires_grad_(True)
    assert torch.autograd.gradcheck(
        lambda p: energy(p, idx)[0], (pose,), eps=1e-7, atol=1e-5, rtol=1e-3
    )


def test_squeeze_closure_is_for_fingertip_grasps():
    import pytest

    from dexnoma.errors import ConfigError
    from dexnoma.synthesis.run import SynthesisConfig

    squeeze = EnergyConfig(fc_form="squeeze", use_direction=False)
    SynthesisConfig(task="grasp", energy=squeeze).validate()
    with pytest.raises(ConfigError, match="task grasp and grasp_contacts tips"):
        SynthesisConfig(task="push", energy=EnergyConfig(fc_form="squeeze")).validate()
    with pytest.raises(ConfigError, match="task grasp and grasp_contacts tips"):
        SynthesisConfig(task="grasp", energy=squeeze, grasp_contacts="any").validate()
    with pytest.raises(ConfigError, match="fc_form must be unit, radius or squeeze"):
        SynthesisConfig(task="grasp", energy=EnergyConfig(fc_form="wrench")).validate()
