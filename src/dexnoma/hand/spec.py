"""Per-hand data: the one table a new hand needs (see ``docs/hand.md``, "Adding a hand").

Everything else (kinematic tree, joint limits, collision primitives) is read from the
compiled Menagerie ``MjModel``.
"""

from __future__ import annotations

from dataclasses import dataclass

from dexnoma.errors import ConfigError


@dataclass(frozen=True)
class HandSpec:
    """What a hand needs beyond its MJCF.

    Attributes:
        name: short name used on the command line (``allegro``).
        menagerie_name, entry: the Menagerie robot and entry point (``wonik_allegro``,
            ``right_hand``).
        root_body: the body whose frame the pose's ``[t, rot6d]`` places (the floating base).
        palm_body: the body carrying the palm contact candidates and ``v_palm``.
        palm_normal: ``v_palm`` in the ``palm_body`` frame: the outward normal of the palm's
            inner face (the side the fingers curl towards). It drives E_dir and E_arm.
        tip_bodies: bodies whose collision geoms are fingertips (one per finger).
        tip_mode: ``"hemisphere"`` (tip candidates uniform on the hemisphere cap of the tip's
            capsule/sphere, as the paper does for Allegro) or ``"surface"`` (area-uniform on
            the tip geoms, for hands whose tips are meshes).
        finger_link_bodies: non-tip finger links that carry contact candidates.
        open_pose: canonical open joint configuration (rad, model joint order); ``None``
            means the midpoint of each joint's range clipped towards zero.
        num_tip_candidates, num_link_candidates, num_palm_candidates: Table II counts.
        fit_primitives: the energy replaces each mesh collision geom by a fitted covering
            box, capsule or cylinder (``hand/fitting.py``); MuJoCo keeps the mesh.
    """

    name: str
    menagerie_name: str
    entry: str
    root_body: str
    palm_body: str
    palm_normal: tuple[float, float, float]
    tip_bodies: tuple[str, ...]
    finger_link_bodies: tuple[str, ...]
    tip_mode: str = "hemisphere"
    open_pose: tuple[float, ...] | None = None
    num_tip_candidates: int = 96
    num_link_candidates: int = 16
    num_palm_candidates: int = 128
    fit_primitives: bool = False


# The paper's Allegro links (DexGraspNet URDF numbering) map to Menagerie bodies as:
# 1,2,3 → ff_proximal, ff_medial, ff_distal; 5,6,7 → mf_*; 9,10,11 → rf_*;
# 14, 15 → th_medial, th_distal; tip_1..tip_4 → ff_tip, mf_tip, rf_tip, th_tip.
ALLEGRO_RIGHT = HandSpec(
    name="allegro",
    menagerie_name="wonik_allegro",
    entry="right_hand",
    root_body="palm",
    palm_body="palm",
    palm_normal=(1.0, 0.0, 0.0),
    tip_bodies=("ff_tip", "mf_tip", "rf_tip", "th_tip"),
    finger_link_bodies=(
        "ff_proximal",
        "ff_medial",
        "ff_distal",
        "mf_proximal",
        "mf_medial",
        "mf_distal",
        "rf_proximal",
        "rf_medial",
        "rf_distal",
        "th_medial",
        "th_distal",
    ),
    # Fingers straight and slightly spread apart, thumb rotated under the palm.
    open_pose=(0.0, 0.0, 0.0, 0.0) * 3 + (0.3, 0.0, 0.0, 0.0),
)

LEAP_RIGHT = HandSpec(
    name="leap",
    menagerie_name="leap_hand",
    entry="right_hand",
    root_body="palm",
    palm_body="palm",
    palm_normal=(0.0, 0.0, -1.0),
    tip_bodies=("if_ds", "mf_ds", "rf_ds", "th_ds"),
    finger_link_bodies=("if_px", "if_md", "mf_px", "mf_md", "rf_px", "rf_md", "th_px"),
    tip_mode="surface",
    fit_primitives=True,
)

SHADOW_RIGHT = HandSpec(
    name="shadow",
    menagerie_name="shadow_hand",
    entry="right_hand",
    root_body="rh_forearm",
    palm_body="rh_palm",
    palm_normal=(0.0, -1.0, 0.0),
    tip_bodies=("rh_ffdistal", "rh_mfdistal", "rh_rfdistal", "rh_lfdistal", "rh_thdistal"),
    finger_link_bodies=(
        "rh_ffproximal",
        "rh_ffmiddle",
        "rh_mfproximal",
        "rh_mfmiddle",
        "rh_rfproximal",
        "rh_rfmiddle",
        "rh_lfproximal",
        "rh_lfmiddle",
        "rh_thproximal",
        "rh_thmiddle",
    ),
    tip_mode="surface",
    fit_primitives=True,
)

HANDS: dict[str, HandSpec] = {s.name: s for s in (ALLEGRO_RIGHT, LEAP_RIGHT, SHADOW_RIGHT)}


def get_hand_spec(name: str) -> HandSpec:
    """The spec of a known hand; an unknown name is a ``ConfigError`` listing the valid ones."""
    try:
        return HANDS[name]
    except KeyError:
        raise ConfigError(f"unknown hand {name!r}; valid hands: {', '.join(HANDS)}") from None
