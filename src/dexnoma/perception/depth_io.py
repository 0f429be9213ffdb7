"""Depth images and object masks from files.

    depth = load_depth("frame.png")     # (H, W) float64 metres, 0 where not measured
    mask = load_mask("mask.png", depth.shape)

A depth image is a 16-bit single-channel PNG in millimetres (what ``rs-save-to-disk``,
``realsense-viewer`` and the ZED SDK write) or a ``.npy`` array in metres; 0 (and NaN) is
no measurement. A mask is a PNG or ``.npy`` of the same size whose non-zero pixels are the
object.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from dexnoma.errors import ConfigError

DEPTH_SUFFIXES = (".png", ".npy")
MAX_DEPTH_M = 10.0  # a depth above this in a metre image is a unit error


def _read(path: Path, what: str) -> np.ndarray:
    if not path.is_file():
        raise ConfigError(f"{what} {path}: no such file")
    suffix = path.suffix.lower()
    if suffix not in DEPTH_SUFFIXES:
        raise ConfigError(f"{what} {path}: unknown format; give a 16-bit PNG or a .npy")
    try:
        if suffix == ".npy":
            return np.load(path, allow_pickle=False)
        import imageio.v3 as iio

        return iio.imread(path)
    except Exception as exc:
        raise ConfigError(f"{what} {path}: could not be read ({exc})") from None


def load_depth(path) -> np.ndarray:
    """``(H, W)`` float64 depth in metres (0 where not measured) from a file (module
    docstring); a unit mismatch or an image that is not depth is a ``ConfigError``."""
    path = Path(path)
    img = _read(path, "--depth")
    if img.ndim != 2:
        raise ConfigError(
            f"--depth {path}: expected one channel, got shape {img.shape}; save the depth "
            "stream itself (16-bit PNG in mm), not a colourised view"
        )
    if path.suffix.lower() == ".png":
        if img.dtype != np.uint16:
            raise ConfigError(
                f"--depth {path}: a depth PNG must be 16-bit (millimetres), got {img.dtype}"
            )
        depth = img.astype(np.float64) / 1000.0
    else:
        if not np.issubdtype(img.dtype, np.number):
            raise ConfigError(f"--depth {path}: not a numeric array ({img.dtype})")
        depth = img.astype(np.float64)
        depth[~np.isfinite(depth)] = 0.0
        valid = depth[depth > 0]
        if valid.size and float(np.median(valid)) > MAX_DEPTH_M:
            raise ConfigError(
                f"--depth {path}: median depth {np.median(valid):.4g} looks like millimetres; "
                "a .npy depth is in metres (divide by 1000) or save a 16-bit PNG in mm"
            )
    depth[depth < 0] = 0.0
    if not (depth > 0).any():
        raise ConfigError(f"--depth {path}: no pixel has a depth measurement")
    return depth


def load_mask(path, shape: tuple[int, int]) -> np.ndarray:
    """``(H, W)`` bool, the object's pixels (non-zero in the file)."""
    path = Path(path)
    img = _read(path, "--mask")
    if img.ndim == 3:  # an RGB(A) mask: any non-zero channel
        img = img[..., :3].max(axis=-1)
    if img.shape != tuple(shape):
        raise ConfigError(
            f"--mask {path} is {img.shape[1]}×{img.shape[0]} pixels, the depth "
            f"{shape[1]}×{shape[0]}; give the mask of this depth image"
        )
    mask = np.asarray(img) != 0
    if not mask.any():
        raise ConfigError(f"--mask {path}: no pixel is set; the object's pixels are non-zero")
    return mask


def save_depth_png(path, depth) -> None:
    """Write ``depth (H, W)`` metres as a 16-bit PNG in millimetres (0: no measurement)."""
    import imageio.v3 as iio

    mm = np.round(np.nan_to_num(np.asarray(depth, dtype=np.float64)) * 1000.0)
    iio.imwrite(Path(path), np.clip(mm, 0, 65535).astype(np.uint16))
