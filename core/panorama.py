"""Panorama from a viewpoint (SPEC section 10): the thesis's strokes in a perspective view.

A viewer stands at P and looks around.  The profiles are *rings* of equal ground distance
around P, the lines of sight are *rays*; the samples sit where rings and rays cross, on a grid
[i, j] (ring i from the front, ray j from the viewer's left), and from there on the sketch's
machinery applies unchanged: ratings along rings (orthogonal) and along rays (parallel), core
cells, p-strokes, and hidden lines on the view grid.

Frames.  The *ground frame* is the azimuthal equidistant projection on WGS 84 centred on P: a
sample at distance r and azimuth theta (degrees clockwise from north at P) lies at
(r sin theta, r cos theta), i.e. at the end of the geodesic of length r leaving P at theta
(``core.geodesic``).  Core reaches the DEM through a :class:`GroundFrame`: the DEM's
geotransform, and two callables the caller supplies for a projected DEM, (x, y) in the DEM's CRS
to WGS 84 (lon, lat) and back (for a geographic DEM the coordinates are taken as WGS 84 ones and
no callable is needed).  Positions are computed exactly on every ``NODE_EVERY``-th ring and
interpolated between, along each ray, by a cubic through four nodes (a geodesic and a map
projection are smooth on the scale of the Earth's radius: the error is far below a micrometre);
so a projected DEM costs the callables about one call per 32 samples.

Samples take the DEM's bilinear value between the four surrounding cell centres, strictly (a
sample whose cells of non-zero weight are not all valid is nodata; beyond the outer cell centres,
inside the extent, the position is clamped onto them; outside the extent: nodata), as the
azimuth views sample.  Rings beyond the DEM are simply nodata.

Eye: h0 = z(P) + observer height, z(P) bilinear at P; with a snap radius, P first moves to the
highest cell centre within that ground distance (ties: the nearest, then the first in row
order).  Rays: theta_j = A - FOV / 2 + (j + 0.5) step, J = round(FOV / step).  Rings:
r_0 = the minimum distance (0: two cells), r_(i+1) = r_i + max(c, r_i * step) up to the maximum
distance (0: the DEM's farthest corner), c the cell size in metres at P.

Apparent elevation z' = z - r^2 (1 - k) / (2 R), R = 6371 km, k the refraction; elevation angle
alpha = atan2(z' - h0, r).  Rings are rated (``core.rating``) with x = r_i * step * j, rays
(``core.panorama_rating``: their rings are not evenly spaced) with x = r_i, both on z', in
metres.  Core cells and p-strokes as in the sketch, shares counted over the valid samples.

Drawing (equirectangular): X = x_P + F (theta - A) (radians, theta - A in [-FOV/2, FOV/2)),
Y = y_P + F VE alpha.  Within the view grid a ray j sits at u = j + 0.5, so
X = x_P + F (u * step - FOV / 2).  Hidden lines: ``layout.visible_intervals`` on the grid of
elevation angles (Y is an increasing affine function of alpha, so this is section 5's rule on
Y[i, j]: a point of ring i is visible exactly when no nearer ring is drawn higher at its X, which
is the line of sight along the ray); with numba, its compiled twin ``layout_numba`` (identical
results).  The skyline is the upper outline of all rings: where a ring is visible from the front
(no nearer ring higher) and from the back (no farther ring higher); one feature per run on one
ring.

Placement (SPEC sections 9 and 10) uses :class:`PanoramaView`, rebuilt from a view record and
the DEM without any rating: ``place_points`` and ``place_lines``.
"""
import math
import time
from dataclasses import dataclass, field

import numpy as np

from . import corecells, geodesic, layout, rating, sketch, strokes, view_record
from . import panorama_rating
from .errors import Cancelled
from .spacing import meridional_radius, prime_vertical_radius

EARTH_RADIUS = 6371000.0
SKYLINE = "skyline"
KIND = "panorama"
ALGORITHM = "terrainsketch:panorama"
NODE_EVERY = 32  # rings between positions computed exactly (interpolated between)
_SNAP = 1e-9  # cells: positions this close to a cell centre are taken as on it
_HIDDEN_TOLERANCE = 1e-9  # of the drawing's height: placed points this close are visible
STAGES = ("sampling", "rating", "hidden lines", "strokes")


class PanoramaError(ValueError):
    """A parameter the panorama cannot use; ``parameter`` names it (SPEC section 8)."""

    def __init__(self, parameter, message):
        super().__init__(message)
        self.parameter = parameter


# ------------------------------------------------------------------------------- the frames


@dataclass
class GroundFrame:
    """Where the DEM lies and how to reach WGS 84 longitude and latitude from its CRS.

    geotransform: GDAL order; shape: (rows, cols); to_lonlat(x, y) and from_lonlat(lon, lat):
    vectorised callables between the DEM's CRS and WGS 84 degrees (None for a geographic DEM,
    whose coordinates are taken as WGS 84 ones)."""
    geotransform: tuple
    shape: tuple
    to_lonlat: object = None
    from_lonlat: object = None

    @property
    def geographic(self):
        return self.to_lonlat is None

    def xy(self, col, row):
        x0, a, b, y0, c, d = self.geotransform
        col = np.asarray(col, dtype=np.float64)
        row = np.asarray(row, dtype=np.float64)
        return x0 + col * a + row * b, y0 + col * c + row * d

    def colrow(self, x, y):
        x0, a, b, y0, c, d = self.geotransform
        det = a * d - b * c
        dx = np.asarray(x, dtype=np.float64) - x0
        dy = np.asarray(y, dtype=np.float64) - y0
        return (d * dx - b * dy) / det, (a * dy - c * dx) / det

    def lonlat(self, x, y):
        if self.to_lonlat is None:
            return np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
        lon, lat = self.to_lonlat(np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64))
        return np.asarray(lon, dtype=np.float64), np.asarray(lat, dtype=np.float64)

    def xy_of_lonlat(self, lon, lat):
        if self.from_lonlat is None:
            return np.asarray(lon, dtype=np.float64), np.asarray(lat, dtype=np.float64)
        shape = np.shape(lon)
        x, y = self.from_lonlat(np.ravel(lon).astype(np.float64),
                                np.ravel(lat).astype(np.float64))
        return (np.asarray(x, dtype=np.float64).reshape(shape),
                np.asarray(y, dtype=np.float64).reshape(shape))


def geographic_cell_size(lat, dx_deg, dy_deg):
    """The cell size c of a geographic DEM at latitude ``lat``: the geometric mean of its
    east-west and north-south spacings on WGS 84 (SPEC sections 1 and 10), metres."""
    ew = prime_vertical_radius(lat) * math.cos(math.radians(lat)) * math.radians(abs(dx_deg))
    ns = meridional_radius(lat) * math.radians(abs(dy_deg))
    return float(math.sqrt(ew * ns))


# ------------------------------------------------------------------------------- parameters


# Readable panoramas (docs/panorama.md): a 360-degree view at 0.05 degrees holds millions of
# samples, most far away, and the sketch's tick-like orthogonal strokes (a cell extended by one)
# become dots; at a smaller share and grown in full along the rings they draw spurs and valleys
# as arcs.  The silhouettes keep the thesis's share (table 4.2).
PANORAMA_SHARES = (2.5, 0.5, 0.5, 1.3)
PANORAMA_EXTEND = (strokes.FULL, strokes.FULL, strokes.FULL, strokes.FULL)


@dataclass
class PanoramaParams:
    observer: tuple  # (x, y) in the DEM's CRS
    observer_height: float = 1.7
    snap_radius: float = 0.0  # metres
    azimuth: float = 0.0
    field_of_view: float = 360.0
    angular_step: float = 0.05
    min_distance: float = 0.0  # 0: two cells
    max_distance: float = 0.0  # 0: the DEM's farthest corner
    refraction: float = 0.13
    vertical_exaggeration: float = 1.5
    focal_length: float = 0.0  # layout units per radian; 0: c / step
    metric: int = rating.AREA
    tolerance_mode: int = corecells.SHARE
    draw: tuple = (True, True, True, True)
    tolerances: tuple = PANORAMA_SHARES
    extend_left: tuple = PANORAMA_EXTEND
    extend_right: tuple = PANORAMA_EXTEND
    simplify_method: int = 0
    simplify_tolerance: float = 0.0  # layout units; 0: off
    skyline: bool = True


