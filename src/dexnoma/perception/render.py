"""Depth images of a mesh standing on the table, rendered with MuJoCo.

    K = Intrinsics.from_fovy(640, 480, 58.0)
    (depth,) = render_depth(mesh, ObjectPlacement(0, 0, 0), K, [T_world_cam])   # (H, W) m

The scene is the table top (a box whose top is the plane z = 0, ``table_half`` wide) and
the object's mesh at its placement, nothing else; each camera renders the z-depth along
its optical axis in metres (0 where a ray meets nothing). Cameras use OpenCV axes
(``perception.camera``); MuJoCo's look along −z with +y up, so the camera's rotation is
turned by ``diag(1, −1, −1)`` here. MuJoCo models a pinhole from ``fovy`` alone: square
pixels and a centred principal point (``Intrinsics.from_fovy``). Needs an OpenGL context
(``MUJOCO_GL=egl`` or ``osmesa`` without a display, as ``sim/render.py``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import mujoco
import numpy as np
import trimesh

from dexnoma.errors import ConfigError
from dexnoma.perception.camera import Intrinsics, look_at

_CV_TO_MJ = np.diag([1.0, -1.0, -1.0])  # OpenCV camera axes → MuJoCo camera axes


@dataclass(frozen=True)
class CameraRig:
    """The evaluation's documented RGB-D camera(s), fixed in the world: ``distance`` (m)
    from ``target`` (the workspace centre, a few cm above the table), looking
    ``elevation_deg`` down, from ``azimuth_deg`` (0: from +x, 180: from the robot's side);
    ``views`` 2 adds a second camera opposite the first. ``width`` × ``height`` pixels,
    vertical field of view ``fovy_deg`` (RealSense D435's depth stream at 848×480 has
    58° vertically; 640×480 here)."""

    distance: float = 0.6
    elevation_deg: float = 45.0
    azimuth_deg: float = 200.0
    views: int = 1
    target: tuple[float, float, float] = (0.0, 0.0, 0.04)
    width: int = 640
    height: int = 480
    fovy_deg: float = 58.0

    def validate(self) -> None:
        if self.views not in (1, 2):
            raise ConfigError(f"camera views must be 1 or 2, got {self.views}")
        if not 0.2 <= self.distance <= 3.0 or not 5.0 <= self.elevation_deg <= 90.0:
            raise ConfigError("camera distance must be 0.2-3 m and elevation 5-90°")

    def intrinsics(self) -> Intrinsics:
        return Intrinsics.from_fovy(self.width, self.height, self.fovy_deg)

    def poses(self) -> list[np.ndarray]:
        """``[(4, 4)]`` ``T_world_cam`` of each view."""
        target = np.asarray(self.target, dtype=np.float64)
        el = np.radians(self.elevation_deg)
        out = []
        for k in range(self.views):
            az = np.radians(self.azimuth_deg + 180.0 * k)
            offset = self.distance * np.array(
                [np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)]
            )
            up = (0.0, 0.0, 1.0) if self.elevation_deg < 89.0 else (1.0, 0.0, 0.0)
            out.append(look_at(target + offset, target, up))
        return out

    def to_dict(self) -> dict:
        return asdict(self)


def _quat_wxyz(R: np.ndarray) -> list[float]:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R).reshape(-1))
    return q.tolist()


def depth_model(mesh: trimesh.Trimesh, placement, K: Intrinsics, cameras, table_half: float = 0.6):
    """The compiled ``MjModel`` of the table, the object at ``placement`` and one camera
    per ``T_world_cam`` in ``cameras`` (named ``view0``, ``view1``, ...)."""
    if abs(K.fx - K.fy) > 1e-6 * K.fx or abs(K.cx - 0.5 * (K.width - 1)) > 1e-6 * K.width:
        raise ConfigError("MuJoCo renders square pixels with a centred principal point only")
    spec = mujoco.MjSpec()
    spec.stat.extent = 1.0
    spec.visual.map.znear = 0.01  # × extent: 1 cm
    spec.visual.map.zfar = 20.0
    spec.visual.global_.offwidth = max(K.width, 64)
    spec.visual.global_.offheight = max(K.height, 64)
    spec.worldbody.add_geom(
        type=mujoco.mjtGeom.mjGEOM_BOX, size=[table_half, table_half, 0.02], pos=[0, 0, -0.02]
    )
    spec.add_mesh(
        name="object",
        uservert=np.asarray(mesh.vertices, dtype=np.float64).reshape(-1).tolist(),
        userface=np.asarray(mesh.faces, dtype=np.int64).reshape(-1).tolist(),
    )
    T = placement.T_world_obj()
    spec.worldbody.add_geom(
        type=mujoco.mjtGeom.mjGEOM_MESH, meshname="object", pos=T[:3, 3].tolist(),
        quat=_quat_wxyz(T[:3, :3]),
    )  # fmt: skip
    for k, T_world_cam in enumerate(cameras):
        T_world_cam = np.asarray(T_world_cam, dtype=np.float64)
        spec.worldbody.add_camera(
            name=f"view{k}", pos=T_world_cam[:3, 3].tolist(),
            quat=_quat_wxyz(T_world_cam[:3, :3] @ _CV_TO_MJ), fovy=K.fovy_deg,
        )  # fmt: skip
    try:
        return spec.compile()
    except ValueError as exc:
        raise ConfigError(f"the object's mesh does not compile in MuJoCo ({exc})") from None


def render_depth(mesh, placement, K: Intrinsics, cameras, table_half: float = 0.6) -> list:
    """``[(H, W) float64]`` z-depth (m) of each camera in ``cameras`` (``T_world_cam``):
    the table and ``mesh`` (object frame) at ``placement``; 0 where nothing is hit."""
    from dexnoma.sim.render import open_renderer

    model = depth_model(mesh, placement, K, cameras, table_half)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    renderer = open_renderer(model, K.width, K.height)
    try:
        renderer.enable_depth_rendering()
        out = []
        for k in range(len(cameras)):
            renderer.update_scene(data, camera=f"view{k}")
            depth = np.asarray(renderer.render(), dtype=np.float64).copy()
            depth[depth >= 0.99 * model.vis.map.zfar * model.stat.extent] = 0.0
            out.append(depth)
        return out
    finally:
        renderer.close()
