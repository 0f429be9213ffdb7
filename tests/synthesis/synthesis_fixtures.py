"""Analytic test objects for the synthesis tests."""

import torch

from dexnoma.synthesis.energy import ObjectGeometry

RADIUS = 0.05
CENTER = (0.0, 0.0, 0.05)


def sphere_object(dtype=torch.float64, n: int = 1000) -> ObjectGeometry:
    """An analytic sphere of radius 5 cm resting on the table."""
    c = torch.tensor(CENTER, dtype=dtype)
    gen = torch.Generator().manual_seed(0)
    pts = torch.nn.functional.normalize(torch.randn(n, 3, generator=gen, dtype=dtype), dim=-1)
    return ObjectGeometry(
        sdf=lambda p: (p - c.to(p)).norm(dim=-1) - RADIUS, surface_points=pts * RADIUS + c, center=c
    )