def check_params(p):
    """Raise PanoramaError for values the panorama cannot use (before any work)."""
    def finite(name, value):
        if not math.isfinite(float(value)):
            raise PanoramaError(name, f"{name} must be a finite number, not {value}.")

    for name, value in (("OBSERVER_HEIGHT", p.observer_height), ("SNAP_RADIUS", p.snap_radius),
                        ("AZIMUTH", p.azimuth), ("FIELD_OF_VIEW", p.field_of_view),
                        ("ANGULAR_STEP", p.angular_step), ("MIN_DISTANCE", p.min_distance),
                        ("MAX_DISTANCE", p.max_distance), ("REFRACTION", p.refraction),
                        ("VERTICAL_EXAGGERATION", p.vertical_exaggeration),
                        ("FOCAL_LENGTH", p.focal_length)):
        finite(name, value)
    if not 0.0 < p.field_of_view <= 360.0:
        raise PanoramaError("FIELD_OF_VIEW", "FIELD_OF_VIEW must be more than 0 and at most "
                            f"360 degrees, not {p.field_of_view:g}.")
    if not p.angular_step > 0.0:
        raise PanoramaError("ANGULAR_STEP", "ANGULAR_STEP must be more than 0 degrees, not "
                            f"{p.angular_step:g}.")
    if ray_count(p.field_of_view, p.angular_step) < 2:
        raise PanoramaError("ANGULAR_STEP", f"ANGULAR_STEP {p.angular_step:g} leaves fewer than "
                            f"two rays in the FIELD_OF_VIEW of {p.field_of_view:g} degrees: "
                            "make the step smaller.")
    for name, value in (("SNAP_RADIUS", p.snap_radius), ("MIN_DISTANCE", p.min_distance),
                        ("MAX_DISTANCE", p.max_distance), ("FOCAL_LENGTH", p.focal_length)):
        if value < 0:
            raise PanoramaError(name, f"{name} must be 0 or more, not {value:g}.")
    if p.max_distance > 0 and p.min_distance >= p.max_distance:
        raise PanoramaError("MIN_DISTANCE", f"MIN_DISTANCE ({p.min_distance:g} m) must be less "
                            f"than MAX_DISTANCE ({p.max_distance:g} m).")
    if not -1.0 <= p.refraction < 1.0:
        raise PanoramaError("REFRACTION", "REFRACTION must be at least -1 and less than 1 (0.13 "
                            f"is usual), not {p.refraction:g}.")
    if not p.vertical_exaggeration > 0:
        raise PanoramaError("VERTICAL_EXAGGERATION", "VERTICAL_EXAGGERATION must be more than 0, "
                            f"not {p.vertical_exaggeration:g}.")


def ray_count(field_of_view, angular_step):
    """J = round(FOV / step) (halves up)."""
    return int(math.floor(float(field_of_view) / float(angular_step) + 0.5))


def ray_azimuths(azimuth, field_of_view, angular_step):
    """theta_j = A - FOV / 2 + (j + 0.5) step, degrees (not wrapped)."""
    j = np.arange(ray_count(field_of_view, angular_step), dtype=np.float64)
    return float(azimuth) - 0.5 * float(field_of_view) + (j + 0.5) * float(angular_step)


def ring_distances(r0, r_max, cell, step_rad):
    """r_0 = r0, r_(i+1) = r_i + max(cell, r_i * step_rad), while r_i <= r_max."""
    out = [float(r0)]
    r = float(r0)
    while True:
        r = r + max(cell, r * step_rad)
        if r > r_max:
            break
        out.append(r)
    return np.asarray(out)


# ------------------------------------------------------------------------------- sampling


def _corners(x, n):
    """Lower neighbour, upper neighbour and the upper one's weight for centre-index positions
    x (cell i's centre at i), clamped onto [0, n - 1] (as core.azimuth samples)."""
    x = np.clip(x, 0.0, n - 1.0)
    i0 = np.minimum(np.floor(x), max(n - 2, 0))
    w = x - i0
    i1 = np.minimum(i0 + 1, n - 1)
    return i0.astype(np.int64), i1.astype(np.int64), w


def _snapped(position):
    centre = np.floor(position) + 0.5
    return np.where(np.abs(position - centre) < _SNAP, centre, position)


def bilinear(z, col, row):
    """Strict bilinear values of z ([row, col], NaN at nodata) at fractional (col, row)."""
    n_rows, n_cols = z.shape
    col = _snapped(np.asarray(col, dtype=np.float64))
    row = _snapped(np.asarray(row, dtype=np.float64))
    inside = ((col >= -_SNAP) & (col <= n_cols + _SNAP)
              & (row >= -_SNAP) & (row <= n_rows + _SNAP))
    c0, c1, wx = _corners(col - 0.5, n_cols)
    r0, r1, wy = _corners(row - 0.5, n_rows)
    flat = z.ravel()
    good = np.isfinite(flat)
    zero = np.where(good, flat, 0.0)
    total = np.zeros(col.shape)
    ok = inside.copy()
    for rows, wr in ((r0, 1.0 - wy), (r1, wy)):
        base = rows * n_cols
        for cols, wc in ((c0, 1.0 - wx), (c1, wx)):
            w = wr * wc
            index = base + cols
            used = w > 0
            ok &= ~used | good[index]
            total += w * zero[index]  # zero weights add an exact 0
    return np.where(ok, total, np.nan)


def _lagrange(nodes, targets):
    """Indices (T, 4) of four nodes around each target and their cubic Lagrange weights."""
    m = nodes.size
    if m < 4:
        k = np.zeros(targets.size, dtype=np.int64)
        width = m
    else:
        k = np.clip(np.searchsorted(nodes, targets) - 2, 0, m - 4)
        width = 4
    idx = k[:, None] + np.arange(width)
    xs = nodes[idx]
    weights = np.ones((targets.size, width))
    for a in range(width):
        for b in range(width):
            if a != b:
                weights[:, a] *= (targets - xs[:, b]) / (xs[:, a] - xs[:, b])
    return idx, weights


@dataclass
class Positions:
    """Fractional DEM (col, row) of every sample: exact on the node rings, interpolated
    between (see the module text)."""
    node_col: np.ndarray  # (nodes, J)
    node_row: np.ndarray
    index: np.ndarray  # (I, w): nodes around each ring
    weight: np.ndarray  # (I, w)

    def of_rings(self, rings):
        """(col, row) of all rays of the given rings, shape (len(rings), J)."""
        idx, w = self.index[rings], self.weight[rings]
        col = np.zeros((len(rings), self.node_col.shape[1]))
        row = np.zeros_like(col)
        for m in range(idx.shape[1]):
            col += w[:, m:m + 1] * self.node_col[idx[:, m]]
            row += w[:, m:m + 1] * self.node_row[idx[:, m]]
        return col, row

    def of_samples(self, ring, ray):
        """(col, row) of single samples (arrays of ring and ray indices)."""
        ring = np.asarray(ring, dtype=np.int64)
        ray = np.asarray(ray, dtype=np.int64)
        idx, w = self.index[ring], self.weight[ring]
        n_rays = self.node_col.shape[1]
        node_col, node_row = self.node_col.ravel(), self.node_row.ravel()
        col = np.zeros(ring.shape)
        row = np.zeros(ring.shape)
        for m in range(idx.shape[1]):
            at = idx[:, m] * n_rays + ray
            col += w[:, m] * node_col[at]
            row += w[:, m] * node_row[at]
        return col, row


def sample_positions(frame, lon0, lat0, theta, r):
    """:class:`Positions` of the samples of rays ``theta`` (degrees) and rings ``r``."""
    n_rings = r.size
    nodes = np.unique(np.concatenate((np.arange(0, n_rings, NODE_EVERY), [n_rings - 1])))
    lon, lat, _ = geodesic.direct(lon0, lat0, theta[None, :], r[nodes][:, None])
    x, y = frame.xy_of_lonlat(lon, lat)
    col, row = frame.colrow(x, y)
    idx, weight = _lagrange(r[nodes], r)
    return Positions(col, row, idx, weight)


