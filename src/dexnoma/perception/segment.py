"""The table plane and the object standing on it, from a cloud in the world frame.

    seg = segment_object(points_world, SegmentConfig(), seed=0)
    seg.points        # (M, 3) the object's points, world frame
    seg.T_world_table # (4, 4) the fitted table plane: z along its normal, origin below the object

The table is the dominant plane: RANSAC (scikit-learn's ``RANSACRegressor`` fitting
``z = αx + βy + γ``, seeded) finds it among the points within ``max_tilt_deg`` of
horizontal, which a cloud in the robot's or the table's frame is. The object is what
stands ``min_height`` to ``max_height`` above it, clustered by DBSCAN (scikit-learn,
``eps`` neighbourhood); the largest cluster (of at least ``min_cluster`` points) whose
centre lies within ``reach`` of the workspace centre is the object, and every other
cluster within ``merge_gap`` of it joins it (a thin handle, an eyeglass temple or a bulb's
base that the dropout at depth edges cut off). With a mask (``object_mask``), the masked points
above the plane are the object and the others give the plane. Each failure is a
``PerceptionError`` that says what to fix.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from dexnoma.errors import DexnomaError


class PerceptionError(DexnomaError):
    """A cloud or image from which no object on a table can be made out."""


@dataclass(frozen=True)
class SegmentConfig:
    """``plane_threshold`` (m): RANSAC inlier distance; ``min_height`` / ``max_height``
    (m): the object's points' height band above the plane; ``eps`` (m), ``min_samples``:
    DBSCAN; ``merge_gap`` (m): clusters this close to the object are part of it (thin
    parts that the depth edges cut apart); ``reach`` (m): the object's cluster is sought
    among those whose centre is within ±``reach`` of the workspace centre in x and y;
    ``min_cluster``: fewest points an object has; ``min_size`` / ``max_size`` (m):
    the object's largest extent; ``max_tilt_deg``: the steepest table accepted;
    ``max_points``: the cloud is thinned at random to this many before RANSAC."""

    plane_threshold: float = 0.005
    min_height: float = 0.004
    max_height: float = 0.6
    eps: float = 0.012
    min_samples: int = 8
    merge_gap: float = 0.04
    reach: float = 0.35
    min_cluster: int = 50
    min_size: float = 0.015
    max_size: float = 0.5
    max_tilt_deg: float = 30.0
    max_points: int = 60000
    ransac_trials: int = 200

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class Segmentation:
    """The object's ``points (M, 3)`` (world), the plane ``normal (3,)`` (unit, up) and
    ``offset`` (``normal · p + offset`` is a point's height above it), the plane's
    ``inliers`` count, ``tilt_deg`` and ``T_world_table (4, 4)``: z along the normal,
    x the world x projected on the plane, origin the object's foot below its centroid."""

    points: np.ndarray
    normal: np.ndarray
    offset: float
    inliers: int
    tilt_deg: float
    T_world_table: np.ndarray

    def heights(self, points) -> np.ndarray:
        return np.asarray(points) @ self.normal + self.offset


def check_units(points: np.ndarray) -> None:
    """A cloud whose extent is tens of metres is in millimetres: say so."""
    if points.ndim != 2 or points.shape[1] != 3:
        raise PerceptionError(f"expected an (N, 3) cloud, got shape {points.shape}")
    if not np.isfinite(points).all():
        raise PerceptionError("the cloud has NaN or infinite points; drop them first")
    extent = float(np.ptp(points, axis=0).max()) if len(points) else 0.0
    if extent > 20.0:
        raise PerceptionError(
            f"the cloud spans {extent:.4g} units: it looks like millimetres; pass --scale 0.001"
        )


def _thin(points: np.ndarray, max_points: int, rng: np.random.Generator) -> np.ndarray:
    if len(points) <= max_points:
        return points
    return points[rng.choice(len(points), max_points, replace=False)]


def tilt_deg(normal: np.ndarray) -> float:
    """The angle (degrees) between a plane's unit ``normal`` and the world's z."""
    return float(np.degrees(np.arccos(np.clip(normal[2], -1.0, 1.0))))


def fit_table_plane(points, config: SegmentConfig, seed: int = 0):
    """``(normal (3,), offset, inliers)`` of the dominant near-horizontal plane."""
    from sklearn.linear_model import LinearRegression, RANSACRegressor

    rng = np.random.default_rng(seed)
    sample = _thin(points, config.max_points, rng)
    if len(sample) < 100:
        raise PerceptionError(
            f"only {len(sample)} points: too few to find the table; give the whole view"
        )
    ransac = RANSACRegressor(
        LinearRegression(),
        residual_threshold=config.plane_threshold,
        max_trials=config.ransac_trials,
        random_state=int(rng.integers(2**31)),
    )
    try:
        ransac.fit(sample[:, :2], sample[:, 2])
    except ValueError as exc:
        raise PerceptionError(f"no table plane found ({exc}); is the table in view?") from None
    alpha, beta = ransac.estimator_.coef_
    gamma = float(ransac.estimator_.intercept_)
    normal = np.array([-alpha, -beta, 1.0])
    scale = np.linalg.norm(normal)
    normal, offset = normal / scale, -gamma / scale
    inliers = int(ransac.inlier_mask_.sum())
    tilt = tilt_deg(normal)
    if inliers < 0.15 * len(sample) or tilt > config.max_tilt_deg:
        raise PerceptionError(
            f"no table plane found (best plane: {inliers} of {len(sample)} points, tilted "
            f"{tilt:.0f}°); give the cloud in the robot's or table's frame (--camera-pose) "
            "with the table around the object in view"
        )
    return normal, offset, inliers


def _table_frame(normal: np.ndarray, offset: float, foot_xy: np.ndarray) -> np.ndarray:
    z = normal
    x = np.array([1.0, 0.0, 0.0]) - normal[0] * normal
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    # the point of the plane below foot_xy (vertical projection)
    p = np.array([foot_xy[0], foot_xy[1], 0.0])
    p[2] = -(normal[:2] @ foot_xy + offset) / normal[2]
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, y, z])
    T[:3, 3] = p
    return T


