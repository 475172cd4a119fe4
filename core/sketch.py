"""A whole sketch from a DEM and its ratings: core cells, p-strokes, layout (thesis figure 3.2).

The Processing algorithm reads the rasters, fills a :class:`Grid` and :class:`SketchParams`
and writes the features this module returns; everything here is plain NumPy.
"""
import functools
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


@dataclass(eq=False)
class StrokeTable:
    """Strokes as columns, as the outputs are written (a sketch has tens of thousands of
    them): stroke s has the attributes [s], its map vertices xyz[offsets[s]:offsets[s + 1]]
    (x, y in the DEM's CRS, elevation) and the layout parts p with part_stroke[p] == s, each
    layout[part_offsets[p]:part_offsets[p + 1]] (X, Y); parts come in stroke order."""
    stroke_type: np.ndarray  # object array of str
    profile: np.ndarray
    first_cell: np.ndarray
    last_cell: np.ndarray
    n_cells: np.ndarray
    n_core: np.ndarray
    max_rating: np.ndarray
    depth: np.ndarray
    xyz: np.ndarray
    offsets: np.ndarray
    layout: np.ndarray
    part_offsets: np.ndarray
    part_stroke: np.ndarray

    COLUMNS = ("stroke_type", "profile", "first_cell", "last_cell", "n_cells", "n_core",
               "max_rating", "depth")
    FLOAT_COLUMNS = ("max_rating", "depth")
    STROKE = Stroke  # what strokes() makes of each row: the columns, then the geometry

    @classmethod
    def _dtype(cls, column):
        return object if column == "stroke_type" else \
            np.float64 if column in cls.FLOAT_COLUMNS else np.int64

    @classmethod
    def empty(cls):
        columns = {c: np.zeros(0, dtype=cls._dtype(c)) for c in cls.COLUMNS}
        return cls(xyz=np.zeros((0, 3)), offsets=np.zeros(1, dtype=np.int64),
                   layout=np.zeros((0, 2)), part_offsets=np.zeros(1, dtype=np.int64),
                   part_stroke=np.zeros(0, dtype=np.int64), **columns)

    @classmethod
    def concatenate(cls, tables):
        """One table of the strokes of ``tables``, in order."""
        tables = [t for t in tables if len(t)]
        if not tables:
            return cls.empty()
        columns = {c: np.concatenate([getattr(t, c) for t in tables]) for c in cls.COLUMNS}
        strokes_before = np.cumsum([0] + [len(t) for t in tables])
        vertices_before = np.cumsum([0] + [t.xyz.shape[0] for t in tables])
        points_before = np.cumsum([0] + [t.layout.shape[0] for t in tables])
        offsets = np.concatenate([[0]] + [t.offsets[1:] + v for t, v in
                                          zip(tables, vertices_before)])
        part_offsets = np.concatenate([[0]] + [t.part_offsets[1:] + v for t, v in
                                               zip(tables, points_before)])
        part_stroke = np.concatenate([t.part_stroke + s for t, s in zip(tables, strokes_before)])
        return cls(xyz=np.concatenate([t.xyz for t in tables]), offsets=offsets,
                   layout=np.concatenate([t.layout for t in tables]), part_offsets=part_offsets,
                   part_stroke=part_stroke, **columns)

    @classmethod
    def of_strokes(cls, strokes):
        """The table of Stroke objects (the few made one by one: a rotated grid's horizon)."""
        if not strokes:
            return cls.empty()
        columns = {c: np.array([getattr(s, c) for s in strokes], dtype=cls._dtype(c))
                   for c in cls.COLUMNS}
        parts = [(j, part) for j, s in enumerate(strokes) for part in s.layout_parts]
        return cls(xyz=np.concatenate([s.map_xyz for s in strokes]),
                   offsets=_offsets([len(s.map_xyz) for s in strokes]),
                   layout=(np.concatenate([part for _, part in parts]) if parts
                           else np.zeros((0, 2))),
                   part_offsets=_offsets([len(part) for _, part in parts]),
                   part_stroke=np.array([j for j, _ in parts], dtype=np.int64), **columns)

    def __len__(self):
        return int(self.profile.size)

    def parts_of(self):
        """first[s]: stroke s owns parts first[s]:first[s + 1]."""
        return np.searchsorted(self.part_stroke, np.arange(len(self) + 1))

    def strokes(self):
        """The strokes as STROKE objects, plain Python values in their fields (for scripts,
        tests and the few callers that take them one by one)."""
        first = self.parts_of().tolist()
        part_offsets = self.part_offsets.tolist()
        offsets = self.offsets.tolist()
        columns = [getattr(self, c).tolist() for c in self.COLUMNS]
        # Stroke's fields: the first seven columns, the geometry, then the other columns.
        return [self.STROKE(*values[:7], self.xyz[offsets[s]:offsets[s + 1]],
                            [self.layout[part_offsets[p]:part_offsets[p + 1]]
                             for p in range(first[s], first[s + 1])], *values[7:])
                for s, values in enumerate(zip(*columns))]


