"""The four views (SPEC section 2): which profiles are drawn, front to back, left to right.

A view grid is the DEM re-indexed as [d, k]: d the profile index from the front (0 nearest the
viewer), k the cell index along the profile from the viewer's left.  DEM arrays are [row, col]
with row 0 the northern edge and col 0 the western edge, as GDAL reads them.
"""
import numpy as np

SOUTH, WEST, NORTH, EAST = 0, 1, 2, 3
VIEWS = (SOUTH, WEST, NORTH, EAST)
VIEW_NAMES = ("south", "west", "north", "east")


def to_view(array, view):
    """The view grid of a [row, col] array (a NumPy view, no copy)."""
    if view == SOUTH:
        return array[::-1, :]
    if view == NORTH:
        return array[:, ::-1]
    if view == WEST:
        return array.T
    if view == EAST:
        return array.T[::-1, ::-1]
    raise ValueError(f"unknown view {view!r}")


def orthogonal_and_parallel(row_rating, col_rating, view):
    """View grids of the orthogonal (along the profile) and parallel (along the line of
    sight) ratings: rows are the profiles seen from south or north, columns from west or east."""
    if view in (SOUTH, NORTH):
        orthogonal, parallel = row_rating, col_rating
    else:
        orthogonal, parallel = col_rating, row_rating
    return to_view(orthogonal, view), to_view(parallel, view)


def profiles_are_rows(view):
    return view in (SOUTH, NORTH)


def grid_position(view, shape, d, u):
    """Fractional (col, row) grid coordinates of position u (cell units from the viewer's
    left, cell k's centre at k + 0.5) on profile d; GDAL's geotransform maps them to x, y."""
    n_rows, n_cols = shape
    d = np.asarray(d, dtype=np.float64)
    u = np.asarray(u, dtype=np.float64)
    if view == SOUTH:
        return u, n_rows - d - 0.5
    if view == NORTH:
        return n_cols - u, d + 0.5
    if view == WEST:
        return d + 0.5, u
    if view == EAST:
        return n_cols - d - 0.5, n_rows - u
    raise ValueError(f"unknown view {view!r}")
