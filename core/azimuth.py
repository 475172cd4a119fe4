"""Any view direction (beyond the thesis, its section 3.3.1.4): the DEM resampled onto a grid
whose rows run across the line of sight, rated, sketched as a view from its south, and the
strokes carried back to map coordinates.

Azimuth: degrees clockwise from north, the direction the viewer looks FROM (180: from the south).
The four sides are azimuths 180 (south), 270 (west), 0 (north) and 90 (east); callers should sketch
those with the cardinal views (``cardinal_view``), which need no resampling and no extra rating.

Frames.  DEM index space is GDAL's: fractional (col, row), cell (r, c) spanning [c, c+1] x [r, r+1]
with its centre at (c + 0.5, r + 0.5).  The *ground frame* is that space in layout units,
east = col * cell_width, north = -row * cell_height, so distances and angles are true (for a
geographic DEM: metres at the central latitude, the same approximation the cardinal views make).
The viewer's right is ``(-cos A, sin A)`` and the line of sight (away from the viewer, into the
scene) ``(-sin A, -cos A)``, east/north components.

The rotated grid.  Its cells have one size h: the DEM's cell size (the geometric mean of width and
height when cells are not square, which keeps the number of cells).  Its columns run along the
viewer's right, from the left edge of the DEM footprint's bounding box in that direction; its rows
along the line of sight, row 0 at the back, so ``views.SOUTH`` of it puts profile 0 at the front,
as the cardinal views do.  Cells whose centre lies outside the DEM's extent are nodata.  A GDAL
geotransform with rotation terms maps its (col, row) to map coordinates, so strokes found on it go
back to the map through ``sketch._map_xyz`` unchanged (the inverse rotation, then the DEM's own
geotransform); their z comes from the resampled grid.

Resampling: exact bilinear interpolation, here in NumPy, not GDAL's warper, because
* core stays testable without GDAL or QGIS, like the rest of the method;
* the nodata rule is explicit and strict: a cell holds a value only when every DEM cell with a
  non-zero weight holds one (no invented elevations at the edges of voids; GDAL renormalises the
  weights over the valid neighbours); in the half-cell border inside the extent, beyond the outer
  cell centres, the position is clamped onto them (linear along the edge);
* positions within 1e-9 cells of a cell centre snap onto it and sines and cosines within 1e-12 of
  0 or 1 are made exact, so at multiples of 90 degrees every weight is exactly 0 or 1 and the
  rotated grid is the DEM re-indexed, bit for bit: azimuths 0, 90, 270 through the resampling give
  the north, east and west sketches (tested), which GDAL's half-pixel arithmetic does not promise.

The layout is drawn in the rotated frame: ``X = X0 + s`` with s the distance from the rotated
grid's left edge along its rows, ``Y = Y0 + (d + 0.5) * separation + VE * (z - z_min)`` with d the
rotated grid's profile from the front and z_min its lowest resampled elevation; (X0, Y0) is the
lower-left corner of the DEM's extent, as for the four sides (SPEC section 5).

Cost: one extra rating per view, of the rotated grid, which holds about as many valid cells as the
DEM (its bounding rectangle up to twice as many cells, at 45 degrees on a square DEM; nodata costs
no rating).  ``RatingCache`` keeps the last few within a session, keyed by the caller (DEM source,
band, metric, z factor, azimuth), so a model that sketches one DEM from one azimuth several times
rates it once.
"""
import dataclasses
import math
import threading
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from . import rating, sketch, views
from .errors import Cancelled

CARDINAL_AZIMUTHS = {180.0: views.SOUTH, 270.0: views.WEST, 0.0: views.NORTH, 90.0: views.EAST}
_SNAP = 1e-9  # cells: positions this close to a cell centre are taken as on it
_EXACT_TRIG = 1e-12


def normalise(azimuth):
    """The azimuth in [0, 360) degrees."""
    azimuth = float(azimuth)
    if not math.isfinite(azimuth):
        raise ValueError(f"azimuth must be a finite number of degrees, not {azimuth!r}")
    azimuth = math.fmod(azimuth, 360.0)
    if azimuth < 0:
        azimuth += 360.0
    return 0.0 if azimuth == 360.0 else azimuth


def cardinal_view(azimuth):
    """views.SOUTH/WEST/NORTH/EAST for an azimuth of 180/270/0/90 degrees (modulo 360), else
    None."""
    return CARDINAL_AZIMUTHS.get(normalise(azimuth))


