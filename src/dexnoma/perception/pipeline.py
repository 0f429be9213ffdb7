"""From a cloud (or depth images) to the object a push plans on.

    seen = perceive_points(points_world, CameraPerception(), seed=0)
    seen.mesh        # the reconstruction, object frame (box centre x = y = 0, table z = 0)
    seen.cloud_obj   # (M, 3) the seen points, object frame: what the model's BPS is taken of
    seen.placement   # ObjectPlacement (x, y, yaw) of that object frame on the world's table

    views = simulated_views(mesh, placement, CameraRig(), DepthNoise(), seed=0)
    seen = perceive_depth(views.depths, views.K, views.poses)

Steps (``docs/perception.md``): segment the table plane and the object
(``perception.segment``), express the object's points in the fitted table's frame,
reconstruct a closed mesh (``perception.reconstruct``) and put the object frame at its
bounding-box centre; the placement is that frame in the world, projected on the world's
table (the planner's table is z = 0; ``table_height`` and ``tilt_deg`` say how far the
fitted plane is from it).
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field

import numpy as np
import trimesh

from dexnoma.errors import ConfigError
from dexnoma.perception.camera import Intrinsics, backproject
from dexnoma.perception.noise import DepthNoise, add_depth_noise
from dexnoma.perception.reconstruct import RECONSTRUCTIONS, reconstruct
from dexnoma.perception.render import CameraRig, render_depth
from dexnoma.perception.segment import PerceptionError, SegmentConfig, segment_object


@dataclass(frozen=True)
class CameraPerception:
    """How a cloud becomes an object: ``segment`` (``SegmentConfig``), ``reconstruction``
    (``hull`` or ``columns``), ``cell`` (m, the columns' grid)."""

    segment: SegmentConfig = field(default_factory=SegmentConfig)
    reconstruction: str = "hull"
    cell: float = 0.004

    def validate(self) -> None:
        if self.reconstruction not in RECONSTRUCTIONS:
            raise ConfigError(
                f"unknown reconstruction {self.reconstruction!r}; use one of {RECONSTRUCTIONS}"
            )

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class Perceived:
    """What perception hands to sampling and planning (module docstring). ``T_world_obj
    (4, 4)``: the object frame on the fitted plane; ``seconds``: ``segment``,
    ``reconstruct``."""

    mesh: trimesh.Trimesh
    cloud_obj: np.ndarray
    placement: object
    T_world_obj: np.ndarray
    table_height: float
    tilt_deg: float
    num_points: int
    reconstruction: str
    seconds: dict

    def summary(self) -> dict:
        return {
            "placement": self.placement.to_dict(),
            "table_height_m": round(self.table_height, 5),
            "tilt_deg": round(self.tilt_deg, 3),
            "num_points": self.num_points,
            "extents_m": [round(float(e), 5) for e in self.mesh.extents],
            "reconstruction": self.reconstruction,
            "seconds": {k: round(v, 4) for k, v in self.seconds.items()},
        }


def perceive_points(
    points_world, config: CameraPerception | None = None, seed: int = 0, object_mask=None
) -> Perceived:
    """The object on the table in ``points_world (N, 3)`` (module docstring)."""
    from dexnoma.planning.world import ObjectPlacement

    config = CameraPerception() if config is None else config
    config.validate()
    t0 = time.perf_counter()
    seg = segment_object(points_world, config.segment, seed, object_mask)
    t1 = time.perf_counter()
    T = seg.T_world_table
    local = (seg.points - T[:3, 3]) @ T[:3, :3]
    local[:, 2] = np.maximum(local[:, 2], 0.0)
    mesh = reconstruct(local, config.reconstruction, config.cell)
    lo, hi = mesh.bounds
    centre = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]])
    mesh.apply_translation(-centre)
    T_world_obj = T.copy()
    T_world_obj[:3, 3] = T[:3, :3] @ centre + T[:3, 3]
    yaw = math.atan2(T_world_obj[1, 0], T_world_obj[0, 0])
    placement = ObjectPlacement(float(T_world_obj[0, 3]), float(T_world_obj[1, 3]), yaw)
    seconds = {"segment": t1 - t0, "reconstruct": time.perf_counter() - t1}
    return Perceived(
        mesh, local - centre, placement, T_world_obj, float(T_world_obj[2, 3]), seg.tilt_deg,
        len(seg.points), config.reconstruction, seconds,
    )  # fmt: skip


