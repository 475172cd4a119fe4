"""A whole sketch from a DEM and its ratings: core cells, p-strokes, layout (thesis figure 3.2).

The Processing algorithm reads the rasters, fills a :class:`Grid` and :class:`SketchParams`
and writes the features this module returns; everything here is plain NumPy.
"""
from dataclasses import dataclass, field

import numpy as np

from . import corecells, depth, layout, strokes, views
from .corecells import SHARE, VALUE  # noqa: F401  (re-exported for callers)
from .errors import Cancelled

HORIZON = "horizon"
# Thesis table 4.3: extension to the viewer's left and right per type.
THESIS_EXTEND_LEFT = (strokes.FULL, strokes.NONE, strokes.MINIMAL, strokes.FULL)
THESIS_EXTEND_RIGHT = (strokes.FULL, strokes.MINIMAL, strokes.NONE, strokes.FULL)


@dataclass
class SketchParams:
    view: int = views.SOUTH
    tolerance_mode: int = SHARE
    draw: tuple = (True, True, True, True)
    tolerances: tuple = corecells.THESIS_SHARES
    extend_left: tuple = THESIS_EXTEND_LEFT
    extend_right: tuple = THESIS_EXTEND_RIGHT
    vertical_exaggeration: float = 3.0
    separation: float = 0.0  # layout units; 0: a fifth of the spacing between profiles
    horizon: bool = True
    simplify_method: int = 0  # 0 Visvalingam, 1 Douglas-Peucker
    simplify_tolerance: float = 0.0  # layout units; 0: no simplification
    depth_detail: float = 0.0  # tol(d) = tol * (1 + depth_detail * depth(d)); 0: the thesis's
    horizon_back_edge: bool = False  # horizon along the farthest valid cell of each column


@dataclass
class Grid:
    """Where the DEM lies.  z: elevations times the z factor (NaN at nodata), [row, col]."""
    z: np.ndarray
    geotransform: tuple  # GDAL order: x0, dx/col, dx/row, y0, dy/col, dy/row
    cell_width: float  # layout units between cell centres along a row
    cell_height: float  # layout units between cell centres along a column
    height_scale: float = 1.0  # layout units per unit of z
    origin: tuple = None  # (X0, Y0) of the layout; default: the extent's lower-left corner

    def lower_left(self):
        if self.origin is not None:
            return self.origin
        x0, a, b, y0, c, d = self.geotransform
        n_rows, n_cols = self.z.shape
        corners_x = [x0, x0 + a * n_cols, x0 + b * n_rows, x0 + a * n_cols + b * n_rows]
        corners_y = [y0, y0 + c * n_cols, y0 + d * n_rows, y0 + c * n_cols + d * n_rows]
        return min(corners_x), min(corners_y)


@dataclass
class Stroke:
    stroke_type: str
    profile: int
    first_cell: int
    last_cell: int
    n_cells: int
    n_core: int
    max_rating: float
    map_xyz: np.ndarray  # (N, 3) on the map, in the DEM's CRS
    layout_parts: list  # visible parts, each (M, 2) in layout coordinates
    depth: float = 0.0  # of its profile: 0 at the front, 1 at the back (core.depth)


@dataclass
class TypeStats:
    stroke_type: str
    drawn: bool
    tolerance: float
    n_core: int
    core_share: float  # per cent of the valid cells
    n_strokes: int
    n_stroke_cells: int


@dataclass
class SketchResult:
    strokes: list = field(default_factory=list)
    stats: list = field(default_factory=list)
    separation: float = 0.0
    z_min: float = 0.0


def resolve_tolerances(orthogonal, parallel, params):
    """The rating tolerance of each type (share mode: computed from the ratings)."""
    result = []
    for i, sign in enumerate(corecells.SIGNS):
        rating = parallel if corecells.USES_PARALLEL[i] else orthogonal
        value = float(params.tolerances[i])
        if params.tolerance_mode == SHARE:
            value = corecells.tolerance_for_share(rating, sign, value)
        elif value < 0:
            raise ValueError(f"tolerance of {corecells.TYPES[i]} must not be negative")
        result.append(value)
    return result


