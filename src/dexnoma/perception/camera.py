"""Pinhole cameras: intrinsics, poses and back-projection.

    K = Intrinsics.from_fovy(640, 480, fovy_deg=58.0)
    T_world_cam = look_at(eye=(-0.4, -0.15, 0.42), target=(0, 0, 0.03))
    points_world = backproject(depth, K, T_world_cam)          # (N, 3), valid pixels only

Camera frame: OpenCV's (x right, y down, z forward along the optical axis); a pixel
``(u, v)`` = (column, row) has its centre at integer coordinates. ``depth`` is the
z-depth along the optical axis in metres (0 or NaN: no measurement), as RealSense and ZED
tools write it. ``T_world_cam (4, 4)`` maps camera-frame points into the world (table)
frame, ``p_world = T_world_cam @ p_cam``.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from dexnoma.errors import ConfigError


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics in pixels: focal lengths ``fx, fy``, principal point ``cx, cy``
    (pixel centres at integers), image ``width`` × ``height``."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    def validate(self) -> None:
        if self.width < 8 or self.height < 8:
            raise ConfigError(f"intrinsics: image {self.width}×{self.height} is too small")
        if not (self.fx > 0 and self.fy > 0 and math.isfinite(self.fx + self.fy)):
            raise ConfigError(f"intrinsics: focal lengths must be positive, got {self.fx, self.fy}")

    @staticmethod
    def from_fovy(width: int, height: int, fovy_deg: float) -> Intrinsics:
        """Square pixels, the principal point at the image centre, vertical field of view
        ``fovy_deg`` (a MuJoCo camera's model)."""
        f = 0.5 * height / math.tan(math.radians(0.5 * fovy_deg))
        return Intrinsics(f, f, 0.5 * (width - 1), 0.5 * (height - 1), int(width), int(height))

    @property
    def fovy_deg(self) -> float:
        return math.degrees(2.0 * math.atan(0.5 * self.height / self.fy))

    def matrix(self) -> np.ndarray:
        """``(3, 3)`` the camera matrix K."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def to_dict(self) -> dict:
        return asdict(self)


def parse_intrinsics(text: str, shape: tuple[int, int] | None = None) -> Intrinsics:
    """``--intrinsics``: ``fx,fy,cx,cy`` (the image size from ``shape (H, W)``), or a JSON
    file with ``fx, fy, cx, cy`` (+ ``width, height``) or ``K`` (3×3) — RealSense's
    ``rs2_intrinsics`` fields (``ppx``, ``ppy``) are accepted too."""
    path = Path(text)
    height, width = shape if shape is not None else (0, 0)
    if path.suffix.lower() == ".json":
        if not path.is_file():
            raise ConfigError(f"--intrinsics {text}: no such file")
        try:
            doc = json.loads(path.read_text())
        except json.JSONDecodeError as exc:
            raise ConfigError(f"--intrinsics {text}: not JSON ({exc.msg})") from None
        if "K" in doc:
            K = np.asarray(doc["K"], dtype=np.float64).reshape(3, 3)
            fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
        else:
            try:
                fx, fy = doc["fx"], doc["fy"]
                cx, cy = doc.get("cx", doc.get("ppx")), doc.get("cy", doc.get("ppy"))
            except KeyError:
                raise ConfigError(
                    f"--intrinsics {text}: needs fx, fy, cx, cy (or K, a 3×3 matrix)"
                ) from None
        width, height = int(doc.get("width", width)), int(doc.get("height", height))
    else:
        try:
            fx, fy, cx, cy = (float(v) for v in text.split(","))
        except ValueError:
            raise ConfigError(
                f"--intrinsics {text!r}: give fx,fy,cx,cy in pixels or a .json file"
            ) from None
    if cx is None or cy is None:
        raise ConfigError(f"--intrinsics {text}: needs the principal point cx, cy (or ppx, ppy)")
    K = Intrinsics(float(fx), float(fy), float(cx), float(cy), int(width), int(height))
    K.validate()
    return K


def parse_pose(text: str, what: str = "--camera-pose") -> np.ndarray:
    """A ``(4, 4)`` rigid transform from ``x,y,z,qw,qx,qy,qz`` (m, quaternion wxyz), 16
    comma-separated row-major values, or a ``.json`` (``{"T": 4×4}``) / ``.npy`` file."""
    path = Path(text)
    if path.suffix.lower() in (".json", ".npy"):
        if not path.is_file():
            raise ConfigError(f"{what} {text}: no such file")
        if path.suffix.lower() == ".npy":
            T = np.load(path, allow_pickle=False)
        else:
            try:
                doc = json.loads(path.read_text())
            except json.JSONDecodeError as exc:
                raise ConfigError(f"{what} {text}: not JSON ({exc.msg})") from None
            T = doc.get("T", doc) if isinstance(doc, dict) else doc
        T = np.asarray(T, dtype=np.float64)
    else:
        try:
            vals = np.array([float(v) for v in text.split(",")])
        except ValueError:
            raise ConfigError(
                f"{what} {text!r}: give x,y,z,qw,qx,qy,qz or a .json/.npy 4×4 matrix"
            ) from None
        if vals.size == 7:
            T = pose_matrix(vals[:3], vals[3:])
        elif vals.size == 16:
            T = vals.reshape(4, 4)
        else:
            raise ConfigError(f"{what}: 7 values (x,y,z,qw,qx,qy,qz) or 16, got {vals.size}")
    return check_rigid(T, what)


def pose_matrix(position, quat_wxyz) -> np.ndarray:
    """``(4, 4)`` from a position (3,) and a quaternion wxyz (normalised here)."""
    from scipy.spatial.transform import Rotation

    q = np.asarray(quat_wxyz, dtype=np.float64)
    if not np.linalg.norm(q) > 1e-9:
        raise ConfigError("camera pose: the quaternion is zero")
    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat(q[[1, 2, 3, 0]]).as_matrix()  # scipy: xyzw
    T[:3, 3] = position
    return T


def check_rigid(T, what: str) -> np.ndarray:
    T = np.asarray(T, dtype=np.float64)
    if T.shape != (4, 4) or not np.isfinite(T).all():
        raise ConfigError(f"{what}: expected a finite 4×4 matrix, got shape {T.shape}")
    R = T[:3, :3]
    if not (np.allclose(R.T @ R, np.eye(3), atol=1e-4) and np.linalg.det(R) > 0):
        raise ConfigError(f"{what}: the rotation part is not a rotation (orthonormal, det +1)")
    if not np.allclose(T[3], [0, 0, 0, 1]):
        raise ConfigError(f"{what}: the last row must be 0, 0, 0, 1")
    return T


def look_at(eye, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """``(4, 4)`` ``T_world_cam`` of a camera at ``eye`` whose optical axis (+z) points at
    ``target``, image rows (+y) pointing down as close to ``-up`` as possible."""
    eye, target, up = (np.asarray(v, dtype=np.float64) for v in (eye, target, up))
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-9:
        raise ConfigError("look_at: the view direction is parallel to up")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, y, z])
    T[:3, 3] = eye
    return T


def backproject(depth, K: Intrinsics, T_world_cam=None, mask=None) -> np.ndarray:
    """``(N, 3)`` points of the valid pixels of ``depth (H, W)`` (m; 0, NaN and inf are
    no measurement), restricted to ``mask (H, W)`` when given, in the world frame
    (camera frame without ``T_world_cam``)."""
    depth = np.asarray(depth, dtype=np.float64)
    if depth.ndim != 2:
        raise ConfigError(f"depth: expected an (H, W) image, got shape {depth.shape}")
    h, w = depth.shape
    if (K.width, K.height) != (w, h) and K.width and K.height:
        raise ConfigError(
            f"depth is {w}×{h} pixels but the intrinsics are for {K.width}×{K.height}"
        )
    valid = np.isfinite(depth) & (depth > 0)
    if mask is not None:
        mask = np.asarray(mask, dtype=bool)
        if mask.shape != depth.shape:
            raise ConfigError(f"mask is {mask.shape[::-1]} pixels, the depth {(w, h)}")
        valid &= mask
    v, u = np.nonzero(valid)
    z = depth[v, u]
    p_cam = np.column_stack([(u - K.cx) * z / K.fx, (v - K.cy) * z / K.fy, z])
    if T_world_cam is None:
        return p_cam
    T = np.asarray(T_world_cam, dtype=np.float64)
    return p_cam @ T[:3, :3].T + T[:3, 3]
