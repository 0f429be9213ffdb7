"""Training: the loss falls, checkpoints round-trip bit-exactly, an interrupted and resumed
run equals an uninterrupted one, and damaged checkpoints are clear errors."""

import json

import pytest
import torch
from generative_fixtures import synthetic, tiny_config

from dexnoma.errors import ConfigError, DexnomaError
from dexnoma.generative.checkpoint import (
    CHECKPOINT_FILE,
    CHECKPOINT_FORMAT,
    MODEL_FILE,
    load_model,
    read_checkpoint,
    read_safetensors,
)
from dexnoma.generative.data import TensorPoseDataset, split_by_object
from dexnoma.generative.errors import CheckpointError
from dexnoma.generative.train import epoch_order, train


def _tensors(path):
    return read_safetensors(path, CHECKPOINT_FORMAT)[0]


def _assert_same_tensors(a, b):
    assert a.keys() == b.keys()
    for k in a:
        assert a[k].dtype == b[k].dtype and torch.equal(a[k], b[k]), k


def test_loss_falls_on_a_tiny_synthetic_task(tmp_path):
    poses, bps, obj = synthetic(n=512)
    data = TensorPoseDataset(poses, bps, obj)
    cfg = tiny_config(epochs=12, batch_size=32, lr=2e-3, warmup_steps=10, checkpoint_every=12)
    result = train(
        cfg, data, None, tmp_path / "run", device="cpu", progress=False, tensorboard=False
    )
    losses = [h["train_loss"] for h in result.history]
    assert len(losses) == 12 and result.steps == 12 * 16
    assert losses[-1] < 0.8 * losses[0], losses
    assert all(torch.isfinite(torch.tensor(losses)))


def test_run_folder_contents(tiny_run):
    for name in (CHECKPOINT_FILE, MODEL_FILE, "config.json", "history.json", "loss_curve.png"):
        assert (tiny_run / name).is_file(), name
    cfg = json.loads((tiny_run / "config.json").read_text())
    assert cfg["config"]["scheduler"]["beta_schedule"] == "squaredcos_cap_v2"
    assert cfg["dexnoma_version"]
    history = json.loads((tiny_run / "history.json").read_text())
    assert [h["epoch"] for h in history] == [1, 2, 3, 4]
    assert all(h["val_loss"] is not None for h in history)
    assert (tiny_run / "loss_curve.png").read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize("stop_at_step", [12, 7], ids=["epoch-boundary", "mid-epoch"])
def test_resume_equals_uninterrupted(tmp_path, tiny_data, stop_at_step):
    # 96 poses / batch 16 = 6 steps per epoch: step 12 ends epoch 2, step 7 is inside epoch 2
    val = tiny_data.subset(torch.arange(8))
    cfg = tiny_config()
    full = train(
        cfg, tiny_data, val, tmp_path / "full", device="cpu", progress=False, tensorboard=False
    )
    first = train(
        cfg,
        tiny_data,
        val,
        tmp_path / "resumed",
        device="cpu",
        progress=False,
        tensorboard=False,
        should_stop=lambda step: step == stop_at_step,
    )
    assert first.interrupted and first.steps == stop_at_step
    second = train(
        cfg, tiny_data, val, tmp_path / "resumed", device="cpu", progress=False, tensorboard=False
    )
    assert second.resumed and not second.interrupted and second.steps == full.steps == 24
    _assert_same_tensors(
        _tensors(tmp_path / "full" / CHECKPOINT_FILE),
        _tensors(tmp_path / "resumed" / CHECKPOINT_FILE),
    )
    assert second.history == [
        dict(h, seconds=s["seconds"]) for h, s in zip(full.history, second.history, strict=True)
    ]