def _exact(value):
    for target in (-1.0, 0.0, 1.0):
        if abs(value - target) < _EXACT_TRIG:
            return target
    return value


def directions(azimuth):
    """(right, forward): unit vectors (east, north) of the viewer's right and of the line of
    sight (into the scene) for a viewer looking from ``azimuth``."""
    a = math.radians(normalise(azimuth))
    s, c = _exact(math.sin(a)), _exact(math.cos(a))
    return (-c, s), (-s, -c)


@dataclass
class Rotation:
    """Where the rotated grid lies, and how each of its cells samples the DEM."""
    azimuth: float
    shape: tuple  # (rows, cols) of the rotated grid, row 0 at the back
    cell_size: float  # layout units
    geotransform: tuple  # GDAL order: rotated (col, row) -> map x, y
    dem_shape: tuple
    # Bilinear sampling, one entry per rotated cell (flattened): the DEM cells at the four
    # corners (row r0/r1, col c0/c1), the weights of r1 and c1, and whether the cell's centre
    # lies inside the DEM's extent.
    r0: np.ndarray
    r1: np.ndarray
    c0: np.ndarray
    c1: np.ndarray
    wy: np.ndarray
    wx: np.ndarray
    inside: np.ndarray
    to_dem: tuple  # affine matrix: rotated (col, row) -> fractional DEM (col, row)

    def dem_position(self, col, row):
        """Fractional DEM (col, row) of fractional rotated (col, row)."""
        return _apply(self.to_dem, col, row)


def _apply(matrix, col, row):
    (a, b, c), (d, e, f) = matrix
    col = np.asarray(col, dtype=np.float64)
    row = np.asarray(row, dtype=np.float64)
    return a + b * col + c * row, d + e * col + f * row


def frame(dem_shape, geotransform, cell_width, cell_height, azimuth, cell_size=None):
    """Where the rotated grid lies, without its sampling (cheap): (azimuth normalised, shape
    (rows, cols), cell size, geotransform, to_dem), exactly as ``plan`` has them."""
    n_rows, n_cols = (int(v) for v in dem_shape)
    sx, sy = float(cell_width), float(cell_height)
    if not (sx > 0 and sy > 0):
        raise ValueError("cell width and height must be positive")
    h = float(cell_size) if cell_size else (sx if sx == sy else math.sqrt(sx * sy))
    azimuth = normalise(azimuth)
    (rx, ry), (fx, fy) = directions(azimuth)

    # Footprint corners in the ground frame, projected on right (u) and forward (v).
    corners = [(c * sx, -r * sy) for r in (0, n_rows) for c in (0, n_cols)]
    us = [e * rx + n * ry for e, n in corners]
    vs = [e * fx + n * fy for e, n in corners]
    u_min, v_min = min(us), min(vs)
    n_k = max(1, int(math.ceil((max(us) - u_min) / h - 1e-9)))
    n_d = max(1, int(math.ceil((max(vs) - v_min) / h - 1e-9)))

    # Rotated (col c, row p) -> u = u_min + c h, v = v_min + (n_d - p) h -> ground (e, n) ->
    # DEM (col = e / sx, row = -n / sy).  Affine, kept as a matrix for exact reuse.
    e0, n0 = u_min * rx + (v_min + n_d * h) * fx, u_min * ry + (v_min + n_d * h) * fy
    to_dem = ((e0 / sx, h * rx / sx, -h * fx / sx),
              (-n0 / sy, -h * ry / sy, h * fy / sy))
    g = geotransform
    (a, b, c), (d, e, f) = to_dem
    rotated_gt = (g[0] + g[1] * a + g[2] * d, g[1] * b + g[2] * e, g[1] * c + g[2] * f,
                  g[3] + g[4] * a + g[5] * d, g[4] * b + g[5] * e, g[4] * c + g[5] * f)
    return azimuth, (n_d, n_k), h, rotated_gt, to_dem