def sample_grid(z, positions, r, drop, eye, progress=None, kernel=None):
    """Elevations (I, J) at the samples and their elevation angles atan2(z' - eye, r), with
    z' = z - r^2 drop.  Compiled when numba imports (identical values)."""
    n_rings, n_rays = r.size, positions.node_col.shape[1]
    zs = np.empty((n_rings, n_rays))
    alpha = np.empty((n_rings, n_rays))
    chunk = max(1, 262144 // max(n_rays, 1))
    compiled = choose_sampler(kernel) == "numba"
    if compiled:
        from . import panorama_numba
        good = np.isfinite(z)
        zc = np.ascontiguousarray(np.where(good, z, 0.0))
        chunk *= 8
    for start in range(0, n_rings, chunk):
        stop = min(n_rings, start + chunk)
        if compiled:
            panorama_numba.sample_rings(zc, good, positions.node_col, positions.node_row,
                                        positions.index, positions.weight, zs[start:stop],
                                        start)
        else:
            col, row = positions.of_rings(np.arange(start, stop))
            zs[start:stop] = bilinear(z, col, row)
        rr = r[start:stop, None]
        alpha[start:stop] = np.arctan2(zs[start:stop] - rr * rr * drop - eye, rr)
        if progress is not None and progress(stop / n_rings) is False:
            raise Cancelled()
    return zs, alpha


def choose_sampler(kernel=None):
    """"numba" or "numpy", as core.rating chooses its kernel."""
    return rating.choose_kernel(kernel)


def ground_points(frame, lon0, lat0, azimuth, distance):
    """(x, y) in the DEM's CRS of ground points at ``distance`` and ``azimuth`` from P."""
    lon, lat, _ = geodesic.direct(lon0, lat0, azimuth, distance)
    return frame.xy_of_lonlat(lon, lat)


def apparent_elevation(z, r, refraction, earth_radius=EARTH_RADIUS):
    """z' = z - r^2 (1 - k) / (2 R): the earth's curvature, less refraction."""
    r = np.asarray(r, dtype=np.float64)
    return z - r * r * ((1.0 - refraction) / (2.0 * earth_radius))


# ------------------------------------------------------------------------------- the observer


@dataclass
class Observer:
    x: float  # in the DEM's CRS, after snapping
    y: float
    lon: float
    lat: float
    col: float
    row: float
    ground: float  # z(P), metres after the z factor
    eye: float  # h0
    height: float
    snapped: bool
    requested: tuple  # (x, y) as given


def locate_observer(z, frame, x, y, height, snap_radius=0.0):
    """The observer at (x, y) (DEM's CRS): snapped, its ground and eye heights.

    Raises PanoramaError('OBSERVER') outside the DEM's extent or on nodata."""
    n_rows, n_cols = z.shape
    col, row = (float(v) for v in frame.colrow(x, y))
    if not (math.isfinite(col) and math.isfinite(row)
            and -_SNAP <= col <= n_cols + _SNAP and -_SNAP <= row <= n_rows + _SNAP):
        raise PanoramaError("OBSERVER", "OBSERVER lies outside the DEM (at column {0:.1f}, row "
                            "{1:.1f} of its {2} x {3} cells): pick a point on the DEM.".format(
                                col, row, n_cols, n_rows))
    lon, lat = (float(v) for v in frame.lonlat(x, y))
    snapped = False
    if snap_radius > 0:
        found = _highest_within(z, frame, lon, lat, col, row, snap_radius)
        if found is not None:
            r, c = found
            if (c + 0.5, r + 0.5) != (col, row):
                snapped = True
            col, row = c + 0.5, r + 0.5
            x, y = (float(v) for v in frame.xy(col, row))
            lon, lat = (float(v) for v in frame.lonlat(x, y))
    ground = float(bilinear(z, np.array([col]), np.array([row]))[0])
    if not math.isfinite(ground):
        raise PanoramaError("OBSERVER", "OBSERVER stands on nodata: the DEM has no elevation "
                            "there{0}. Pick a point with elevations around it{1}.".format(
                                "" if snap_radius <= 0 else
                                f" nor within SNAP_RADIUS {snap_radius:g} m",
                                "" if snap_radius > 0 else ", or set SNAP_RADIUS"))
    return Observer(float(x), float(y), lon, lat, col, row, ground, ground + float(height),
                    float(height), snapped, (float(x), float(y)))


def _highest_within(z, frame, lon, lat, col, row, radius):
    """(row, col) of the highest valid cell centre within ``radius`` metres, or None."""
    n_rows, n_cols = z.shape
    # Local metres per cell, to bound the window.
    lons, lats = frame.lonlat(*frame.xy(np.array([col - 0.5, col + 0.5, col, col]),
                                        np.array([row, row, row - 0.5, row + 0.5])))
    ew = float(geodesic.inverse(lons[0], lats[0], lons[1], lats[1])[0])
    ns = float(geodesic.inverse(lons[2], lats[2], lons[3], lats[3])[0])
    reach_c = int(math.ceil(radius / max(ew, 1e-12))) + 1
    reach_r = int(math.ceil(radius / max(ns, 1e-12))) + 1
    c_lo, c_hi = max(0, int(col) - reach_c), min(n_cols, int(col) + reach_c + 1)
    r_lo, r_hi = max(0, int(row) - reach_r), min(n_rows, int(row) + reach_r + 1)
    if c_lo >= c_hi or r_lo >= r_hi:
        return None
    rr, cc = np.mgrid[r_lo:r_hi, c_lo:c_hi]
    values = z[r_lo:r_hi, c_lo:c_hi]
    clon, clat = frame.lonlat(*frame.xy(cc + 0.5, rr + 0.5))
    dist = geodesic.inverse(lon, lat, clon, clat)[0]
    ok = np.isfinite(values) & (dist <= radius)
    if not ok.any():
        return None
    # Highest; then nearest; then first in row order.
    order = np.lexsort((np.arange(values.size), dist.ravel(),
                        -np.where(ok, values, -np.inf).ravel()))
    best = int(order[0])
    return int(rr.ravel()[best]), int(cc.ravel()[best])


# ------------------------------------------------------------------------------- the view


@dataclass
class PanoramaView:
    """The panorama's geometry without ratings: what drawing and placement need."""
    observer: Observer
    frame: GroundFrame
    theta: np.ndarray  # (J,) degrees, ray azimuths
    r: np.ndarray  # (I,) ring distances, metres
    cell: float  # c, metres
    azimuth: float
    field_of_view: float
    angular_step: float
    refraction: float
    vertical_exaggeration: float
    focal_length: float  # layout units per radian (resolved)
    layout_origin: tuple  # (x_P, y_P)
    layout_units_per_metre: float
    positions: Positions
    z: np.ndarray  # (I, J) true elevations (after the z factor), NaN at nodata
    valid: np.ndarray
    alpha: np.ndarray  # (I, J) elevation angles, radians (NaN at nodata)
    earth_radius: float = EARTH_RADIUS
    min_distance: float = 0.0
    max_distance: float = 0.0

    @property
    def step_rad(self):
        return math.radians(self.angular_step)

    @property
    def shape(self):
        return self.z.shape

    def layout_x(self, u):
        """X of positions u along the rings (ray j at u = j + 0.5)."""
        return self.layout_origin[0] + self.focal_length * np.radians(
            np.asarray(u, dtype=np.float64) * self.angular_step - 0.5 * self.field_of_view)

    def layout_y(self, alpha):
        return (self.layout_origin[1]
                + self.focal_length * self.vertical_exaggeration * np.asarray(alpha))

    def u_of_azimuth(self, azimuth):
        """u of azimuths (degrees): theta - A taken in [-FOV/2, FOV/2) for a full circle,
        else the nearest turn (outside the view: u < 0 or u > J)."""
        offset = (np.asarray(azimuth, dtype=np.float64) - self.azimuth + 180.0) % 360.0 - 180.0
        return (offset + 0.5 * self.field_of_view) / self.angular_step

    def ground_xy(self, ring, u):
        """(x, y) in the DEM's CRS of points on rings ``ring`` at positions ``u``: the sample
        positions at ray centres, the geodesic at the azimuth of u elsewhere."""
        ring = np.asarray(ring, dtype=np.int64)
        u = np.asarray(u, dtype=np.float64)
        x = np.empty(u.shape)
        y = np.empty(u.shape)
        j = np.floor(u)
        centre = (u - j == 0.5) & (j >= 0) & (j < self.theta.size)
        if centre.any():
            col, row = self.positions.of_samples(ring[centre], j[centre].astype(np.int64))
            x[centre], y[centre] = self.frame.xy(col, row)
        other = ~centre
        if other.any():
            az = self.azimuth - 0.5 * self.field_of_view + u[other] * self.angular_step
            x[other], y[other] = ground_points(self.frame, self.observer.lon, self.observer.lat,
                                               az, self.r[ring[other]])
        return x, y

    def record(self, *, dem_source, band, z_factor, dem_crs, dem_crs_authid, digest, layout_crs,
               layout_crs_authid):
        """The layout's view record (SPEC section 9, VIEW_RECORD.md), kind "panorama",
        validated; digest: ``view_record.dem_digest`` of the raw band and its mask."""
        record = {
            "format": view_record.FORMAT, "version": view_record.VERSION,
            "dem": {"source": str(dem_source), "band": int(band), "z_factor": float(z_factor),
                    "shape": [int(n) for n in self.frame.shape],
                    "geotransform": [float(g) for g in self.frame.geotransform],
                    "crs": str(dem_crs or ""), "crs_authid": str(dem_crs_authid or ""),
                    "digest": str(digest)},
            "layout_crs": str(layout_crs or ""), "layout_crs_authid": str(layout_crs_authid or ""),
        }
        record.update(self.view_part())
        return view_record.validate(record)

    def view_part(self):
        """The panorama's own keys of the view record."""
        o = self.observer
        return {
            "kind": KIND,
            "algorithm": ALGORITHM,
            "vertical_exaggeration": float(self.vertical_exaggeration),
            "z_min": float(np.nanmin(self.z)) if self.valid.any() else float(o.ground),
            "height_scale": float(self.layout_units_per_metre),
            "observer": {"x": o.x, "y": o.y, "layout_x": float(self.layout_origin[0]),
                         "layout_y": float(self.layout_origin[1]), "ground": o.ground,
                         "eye": o.eye, "height": o.height, "snapped": bool(o.snapped),
                         "lon": o.lon, "lat": o.lat},
            "azimuth": float(self.azimuth),
            "field_of_view": float(self.field_of_view),
            "angular_step": float(self.angular_step),
            "rays": int(self.theta.size),
            "rings": {"min_distance": float(self.r[0]), "max_distance": float(self.max_distance),
                      "cell": float(self.cell), "count": int(self.r.size),
                      "last": float(self.r[-1])},
            "refraction": float(self.refraction),
            "earth_radius": float(self.earth_radius),
            "focal_length": float(self.focal_length),
        }


def farthest_corner(frame, lon0, lat0):
    """Ground distance from P to the DEM's farthest extent corner, metres."""
    n_rows, n_cols = frame.shape
    lon, lat = frame.lonlat(*frame.xy(np.array([0.0, n_cols, 0.0, n_cols]),
                                      np.array([0.0, 0.0, n_rows, n_rows])))
    return float(np.max(geodesic.inverse(lon0, lat0, lon, lat)[0]))


def build_view(z, frame, params, cell_size, layout_origin, layout_units_per_metre=1.0,
               progress=None, observer=None, max_samples=None, kernel=None):
    """The :class:`PanoramaView`: observer, rays, rings, samples, elevation angles.

    z: elevations after the z factor ([row, col], NaN at nodata); cell_size: c in metres, or a
    callable of the located :class:`Observer` giving it (a geographic DEM's cells change size
    with latitude); max_samples: refuse (PanoramaError) a view grid of more samples;
    layout_origin: (x_P, y_P), the observer in the layout's CRS (a callable of the observer's
    (x, y) in the DEM's CRS, since snapping may move it); observer: a located
    :class:`Observer` to use as it is (placement: the record's)."""
    check_params(params)
    if observer is None:
        observer = locate_observer(z, frame, params.observer[0], params.observer[1],
                                   params.observer_height, params.snap_radius)
    if callable(cell_size):
        cell_size = cell_size(observer)
    step_rad = math.radians(params.angular_step)
    theta = ray_azimuths(params.azimuth, params.field_of_view, params.angular_step)
    r0 = params.min_distance if params.min_distance > 0 else 2.0 * cell_size
    r_max = params.max_distance if params.max_distance > 0 else farthest_corner(
        frame, observer.lon, observer.lat)
    if r0 > r_max:
        raise PanoramaError("MIN_DISTANCE", f"MIN_DISTANCE ({r0:g} m) reaches beyond the "
                            f"farthest corner of the DEM ({r_max:g} m from the observer).")
    r = ring_distances(r0, r_max, cell_size, step_rad)
    if max_samples is not None and r.size * theta.size > max_samples:
        raise PanoramaError("ANGULAR_STEP", (
            "{0} rings x {1} rays are {2:.3g} samples, more than this machine's memory holds "
            "({3:.3g}): make ANGULAR_STEP larger, FIELD_OF_VIEW or MAX_DISTANCE smaller, or "
            "MIN_DISTANCE larger.").format(r.size, theta.size, float(r.size * theta.size),
                                           float(max_samples)))
    origin = layout_origin(observer.x, observer.y) if callable(layout_origin) else layout_origin
    focal = params.focal_length if params.focal_length > 0 else \
        cell_size * layout_units_per_metre / step_rad
    positions = sample_positions(frame, observer.lon, observer.lat, theta, r)
    drop = (1.0 - params.refraction) / (2.0 * EARTH_RADIUS)  # as apparent_elevation
    zs, alpha = sample_grid(z, positions, r, drop, observer.eye, progress, kernel)
    valid = np.isfinite(zs)
    return PanoramaView(observer, frame, theta, r, float(cell_size), float(params.azimuth),
                        float(params.field_of_view), float(params.angular_step),
                        float(params.refraction), float(params.vertical_exaggeration),
                        float(focal), (float(origin[0]), float(origin[1])),
                        float(layout_units_per_metre), positions, zs, valid, alpha,
                        EARTH_RADIUS, float(r0), float(r_max))


def hidden_line_intervals(alpha, valid, skyline=False, kernel=None):
    """layout.visible_intervals on the view grid (compiled when numba imports: identical
    results): (t0, t1), and with ``skyline`` also the skyline as (ring, interval, lo, hi)
    (see skyline_segments)."""
    if rating.choose_kernel(kernel) == "numba":
        from . import layout_numba
        # Views, not copies: the kernel reads each interval's two columns in place.
        alpha_t = alpha.T
        valid_t = (valid & np.isfinite(alpha)).T
        if not skyline:
            return layout_numba.visible_intervals_transposed(alpha_t, valid_t)
        # The outline is the final envelope of the front-to-back scan: one pass for both.
        t0, t1, (k, ring, lo, hi) = layout_numba.visible_intervals_and_outline(alpha_t,
                                                                               valid_t)
        return t0, t1, (ring, k, lo, hi)
    front = layout.visible_intervals(alpha, valid)
    if not skyline:
        return front
    b0, b1 = layout.visible_intervals(alpha[::-1], valid[::-1])
    return front + (skyline_segments(front[0], front[1], b0[::-1], b1[::-1]),)


# ------------------------------------------------------------------------------- the sketch


@dataclass
class PanoramaStroke(sketch.Stroke):
    distance: float = 0.0  # r of its ring, metres


@dataclass(eq=False)
class StrokeTable(sketch.StrokeTable):
    """A panorama's strokes as columns (it has a hundred thousand of them): those of
    sketch.StrokeTable, x, y in the DEM's CRS and true elevations, and each stroke's
    distance."""
    # r of each stroke's ring, metres: always given (by keyword); the default only lets the
    # field follow the base's.
    distance: np.ndarray = None

    COLUMNS = sketch.StrokeTable.COLUMNS + ("distance",)
    FLOAT_COLUMNS = sketch.StrokeTable.FLOAT_COLUMNS + ("distance",)
    STROKE = PanoramaStroke

    def __post_init__(self):
        if self.distance is None:
            raise TypeError("a panorama's StrokeTable needs the distance of each stroke")


@dataclass
class PanoramaResult:
    view: PanoramaView
    table: StrokeTable = None
    stats: list = field(default_factory=list)
    times: dict = field(default_factory=dict)  # stage -> (wall, cpu) seconds

    @property
    def strokes(self):
        """The strokes as objects (built on each call: use ``table`` for speed)."""
        return self.table.strokes()


class _Stages:
    """Progress over the stages (weights) and their times."""

    WEIGHTS = {"sampling": 0.15, "rating": 0.5, "hidden lines": 0.1, "strokes": 0.25}

    def __init__(self, progress):
        self.progress = progress
        self.times = {}
        self.done = 0.0
        self.current = None

    def start(self, name):
        self.finish()
        self.current = (name, time.perf_counter(), time.process_time())
        self.report(0.0)

    def report(self, fraction):
        if self.progress is None or self.current is None:
            return True
        weight = self.WEIGHTS[self.current[0]]
        if self.progress(min(1.0, self.done + weight * fraction)) is False:
            raise Cancelled()
        return True

    def finish(self):
        if self.current is None:
            return
        name, wall, cpu = self.current
        self.times[name] = (time.perf_counter() - wall, time.process_time() - cpu)
        self.done += self.WEIGHTS[name]
        self.current = None


def panorama(z, frame, params, cell_size, layout_origin, layout_units_per_metre=1.0,
             progress=None, kernel=None, max_samples=None):
    """The whole panorama: :class:`PanoramaResult` (strokes of the four types and the skyline,
    each on the ground and as its visible parts in the layout).

    z: elevations after the z factor, [row, col], NaN at nodata; frame: :class:`GroundFrame`;
    params: :class:`PanoramaParams`; cell_size: c in metres (or a callable of the observer);
    layout_origin: (x_P, y_P) or a callable of the observer's (x, y) in the DEM's CRS giving
    it; progress(fraction) returning False cancels (errors.Cancelled); kernel: the rating
    kernel (core.rating.choose_kernel); max_samples: see build_view."""
    stages = _Stages(progress)
    stages.start("sampling")
    view = build_view(z, frame, params, cell_size, layout_origin, layout_units_per_metre,
                      stages.report, max_samples=max_samples, kernel=kernel)
    result = PanoramaResult(view)

    stages.start("rating")
    zp = apparent_elevation(view.z, view.r[:, None], view.refraction)
    valid = view.valid
    step_rad = view.step_rad
    orthogonal = rating.rate_profiles(
        zp, valid, params.metric, spacing=view.r * step_rad, z_factor=1.0,
        progress=lambda f: stages.report(0.5 * f), kernel=kernel)
    parallel = panorama_rating.rate_columns_at(
        zp, view.r, valid, params.metric, progress=lambda f: stages.report(0.5 + 0.5 * f),
        kernel=kernel)
    del zp

    stages.start("hidden lines")
    intervals = hidden_line_intervals(view.alpha, valid, params.skyline, kernel)
    t0, t1 = intervals[:2]

    stages.start("strokes")
    depth = ring_depth(view)
    n_valid = int(np.count_nonzero(valid))
    # The shares count the valid samples: their ratings, once.
    tolerances = sketch.resolve_tolerances(orthogonal[valid], parallel[valid], params)
    tables = []
    for i, name in enumerate(corecells.TYPES):
        sign = corecells.SIGNS[i]
        rated = parallel if corecells.USES_PARALLEL[i] else orthogonal
        core = corecells.core_mask(rated, sign, tolerances[i])
        n_core = int(np.count_nonzero(core))
        stats = sketch.TypeStats(name, bool(params.draw[i]), tolerances[i], n_core,
                                 100.0 * n_core / n_valid if n_valid else 0.0, 0, 0)
        result.stats.append(stats)
        if not params.draw[i]:
            continue
        found = find_strokes(rated, sign, core, params.extend_left[i], params.extend_right[i])
        stats.n_strokes = int(found["profile"].size)
        stats.n_stroke_cells = int(found["n_cells"].sum())
        tables.append(_strokes_of_type(name, found, view, t0, t1, params, depth))
        stages.report(0.2 * (i + 1))
    del orthogonal, parallel
    if params.skyline:
        tables.append(_skyline(view, intervals[2], params, depth))
    result.table = StrokeTable.concatenate(tables)
    stages.finish()
    result.times = stages.times
    return result


def find_strokes(rating, sign, core, extend_left, extend_right):
    """``strokes.find_strokes`` (the same dict, value for value) working on the core cells and
    the cells that stop extensions only: a panorama's view grid holds millions of samples and
    few core cells, and the whole-grid passes of the sketch's version dominated its time."""
    n_prof, n = rating.shape
    flat = rating.ravel()
    core_flat = np.flatnonzero(core.ravel() & np.isfinite(flat))
    empty = np.zeros(0, dtype=np.int64)
    if core_flat.size == 0:
        return {"profile": empty, "first_cell": empty, "last_cell": empty, "n_cells": empty,
                "n_core": empty, "max_rating": np.zeros(0)}
    k = core_flat % n
    new_string = np.ones(core_flat.size, dtype=bool)
    new_string[1:] = (core_flat[1:] != core_flat[:-1] + 1) | (k[1:] == 0)
    starts = core_flat[new_string]
    ends = core_flat[np.append(new_string[1:], True)]
    stops = None
    if strokes.FULL in (extend_left, extend_right):
        with np.errstate(invalid="ignore"):
            # Extensions stop at a rating zero or of the opposite sign, or before nodata:
            # ~(sign * flat > 0), without the product's temporary (sign is +1 or -1).
            going = flat > 0 if sign > 0 else flat < 0
            stops = np.flatnonzero(np.logical_not(going, out=going))
    lo = _extended(starts, flat, n, extend_left, -1, stops)
    hi = _extended(ends, flat, n, extend_right, +1, stops)
    # Extended strings are in order along each profile: merge those that overlap or touch.
    reach = np.maximum.accumulate(hi)
    new_stroke = np.ones(lo.size, dtype=bool)
    new_stroke[1:] = (lo[1:] > reach[:-1] + 1) | (lo[1:] // n != lo[:-1] // n)
    first = lo[new_stroke]
    group_end = np.append(np.flatnonzero(new_stroke)[1:], lo.size) - 1
    last = reach[group_end]
    a = np.searchsorted(core_flat, first, side="left")
    b = np.searchsorted(core_flat, last, side="right")
    magnitude = np.abs(flat[core_flat])
    max_mag = np.maximum.reduceat(magnitude, a)
    return {"profile": first // n, "first_cell": first % n, "last_cell": last % n,
            "n_cells": last - first + 1, "n_core": b - a, "max_rating": sign * max_mag}


def _extended(ends, flat, n, extension, direction, stops):
    """Where extensions from string ends (flat indices) stop, as strokes._reach."""
    if extension == strokes.NONE:
        return ends
    k = ends % n
    if extension == strokes.MINIMAL:
        step = ends + direction
        inside = (k + direction >= 0) & (k + direction < n)
        ok = inside.copy()
        ok[inside] = np.isfinite(flat[step[inside]])
        return np.where(ok, step, ends)
    if extension != strokes.FULL:
        raise ValueError(f"unknown extension rule {extension!r}")
    row_start = ends - k
    if direction < 0:
        at = np.searchsorted(stops, ends, side="left") - 1
        j = np.where(at >= 0, stops[np.maximum(at, 0)], -1)
        found = j >= row_start
        jj = np.where(found, j, 0)
        return np.where(found, np.where(np.isnan(flat[jj]), jj + 1, jj), row_start)
    at = np.searchsorted(stops, ends, side="right")
    j = np.where(at < stops.size, stops[np.minimum(at, stops.size - 1)], flat.size)
    row_end = row_start + n - 1
    found = j <= row_end
    jj = np.where(found, j, 0)
    return np.where(found, np.where(np.isnan(flat[jj]), jj - 1, jj), row_end)


def ring_depth(view):
    """Depth of every ring for depth cueing: 0 at the nearest ring holding a valid sample, 1
    at the farthest, linear in distance between (clipped outside)."""
    holding = np.flatnonzero(view.valid.any(axis=1))
    if holding.size < 2:
        return np.zeros(view.r.size)
    near, far = view.r[holding[0]], view.r[holding[-1]]
    return np.clip((view.r - near) / (far - near), 0.0, 1.0)


def _simplified(view, points, offsets, params):
    """Layout (X, Y) of visible_pieces_many's (u, alpha) points, simplified when asked:
    (points, offsets)."""
    xy = np.column_stack((view.layout_x(points[:, 0]), view.layout_y(points[:, 1])))
    return layout.simplify_parts(xy, offsets, params.simplify_tolerance, params.simplify_method)


def _table(name, profile, first, last, n_cells, n_core, max_rating, view, depth, xyz, offsets,
           points, part_offsets, part_stroke, params):
    layout_xy, part_offsets = _simplified(view, points, part_offsets, params)
    return StrokeTable(np.full(profile.size, name, dtype=object), profile, first, last, n_cells,
                       n_core, np.asarray(max_rating, dtype=np.float64), depth[profile], xyz,
                       offsets, layout_xy, part_offsets, part_stroke, distance=view.r[profile])


def _strokes_of_type(name, found, view, t0, t1, params, depth):
    profile, first, last = found["profile"], found["first_cell"], found["last_cell"]
    if profile.size == 0:
        return StrokeTable.empty()
    u, z, offsets = strokes.stroke_vertices_many(view.z, profile, first, last)
    owner = np.repeat(np.arange(first.size), np.diff(offsets))
    x, y = view.ground_xy(profile[owner], u)
    points, part_offsets, part_stroke = layout.visible_pieces_many(
        view.alpha, t0, t1, profile, u[offsets[:-1]], u[offsets[1:] - 1])
    return _table(name, profile, first, last, found["n_cells"], found["n_core"],
                  found["max_rating"], view, depth, np.column_stack((x, y, z)), offsets, points,
                  part_offsets, part_stroke, params)


def skyline_segments(t0, t1, b0, b1):
    """The upper outline of all rings, as the parts of segments it runs on: (ring, interval,
    lo, hi) arrays sorted by ring then interval, where [lo, hi] (t along the interval) is
    visible from the front (t0, t1: no nearer ring higher) and from the back (b0, b1: no
    farther ring higher)."""
    # The arrays may be transposed views of contiguous (interval, ring) ones: work there.
    contiguous = t0.T.flags.c_contiguous
    arrays = [a.T if contiguous else a for a in (t0, t1, b0, b1)]
    first, second = np.nonzero(np.isfinite(arrays[0]) & np.isfinite(arrays[2]))
    lo = np.fmax(arrays[0][first, second], arrays[2][first, second])
    hi = np.fmin(arrays[1][first, second], arrays[3][first, second])
    ring, k = (second, first) if contiguous else (first, second)
    keep = lo < hi
    ring, k, lo, hi = ring[keep], k[keep], lo[keep], hi[keep]
    order = np.lexsort((k, ring))
    return ring[order], k[order], lo[order], hi[order]


def _skyline(view, segments, params, depth):
    """The skyline as strokes, from its (ring, interval, lo, hi) pieces: one per run of the
    outline on one ring."""
    ring, k, a, b = segments
    if ring.size == 0:
        return StrokeTable.empty()
    joins = (ring[1:] == ring[:-1]) & (k[1:] == k[:-1] + 1) & (b[:-1] == 1.0) & (a[1:] == 0.0)
    starts = np.flatnonzero(np.concatenate(([True], ~joins)))
    ends = np.append(starts[1:], ring.size) - 1
    # Vertices as (interval, t): the start of each run, then the end of each of its intervals.
    counts = ends - starts + 2
    run_of = np.repeat(np.arange(starts.size), counts)
    offsets = np.concatenate(([0], np.cumsum(counts)))
    m = np.arange(run_of.size) - offsets[run_of]  # 0 at a run's start
    seg = starts[run_of] + np.maximum(m - 1, 0)
    k_all = k[seg]
    t = np.where(m == 0, a[seg], b[seg])
    ring_all = ring[seg]
    u_all = k_all + 0.5 + t
    x, y = view.ground_xy(ring_all, u_all)
    zv = (1.0 - t) * view.z[ring_all, k_all] + t * view.z[ring_all, k_all + 1]
    av = (1.0 - t) * view.alpha[ring_all, k_all] + t * view.alpha[ring_all, k_all + 1]
    n_runs = starts.size
    first_cell, last_cell = k[starts], k[ends] + 1
    points = np.column_stack((u_all, av))
    return _table(SKYLINE, ring[starts], first_cell, last_cell, last_cell - first_cell + 1,
                  np.zeros(n_runs, dtype=np.int64), np.zeros(n_runs), view, depth,
                  np.column_stack((x, y, zv)), offsets, points, offsets.copy(),
                  np.arange(n_runs), params)


# ------------------------------------------------------------------------------- placement
#
# Other layers drawn into a panorama (SPEC sections 9 and 10).  A point at ground distance r
# and azimuth theta from the observer, elevation z, goes to X = x_P + F (theta - A),
# Y = y_P + F VE atan2(z' - h0, r), and is hidden when the outline of the rings nearer than r
# (r_i < r) is drawn above it at that X by more than TOLERANCE of the drawing's height.  Lines
# are straight between their vertices on the ground frame (the azimuthal equidistant plane),
# split at every ray (theta_j) and ring (r_i) they cross and at the view's edges (the seam of a
# full circle); between two splits the set of nearer rings is fixed and each of them is one
# straight segment of the drawing, so the outline is a maximum of lines and the placed
# segment's visible part is one interval, found exactly as the intersection of the half-lines
# where it is above each nearer ring.

DEM_SURFACE, OWN_Z, DEM_PLUS_OFFSET = 0, 1, 2
TOLERANCE = _HIDDEN_TOLERANCE


@dataclass
class PlacedPoints:
    """As core.placement.PlacedPoints: placed (had an elevation, lay in the view), visible,
    layout x and y (NaN where not placed), the elevation used."""
    placed: np.ndarray
    visible: np.ndarray
    x: np.ndarray
    y: np.ndarray
    z: np.ndarray


@dataclass
class PlacedLines:
    """As core.placement.PlacedLines: piece p is xy[offsets[p]:offsets[p + 1]] of input part
    part[p], visible[p]; per input part, cut (some of it not placed) and placed."""
    xy: np.ndarray
    offsets: np.ndarray
    part: np.ndarray
    visible: np.ndarray
    cut: np.ndarray
    placed: np.ndarray


def view_from_record(record, dem, valid, frame=None, progress=None, kernel=None):
    """The :class:`PanoramaView` a panorama layout records (no rating): the DEM sampled again
    on the recorded rings and rays from the recorded observer.  dem, valid: the raw band and
    its mask; frame: a :class:`GroundFrame` (None: :func:`ground_frame_of_crs` from the
    record's CRS).  Raises view_record.ViewRecordError when the rings or rays come out other
    than recorded."""
    record = view_record.validate(record)
    if record["kind"] != KIND:
        raise view_record.ViewRecordError(f"kind: {record['kind']!r} is not a panorama")
    d = record["dem"]
    shape = tuple(int(n) for n in d["shape"])
    if frame is None:
        frame = ground_frame_of_crs(d["crs"], d["geotransform"], shape)
    z = np.where(valid, np.asarray(dem, dtype=np.float64) * float(d["z_factor"]), np.nan)
    o = record["observer"]
    col, row = (float(v) for v in frame.colrow(o["x"], o["y"]))
    lon, lat = (float(v) for v in frame.lonlat(o["x"], o["y"]))
    observer = Observer(float(o["x"]), float(o["y"]), lon, lat, col, row, float(o["ground"]),
                        float(o["eye"]), float(o["height"]), bool(o.get("snapped", False)),
                        (float(o["x"]), float(o["y"])))
    rings = record["rings"]
    params = PanoramaParams(
        observer=(observer.x, observer.y), observer_height=observer.height,
        azimuth=record["azimuth"], field_of_view=record["field_of_view"],
        angular_step=record["angular_step"], min_distance=rings["min_distance"],
        max_distance=rings["max_distance"], refraction=record["refraction"],
        vertical_exaggeration=record["vertical_exaggeration"],
        focal_length=record["focal_length"])
    view = build_view(z, frame, params, rings["cell"], (o["layout_x"], o["layout_y"]),
                      record["height_scale"], progress, observer=observer, kernel=kernel)
    if view.theta.size != int(record["rays"]) or view.r.size != int(rings["count"]):
        raise view_record.ViewRecordError(
            "rings.count: the recorded view has {0} rays and {1} rings, this DEM gives {2} and "
            "{3}".format(record["rays"], rings["count"], view.theta.size, view.r.size))
    return view


def ground_frame_of_crs(crs_wkt, geotransform, shape):
    """A :class:`GroundFrame` from the DEM's CRS as WKT: geographic (or none) as WGS 84
    coordinates; projected through PROJ (GDAL's osr, imported here only: core needs no GIS
    library otherwise)."""
    from osgeo import osr  # noqa: PLC0415 -- only for projected DEMs

    geotransform, shape = tuple(float(g) for g in geotransform), tuple(int(n) for n in shape)
    source = osr.SpatialReference()
    if not crs_wkt or source.ImportFromWkt(str(crs_wkt)) != 0 or source.IsGeographic():
        return GroundFrame(geotransform, shape)
    source.SetAxisMappingStrategy(osr.OAMS_TRADITIONAL_GIS_ORDER)
    wgs84 = osr.SpatialReference()
    wgs84.ImportFromEPSG(4326)
    wgs84.SetAxisMappingStrategy(osr.OAMS_TRADITIONAL_GIS_ORDER)
    return GroundFrame(geotransform, shape, _transformer(osr.CoordinateTransformation(
        source, wgs84)), _transformer(osr.CoordinateTransformation(wgs84, source)))


def _transformer(transform):
    def apply(x, y):
        x = np.asarray(x, dtype=np.float64)
        shape = x.shape
        points = np.column_stack((x.ravel(), np.asarray(y, dtype=np.float64).ravel()))
        if points.shape[0] == 0:
            return np.zeros(shape), np.zeros(shape)
        out = np.asarray(transform.TransformPoints(points), dtype=np.float64)
        return out[:, 0].reshape(shape), out[:, 1].reshape(shape)
    return apply


class PanoramaPlacement:
    """Placement into a panorama: ``place_points`` and ``place_lines`` (exact, see above).

    It also has the members of core.placement's frames (frame_of_map, ground, drawn_xy,
    drawn_y, drawn_valid, height, x_origin, x_scale, split), with u = j + 0.5 at ray j and
    v = i + 0.5 at ring i (linear in r between rings), so generic placement code can take it;
    generic code that interpolates lines in (u, v) draws them straight in (azimuth, distance)
    rather than on the ground, so prefer the methods here for lines."""

    def __init__(self, view, dem, valid, z_factor):
        self.view = view
        self.dem = np.asarray(dem, dtype=np.float64)
        self.valid = np.asarray(valid, dtype=bool) & np.isfinite(self.dem)
        self.z = np.where(self.valid, self.dem * float(z_factor), np.nan)
        self.drawn_y = view.layout_y(view.alpha)
        self.drawn_valid = view.valid.copy()
        finite = self.drawn_y[self.drawn_valid]
        self.height = float(finite.max() - finite.min()) if finite.size else 0.0
        self.x_scale = view.focal_length * view.step_rad
        self.x_origin = float(view.layout_x(0.0))
        self.shape = view.shape
        self.dem_shape = self.dem.shape
        self._seg = view.valid[:, :-1] & view.valid[:, 1:]
        self._drawn_zero = np.where(self.drawn_valid, self.drawn_y, 0.0)

    @classmethod
    def from_record(cls, record, dem, valid, frame=None, progress=None, kernel=None):
        view = view_from_record(record, dem, valid, frame, progress, kernel)
        return cls(view, dem, valid, record["dem"]["z_factor"])

    # -- polar positions

    def polar(self, x, y):
        """(r, azimuth) of map points (the DEM's CRS) from the observer."""
        o = self.view.observer
        lon, lat = self.view.frame.lonlat(np.asarray(x, np.float64), np.asarray(y, np.float64))
        r, az = geodesic.inverse(o.lon, o.lat, lon, lat)
        return np.asarray(r, dtype=np.float64), np.asarray(az, dtype=np.float64)

    def ring_coordinate(self, r):
        """v of distances: i + 0.5 at ring i, linear between, extended beyond the ends."""
        rings = self.view.r
        idx = np.arange(rings.size) + 0.5
        if rings.size == 1:
            return 0.5 + (np.asarray(r, np.float64) - rings[0]) / max(self.view.cell, 1e-12)
        v = np.interp(r, rings, idx)
        first = (rings[1] - rings[0])
        last = (rings[-1] - rings[-2])
        v = np.where(r < rings[0], 0.5 + (r - rings[0]) / first, v)
        return np.where(r > rings[-1], idx[-1] + (r - rings[-1]) / last, v)

    def distance_of(self, v):
        rings = self.view.r
        idx = np.arange(rings.size) + 0.5
        v = np.asarray(v, dtype=np.float64)
        if rings.size == 1:
            return rings[0] + (v - 0.5) * self.view.cell
        r = np.interp(v, idx, rings)
        r = np.where(v < 0.5, rings[0] + (v - 0.5) * (rings[1] - rings[0]), r)
        return np.where(v > idx[-1], rings[-1] + (v - idx[-1]) * (rings[-1] - rings[-2]), r)

    def _drawn_y(self, z, r):
        v = self.view
        rr = np.asarray(r, dtype=np.float64)
        zp = apparent_elevation(np.asarray(z, dtype=np.float64), rr, v.refraction)
        with np.errstate(invalid="ignore"):
            return v.layout_y(np.arctan2(zp - v.observer.eye, rr))

    def _elevation(self, x, y, z_own, mode, offset):
        col, row = self.view.frame.colrow(x, y)
        n_rows, n_cols = self.dem_shape
        on = ((col >= -_SNAP) & (col <= n_cols + _SNAP) & (row >= -_SNAP)
              & (row <= n_rows + _SNAP))
        if mode == OWN_Z:
            z = np.asarray(z_own, dtype=np.float64)
            ok = on & np.isfinite(z)
            return np.where(ok, z, np.nan), ok
        z = bilinear(self.z, col, row)
        if mode == DEM_PLUS_OFFSET:
            z = z + float(offset)
        return z, np.isfinite(z) & on

    def _in_view(self, u, r):
        J = self.view.theta.size
        return (r > 0) & (u >= 0) & (u <= J)

    # -- the frame members of core.placement

    def frame_of_map(self, x, y):
        r, az = self.polar(x, y)
        return _snap_half(self.view.u_of_azimuth(az)), _snap_half(self.ring_coordinate(r))

    def map_of_frame(self, u, v):
        v_ = self.view
        az = v_.azimuth - 0.5 * v_.field_of_view + np.asarray(u, np.float64) * v_.angular_step
        return ground_points(v_.frame, v_.observer.lon, v_.observer.lat, az, self.distance_of(v))

    def ground(self, u, v, z_own=None, mode=DEM_SURFACE, offset=0.0, need_z=True):
        x, y = self.map_of_frame(u, v)
        z, ok = self._elevation(x, y, z_own, mode, offset)
        ok &= self._in_view(np.asarray(u, np.float64), self.distance_of(v))
        return (np.where(ok, z, np.nan) if need_z else None), ok

    def drawn_xy(self, u, v, z):
        return self.view.layout_x(u), self._drawn_y(z, self.distance_of(v))

    def split(self, ua, va, ub, vb):
        """Crossings of (u, v)-straight segments with the lattice u = k + 0.5, v = d + 0.5
        (hard) and with the view's edges u = 0 and u = J (soft): (segment, s, hard)."""
        out = [_lattice_crossings(ua, ub, 0.5, True), _lattice_crossings(va, vb, 0.5, True)]
        J = float(self.view.theta.size)
        for edge in (0.0, J):
            a, b = np.asarray(ua, np.float64), np.asarray(ub, np.float64)
            hit = np.flatnonzero((np.minimum(a, b) < edge) & (edge < np.maximum(a, b)))
            out.append((hit, (edge - a[hit]) / (b[hit] - a[hit]), np.zeros(hit.size, bool)))
        return (np.concatenate([o[0] for o in out]), np.concatenate([o[1] for o in out]),
                np.concatenate([o[2] for o in out]))

    # -- visibility

    def _outline_ranges(self, k, m, ta, tb, ya, yb):
        """Visible s-range [s0, s1] (NaN: hidden) of placed segments from (t = ta, Y = ya) to
        (tb, yb) in interval k, against the rings i < m (the outline is their maximum)."""
        n = k.size
        s0 = np.zeros(n)
        s1 = np.ones(n)
        J = self.view.theta.size
        inside = (k >= 0) & (k < J - 1) & (m > 0)
        idx = np.flatnonzero(inside)
        if idx.size == 0:
            return s0, s1
        tol = TOLERANCE * self.height
        Yz = self._drawn_zero
        # Chunks of segments x all rings up to the largest m in the chunk.
        order = idx[np.argsort(m[idx], kind="stable")]
        chunk = max(1, 2_000_000 // max(self.view.r.size, 1))
        for start in range(0, order.size, chunk):
            sel = order[start:start + chunk]
            top = int(m[sel].max())
            ring = np.arange(top)
            kk = k[sel][:, None]
            use = (ring[None, :] < m[sel][:, None]) & self._seg[ring[None, :], kk]
            y0 = Yz[ring[None, :], kk]
            y1 = Yz[ring[None, :], kk + 1]
            ta_, tb_ = ta[sel][:, None], tb[sel][:, None]
            la = (1.0 - ta_) * y0 + ta_ * y1
            lb = (1.0 - tb_) * y0 + tb_ * y1
            g0 = ya[sel][:, None] - la + tol  # >= 0: not below ring i at s = 0
            g1 = yb[sel][:, None] - lb + tol
            with np.errstate(divide="ignore", invalid="ignore"):
                root = g0 / (g0 - g1)
            lo_bound = np.where(use & (g0 < 0) & (g1 > g0), root, -np.inf)
            hi_bound = np.where(use & (g1 < 0) & (g0 > g1), root, np.inf)
            never = use & (g0 < 0) & (g1 < 0)
            lo = np.clip(lo_bound.max(axis=1), 0.0, 1.0)
            hi = np.clip(hi_bound.min(axis=1), 0.0, 1.0)
            hidden = never.any(axis=1) | (lo > hi)
            s0[sel] = np.where(hidden, np.nan, lo)
            s1[sel] = np.where(hidden, np.nan, hi)
        return s0, s1

    def _point_visible(self, u, r, y):
        """Visibility of placed points at u (ray coordinate), distance r, drawn at y."""
        J = self.view.theta.size
        m = np.searchsorted(self.view.r, r, side="left")  # rings strictly nearer
        k = np.floor(u - 0.5).astype(np.int64)
        t = u - 0.5 - k
        s0, _ = self._outline_ranges(k, m, t, t, y, y)
        visible = np.isfinite(s0)
        # On a ray itself the ring segments of the interval before it count as well.
        at_ray = (t == 0) & (k >= 1) & (k <= J - 1)
        if at_ray.any():
            i = np.flatnonzero(at_ray)
            s0b, _ = self._outline_ranges(k[i] - 1, m[i], np.ones(i.size), np.ones(i.size),
                                          y[i], y[i])
            visible[i] &= np.isfinite(s0b)
        return visible

    # -- points

    def place_points(self, x, y, z_own=None, mode=DEM_SURFACE, offset=0.0):
        """Points (the DEM's CRS) placed into the panorama, and which are visible."""
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        r, az = self.polar(x, y)
        u = _snap_half(self.view.u_of_azimuth(az))
        z, ok = self._elevation(x, y, z_own, mode, offset)
        ok &= self._in_view(u, r)
        X = self.view.layout_x(u)
        Y = self._drawn_y(z, r)
        visible = np.zeros(x.size, bool)
        idx = np.flatnonzero(ok)
        if idx.size:
            visible[idx] = self._point_visible(u[idx], r[idx], Y[idx])
        return PlacedPoints(ok, visible, np.where(ok, X, np.nan), np.where(ok, Y, np.nan), z)

    # -- lines

    def place_lines(self, x, y, offsets, z_own=None, mode=DEM_SURFACE, offset=0.0,
                    keep_hidden=False):
        """Polylines (the DEM's CRS; part i is x[offsets[i]:offsets[i + 1]]) split, placed and
        cut into visible pieces (and hidden ones with keep_hidden)."""
        seg = self.placed_segments(x, y, offsets, z_own, mode, offset)
        return _pieces(seg["p"], seg["q"], seg["s0"], seg["s1"], seg["xa"], seg["xb"],
                       seg["ya"], seg["yb"], seg["vertex_part"], seg["cut"], seg["placed"],
                       keep_hidden)

    def placed_segments(self, x, y, offsets, z_own=None, mode=DEM_SURFACE, offset=0.0):
        """The placed segments of polylines, between consecutive splits, in order: a dict of
        arrays p, q (vertex numbers), xa, ya, xb, yb (layout ends), ring_count (how many rings
        are nearer), interval (of rays), s0, s1 (the visible part, NaN: hidden), and per
        vertex vertex_part, per input part cut and placed."""
        view = self.view
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        offsets = np.asarray(offsets, dtype=np.int64)
        n_parts = offsets.size - 1
        own = None if z_own is None else np.asarray(z_own, dtype=np.float64)
        counts = np.diff(offsets)
        owner = np.repeat(np.arange(n_parts), counts)
        r, az = self.polar(x, y)
        east, north = r * np.sin(np.radians(az)), r * np.cos(np.radians(az))
        a = np.flatnonzero(owner[:-1] == owner[1:]) if x.size else np.zeros(0, np.int64)
        b = a + 1
        seg, s = self._line_crossings(east[a], north[a], east[b], north[b])
        # Vertices along each part: segment starts, crossings, each part's last vertex.
        last = (offsets[1:] - 1)[counts > 0]
        v_from = np.concatenate((a, a[seg], last))
        v_to = np.concatenate((b, b[seg], last))
        v_s = np.concatenate((np.zeros(a.size), s, np.zeros(last.size)))
        order = np.lexsort((v_s, v_from))
        v_from, v_to, v_s = v_from[order], v_to[order], v_s[order]
        ve = east[v_from] + v_s * (east[v_to] - east[v_from])
        vn = north[v_from] + v_s * (north[v_to] - north[v_from])
        vpart = owner[v_from] if v_from.size else np.zeros(0, np.int64)
        keep = np.ones(ve.size, bool)
        if ve.size:
            keep[1:] = ~((vpart[1:] == vpart[:-1]) & (ve[1:] == ve[:-1]) & (vn[1:] == vn[:-1]))
        v_from, v_to, v_s, ve, vn, vpart = (q[keep] for q in (v_from, v_to, v_s, ve, vn, vpart))
        vr = np.hypot(ve, vn)
        vaz = np.degrees(np.arctan2(ve, vn)) % 360.0
        # Ground positions: input vertices as given, crossings from the ground frame.
        vx = np.where(v_s == 0, x[v_from], np.nan)
        vy = np.where(v_s == 0, y[v_from], np.nan)
        new = v_s > 0
        if new.any():
            vx[new], vy[new] = ground_points(view.frame, view.observer.lon, view.observer.lat,
                                             vaz[new], vr[new])
        vz_own = None
        if own is not None:
            vz_own = np.where(v_s == 0, own[v_from], own[v_from] + v_s * (own[v_to] - own[v_from]))
        vz, vok = self._elevation(vx, vy, vz_own, mode, offset)
        vY = self._drawn_y(vz, vr)
        # Pieces between consecutive vertices of a part.
        p = np.flatnonzero(vpart[:-1] == vpart[1:]) if ve.size else np.zeros(0, np.int64)
        q = p + 1
        me, mn = 0.5 * (ve[p] + ve[q]), 0.5 * (vn[p] + vn[q])
        mr = np.hypot(me, mn)
        maz = np.degrees(np.arctan2(me, mn)) % 360.0
        mu = view.u_of_azimuth(maz)
        # u of the ends: each vertex's own (so that segments meeting there meet in the
        # drawing), taken on the middle's turn of the circle (apart at the seam).
        turn = 360.0 / view.angular_step
        vu = view.u_of_azimuth(vaz)
        ua = vu[p] + turn * np.round((mu - vu[p]) / turn)
        ub = vu[q] + turn * np.round((mu - vu[q]) / turn)
        mx, my = ground_points(view.frame, view.observer.lon, view.observer.lat, maz, mr)
        mz_own = None if vz_own is None else 0.5 * (vz_own[p] + vz_own[q])
        _, mok = self._elevation(mx, my, mz_own, mode, offset)
        good = vok[p] & vok[q] & mok & self._in_view(mu, mr) & (mr > 0)
        cut = np.zeros(n_parts, bool)
        cut[vpart[p[~good]]] = True
        cut[np.flatnonzero(counts < 2)] = True
        p, q, ua, ub, mu, mr = p[good], q[good], ua[good], ub[good], mu[good], mr[good]
        placed = np.zeros(n_parts, bool)
        placed[vpart[p]] = True
        k = np.floor(mu - 0.5).astype(np.int64)
        m = np.searchsorted(view.r, mr, side="left")
        ta, tb = ua - 0.5 - k, ub - 0.5 - k
        ya, yb = vY[p], vY[q]
        s0, s1 = self._outline_ranges(k, m, ta, tb, ya, yb)
        return {"p": p, "q": q, "xa": view.layout_x(ua), "xb": view.layout_x(ub), "ya": ya,
                "yb": yb, "ring_count": m, "interval": k, "s0": s0, "s1": s1,
                "vertex_part": vpart, "cut": cut, "placed": placed}

    def _line_crossings(self, ea, na, eb, nb):
        """(segment, s) of the crossings of ground-frame segments with the rays, the rings
        and the view's edges (the seam), 0 < s < 1."""
        view = self.view
        de, dn = eb - ea, nb - na
        out_seg, out_s = [], []
        # Rays (and the edges u = 0, u = J): the segment's azimuth sweep, the shorter way.
        aza = np.degrees(np.arctan2(ea, na)) % 360.0
        azb = np.degrees(np.arctan2(eb, nb)) % 360.0
        ua = view.u_of_azimuth(aza)
        sweep = ((azb - aza + 180.0) % 360.0 - 180.0) / view.angular_step
        ub = ua + sweep
        lo, hi = np.minimum(ua, ub), np.maximum(ua, ub)
        J = view.theta.size
        for offset_, period in ((0.5, 1.0), (0.0, float(J))):
            first = np.floor((lo - offset_) / period) + 1
            last = np.ceil((hi - offset_) / period) - 1
            count = np.where(hi > lo, np.maximum(last - first + 1, 0), 0).astype(np.int64)
            seg = np.repeat(np.arange(ea.size), count)
            start = np.cumsum(count) - count
            line = first[seg] + (np.arange(seg.size) - start[seg])
            u_line = line * period + offset_
            phi = np.radians(view.azimuth - 0.5 * view.field_of_view + u_line * view.angular_step)
            sin_p, cos_p = np.sin(phi), np.cos(phi)
            with np.errstate(divide="ignore", invalid="ignore"):
                s = -(ea[seg] * cos_p - na[seg] * sin_p) / (de[seg] * cos_p - dn[seg] * sin_p)
            ok = (s > 0) & (s < 1)
            out_seg.append(seg[ok])
            out_s.append(s[ok])
        # Rings: |A + s D| = r_i.
        aa = de * de + dn * dn
        bb = ea * de + na * dn
        cc = ea * ea + na * na
        with np.errstate(divide="ignore", invalid="ignore"):
            s_closest = np.clip(np.where(aa > 0, -bb / aa, 0.0), 0.0, 1.0)
        r_min = np.sqrt(np.maximum(cc + 2 * bb * s_closest + aa * s_closest ** 2, 0.0))
        r_max = np.maximum(np.sqrt(cc), np.sqrt(cc + 2 * bb + aa))
        i_lo = np.searchsorted(view.r, r_min, side="left")
        i_hi = np.searchsorted(view.r, r_max, side="right")
        count = np.maximum(i_hi - i_lo, 0)
        seg = np.repeat(np.arange(ea.size), count)
        start = np.cumsum(count) - count
        ring = i_lo[seg] + (np.arange(seg.size) - start[seg])
        rr = view.r[ring]
        disc = bb[seg] ** 2 - aa[seg] * (cc[seg] - rr * rr)
        root = np.sqrt(np.maximum(disc, 0.0))
        for sign in (-1.0, 1.0):
            with np.errstate(divide="ignore", invalid="ignore"):
                s = (-bb[seg] + sign * root) / aa[seg]
            ok = (disc >= 0) & (s > 0) & (s < 1) & (aa[seg] > 0)
            out_seg.append(seg[ok])
            out_s.append(s[ok])
        return np.concatenate(out_seg), np.concatenate(out_s)


def _pieces(p, q, s0, s1, Xa, Xb, ya, yb, vpart, cut, placed, keep_hidden):
    """Placed segments p -> q (vertex indices, in order) with visible ranges [s0, s1] as
    polylines: runs of touching intervals of one flag, per part."""
    n = p.size
    hidden_all = ~np.isfinite(s0)
    s0f = np.where(hidden_all, 1.0, s0)
    s1f = np.where(hidden_all, 1.0, s1)
    lo = np.column_stack((np.zeros(n), s0f, s1f)).ravel()
    hi = np.column_stack((s0f, s1f, np.ones(n))).ravel()
    flag = np.tile(np.array([False, True, False]), n)
    seg = np.repeat(np.arange(n), 3)
    keep = hi > lo
    if not keep_hidden:
        keep &= flag
    seg, lo, hi, flag = seg[keep], lo[keep], hi[keep], flag[keep]
    if seg.size == 0:
        return PlacedLines(np.zeros((0, 2)), np.zeros(1, np.int64), np.zeros(0, np.int64),
                           np.zeros(0, bool), cut, placed)
    # A piece continues across consecutive segments (q of one is p of the next, same X there:
    # not across the seam) and within a segment.
    cont = np.zeros(seg.size, bool)
    joined = np.zeros(n, bool)
    if n > 1:
        joined[1:] = (p[1:] == q[:-1]) & (Xa[1:] == Xb[:-1])
    cont[1:] = ((flag[1:] == flag[:-1]) & (hi[:-1] == 1.0) & (lo[1:] == 0.0)
                & (seg[1:] == seg[:-1] + 1) & joined[seg[1:]]) | (
        (seg[1:] == seg[:-1]) & (flag[1:] == flag[:-1]) & (lo[1:] == hi[:-1]))
    starts = ~cont
    t = np.column_stack((lo, hi)).ravel()
    sg = np.repeat(seg, 2)
    use = np.column_stack((starts, np.ones(seg.size, bool))).ravel()
    first = np.column_stack((starts, np.zeros(seg.size, bool))).ravel()
    t, sg, first = t[use], sg[use], first[use]
    px = np.where(t == 0, Xa[sg], np.where(t == 1, Xb[sg], Xa[sg] + t * (Xb[sg] - Xa[sg])))
    py = np.where(t == 0, ya[sg], np.where(t == 1, yb[sg], ya[sg] + t * (yb[sg] - ya[sg])))
    piece_start = np.flatnonzero(first)
    offsets = np.append(piece_start, px.size)
    part = vpart[p[sg[piece_start]]]
    return PlacedLines(np.column_stack((px, py)), offsets, part, flag[starts], cut, placed)


def _snap_half(values):
    """Positions within _SNAP of a lattice line (x.5) put exactly on it."""
    centre = np.floor(values) + 0.5
    return np.where(np.abs(values - centre) < _SNAP, centre, values)


def _lattice_crossings(a, b, offset, hard):
    """(segment, s, hard) for every line x = k + offset strictly between a and b."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    first = np.floor(lo - offset) + 1
    last = np.ceil(hi - offset) - 1
    count = np.where(hi > lo, np.maximum(last - first + 1, 0), 0).astype(np.int64)
    seg = np.repeat(np.arange(a.size), count)
    start = np.cumsum(count) - count
    k = first[seg] + (np.arange(seg.size) - start[seg])
    return seg, (k + offset - a[seg]) / (b[seg] - a[seg]), np.full(seg.size, hard)


def placement_frame(record, dem, valid, frame=None):
    """The :class:`PanoramaPlacement` of a panorama layout's view record (SPEC section 10):
    dem, valid: the raw band and its mask the record names; frame: a :class:`GroundFrame`
    (None: from the record's CRS)."""
    return PanoramaPlacement.from_record(record, dem, valid, frame)


def place_points(record, dem, valid, x, y, z_own=None, mode=DEM_SURFACE, offset=0.0,
                 frame=None):
    """Points (x, y in the DEM's CRS) placed into the panorama the record describes."""
    return placement_frame(record, dem, valid, frame).place_points(x, y, z_own, mode, offset)


def place_lines(record, dem, valid, x, y, offsets, z_own=None, mode=DEM_SURFACE, offset=0.0,
                keep_hidden=False, frame=None):
    """Polylines (the DEM's CRS) placed into the panorama the record describes."""
    return placement_frame(record, dem, valid, frame).place_lines(
        x, y, offsets, z_own, mode, offset, keep_hidden)