def test_checkpoint_round_trips_bit_exactly(tmp_path, tiny_run):
    """Restoring a checkpoint into fresh objects and writing it again reproduces every
    tensor and the whole training state; the model file holds its EMA weights."""
    from diffusers.optimization import get_cosine_schedule_with_warmup
    from diffusers.training_utils import EMAModel

    from dexnoma.generative.checkpoint import restore_training, save_checkpoint
    from dexnoma.generative.train import init_model

    path = tiny_run / CHECKPOINT_FILE
    ckpt = read_checkpoint(path)
    model = init_model(ckpt.config)
    opt = torch.optim.Adam(model.parameters(), lr=ckpt.config.train.lr)
    sched = get_cosine_schedule_with_warmup(opt, 5, 24)
    ema = EMAModel(model.parameters(), power=0.75, use_ema_warmup=True)
    gen = torch.Generator()
    restore_training(
        ckpt, path, model=model, ema=ema, optimizer=opt, lr_scheduler=sched, noise_generator=gen
    )
    again = save_checkpoint(
        tmp_path / "again.safetensors",
        config=ckpt.config,
        state=ckpt.state,
        model=model,
        ema=ema,
        optimizer=opt,
        lr_scheduler=sched,
        normalizer=ckpt.normalizer,
        noise_generator=gen,
        info=ckpt.meta["info"],
    )
    _assert_same_tensors(_tensors(path), _tensors(again))
    assert read_checkpoint(again).meta["state"] == ckpt.meta["state"]
    # the model file holds exactly the EMA weights of the checkpoint
    dm = load_model(tiny_run)
    for name, p in dm.model.named_parameters():
        assert torch.equal(p, ckpt.tensors[f"ema.{name}"]), name
    for name, t in dm.normalizer.tensors().items():
        assert torch.equal(t, ckpt.tensors[f"normalizer.{name}"])


def test_changed_config_on_resume_is_a_config_error(tiny_run, tiny_data):
    with pytest.raises(ConfigError, match="different config"):
        train(
            tiny_config(lr=5e-3),
            tiny_data,
            None,
            tiny_run,
            device="cpu",
            progress=False,
            tensorboard=False,
        )