def plan(dem_shape, geotransform, cell_width, cell_height, azimuth, cell_size=None):
    """The rotated grid for a DEM of ``dem_shape`` (rows, cols) and its sampling of the DEM.

    cell_width, cell_height: layout units between cell centres along a row and a column (as in
    ``sketch.Grid``); geotransform: the DEM's (GDAL order); cell_size: the rotated grid's, default
    the DEM's (geometric mean when not square)."""
    n_rows, n_cols = (int(v) for v in dem_shape)
    azimuth, (n_d, n_k), h, rotated_gt, to_dem = frame(dem_shape, geotransform, cell_width,
                                                      cell_height, azimuth, cell_size)
    cols = np.arange(n_k, dtype=np.float64) + 0.5
    rows = np.arange(n_d, dtype=np.float64) + 0.5
    col_f, row_f = _apply(to_dem, cols[None, :], rows[:, None])
    col_f, row_f = _snapped(col_f), _snapped(row_f)
    inside = ((col_f >= -_SNAP) & (col_f <= n_cols + _SNAP)
              & (row_f >= -_SNAP) & (row_f <= n_rows + _SNAP))
    c0, c1, wx = _corners(col_f - 0.5, n_cols)
    r0, r1, wy = _corners(row_f - 0.5, n_rows)
    return Rotation(azimuth, (n_d, n_k), h, rotated_gt, (n_rows, n_cols),
                    r0.ravel(), r1.ravel(), c0.ravel(), c1.ravel(), wy.ravel(), wx.ravel(),
                    inside.ravel(), to_dem)


def _snapped(position):
    """Positions within _SNAP of a cell centre (x.5) put exactly on it."""
    centre = np.floor(position) + 0.5
    return np.where(np.abs(position - centre) < _SNAP, centre, position)


def _corners(x, n):
    """Lower and upper neighbour indices and the upper one's weight for centre-index positions
    x (cell i's centre at i), clamped onto [0, n - 1]."""
    x = np.clip(x, 0.0, n - 1.0)
    i0 = np.minimum(np.floor(x), max(n - 2, 0))
    w = x - i0
    i1 = np.minimum(i0 + 1, n - 1)
    return i0.astype(np.int32), i1.astype(np.int32), w  # int32: half the memory


def resample(rot, array, valid=None):
    """``array`` ([row, col] on the DEM's grid) sampled at the rotated grid's cell centres.

    Returns (values, valid) of the rotated grid's shape; values are NaN where not valid: outside
    the DEM's extent, or where a DEM cell of non-zero weight is not valid (None: not finite)."""
    array = np.asarray(array, dtype=np.float64)
    if array.shape != tuple(rot.dem_shape):
        raise ValueError(f"array of shape {array.shape} is not on the DEM's grid {rot.dem_shape}")
    valid = np.isfinite(array) if valid is None else (np.asarray(valid, bool) & np.isfinite(array))
    n_cols = array.shape[1]
    flat, ok_flat = array.ravel(), valid.ravel()
    total = np.zeros(rot.r0.size)
    ok = rot.inside.copy()
    for rows, wr in ((rot.r0, 1.0 - rot.wy), (rot.r1, rot.wy)):
        for cols, wc in ((rot.c0, 1.0 - rot.wx), (rot.c1, rot.wx)):
            w = wr * wc
            used = w > 0
            index = rows.astype(np.int64) * n_cols + cols
            ok &= ~used | ok_flat[index]
            # Zero weights contribute nothing, not 0 * NaN: exact at cell centres.
            total += np.where(used & ok_flat[index], w * np.where(ok_flat, flat, 0.0)[index], 0.0)
    values = np.where(ok, total, np.nan).reshape(rot.shape)
    return values, ok.reshape(rot.shape)


def rotated_grid(rot, z, like):
    """The ``sketch.Grid`` of the rotated grid: elevations z (rotated, NaN at nodata), its cell
    size and geotransform, the height scale of ``like`` (the DEM's Grid) and the layout origin
    (X0, Y0) at the lower-left corner of the DEM's extent."""
    return sketch.Grid(z=z, geotransform=rot.geotransform, cell_width=rot.cell_size,
                       cell_height=rot.cell_size, height_scale=like.height_scale,
                       origin=like.lower_left())


class RatingCache:
    """The most recently used rotated grids and their ratings, keyed by the caller, within a
    memory budget (the values are tuples of arrays); thread-safe."""

    def __init__(self, max_entries=4, max_bytes=1 << 30):
        self.max_entries = max_entries
        self.max_bytes = max_bytes
        self._items = OrderedDict()
        self._lock = threading.Lock()

    @staticmethod
    def _size(value):
        return sum(int(a.nbytes) for a in value)

    def get(self, key):
        with self._lock:
            if key not in self._items:
                return None
            self._items.move_to_end(key)
            return self._items[key]

    def put(self, key, value):
        if self._size(value) > self.max_bytes:
            return  # larger than the whole budget: not kept
        with self._lock:
            self._items[key] = value
            self._items.move_to_end(key)
            while (len(self._items) > self.max_entries
                   or sum(self._size(v) for v in self._items.values()) > self.max_bytes):
                self._items.popitem(last=False)

    def clear(self):
        with self._lock:
            self._items.clear()

    def __len__(self):
        return len(self._items)


