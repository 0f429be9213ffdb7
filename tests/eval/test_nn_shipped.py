"""The nn index shipped beside the model (``resources/nn_index.npz``, exported from the
reference dataset ``ref4``'s train split): it reads without pickle, has the documented
arrays, and ``nn`` retrieves from it with no ``--data``."""

from importlib import resources

import numpy as np

from dexnoma.baselines.methods import MethodContext, get_method
from dexnoma.baselines.nearest import SHIPPED_INDEX, shipped_index
from dexnoma.data.units import list_objects
from dexnoma.objects.load import load_object

PATH = resources.files("dexnoma").joinpath("resources", SHIPPED_INDEX)
TRAIN_UNITS = 160 * 3  # ref4: 200 objects, splits 160 / 20 / 20, 3 directions


def _mesh(spec, tmp_path, object_id):
    entry = next(e for e in list_objects(spec, tmp_path) if e.object_id == object_id)
    return load_object(entry.path)[0]


def test_shipped_index_is_compact_and_reads_without_pickle():
    assert PATH.is_file(), "export it: docs/eval.md, 'nn without --data'"
    assert PATH.stat().st_size <= 5.5e6
    with np.load(PATH, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    assert set(arrays) == {"format", "object_id", "direction_angle", "bps", "poses", "counts"}
    assert str(arrays["format"]) == "dexnoma-nn-index-v1"
    units = len(arrays["counts"])
    assert 0 < units <= TRAIN_UNITS
    assert arrays["bps"].dtype == np.float16 and arrays["bps"].shape == (units, 4096)
    assert arrays["poses"].dtype == np.float16
    assert arrays["poses"].shape == (int(arrays["counts"].sum()), 25)
    assert np.all(arrays["counts"] > 0)  # only units with successful poses are kept
    assert arrays["object_id"].shape == arrays["direction_angle"].shape == (units,)
    assert np.all(np.isfinite(arrays["bps"])) and np.all(np.isfinite(arrays["poses"]))
    assert np.all(arrays["bps"] >= 0)  # BPS values are distances
    thirds = 2 * np.pi * np.arange(3) / 3  # --directions 3
    assert np.all(np.min(np.abs(arrays["direction_angle"][:, None] - thirds), axis=1) < 1e-5)
    index = shipped_index()
    assert index.bps.dtype == np.float64 and len(index.poses) == units
    assert [len(p) for p in index.poses] == arrays["counts"].tolist()


def test_nn_runs_without_data_on_a_builtin_object(menagerie_root, tmp_path):
    ctx = MethodContext(_mesh("procedural:1:100", tmp_path, "box_000"))
    assert ctx.data_path is None
    u_obj = np.array([1.0, 0.0, 0.0])
    poses = get_method("nn").candidates(ctx, u_obj, 200, 0)
    assert poses.shape == (200, 25) and np.all(np.isfinite(poses))
    found = ctx.cache["nn_last"]
    assert np.isfinite(found.distance) and found.distance > 0 and found.units >= 1
    assert np.array_equal(poses, get_method("nn").candidates(ctx, u_obj, 200, 0))  # seeded


def test_a_training_unit_retrieves_itself(menagerie_root, tmp_path):
    """box_000 of ``procedural:200:0`` (the same object as ``procedural:1:0``'s) is a train
    object of ref4 with successful poses at 0° and 120°: each direction retrieves its own
    unit, at a distance of the point-cloud resampling and float16 only (≈ 0.01; the other
    direction's unit is ≈ 0.12 away, other objects ≥ 0.18)."""
    ctx = MethodContext(_mesh("procedural:1:0", tmp_path, "box_000"))
    for angle in (0.0, 2 * np.pi / 3):
        u_obj = np.array([np.cos(angle), np.sin(angle), 0.0])
        get_method("nn").candidates(ctx, u_obj, 200, 0)
        found = ctx.cache["nn_last"]
        assert found.object_id == "box_000" and abs(found.direction_angle - angle) < 1e-5
        assert found.distance < 0.05
