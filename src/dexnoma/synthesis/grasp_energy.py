"""The grasp energy with one selected contact per fingertip.

    energy = TipContactEnergy(hand, geometry, EnergyConfig(...), seed=0)
    optimize(energy, pose0, energy.num_local, replace(opt, num_contacts=energy.num_tips), gen)
    energy.global_index(result.contact_idx)      # (B, T) indices into hand.contact_candidates()

The push energy selects ``num_contacts`` contacts uniformly over all candidates (palm,
links, tips), so a grasp often has two contacts on one link and a finger that touches
nothing. Here contact slot ``j`` is a point of fingertip ``j``'s candidates (the
optimiser's local index modulo that tip's count): E_dis draws every fingertip to the
surface and E_fc asks those four contacts for force closure — DexGraspBench's Q1 and its
contact count are computed on fingertips too.
"""

from __future__ import annotations

import torch
from torch import Tensor

from dexnoma.hand.contacts import REGION_TIP
from dexnoma.hand.model import HandModel
from dexnoma.synthesis.energy import Energy, EnergyConfig, ObjectGeometry


class TipContactEnergy(Energy):
    """:class:`Energy` whose ``(B, T)`` contact indices are local to each fingertip."""

    def __init__(
        self, hand: HandModel, obj: ObjectGeometry, config: EnergyConfig, seed: int = 0
    ) -> None:
        super().__init__(hand, obj, None, config, seed)
        cand = self.candidates
        tips = cand.region == REGION_TIP
        links = [int(i) for i in torch.unique(cand.link[tips]).tolist()]
        per_tip = [torch.nonzero(tips & (cand.link == i)).flatten() for i in links]
        n = min(len(p) for p in per_tip)
        self.tip_index = torch.stack([p[:n] for p in per_tip]).to(cand.link.device)  # (T, n)

    @property
    def num_tips(self) -> int:
        return int(self.tip_index.shape[0])

    @property
    def num_local(self) -> int:
        """Candidates per fingertip: the optimiser's ``num_candidates``."""
        return int(self.tip_index.shape[1])

    def global_index(self, contact_idx: Tensor) -> Tensor:
        """``(B, T)`` local indices (slot j on tip j) → indices into the candidates."""
        slots = torch.arange(self.num_tips, device=contact_idx.device)[None]
        return self.tip_index.to(contact_idx.device)[slots, contact_idx % self.num_local]

    def terms(self, pose: Tensor, contact_idx: Tensor) -> dict[str, Tensor]:
        return super().terms(pose, self.global_index(contact_idx))