CACHE = RatingCache()


@dataclass
class RotatedSketch:
    result: sketch.SketchResult
    rotation: Rotation
    grid: sketch.Grid  # the rotated grid as sketched (view from its south)
    row_rating: np.ndarray  # the rotated grid's ratings
    col_rating: np.ndarray
    cached: bool  # the rating came from the cache


@dataclass
class RatedView:
    """The rotated grid of one azimuth and its ratings: what a sketch from there starts from
    (``sketch.SketchView`` of it with ``sketch_params``)."""
    rotation: Rotation
    grid: sketch.Grid  # the rotated grid, sketched as a view from its south
    row_rating: np.ndarray
    col_rating: np.ndarray
    cached: bool  # the rating came from the cache

    @staticmethod
    def sketch_params(params):
        """``params`` as the rotated grid is sketched: from its south, the horizon along its
        back edge."""
        return dataclasses.replace(params, view=views.SOUTH, horizon_back_edge=True)


def rated_view(grid, dem, valid, azimuth, metric=rating.AREA, z_factor=1.0, progress=None,
               cache=None, cache_key=None, kernel=None, rotation=None):
    """The :class:`RatedView` from ``azimuth``: the DEM resampled onto the rotated grid and
    rated (or its rating taken from ``cache``); arguments as ``sketch_rotated``'s."""
    def report(fraction):
        if progress is not None and progress(fraction) is False:
            raise Cancelled()

    rot = rotation or plan(grid.z.shape, grid.geotransform, grid.cell_width, grid.cell_height,
                           azimuth)
    key = None if cache is None or cache_key is None else (cache_key, rot.azimuth)
    hit = cache.get(key) if key is not None else None
    if hit is None:
        z_raw, ok = resample(rot, dem, valid)
        report(0.05 / 0.65)
        metres = rot.cell_size / grid.height_scale  # rating spacing in metres
        row_rating, col_rating = rating.rate_dem(
            z_raw, ok, metric, metres, metres, z_factor,
            None if progress is None else (lambda f: progress((0.05 + 0.6 * f) / 0.65)),
            kernel=kernel)
        for array in (z_raw, ok, row_rating, col_rating):
            array.flags.writeable = False  # shared through the cache
        if key is not None:
            cache.put(key, (z_raw, ok, row_rating, col_rating))
    else:
        z_raw, ok, row_rating, col_rating = hit
    report(1.0)
    rgrid = rotated_grid(rot, np.where(ok, z_raw * z_factor, np.nan), grid)
    return RatedView(rot, rgrid, row_rating, col_rating, hit is not None)


def sketch_rotated(grid, dem, valid, params, azimuth, metric=rating.AREA, z_factor=1.0,
                   progress=None, cache=None, cache_key=None, kernel=None, rotation=None):
    """Sketch the DEM seen from ``azimuth`` through the rotated grid (see the module text).

    grid: the DEM's ``sketch.Grid`` (z = dem * z_factor); dem, valid: the raw band and its
    valid mask, which are resampled and rated as ``rating.rate_dem`` rates a DEM (areas on raw
    elevations, times the z factor); params: ``sketch.SketchParams`` (its view is ignored: the
    rotated grid is sketched from its south, with the horizon along its back edge).  cache and
    cache_key: a ``RatingCache`` and a hashable key naming DEM, band, metric, z factor (the
    azimuth is added here); nothing is cached without both.  progress(fraction) returning False
    cancels (errors.Cancelled).  rotation: ``plan(...)`` for this grid and azimuth, if the caller
    made it already.  Works at any azimuth, the four sides included (tests use that); callers
    sketch those with the cardinal views instead.
    """
    rated = rated_view(grid, dem, valid, azimuth, metric, z_factor,
                       None if progress is None else (lambda f: progress(0.65 * f)),
                       cache, cache_key, kernel, rotation)
    result = sketch.sketch(rated.grid, rated.row_rating, rated.col_rating,
                           RatedView.sketch_params(params),
                           None if progress is None else (lambda f: progress(0.65 + 0.35 * f)))
    return RotatedSketch(result, rated.rotation, rated.grid, rated.row_rating,
                         rated.col_rating, rated.cached)
