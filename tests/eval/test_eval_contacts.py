"""Contact counts, ratios and contact points on constructed hand placements."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from eval_fixtures import fingers_down, tip_poles

from dexnoma.errors import ConfigError
from dexnoma.metrics.contacts import (
    ContactConfig,
    any_contact_rate,
    contact_mask,
    contact_stats,
    link_contacts,
)

TOP = 0.05  # the slab's top face
GAP = 0.001  # lowest fingertip pole above it


def test_contact_mask_counts_points_within_threshold_or_inside():
    d = np.array([-0.01, 0.0, 0.002, 0.0021, 0.5])
    np.testing.assert_array_equal(contact_mask(d, 0.002), [True, True, True, False, False])
    with pytest.raises(ConfigError, match="threshold"):
        contact_mask(d, -1.0)


def test_single_fingertip_contact(allegro, slab_sdf):
    pose = fingers_down(allegro, TOP, GAP)
    threshold = 0.002
    stats = contact_stats(allegro, pose, slab_sdf, ContactConfig(threshold))
    assert stats.num_contacts.tolist() == [1]
    assert stats.link_names[int(np.flatnonzero(stats.link_mask[0])[0])] == "mf_tip"
    assert len(stats.link_names) == 16  # 4 tips, 11 finger links, the palm
    assert stats.contact_ratio[0] == pytest.approx(1 / 16)
    # independent count: the finger points straight down, so an mf-tip candidate is within
    # the threshold iff it lies within (threshold - GAP) of the pole along the tip's axis
    cand = allegro.contact_candidates()
    link = allegro.link_names.index("mf_tip")
    rot, _ = allegro.forward_kinematics(pose)
    np.testing.assert_allclose(rot[0, link].numpy() @ [0, 0, 1.0], [0, 0, -1.0], atol=1e-12)
    (geom,) = [g for g in allegro.geoms if g.link == link]
    pole_z = geom.pos[2] + geom.size[1] + geom.size[0]
    local_z = cand.points[cand.link == link][:, 2].numpy()
    expected = int((local_z >= pole_z - (threshold - GAP)).sum())
    assert 2 <= expected <= 20  # ≈ 96 · (1 mm / 12 mm) by Archimedes' hat-box theorem
    assert stats.num_candidates_in_contact.tolist() == [expected]
    assert stats.candidate_ratio[0] == pytest.approx(expected / len(cand))


def test_larger_threshold_reaches_the_other_straight_fingers(allegro, slab_sdf):
    pose = fingers_down(allegro, TOP, GAP)
    poles = tip_poles(allegro, pose)
    threshold = 0.005
    expected = {n for n, p in poles.items() if p[2] - TOP <= threshold}
    assert expected == {"ff_tip", "mf_tip", "rf_tip"}  # the thumb is far above the plane
    stats = contact_stats(allegro, pose, slab_sdf, ContactConfig(threshold))
    touching = {n for n, m in zip(stats.link_names, stats.link_mask[0], strict=True) if m}
    assert touching == expected
    assert stats.num_contacts.tolist() == [3]


def test_link_contacts_lie_on_the_surface(allegro, slab_sdf):
    poses = torch.cat([fingers_down(allegro, TOP, GAP), fingers_down(allegro, TOP, 0.05)])
    sets = link_contacts(allegro, poses, slab_sdf, ContactConfig(0.005))
    near, far = sets
    assert len(far) == 0 and far.points.shape == (0, 3)
    assert set(near.links) == {"ff_tip", "mf_tip", "rf_tip"}
    np.testing.assert_allclose(near.points[:, 2], TOP, atol=1e-6)
    np.testing.assert_allclose(near.normals, np.tile([0.0, 0.0, 1.0], (3, 1)), atol=1e-6)
    mf = near.links.index("mf_tip")
    # the closest mf candidate is at least GAP away, and within a sliver of the pole
    assert GAP - 1e-9 <= near.distance[mf] < GAP + 0.0006
    assert (near.distance <= 0.005).all()


def test_any_contact_rate_over_a_set():
    assert any_contact_rate([0, 2, 1, 0]) == 0.5
    assert any_contact_rate(np.zeros(3, dtype=int)) == 0.0
    with pytest.raises(ConfigError):
        any_contact_rate([])


def test_bad_threshold_and_pose(allegro, slab_sdf):
    with pytest.raises(ConfigError, match="threshold"):
        ContactConfig(threshold=float("nan"))
    with pytest.raises(ConfigError, match="NaN"):
        contact_stats(allegro, torch.full((1, 25), float("nan")), slab_sdf)