def _offsets(lengths):
    return np.concatenate(([0], np.cumsum(lengths))).astype(np.int64)


@dataclass
class SketchResult:
    """A sketch: its strokes (``table``; ``strokes`` as objects, made when first asked),
    the statistics of each type, and the layout's separation and lowest elevation."""
    table: StrokeTable = field(default_factory=StrokeTable.empty)
    stats: list = field(default_factory=list)
    separation: float = 0.0
    z_min: float = 0.0

    @functools.cached_property
    def strokes(self):
        """The table's strokes as Stroke objects, made once.  The outputs are written from
        ``table``: changing this list changes nothing written."""
        return self.table.strokes()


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
    """Sketch the DEM from one side.  progress(fraction) returning False cancels.

    The view stage (hidden lines, the longest step) reports up to 0.3, the strokes the rest."""
    view = SketchView(grid, row_rating, col_rating, params,
                      None if progress is None else (lambda f: progress(VIEW_SHARE * f)))
    return view.result(params, None if progress is None else
                       (lambda f: progress(VIEW_SHARE + (1.0 - VIEW_SHARE) * f)))


VIEW_SHARE = 0.3  # of a whole sketch's progress: the view stage


def _report(progress, fraction):
    if progress is not None and progress(fraction) is False:
        raise Cancelled()


@dataclass
class TypeGeometry:
    """The p-strokes of one type (or the horizon) and their visible pieces, unsimplified.

    found: ``strokes.find_strokes``'s arrays; u, z, offsets: the strokes' vertices
    (``strokes.stroke_vertices_many``); points (N, 2): the visible pieces in layout
    coordinates, piece i being points[piece_offsets[i]:piece_offsets[i + 1]] of stroke
    piece_stroke[i]."""
    found: dict
    u: np.ndarray
    z: np.ndarray
    offsets: np.ndarray
    points: np.ndarray
    piece_offsets: np.ndarray
    piece_stroke: np.ndarray


@dataclass
class LayoutLines:
    """What a preview draws of one stroke type: its visible pieces as flat arrays."""
    stroke_type: str
    points: np.ndarray  # (N, 2) layout coordinates
    offsets: np.ndarray  # piece i is points[offsets[i]:offsets[i + 1]]
    n_strokes: int