def _clusters(points: np.ndarray, config: SegmentConfig) -> list[np.ndarray]:
    from sklearn.cluster import DBSCAN

    labels = DBSCAN(eps=config.eps, min_samples=config.min_samples).fit_predict(points)
    return [np.flatnonzero(labels == k) for k in range(labels.max() + 1)]


def _grow(points: np.ndarray, clusters: list[np.ndarray], seed: int, gap: float) -> np.ndarray:
    """The indices of cluster ``seed`` and of every cluster within ``gap`` of the growing
    union (single linkage over clusters)."""
    from scipy.spatial import cKDTree

    members, todo = [clusters[seed]], [k for k in range(len(clusters)) if k != seed]
    grew = True
    while grew and todo:
        tree = cKDTree(points[np.concatenate(members)])
        grew = False
        for k in list(todo):
            dist, _ = tree.query(points[clusters[k]], k=1, distance_upper_bound=gap)
            if np.isfinite(dist).any():
                members.append(clusters[k])
                todo.remove(k)
                grew = True
    return np.concatenate(members)


def segment_object(
    points, config: SegmentConfig | None = None, seed: int = 0, object_mask=None
) -> Segmentation:
    """The object on the table in ``points (N, 3)`` (world frame; module docstring).
    ``object_mask (N,)`` bool: these points are the object (the plane from the rest)."""
    config = SegmentConfig() if config is None else config
    points = np.asarray(points, dtype=np.float64)
    check_units(points)
    if object_mask is not None:
        object_mask = np.asarray(object_mask, dtype=bool)
        plane_points = points[~object_mask]
    else:
        plane_points = points
    normal, offset, inliers = fit_table_plane(plane_points, config, seed)
    h = points @ normal + offset
    above = (h > config.min_height) & (h < config.max_height)
    if object_mask is not None:
        chosen = points[above & object_mask]
        if len(chosen) < config.min_cluster:
            raise PerceptionError(
                f"the mask has {len(chosen)} points above the table (need "
                f"{config.min_cluster}); check that the mask matches the depth image"
            )
    else:
        candidates = points[above]
        clusters = _clusters(candidates, config) if len(candidates) else []
        big = [k for k, idx in enumerate(clusters) if len(idx) >= config.min_cluster]
        if not big:
            raise PerceptionError(
                f"no object above the table ({len(candidates)} points stand "
                f"{config.min_height * 1e3:.0f} mm or more above the plane, none in a "
                f"cluster of {config.min_cluster}); is the object in view?"
            )
        centres = [candidates[clusters[k], :2].mean(axis=0) for k in big]
        inside = [k for k, c in zip(big, centres, strict=True) if np.abs(c).max() <= config.reach]
        seed_cluster = max(inside or big, key=lambda k: len(clusters[k]))
        chosen = candidates[_grow(candidates, clusters, seed_cluster, config.merge_gap)]
    T = _table_frame(normal, offset, chosen[:, :2].mean(axis=0))
    local = (chosen - T[:3, 3]) @ T[:3, :3]
    size = float(np.ptp(local, axis=0).max())
    if size < config.min_size:
        raise PerceptionError(
            f"the object is {size * 1e3:.0f} mm across: too small to push (at least "
            f"{config.min_size * 1e3:.0f} mm); is it the object or noise on the table?"
        )
    if size > config.max_size:
        raise PerceptionError(
            f"the object is {size:.2f} m across: too big (at most {config.max_size} m); "
            "crop the cloud to the object's surroundings or give a --mask"
        )
    return Segmentation(chosen, normal, float(offset), inliers, tilt_deg(normal), T)