def perceive_depth(
    depths, K: Intrinsics, T_world_cams, masks=None, config=None, seed: int = 0
) -> Perceived:
    """``perceive_points`` of the back-projected ``depths`` (one ``(H, W)`` image per
    camera pose in ``T_world_cams``; ``masks``: the object's pixels of each, or None)."""
    clouds, flags = [], []
    masks = [None] * len(depths) if masks is None else masks
    t0 = time.perf_counter()
    for depth, T, mask in zip(depths, T_world_cams, masks, strict=True):
        pts = backproject(depth, K, T)
        clouds.append(pts)
        if mask is not None:
            valid = np.isfinite(depth) & (depth > 0)
            flags.append(np.asarray(mask, dtype=bool)[valid])
    points = np.vstack(clouds)
    if len(points) == 0:
        raise PerceptionError("the depth image has no valid pixel; check the camera stream")
    object_mask = np.concatenate(flags) if flags else None
    seconds = time.perf_counter() - t0
    seen = perceive_points(points, config, seed, object_mask)
    seen.seconds = {"backproject": seconds, **seen.seconds}
    return seen


@dataclass
class SimulatedViews:
    """Rendered, noisy depth images of a known object: ``depths [(H, W)]``, the shared
    ``K``, the ``poses [T_world_cam]`` and ``seconds`` (render, noise)."""

    depths: list
    K: Intrinsics
    poses: list
    seconds: dict


def simulated_views(
    mesh, placement, rig: CameraRig | None = None, noise: DepthNoise | None = None, seed: int = 0
) -> SimulatedViews:
    """The documented camera rig's view(s) of ``mesh`` (object frame) at ``placement``,
    with the camera's noise (``noise=None``: clean) drawn from ``seed``."""
    rig = CameraRig() if rig is None else rig
    rig.validate()
    K, poses = rig.intrinsics(), rig.poses()
    t0 = time.perf_counter()
    clean = render_depth(mesh, placement, K, poses)
    t1 = time.perf_counter()
    rng = np.random.default_rng(seed)
    depths = clean if noise is None else [add_depth_noise(d, K, noise, rng) for d in clean]
    return SimulatedViews(depths, K, poses, {"render": t1 - t0, "noise": time.perf_counter() - t1})


@dataclass(frozen=True)
class SimulatedCamera:
    """A camera perceiving a known object in simulation (``dexnoma eval --perception
    depth``, the partial-view training clouds): the ``rig``, its ``noise`` and the
    ``pipeline`` that turns its view into an object."""

    rig: CameraRig = field(default_factory=CameraRig)
    noise: DepthNoise = field(default_factory=DepthNoise)
    pipeline: CameraPerception = field(default_factory=CameraPerception)

    def validate(self) -> None:
        self.rig.validate()
        self.noise.validate()
        self.pipeline.validate()

    def perceive(self, mesh, placement, seed: int) -> Perceived:
        """What the camera makes of ``mesh`` (object frame) standing at ``placement``;
        ``seconds`` adds the rendering and the noise."""
        views = simulated_views(mesh, placement, self.rig, self.noise, seed)
        seen = perceive_depth(views.depths, views.K, views.poses, None, self.pipeline, seed)
        seen.seconds = {**views.seconds, **seen.seconds}
        return seen

    def to_dict(self) -> dict:
        return asdict(self)


def seen_in_true_frame(seen: Perceived, true_placement) -> trimesh.Trimesh:
    """The reconstruction moved into the true object's frame (to compare with the truth)."""
    mesh = seen.mesh.copy()
    mesh.apply_transform(np.linalg.inv(true_placement.T_world_obj()) @ seen.T_world_obj)
    return mesh
