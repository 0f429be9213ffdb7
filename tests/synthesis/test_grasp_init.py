"""Grasp initialisation: palms on the inflated hull facing it; joints curl towards the
middle of their ranges by ``grasp_curl``."""

import torch
from synthesis_fixtures import CENTER, RADIUS, sphere_object

from dexnoma.hand import load_hand
from dexnoma.synthesis.init import InitConfig, grasp_init, hand_frame_axes


def test_grasp_init_curls_the_joints_and_faces_the_object(menagerie_root):
    hand = load_hand("allegro")
    ball = sphere_object()
    gen = torch.Generator().manual_seed(0)
    straight = grasp_init(hand, ball.surface_points, 8, gen, InitConfig(joint_std=0.0))
    q_open = hand.open_pose().double()
    assert torch.allclose(straight[:, 9:].double(), q_open.expand(8, -1))
    cfg = InitConfig(joint_std=0.0, grasp_curl=(0.5, 0.5), tilt_max=0.0)
    curled = grasp_init(hand, ball.surface_points, 8, torch.Generator().manual_seed(0), cfg)
    mid = 0.5 * (hand.joint_lower + hand.joint_upper).double()
    assert torch.allclose(curled[:, 9:].double(), (0.5 * (q_open + mid)).expand(8, -1))
    # the palm-face centre sits gap (1-4 cm) off the sphere and the palm normal faces it
    n_l, _, face_l = hand_frame_axes(hand)
    rot, pos = hand.forward_kinematics(curled.double())
    r_palm, p_palm = rot[:, hand.palm_index], pos[:, hand.palm_index]
    face = p_palm + (r_palm @ face_l.double()[:, None]).squeeze(-1)
    normal = (r_palm @ n_l.double()[:, None]).squeeze(-1)
    c = torch.tensor(CENTER, dtype=torch.float64)
    gap = (face - c).norm(dim=-1) - RADIUS
    assert ((gap > 0.005) & (gap < 0.045)).all()
    to_center = torch.nn.functional.normalize(c - face, dim=-1)
    assert ((normal * to_center).sum(-1) > 0.95).all()
