"""The pose denoiser: shapes for one vector per sample, dependence on the condition and
the step, the exact split of FiLM into condition and step parts, and preset sizes."""

import pytest
import torch

from dexnoma.generative.config import PRESETS
from dexnoma.models.embeddings import SinusoidalPosEmb
from dexnoma.models.unet import PoseUNet, UnetConfig, count_parameters

TINY = UnetConfig(down_dims=(64, 128), step_embed_dim=16, cond_embed_dim=16)


def _model(config=TINY, seed=0):
    torch.manual_seed(seed)
    return PoseUNet(config).eval()


@pytest.mark.parametrize("config", [TINY, PRESETS["small"].model], ids=["tiny", "small"])
@pytest.mark.parametrize("batch", [1, 7])
def test_output_shape_equals_input(config, batch):
    model = _model(config)
    x = torch.randn(batch, 25)
    out = model(x, torch.randint(0, 100, (batch,)), torch.randn(batch, 4096))
    assert out.shape == x.shape
    assert torch.isfinite(out).all()


def test_output_depends_on_condition_and_timestep():
    model = _model()
    x, c = torch.randn(3, 25), torch.randn(3, 4096)
    t = torch.tensor([10, 10, 10])
    base = model(x, t, c)
    assert (model(x, t, c + torch.randn(3, 4096)) - base).abs().max() > 1e-4
    assert (model(x, t + 50, c) - base).abs().max() > 1e-4
    assert (model(x + 0.5, t, c) - base).abs().max() > 1e-4


def test_cached_condition_equals_forward_and_broadcasts():
    model = _model()
    x, c = torch.randn(5, 25), torch.randn(1, 4096)
    t = torch.full((5,), 42)
    full = model(x, t, c.expand(5, -1))
    cached = model.denoise(x, model.condition(c), model.step(42))
    torch.testing.assert_close(cached, full, rtol=1e-5, atol=1e-6)


def test_samples_are_independent_of_their_batch_neighbours():
    model = _model()
    x, c = torch.randn(4, 25), torch.randn(4, 4096)
    t = torch.tensor([3, 30, 60, 99])
    together = model(x, t, c)
    alone = torch.cat([model(x[i : i + 1], t[i : i + 1], c[i : i + 1]) for i in range(4)])
    torch.testing.assert_close(together, alone, rtol=1e-5, atol=1e-6)


def test_sinusoidal_embedding_distinguishes_steps():
    emb = SinusoidalPosEmb(16)(torch.arange(100))
    assert emb.shape == (100, 16)
    assert torch.cdist(emb, emb).add(torch.eye(100) * 10).min() > 1e-2


def test_preset_sizes():
    with torch.device("meta"):
        paper = PoseUNet(PRESETS["paper"].model)
        small = PoseUNet(PRESETS["small"].model)
        compact = PoseUNet(PRESETS["compact"].model)
    n_paper, n_small = count_parameters(paper), count_parameters(small)
    assert count_parameters(compact) * 4 <= 10e6  # the shipped grasp model: under 10 MB
    assert PRESETS["paper"].model.down_dims == (256, 512, 1024)
    assert PRESETS["paper"].model.step_embed_dim == 256
    assert 70e6 < n_paper < 80e6  # 76.3 M, docs/generative.md
    assert n_small * 4 <= 25e6  # float32 weights of the model file fit in 25 MB
