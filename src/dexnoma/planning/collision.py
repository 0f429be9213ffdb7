"""Collision checks of arm + hand configurations in the MuJoCo arm scene.

    checker = CollisionChecker(scene, object_pose)     # object placed once (7,) [pos, wxyz]
    checker.set_hand(q_hand)                           # (16,) finger joints, held fixed
    checker.collides(q_arm)                            # (7,) -> None or "arm-table", ...
    checker.collides(q_arm, hand_object=np.inf)        # hand–object contact allowed

A configuration collides when MuJoCo reports a contact deeper than ``tolerance`` between
the arm or the hand and the table or the object, or between the arm and the hand. The
hand–object pair has its own depth limit per query, ``hand_object``: the tolerance by
default, ``np.inf`` during the push (the contact is the point), a few mm at the
pre-contact pose. Positions only: ``mj_kinematics`` + ``mj_collision`` on a private ``MjData``.

The checker queries its own copy of the model whose collision filter (``contype`` /
``conaffinity`` by role) generates contacts only for the pairs a query can reject:
arm–{table, object, hand} and hand–{table, object}. The physics model also makes the
object–table contact (the object rests on the table, so every query would see it), which
cost about two thirds of a check; the verdicts are the same, since MuJoCo finds each
pair's contacts independently of the other pairs.
"""

from __future__ import annotations

import copy

import mujoco
import numpy as np

from dexnoma.sim.scene import ROLE_ARM, ROLE_HAND, ROLE_OBJECT, ROLE_TABLE, Scene

_NAMES = {ROLE_ARM: "arm", ROLE_HAND: "hand", ROLE_OBJECT: "object", ROLE_TABLE: "table"}
_ORDER = (ROLE_ARM, ROLE_HAND, ROLE_OBJECT, ROLE_TABLE)  # pair names read "arm-table" etc.


# contype / conaffinity bits of the checker's model: a pair is tested when one geom's
# contype meets the other's conaffinity. Arm 1, hand 2, object 4, table 8.
_CHECK_BITS = {
    ROLE_ARM: (1, 2 | 4 | 8),
    ROLE_HAND: (2, 1 | 4 | 8),
    ROLE_OBJECT: (4, 1 | 2),
    ROLE_TABLE: (8, 1 | 2),
}


def checker_model(scene: Scene) -> mujoco.MjModel:
    """A copy of ``scene.model`` that collides only the pairs a planning query rejects
    (arm–table, arm–object, arm–hand, hand–table, hand–object); geoms that do not collide
    in the physics model (visual ones) stay out."""
    model = copy.deepcopy(scene.model)
    if model.npair:
        raise ValueError("the collision checker expects no explicit <pair> contacts")
    active = (model.geom_contype != 0) | (model.geom_conaffinity != 0)
    for g in range(model.ngeom):
        contype, conaffinity = _CHECK_BITS.get(int(scene.geom_role[g]), (0, 0))
        if not active[g]:
            contype = conaffinity = 0
        model.geom_contype[g], model.geom_conaffinity[g] = contype, conaffinity
    return model


class CollisionChecker:
    """Collision queries for one scene and object placement (one per thread)."""

    def __init__(self, scene: Scene, object_pose: np.ndarray, tolerance: float = 1e-3):
        self.scene = scene
        self.tolerance = float(tolerance)
        self.model = checker_model(scene)
        self.data = mujoco.MjData(self.model)
        self.set_object(object_pose)
        self.checks = 0
        role = scene.geom_role
        n = len(_NAMES) + 1
        forbidden = np.zeros((n, n), dtype=bool)
        for a, b in (
            (ROLE_ARM, ROLE_TABLE),
            (ROLE_ARM, ROLE_OBJECT),
            (ROLE_ARM, ROLE_HAND),
            (ROLE_HAND, ROLE_TABLE),
            (ROLE_HAND, ROLE_OBJECT),
        ):
            forbidden[a, b] = forbidden[b, a] = True
        self._forbidden = forbidden
        self._role = role

    def set_object(self, object_pose: np.ndarray) -> None:
        """Place the object at ``object_pose (7,)`` ``[pos, quat wxyz]``."""
        q = self.scene.object_qpos
        self.data.qpos[q : q + 7] = object_pose

    def set_hand(self, q_hand: np.ndarray) -> None:
        self.data.qpos[self.scene.finger_qpos] = q_hand

    def collides(self, q_arm: np.ndarray, hand_object: float | None = None) -> str | None:
        """``None`` if ``q_arm (7,)`` is free, else the colliding pair, e.g. ``"arm-table"``.

        ``hand_object``: deepest tolerated hand–object contact (m; default ``tolerance``,
        ``np.inf`` allows it)."""
        self.checks += 1
        d = self.data
        d.qpos[self.scene.arm_qpos] = q_arm
        mujoco.mj_kinematics(self.model, d)
        mujoco.mj_collision(self.model, d)
        if not d.ncon:
            return None
        g = d.contact.geom[: d.ncon]
        dist = d.contact.dist[: d.ncon]
        r1, r2 = self._role[g[:, 0]], self._role[g[:, 1]]
        ho = ((r1 == ROLE_HAND) & (r2 == ROLE_OBJECT)) | ((r2 == ROLE_HAND) & (r1 == ROLE_OBJECT))
        bad = self._forbidden[r1, r2] & (dist < -self.tolerance) & ~ho
        limit = self.tolerance if hand_object is None else hand_object
        bad |= ho & (dist < -limit)
        if not bad.any():
            return None
        i = int(np.argmax(bad))
        a, b = sorted((int(r1[i]), int(r2[i])), key=_ORDER.index)
        return f"{_NAMES[a]}-{_NAMES[b]}"

    def first_collision(
        self, path: np.ndarray, hand_object: float | None = None
    ) -> tuple[int, str] | None:
        """The first colliding configuration of ``path (K, 7)``: ``(index, pair)`` or ``None``."""
        for k, q in enumerate(path):
            hit = self.collides(q, hand_object)
            if hit is not None:
                return k, hit
        return None
