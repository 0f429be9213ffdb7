"""An analytic Allegro pinch grasp of a box fitted to the hand.

Palm frame (Allegro): palm normal +x, fingers +z, thumb on the +y side. With the index and
middle fingers bent (``PINCH_Q``) their tip pads face −z, and the opposed thumb's tip
faces +z; the ring finger stays straight, out of the way. The box's faces are put where
the tip capsules touch them (planes tangent to the capsules, computed from the capsule
end points): its −z face on the thumb tip, its +z face on the lower of the index and
middle pads. In the world the palm faces down (palm x → world −z) and the pinch axis is
world x, so the box stands on the table below the palm with the tips on two side faces.
"""

from __future__ import annotations

import numpy as np
import trimesh
from sim_fixtures import pose_from

# ff (0–3), mf (4–7), rf (8–11), th (12–15)
PINCH_Q = np.r_[0, 0.3, 1.06, 0.32, 0, 0.3, 1.06, 0.32, 0, 0, 0, 0, 1.38, 0.16, 0.86, 0.49]
# palm frame → world: x_p → −z, y_p → y, z_p → x
R_WORLD_PALM = np.array([[0.0, 0, 1], [0, 1, 0], [-1, 0, 0]])
BOX_X = (0.06, 0.13)  # palm-frame x range of the box (its height in the world)
BOX_Y = (-0.02, 0.07)  # palm-frame y range (covers the index, middle and thumb tips)


def _tip_capsules(scene, q):
    """``{tip body: (end points (2, 3), radius)}`` in the palm frame at joints ``q``."""
    from dexnoma.sim.scene import ROLE_HAND

    data = scene.make_data()
    lift = np.array([0.0, 0.0, 1.0])  # far from the object
    scene.reset(data, pose_from(np.eye(3), lift, q))
    m = scene.model
    out = {}
    for g in np.where(scene.geom_role == ROLE_HAND)[0]:
        name = m.body(int(m.geom_bodyid[g])).name.split("/")[-1]
        if name.endswith("_tip"):
            axis = data.geom_xmat[g].reshape(3, 3)[:, 2]
            c, (r, half) = data.geom_xpos[g] - lift, m.geom_size[g, :2]
            out[name] = (np.stack([c - half * axis, c + half * axis]), float(r))
    return out


def _pad_z(scene, q, tip):
    ends, r = _tip_capsules(scene, q)[tip]
    return ends[:, 2].min() - r


def level_middle_finger(scene, q=PINCH_Q) -> np.ndarray:
    """``q`` with the middle finger's proximal joint (index 5) set by bisection so that its
    pad is as low as the index finger's: both press on the box's face."""
    target = _pad_z(scene, q, "ff_tip")
    lo, hi = q[5] - 0.3, q[5] + 0.3  # more flexion lowers the pad
    out = q.copy()
    for _ in range(30):
        out[5] = 0.5 * (lo + hi)
        lo, hi = (out[5], hi) if _pad_z(scene, out, "mf_tip") > target else (lo, out[5])
    return out


def pinch_box(scene, q=None):
    """``(box mesh in the object frame, grasp pose (25,))`` for the pinch ``q``.

    ``scene``: any floating Allegro scene (only the hand's kinematics are read).
    """
    q = level_middle_finger(scene) if q is None else q
    caps = _tip_capsules(scene, q)
    thumb_ends, r_t = caps["th_tip"]
    z_lo = thumb_ends[:, 2].max() + r_t  # tangent to the thumb tip from above
    z_hi = min(caps[f][0][:, 2].min() - caps[f][1] for f in ("ff_tip", "mf_tip"))
    lo = np.array([BOX_X[0], BOX_Y[0], z_lo])
    hi = np.array([BOX_X[1], BOX_Y[1], z_hi])
    c_palm = (lo + hi) / 2
    extents_palm = hi - lo
    extents_world = np.abs(R_WORLD_PALM) @ extents_palm
    box = trimesh.creation.box(extents_world)
    box.apply_translation([0, 0, extents_world[2] / 2])
    t = np.array([0.0, 0.0, extents_world[2] / 2]) - R_WORLD_PALM @ c_palm
    return box, pose_from(R_WORLD_PALM, t, q)