def sketch(grid, row_rating, col_rating, params, progress=None):
    """Sketch the DEM from one side.  progress(fraction) returning False cancels."""
    def report(fraction):
        if progress is not None and progress(fraction) is False:
            raise Cancelled()

    view = params.view
    z_view = views.to_view(grid.z, view)
    orthogonal, parallel = views.orthogonal_and_parallel(row_rating, col_rating, view)
    valid_view = np.isfinite(z_view)
    n_valid = int(np.count_nonzero(valid_view))
    rows = views.profiles_are_rows(view)
    along = grid.cell_width if rows else grid.cell_height
    across = grid.cell_height if rows else grid.cell_width
    separation = params.separation if params.separation > 0 else across / 5.0
    z_min = float(np.nanmin(grid.z)) if n_valid else 0.0
    x0, y0 = grid.lower_left()
    n_prof = z_view.shape[0]
    drawn_y = (y0 + (np.arange(n_prof)[:, None] + 0.5) * separation
               + params.vertical_exaggeration * grid.height_scale * (z_view - z_min))
    profile_depth = depth.profile_depth(valid_view)
    edge = None
    if params.horizon and params.horizon_back_edge and n_prof:
        # The back edge as one more, farthest profile: hidden by everything else, ties visible.
        edge = _back_edge(valid_view)
        edge_y = np.where(edge >= 0, drawn_y[np.maximum(edge, 0), np.arange(edge.size)], np.nan)
        drawn_y = np.vstack((drawn_y, edge_y))
        valid_view = np.vstack((valid_view, edge >= 0))
    report(0.05)
    # Hidden lines are the longest step on a big DEM: report (and cancel) within it.
    t0, t1 = layout.visible_intervals(
        drawn_y, valid_view,
        progress=None if progress is None else lambda f: progress(0.05 + 0.25 * f))
    report(0.3)

    result = SketchResult(separation=separation, z_min=z_min)
    tolerances = resolve_tolerances(orthogonal, parallel, params)
    for i, name in enumerate(corecells.TYPES):
        sign = corecells.SIGNS[i]
        rating = parallel if corecells.USES_PARALLEL[i] else orthogonal
        core = depth.core_mask(rating, sign, tolerances[i], profile_depth, params.depth_detail)
        n_core = int(np.count_nonzero(core))
        stats = TypeStats(name, bool(params.draw[i]), tolerances[i], n_core,
                          100.0 * n_core / n_valid if n_valid else 0.0, 0, 0)
        result.stats.append(stats)
        if not params.draw[i]:
            continue
        found = strokes.find_strokes(rating, sign, core, params.extend_left[i],
                                     params.extend_right[i])
        stats.n_strokes = int(found["profile"].size)
        stats.n_stroke_cells = int(found["n_cells"].sum())
        result.strokes.extend(_strokes_of_type(
            name, found, grid, view, z_view, drawn_y, t0, t1, params, along, x0,
            depth=profile_depth))
        report(0.3 + 0.15 * (i + 1))
    has_cells = np.flatnonzero(valid_view.any(axis=1))
    if edge is not None:
        result.strokes.extend(_back_edge_horizon(grid, view, z_view, drawn_y, t0, t1, edge,
                                                 params, along, x0))
    elif params.horizon and has_cells.size:
        # The most distant profile that has elevations (a nodata collar leaves the grid's
        # last ones empty), one feature per run of valid cells, subject to hiding.
        back = int(has_cells[-1])
        line = valid_view[back]
        run_first = np.flatnonzero(line & ~np.concatenate(([False], line[:-1])))
        run_last = np.flatnonzero(line & ~np.concatenate((line[1:], [False])))
        n_runs = run_first.size
        horizon = {"profile": np.full(n_runs, back), "first_cell": run_first,
                   "last_cell": run_last, "n_cells": run_last - run_first + 1,
                   "n_core": np.zeros(n_runs, dtype=np.int64), "max_rating": np.zeros(n_runs)}
        result.strokes.extend(_strokes_of_type(
            HORIZON, horizon, grid, view, z_view, drawn_y, t0, t1, params, along, x0,
            midpoints=False, depth=profile_depth))
    report(1.0)
    return result


