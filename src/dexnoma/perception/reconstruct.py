"""A closed mesh of an object seen from one side, standing on the table.

    mesh = reconstruct(points_table, "hull")       # or "columns"; table frame, watertight

``points_table (M, 3)`` are the seen points in a table frame (z: height above the plane).
What the camera did not see is filled conservatively, so that a plan does not reach into
the object's hidden side:

- ``hull``: the convex hull of the seen points and their vertical projections onto the
  table (the points swept down to the table, then hulled);
- ``columns``: the seen surface swept down to the table as a height map: every
  ``cell``-sized square of the footprint is a column as high as the highest point seen in
  it (holes in the footprint filled, unseen cells given their nearest seen neighbour's
  height), meshed by libigl's marching cubes. Keeps concavities the camera sees from above
  (a bowl's rim, the gap under a handle is filled).
"""

from __future__ import annotations

import numpy as np
import trimesh

from dexnoma.errors import ConfigError
from dexnoma.perception.segment import PerceptionError

RECONSTRUCTIONS = ("hull", "columns")


def swept_hull(points: np.ndarray) -> trimesh.Trimesh:
    """The convex hull of ``points (M, 3)`` and their projections onto z = 0."""
    floor = points.copy()
    floor[:, 2] = 0.0
    try:
        hull = trimesh.convex.convex_hull(np.vstack([points, floor]))
    except Exception as exc:  # qhull on degenerate input
        raise PerceptionError(
            f"the seen points span no volume ({exc}); is the object in view?"
        ) from None
    return hull


def swept_columns(points: np.ndarray, cell: float = 0.004, margin: float = 0.001):
    """The height-map solid of ``points (M, 3)`` (module docstring), watertight."""
    import igl
    from scipy import ndimage

    lo = points[:, :2].min(axis=0) - 3 * cell
    hi = points[:, :2].max(axis=0) + 3 * cell
    shape = np.ceil((hi - lo) / cell).astype(int) + 1
    ij = np.floor((points[:, :2] - lo) / cell + 0.5).astype(int)
    height = np.full(shape, -np.inf)
    np.maximum.at(height, (ij[:, 0], ij[:, 1]), points[:, 2])
    seen = np.isfinite(height)
    footprint = ndimage.binary_closing(seen, np.ones((3, 3)), iterations=2)
    footprint = ndimage.binary_fill_holes(footprint | seen)
    _, (ni, nj) = ndimage.distance_transform_edt(~seen, return_indices=True)
    height = np.where(seen, height, height[ni, nj]) + margin
    height = ndimage.maximum_filter(height, size=3)  # a column covers its neighbours' points
    inside = ndimage.distance_transform_edt(footprint) * cell
    outside = ndimage.distance_transform_edt(~footprint) * cell
    # > 0 inside: the boundary half a cell and ``margin`` beyond the outermost cells' centres
    sd_xy = inside - outside + margin
    top = float(height[footprint].max()) + 2 * cell
    z = np.arange(-1.5 * cell, top + cell, cell)  # no corner exactly on the table plane
    # field on the grid corners: > 0 inside the solid
    S = np.minimum(np.minimum(sd_xy[:, :, None], height[:, :, None] - z), z[None, None, :])
    nx, ny, nz = S.shape
    gx, gy, gz = np.meshgrid(lo[0] + cell * np.arange(nx), lo[1] + cell * np.arange(ny), z,
                             indexing="ij")  # fmt: skip
    # libigl indexes S(x + y·nx + z·nx·ny)
    order = lambda a: np.ascontiguousarray(a.transpose(2, 1, 0).reshape(-1))  # noqa: E731
    GV = np.column_stack([order(gx), order(gy), order(gz)])
    V, F, _ = igl.marching_cubes(order(-S), GV, nx, ny, nz, 0.0)
    mesh = trimesh.Trimesh(V, F, process=True)
    mesh.merge_vertices()
    trimesh.repair.fix_normals(mesh)
    if not mesh.is_watertight or mesh.volume <= 0:
        raise PerceptionError(
            "the height-map reconstruction is not closed; try --reconstruction hull"
        )
    return mesh


def reconstruct(points_table, method: str = "hull", cell: float = 0.004) -> trimesh.Trimesh:
    """A watertight mesh (table frame, standing on z = 0) of the seen points."""
    if method not in RECONSTRUCTIONS:
        raise ConfigError(f"unknown reconstruction {method!r}; use one of {RECONSTRUCTIONS}")
    points = np.asarray(points_table, dtype=np.float64)
    if method == "hull":
        return swept_hull(points)
    return swept_columns(points, cell)