@pytest.mark.parametrize("damage", ["truncate", "garbage", "empty"])
def test_corrupt_checkpoint_is_a_clear_error(tmp_path, tiny_run, damage):
    raw = (tiny_run / MODEL_FILE).read_bytes()
    bad = tmp_path / "run"
    bad.mkdir()
    data = {"truncate": raw[: len(raw) // 2], "garbage": b"\x00\xff" * 500, "empty": b""}
    (bad / MODEL_FILE).write_bytes(data[damage])
    with pytest.raises(CheckpointError) as err:
        load_model(bad)
    assert len(str(err.value).splitlines()) == 1 and "dexnoma train" in str(err.value)


def test_missing_model_is_a_clear_error(tmp_path):
    with pytest.raises(CheckpointError, match="no model there"):
        load_model(tmp_path)
    with pytest.raises(CheckpointError, match="no model there"):
        load_model(tmp_path / "nope.safetensors")


def test_missing_shipped_model_is_a_clear_error():
    if _shipped_exists():
        pytest.skip("a shipped model exists")
    with pytest.raises(DexnomaError, match="no shipped model"):
        load_model(None)


def _shipped_exists():
    from dexnoma.generative.checkpoint import shipped_model_path

    return (shipped_model_path() / MODEL_FILE).is_file()


def test_data_order_is_seeded_per_epoch():
    a, b = epoch_order(50, 0, 3), epoch_order(50, 0, 3)
    assert torch.equal(a, b)
    assert not torch.equal(a, epoch_order(50, 0, 4))
    assert not torch.equal(a, epoch_order(50, 1, 3))
    assert torch.equal(a.sort().values, torch.arange(50))


def test_validation_split_holds_out_whole_objects():
    poses, bps, _ = synthetic(n=40)
    obj = torch.arange(40) % 10
    data = TensorPoseDataset(poses, bps.repeat(5, 1), obj)
    train_ds, val_ds = split_by_object(data, 0.2, seed=0)
    assert len(train_ds) + len(val_ds) == 40
    assert set(train_ds.objects().tolist()).isdisjoint(val_ds.objects().tolist())
    assert len(set(val_ds.objects().tolist())) == 2


@pytest.mark.slow
def test_trained_model_samples_the_right_object(tmp_path):
    """Two objects whose poses lie on short segments far apart: after ~1000 steps the
    DDIM samples conditioned on each object's BPS lie on that object's segment (~30 s)."""
    from dexnoma.generative.config import RunConfig, SchedulerConfig, TrainConfig
    from dexnoma.generative.sampling import sample
    from dexnoma.models.unet import UnetConfig

    g = torch.Generator().manual_seed(0)
    n = 2048
    bps = 0.3 * torch.rand(2, 4096, generator=g)
    obj = torch.arange(n) % 2
    s = torch.rand(n, generator=g)
    a, b = 0.5 * torch.randn(2, 25, generator=g), 0.05 * torch.randn(2, 25, generator=g)
    data = TensorPoseDataset(a[obj] + s[:, None] * b[obj], bps, obj)
    cfg = RunConfig(
        "test",
        UnetConfig(down_dims=(128, 256), step_embed_dim=32, cond_embed_dim=32),
        SchedulerConfig(),
        TrainConfig(epochs=30, batch_size=64, lr=2e-3, warmup_steps=50, checkpoint_every=30),
    )
    train(cfg, data, None, tmp_path / "run", device="cpu", progress=False, tensorboard=False)
    keep = torch.ones(25, dtype=torch.bool)
    keep[3:9] = False  # rot6d is re-orthonormalised, so compare t and joints
    for k in (0, 1):
        p = torch.as_tensor(sample(tmp_path / "run", bps[k].numpy(), n=64, seed=1))
        own = (p - a[k])[:, keep].norm(dim=1).median()
        other = (p - a[1 - k])[:, keep].norm(dim=1).median()
        assert own < 0.15 * other, (own, other)
        assert own < 2 * b[k][keep].norm() + 0.1, own


class _ItemsOnly(torch.utils.data.Dataset):
    """The minimal protocol: items only (numpy arrays, an extra key), no ``get_batch``."""

    def __init__(self, data):
        self.data = data

    def __len__(self):
        return len(self.data)

    def __getitem__(self, i):
        item = self.data[i]
        return {"pose": item["pose"].numpy(), "bps": item["bps"].numpy(), "unit": 0}


def test_any_dataset_with_pose_and_bps_items_trains_identically(tmp_path, tiny_data):
    cfg = tiny_config(epochs=1)
    kw = dict(device="cpu", progress=False, tensorboard=False)
    train(cfg, tiny_data, None, tmp_path / "fast", **kw)
    train(cfg, _ItemsOnly(tiny_data), None, tmp_path / "plain", **kw)
    _assert_same_tensors(
        _tensors(tmp_path / "fast" / CHECKPOINT_FILE),
        _tensors(tmp_path / "plain" / CHECKPOINT_FILE),
    )


def test_ctrl_c_saves_a_checkpoint_and_stops(tmp_path, tiny_data):
    import os
    import signal

    def ctrl_c(step):
        if step == 5:
            os.kill(os.getpid(), signal.SIGINT)  # handled by train(): finish step, save
        return False

    before = signal.getsignal(signal.SIGINT)
    result = train(
        tiny_config(),
        tiny_data,
        None,
        tmp_path / "run",
        device="cpu",
        progress=False,
        tensorboard=False,
        should_stop=ctrl_c,
    )
    assert result.interrupted and result.steps == 5
    assert signal.getsignal(signal.SIGINT) is before
    state = read_checkpoint(tmp_path / "run" / CHECKPOINT_FILE).state
    assert (state.epoch, state.batch_in_epoch, state.step) == (0, 5, 5)


def test_fine_tuning_starts_from_the_init_models_weights_and_normaliser(tmp_path, tiny_run):
    """``init``: a run starts where the given model ended (its EMA weights and its
    normaliser, not one fitted to the new data)."""
    from dexnoma.generative.diffusion import fit_normalizer

    start = load_model(tiny_run)
    poses, bps, obj = synthetic(n=64, seed=5)  # other data: the normaliser is not refit
    data = TensorPoseDataset(poses, bps, obj)
    cfg = tiny_config(epochs=1, checkpoint_every=1).with_train(init=str(tiny_run / MODEL_FILE))
    train(cfg, data, None, tmp_path / "ft", device="cpu", progress=False, tensorboard=False)
    tuned = load_model(tmp_path / "ft")
    for a, b in zip(start.normalizer.tensors().values(), tuned.normalizer.tensors().values(),
                    strict=True):  # fmt: skip
        assert torch.equal(a, b)
    assert not torch.equal(
        fit_normalizer(data).tensors()["pose_lo"], start.normalizer.tensors()["pose_lo"]
    )
    # one epoch of small steps from the init weights stays near them; a fresh init does not
    near = [(p - q).abs().max() for p, q in zip(start.model.parameters(), tuned.model.parameters(),
                                                strict=True)]  # fmt: skip
    assert max(near) < 0.05
    other = tiny_config(epochs=1, lr=1e-6).with_train(init="/no/such/model.safetensors")
    with pytest.raises(DexnomaError):
        train(other, data, None, tmp_path / "bad", device="cpu", progress=False, tensorboard=False)