def _strokes_of_type(name, found, grid, view, z_view, drawn_y, t0, t1, params, along, x0,
                     midpoints=True, depth=None):
    """Stroke objects for the p-strokes ``found`` of one type, geometry built for all at once.

    midpoints=False draws from the first to the last cell centre (the horizon); depth: of
    every profile (core.depth), for the strokes' depth."""
    profile, first, last = found["profile"], found["first_cell"], found["last_cell"]
    if midpoints:
        u, z, offsets = strokes.stroke_vertices_many(z_view, profile, first, last)
    else:
        counts = last - first + 1
        offsets = np.concatenate(([0], np.cumsum(counts)))
        owner = np.repeat(np.arange(first.size), counts)
        cell = first[owner] + np.arange(owner.size) - offsets[owner]
        u, z = cell + 0.5, z_view[profile[owner], cell]
    owner = np.repeat(np.arange(first.size), np.diff(offsets))
    xyz = _map_xyz(grid, view, profile[owner], u, z)
    points, piece_offsets, piece_stroke = layout.visible_pieces_many(
        drawn_y, t0, t1, profile, u[offsets[:-1]], u[offsets[1:] - 1])
    points = np.column_stack((x0 + points[:, 0] * along, points[:, 1]))
    # Pieces come in stroke order: stroke j owns pieces piece_first[j]:piece_first[j + 1].
    piece_first = np.searchsorted(piece_stroke, np.arange(first.size + 1))
    simplify = params.simplify_tolerance > 0
    out = []
    for j in range(first.size):
        parts = [points[piece_offsets[p]:piece_offsets[p + 1]]
                 for p in range(piece_first[j], piece_first[j + 1])]
        if simplify:
            parts = [layout.simplify_polyline(part, params.simplify_tolerance,
                                              params.simplify_method) for part in parts]
        out.append(Stroke(name, int(profile[j]), int(first[j]), int(last[j]),
                          int(found["n_cells"][j]), int(found["n_core"][j]),
                          float(found["max_rating"][j]), xyz[offsets[j]:offsets[j + 1]], parts,
                          0.0 if depth is None else float(depth[profile[j]])))
    return out


def _map_xyz(grid, view, d, u, z):
    col, row = views.grid_position(view, grid.z.shape, d, u)
    x0, a, b, y0, c, e = grid.geotransform
    return np.column_stack((x0 + col * a + row * b, y0 + col * c + row * e, z))


def _back_edge(valid_view):
    """Per column k, the farthest profile holding a valid cell there (-1: none)."""
    n_prof = valid_view.shape[0]
    farthest = n_prof - 1 - np.argmax(valid_view[::-1], axis=0)
    return np.where(valid_view.any(axis=0), farthest, -1)


def _back_edge_horizon(grid, view, z_view, drawn_y, t0, t1, edge, params, along, x0):
    """The horizon of a view whose back profile does not span the DEM (a rotated grid): the
    polyline through the farthest valid cell of each column, one feature per run of columns,
    as far as it is visible (it is the last row of drawn_y)."""
    line = edge >= 0
    run_first = np.flatnonzero(line & ~np.concatenate(([False], line[:-1])))
    run_last = np.flatnonzero(line & ~np.concatenate((line[1:], [False])))
    out = []
    for first, last in zip(run_first.tolist(), run_last.tolist()):
        k = np.arange(first, last + 1)
        d = edge[k]
        u = k + 0.5
        parts = []
        for part in layout.visible_pieces(drawn_y, t0, t1, drawn_y.shape[0] - 1, float(u[0]),
                                          float(u[-1])):
            xy = np.column_stack((x0 + part[:, 0] * along, part[:, 1]))
            if params.simplify_tolerance > 0:
                xy = layout.simplify_polyline(xy, params.simplify_tolerance,
                                              params.simplify_method)
            parts.append(xy)
        out.append(Stroke(HORIZON, int(d.max()), first, last, last - first + 1, 0, 0.0,
                          _map_xyz(grid, view, d, u, z_view[d, k]), parts, 1.0))
    return out