class SketchView:
    """A sketch's view stage: everything that depends on the DEM, its ratings and the view but
    not on tolerances, draw toggles, extensions or simplification.

    That is the view grids of elevations and ratings, the drawn heights, the hidden-line
    intervals (``layout.visible_intervals``, a sketch's longest step), the profiles' depth and
    the horizon.  Made once, it gives the sketch for any tolerances (``result``) or only what
    a preview draws (``layout_lines``); the tolerance, the core cells and the strokes of each
    type are kept for the values last asked, so a change of one type's tolerance redoes only
    that type.  ``key(params)`` names what the stage depends on: a SketchView answers only
    for parameters with its key (``matches``).  Not thread-safe: one caller at a time.
    """

    def __init__(self, grid, row_rating, col_rating, params, progress=None):
        self.grid = grid
        self.params_key = self.key(params)
        view = self.view = params.view
        self.z_view = views.to_view(grid.z, view)
        self.orthogonal, self.parallel = views.orthogonal_and_parallel(
            row_rating, col_rating, view)
        valid_view = np.isfinite(self.z_view)
        self.n_valid = int(np.count_nonzero(valid_view))
        rows = views.profiles_are_rows(view)
        self.along = grid.cell_width if rows else grid.cell_height
        across = grid.cell_height if rows else grid.cell_width
        self.separation = params.separation if params.separation > 0 else across / 5.0
        self.z_min = float(np.nanmin(grid.z)) if self.n_valid else 0.0
        self.x0, y0 = grid.lower_left()
        n_prof = self.z_view.shape[0]
        drawn_y = (y0 + (np.arange(n_prof)[:, None] + 0.5) * self.separation
                   + params.vertical_exaggeration * grid.height_scale
                   * (self.z_view - self.z_min))
        self.profile_depth = depth.profile_depth(valid_view)
        self.has_cells = np.flatnonzero(valid_view.any(axis=1))
        self.edge = None
        if params.horizon_back_edge and n_prof:
            # The back edge as one more, farthest profile: hidden by everything else, ties
            # visible.  Being the last row it changes no other row's visibility, so it is
            # there whether or not a horizon is asked for.
            self.edge = _back_edge(valid_view)
            edge_y = np.where(self.edge >= 0,
                              drawn_y[np.maximum(self.edge, 0), np.arange(self.edge.size)],
                              np.nan)
            drawn_y = np.vstack((drawn_y, edge_y))
            valid_view = np.vstack((valid_view, self.edge >= 0))
        self.drawn_y = drawn_y
        _report(progress, 0.05 / VIEW_SHARE)
        # Hidden lines are the longest step on a big DEM: report (and cancel) within it.
        self.t0, self.t1 = layout.visible_intervals(
            drawn_y, valid_view, progress=None if progress is None else
            (lambda f: progress((0.05 + 0.25 * f) / VIEW_SHARE)))
        self._tolerance = {}  # type index -> ((mode, value), tolerance)
        self._core = {}  # type index -> ((tolerance, depth detail), core mask, n_core)
        self._geometry = {}  # type index -> ((tolerance, depth detail, extensions), geometry)
        self._horizon = None  # cardinal views: TypeGeometry of the horizon, made when asked
        self._edge_table = None  # rotated grids: ((simplification), horizon StrokeTable)
        _report(progress, 1.0)

    # ------------------------------------------------------------------ what the stage is for

    @staticmethod
    def key(params):
        """What the view stage depends on, of the sketch's parameters."""
        return (params.view, float(params.vertical_exaggeration), float(params.separation),
                bool(params.horizon_back_edge))

    def matches(self, params):
        return self.key(params) == self.params_key

    def _check(self, params):
        if not self.matches(params):
            raise ValueError("these parameters need another view stage: view, vertical "
                             "exaggeration, separation or horizon differ")

    # ------------------------------------------------------------------ per type, cached

    def _rating(self, i):
        return self.parallel if corecells.USES_PARALLEL[i] else self.orthogonal

    def tolerance(self, i, params):
        """The rating tolerance of type i (share mode: the one that selects the share)."""
        asked = (int(params.tolerance_mode), float(params.tolerances[i]))
        cached = self._tolerance.get(i)
        if cached is None or cached[0] != asked:
            mode, value = asked
            if mode == SHARE:
                value = corecells.tolerance_for_share(self._rating(i), corecells.SIGNS[i],
                                                      value)
            elif value < 0:
                raise ValueError(f"tolerance of {corecells.TYPES[i]} must not be negative")
            cached = self._tolerance[i] = (asked, value)
        return cached[1]

    def _core_cells(self, i, tolerance, params):
        asked = (tolerance, float(params.depth_detail))
        cached = self._core.get(i)
        if cached is None or cached[0] != asked:
            core = depth.core_mask(self._rating(i), corecells.SIGNS[i], tolerance,
                                   self.profile_depth, params.depth_detail)
            cached = self._core[i] = (asked, core, int(np.count_nonzero(core)))
        return cached[1], cached[2]

    def type_stats(self, i, params):
        """TypeStats of type i, its strokes counted only when it is drawn."""
        tolerance = self.tolerance(i, params)
        _, n_core = self._core_cells(i, tolerance, params)
        stats = TypeStats(corecells.TYPES[i], bool(params.draw[i]), tolerance, n_core,
                          100.0 * n_core / self.n_valid if self.n_valid else 0.0, 0, 0)
        if stats.drawn:
            found = self.type_geometry(i, params).found
            stats.n_strokes = int(found["profile"].size)
            stats.n_stroke_cells = int(found["n_cells"].sum())
        return stats

    def type_geometry(self, i, params):
        """TypeGeometry of the p-strokes of type i (drawn or not)."""
        tolerance = self.tolerance(i, params)
        asked = (tolerance, float(params.depth_detail), int(params.extend_left[i]),
                 int(params.extend_right[i]))
        cached = self._geometry.get(i)
        if cached is None or cached[0] != asked:
            core, _ = self._core_cells(i, tolerance, params)
            found = strokes.find_strokes(self._rating(i), corecells.SIGNS[i], core,
                                         params.extend_left[i], params.extend_right[i])
            cached = self._geometry[i] = (asked, self._pieces(found, midpoints=True))
        return cached[1]

    def horizon_geometry(self):
        """TypeGeometry of the horizon of a cardinal view: the most distant profile that has
        elevations (a nodata collar leaves the grid's last ones empty), one stroke per run of
        valid cells, subject to hiding.  None when no profile has elevations."""
        if self._horizon is None and self.has_cells.size:
            back = int(self.has_cells[-1])
            line = np.isfinite(self.z_view[back])
            run_first = np.flatnonzero(line & ~np.concatenate(([False], line[:-1])))
            run_last = np.flatnonzero(line & ~np.concatenate((line[1:], [False])))
            n_runs = run_first.size
            found = {"profile": np.full(n_runs, back), "first_cell": run_first,
                     "last_cell": run_last, "n_cells": run_last - run_first + 1,
                     "n_core": np.zeros(n_runs, dtype=np.int64), "max_rating": np.zeros(n_runs)}
            self._horizon = self._pieces(found, midpoints=False)
        return self._horizon

    def _pieces(self, found, midpoints):
        """TypeGeometry of the strokes ``found``, geometry built for all at once.
        midpoints=False draws from the first to the last cell centre (the horizon)."""
        profile, first, last = found["profile"], found["first_cell"], found["last_cell"]
        if midpoints:
            u, z, offsets = strokes.stroke_vertices_many(self.z_view, profile, first, last)
        else:
            counts = last - first + 1
            offsets = np.concatenate(([0], np.cumsum(counts)))
            owner = np.repeat(np.arange(first.size), counts)
            cell = first[owner] + np.arange(owner.size) - offsets[owner]
            u, z = cell + 0.5, self.z_view[profile[owner], cell]
        points, piece_offsets, piece_stroke = layout.visible_pieces_many(
            self.drawn_y, self.t0, self.t1, profile, u[offsets[:-1]], u[offsets[1:] - 1])
        points = np.column_stack((self.x0 + points[:, 0] * self.along, points[:, 1]))
        return TypeGeometry(found, u, z, offsets, points, piece_offsets, piece_stroke)

    def _edge_horizon(self, params):
        """The StrokeTable of a rotated grid's horizon (made once for each simplification)."""
        asked = (int(params.simplify_method), float(params.simplify_tolerance))
        if self._edge_table is None or self._edge_table[0] != asked:
            self._edge_table = (asked, StrokeTable.of_strokes(_back_edge_horizon(
                self.grid, self.view, self.z_view, self.drawn_y, self.t0, self.t1, self.edge,
                params, self.along, self.x0)))
        return self._edge_table[1]

    # ------------------------------------------------------------------ results

    def result(self, params, progress=None):
        """The SketchResult of ``params`` (as ``sketch`` returns it); progress(fraction)
        returning False cancels."""
        self._check(params)
        stats, tables = [], []
        for i, name in enumerate(corecells.TYPES):
            stats.append(self.type_stats(i, params))
            if stats[-1].drawn:
                tables.append(self._table(name, self.type_geometry(i, params), params))
                _report(progress, (i + 1) * 0.15 / (1.0 - VIEW_SHARE))
        if params.horizon:
            if self.edge is not None:
                tables.append(self._edge_horizon(params))
            else:
                horizon = self.horizon_geometry()
                if horizon is not None:
                    tables.append(self._table(HORIZON, horizon, params))
        result = SketchResult(StrokeTable.concatenate(tables), stats, self.separation,
                              self.z_min)
        _report(progress, 1.0)
        return result

    def layout_lines(self, params):
        """What a preview draws: a LayoutLines per drawn type (in the thesis's order), then the
        horizon, the layout parts ``result`` would give, without the strokes' map vertices
        and attributes (simplified only when params ask for it)."""
        self._check(params)
        out = []
        for i, name in enumerate(corecells.TYPES):
            if params.draw[i]:
                geometry = self.type_geometry(i, params)
                out.append(self._lines(name, geometry.points, geometry.piece_offsets,
                                       geometry.found["profile"].size, params))
        if params.horizon:
            if self.edge is not None:
                edge = self._edge_horizon(params)
                out.append(LayoutLines(HORIZON, edge.layout, edge.part_offsets, len(edge)))
            else:
                horizon = self.horizon_geometry()
                if horizon is not None:
                    out.append(self._lines(HORIZON, horizon.points, horizon.piece_offsets,
                                           horizon.found["profile"].size, params))
        return out

    @staticmethod
    def _lines(name, points, offsets, n_strokes, params):
        points, offsets = layout.simplify_parts(points, offsets, params.simplify_tolerance,
                                                params.simplify_method)
        return LayoutLines(name, points, offsets, int(n_strokes))

    def _table(self, name, geometry, params):
        """The StrokeTable of one type (or the horizon) from its TypeGeometry."""
        found, offsets = geometry.found, geometry.offsets
        profile = found["profile"]
        owner = np.repeat(np.arange(profile.size), np.diff(offsets))
        points, part_offsets = layout.simplify_parts(
            geometry.points, geometry.piece_offsets, params.simplify_tolerance,
            params.simplify_method)
        return StrokeTable(
            stroke_type=np.full(profile.size, name, dtype=object),
            **{c: found[c] for c in ("profile", "first_cell", "last_cell", "n_cells", "n_core")},
            max_rating=np.asarray(found["max_rating"], dtype=np.float64),
            depth=self.profile_depth[profile],
            xyz=_map_xyz(self.grid, self.view, profile[owner], geometry.u, geometry.z),
            offsets=offsets, layout=points, part_offsets=part_offsets,
            part_stroke=geometry.piece_stroke)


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
