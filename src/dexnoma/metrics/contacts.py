"""Hand–object contacts (survey §2.1, "Contact Ratio"): counts, ratios and contact points.

Definitions (per pose; frames: pose and SDF in the object frame; distances in m). The
hand's contact candidates are the paper's Table II points (:meth:`HandModel.
contact_candidates`; Allegro: 4 × 96 tip, 11 × 16 finger-link, 128 palm = 688 points on 16
links). A candidate ``x`` is **in contact** iff ``sdf_obj(x) <= threshold``: within
``threshold`` of the surface outside, or inside the object (its depth is what
:mod:`.penetration` measures).

- ``num_candidates_in_contact``: candidates in contact; ``candidate_ratio`` = that / C.
- ``num_contacts``: **links** with at least one candidate in contact (a finger link
  touching the object is one contact however many of its candidates are close);
  ``contact_ratio`` = ``num_contacts`` / K, K the links that carry candidates (16 for
  Allegro).
- Over a set of poses, :func:`any_contact_rate` is the survey's set-level contact ratio:
  the fraction of poses with ``num_contacts >= 1``.

:func:`link_contacts` gives, per pose, one contact per link in contact (its candidate with
the smallest signed distance), projected onto the object surface along the SDF gradient,
with the outward surface normal there: the input of the Q1 metric (:mod:`.wrench`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from dexnoma.errors import ConfigError
from dexnoma.metrics._inputs import pose_batch, positive


@dataclass(frozen=True)
class ContactConfig:
    """``threshold``: a candidate with ``sdf_obj <= threshold`` (m) is in contact."""

    threshold: float = 0.005

    def __post_init__(self) -> None:
        positive(self.threshold, "contact threshold (m)", allow_zero=True)


@dataclass(frozen=True)
class ContactStats:
    """Contact counts per pose.

    ``num_contacts (B,)`` links in contact, ``contact_ratio (B,)`` = / K;
    ``num_candidates_in_contact (B,)``, ``candidate_ratio (B,)`` = / C;
    ``link_mask (B, K)`` which candidate-carrying links touch, named by ``link_names (K,)``.
    """

    num_contacts: np.ndarray
    contact_ratio: np.ndarray
    num_candidates_in_contact: np.ndarray
    candidate_ratio: np.ndarray
    link_mask: np.ndarray
    link_names: tuple[str, ...]


@dataclass(frozen=True)
class ContactSet:
    """The contacts of one pose: ``points (n, 3)`` on the object surface and ``normals
    (n, 3)`` outward unit, object frame; ``links (n,)`` their hand link names;
    ``distance (n,)`` the chosen candidates' signed distance (m, < 0: penetrating)."""

    points: np.ndarray
    normals: np.ndarray
    links: tuple[str, ...]
    distance: np.ndarray

    def __len__(self) -> int:
        return len(self.points)


def contact_mask(object_sdf_values, threshold: float) -> np.ndarray:
    """``sdf <= threshold`` elementwise (bool, same shape): which points are in contact."""
    d = np.asarray(object_sdf_values, dtype=np.float64)
    if not np.isfinite(d).all():
        raise ConfigError("object_sdf_values has NaN or infinite values; pass finite numbers")
    return d <= positive(threshold, "contact threshold (m)", allow_zero=True)


def _candidates_in_object_frame(hand, pose, sdf):
    """Candidate points ``(B, C, 3)``, their signed distance ``(B, C)`` and the candidates."""
    p = pose_batch(hand, pose)
    cand = hand.contact_candidates()
    link_rot, link_pos = hand.forward_kinematics(p)
    with torch.no_grad():
        x = hand.points_to_frame(link_rot, link_pos, cand.link, cand.points)
        d = sdf.query(x)
    return x, d, cand


def contact_stats(hand, pose, sdf, config: ContactConfig = ContactConfig()) -> ContactStats:
    """Contact counts and ratios (module docstring) of ``pose (B, D)`` or ``(D,)``."""
    _, d, cand = _candidates_in_object_frame(hand, pose, sdf)
    mask = contact_mask(d.cpu().numpy(), config.threshold)  # (B, C)
    link = cand.link.cpu().numpy()
    links = np.unique(link)
    link_mask = np.stack([mask[:, link == k].any(axis=1) for k in links], axis=1)
    n_links = link_mask.sum(axis=1)
    n_cand = mask.sum(axis=1)
    return ContactStats(
        num_contacts=n_links,
        contact_ratio=n_links / len(links),
        num_candidates_in_contact=n_cand,
        candidate_ratio=n_cand / mask.shape[1],
        link_mask=link_mask,
        link_names=tuple(cand.link_names[k] for k in links),
    )


def any_contact_rate(num_contacts) -> float:
    """Fraction of poses with at least one contact (the survey's set-level contact ratio)."""
    n = np.asarray(num_contacts)
    if n.ndim != 1 or len(n) == 0:
        raise ConfigError(f"num_contacts must be a non-empty (N,) array; got shape {n.shape}")
    return float((n >= 1).mean())


def link_contacts(hand, pose, sdf, config: ContactConfig = ContactConfig()) -> list[ContactSet]:
    """One :class:`ContactSet` per pose: per link in contact, its closest (or deepest)
    candidate ``x`` moved onto the surface, ``x − sdf(x) ∇sdf(x)/|∇sdf(x)|``, with the
    outward normal ``∇sdf/|∇sdf|`` at the projected point."""
    x, d, cand = _candidates_in_object_frame(hand, pose, sdf)
    link = cand.link.to(x.device)
    out = []
    for b in range(x.shape[0]):
        hit = torch.nonzero(d[b] <= config.threshold).flatten()
        if hit.numel() == 0:
            out.append(ContactSet(np.zeros((0, 3)), np.zeros((0, 3)), (), np.zeros(0)))
            continue
        # per link, the candidate with the smallest signed distance
        order = hit[torch.argsort(d[b, hit], stable=True)]
        _, first = np.unique(link[order].cpu().numpy(), return_index=True)
        pick = order[torch.as_tensor(first, device=order.device)]
        pts, dist = x[b, pick], d[b, pick]
        surf = pts - dist[:, None] * sdf.normals(pts)
        out.append(
            ContactSet(
                points=surf.cpu().numpy().astype(np.float64),
                normals=sdf.normals(surf).cpu().numpy().astype(np.float64),
                links=tuple(cand.link_names[k] for k in link[pick].tolist()),
                distance=dist.cpu().numpy().astype(np.float64),
            )
        )
    return out
