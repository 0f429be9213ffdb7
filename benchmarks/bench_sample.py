"""Sampling speed of the diffusion model: 200 poses of one object (goal with the ``small``
preset and 10 DDIM steps: <= 1 s on 2 CPU cores), plus the model file size and the
training-step time behind the "under an hour on ~100k poses" claim.

    python benchmarks/bench_sample.py [--preset small] [--threads 2] [--model RUN]
        [--n 200] [--repeats 5] [--device cpu]

Without ``--model`` the network has its seeded initial weights (speed does not depend on
the weights) and a normaliser fitted on random data. Prints the median wall time of
``dexnoma.generative.sampling.sample`` for DDIM at several step counts and DDPM-100.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
import torch


def _median_s(fn, repeats: int) -> float:
    fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def _random_model(preset_name: str, device: str):
    from dexnoma.generative.config import preset
    from dexnoma.generative.diffusion import DiffusionModel
    from dexnoma.generative.normalizer import Normalizer
    from dexnoma.generative.train import init_model

    config = preset(preset_name)
    g = torch.Generator().manual_seed(0)
    poses = torch.rand(1000, 25, generator=g) * 2 - 1
    bps = torch.rand(1000, 4096, generator=g, dtype=torch.float64) * 0.3
    norm = Normalizer.fit(poses, bps.sum(0), (bps**2).sum(0), 1000)
    return DiffusionModel(init_model(config).eval(), norm, config).to(device)


def main() -> None:
    from dexnoma.generative.checkpoint import MODEL_FILE, load_model, save_model_file
    from dexnoma.generative.data import TensorPoseDataset
    from dexnoma.generative.diffusion import diffusion_loss, train_scheduler
    from dexnoma.generative.sampling import sample
    from dexnoma.models.unet import count_parameters

    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--preset", default="small")
    ap.add_argument("--model", default=None, help="a trained run folder instead")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--n", type=int, default=200)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--train-batch", type=int, default=256)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    dm = (
        load_model(args.model, args.device)
        if args.model
        else _random_model(args.preset, args.device)
    )
    name = dm.config.preset
    n_par = count_parameters(dm.model)
    with tempfile.TemporaryDirectory() as tmp:
        path = save_model_file(Path(tmp) / MODEL_FILE, dm.model, dm.normalizer, dm.config, {})
        mb = path.stat().st_size / 2**20
        t_load = _median_s(lambda: load_model(path), 3)
    print(
        f"preset {name}: {n_par / 1e6:.2f} M parameters, model file {mb:.1f} MB, "
        f"load {t_load * 1e3:.0f} ms; {args.threads} torch threads, {args.device}"
    )
    bps = np.random.default_rng(0).uniform(0, 0.3, 4096).astype(np.float32)
    print(f"| sampler | steps | {args.n} samples (s, median of {args.repeats}) |")
    print("|---|---|---|")
    for kind, steps in [
        ("ddim", 1),
        ("ddim", 5),
        ("ddim", 10),
        ("ddim", 20),
        ("ddim", 50),
        ("ddpm", 100),
    ]:
        t = _median_s(lambda k=kind, s=steps: sample(dm, bps, args.n, s, k, seed=0), args.repeats)
        print(f"| {kind} | {steps} | {t:.3f} |")
    # one optimiser step at the preset's batch size (forward, backward, Adam)
    model = dm.model.train()
    bs = args.train_batch
    data = TensorPoseDataset(torch.rand(bs, 25) * 2 - 1, torch.rand(bs, 4096) * 0.3)
    opt = torch.optim.Adam(model.parameters(), lr=1e-4)
    sched = train_scheduler(dm.config.scheduler)
    gen = torch.Generator(device=args.device).manual_seed(0)
    batch = {k: v.to(args.device) for k, v in data.get_batch(torch.arange(bs)).items()}

    def step() -> None:
        loss = diffusion_loss(model, dm.normalizer, sched, batch["pose"], batch["bps"], gen)
        opt.zero_grad()
        loss.backward()
        opt.step()

    t = _median_s(step, max(3, args.repeats))
    print(
        f"train step, batch {bs}: {t * 1e3:.0f} ms -> {t * 100_000 / bs / 60:.1f} min "
        f"per epoch of 100k poses"
    )


if __name__ == "__main__":
    main()
