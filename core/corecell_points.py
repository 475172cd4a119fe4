"""Core cells as points on the map (thesis figure 4.3), one point per cell and stroke type.

The tolerances and masks are the sketch's own (``core.sketch.resolve_tolerances`` and
``core.depth.core_mask``, the tolerance raised with depth when params.depth_detail > 0, on the
same view grids), so the points of a type are exactly the core cells the sketch counts in its
N_CORE statistic.
"""
from dataclasses import dataclass

import numpy as np

from . import corecells, depth, sketch, views


@dataclass
class CoreCells:
    stroke_type: str
    tolerance: float
    profile: np.ndarray  # view grid index d (from the front)
    cell: np.ndarray  # view grid index k (from the viewer's left)
    row: np.ndarray  # DEM row (0 = northern edge)
    col: np.ndarray  # DEM column (0 = western edge)
    x: np.ndarray  # cell centre on the map, the DEM's CRS
    y: np.ndarray
    z: np.ndarray  # elevation times the z factor
    orthogonal: np.ndarray
    parallel: np.ndarray
    rating: np.ndarray  # the rating the type uses (orthogonal or parallel)


def core_cells(grid, row_rating, col_rating, params):
    """The core cells of every type that params.draw switches on, in corecells.TYPES order
    (types switched off are left out)."""
    view = params.view
    orthogonal, parallel = views.orthogonal_and_parallel(row_rating, col_rating, view)
    z_view = views.to_view(grid.z, view)
    tolerances = sketch.resolve_tolerances(orthogonal, parallel, params)
    profile_depth = depth.profile_depth(np.isfinite(z_view))
    x0, a, b, y0, c, e = grid.geotransform
    out = []
    for i, name in enumerate(corecells.TYPES):
        if not params.draw[i]:
            continue
        rating = parallel if corecells.USES_PARALLEL[i] else orthogonal
        mask = depth.core_mask(rating, corecells.SIGNS[i], tolerances[i], profile_depth,
                               params.depth_detail)
        d, k = np.nonzero(mask)
        col_f, row_f = views.grid_position(view, grid.z.shape, d, k + 0.5)
        out.append(CoreCells(
            name, tolerances[i], d, k, np.floor(row_f).astype(np.int64),
            np.floor(col_f).astype(np.int64), x0 + col_f * a + row_f * b,
            y0 + col_f * c + row_f * e, z_view[d, k], orthogonal[d, k], parallel[d, k],
            rating[d, k]))
    return out
