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

from . import corecells, geodesic, layout, rating, sketch, strokes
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
    tolerances: tuple = corecells.THESIS_SHARES
    extend_left: tuple = sketch.THESIS_EXTEND_LEFT
    extend_right: tuple = sketch.THESIS_EXTEND_RIGHT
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

    def record(self):
        """The panorama's part of the view record (VIEW_RECORD.md)."""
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
    results): (t0, t1), and with ``skyline`` also (b0, b1), the same from the back (no farther
    ring higher)."""
    if rating.choose_kernel(kernel) == "numba":
        from . import layout_numba
        alpha_t = np.ascontiguousarray(alpha.T)
        valid_t = np.ascontiguousarray(valid.T) & np.isfinite(alpha_t)
        front = layout_numba.visible_intervals_transposed(alpha_t, valid_t)
        if not skyline:
            return front
        return front + layout_numba.visible_intervals_transposed(alpha_t, valid_t, True)
    front = layout.visible_intervals(alpha, valid)
    if not skyline:
        return front
    b0, b1 = layout.visible_intervals(alpha[::-1], valid[::-1])
    return front + (b0[::-1], b1[::-1])


# ------------------------------------------------------------------------------- the sketch


@dataclass
class PanoramaStroke(sketch.Stroke):
    distance: float = 0.0  # r of its ring, metres


@dataclass
class StrokeTable:
    """Strokes as columns (a panorama has a hundred thousand of them): stroke s has the
    attributes [s], its ground vertices xyz[offsets[s]:offsets[s + 1]] (x, y in the DEM's CRS,
    true elevation) and the layout parts p with part_stroke[p] == s, each
    layout[part_offsets[p]:part_offsets[p + 1]] (X, Y)."""
    stroke_type: np.ndarray  # object array of str
    profile: np.ndarray
    first_cell: np.ndarray
    last_cell: np.ndarray
    n_cells: np.ndarray
    n_core: np.ndarray
    max_rating: np.ndarray
    depth: np.ndarray
    distance: np.ndarray
    xyz: np.ndarray
    offsets: np.ndarray
    layout: np.ndarray
    part_offsets: np.ndarray
    part_stroke: np.ndarray

    COLUMNS = ("stroke_type", "profile", "first_cell", "last_cell", "n_cells", "n_core",
               "max_rating", "depth", "distance")

    @classmethod
    def empty(cls):
        i = np.zeros(0, dtype=np.int64)
        f = np.zeros(0)
        return cls(np.zeros(0, dtype=object), i, i, i, i, i, f, f, f, np.zeros((0, 3)),
                   np.zeros(1, dtype=np.int64), np.zeros((0, 2)), np.zeros(1, dtype=np.int64), i)

    @classmethod
    def concatenate(cls, tables):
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

    def __len__(self):
        return int(self.profile.size)

    def parts_of(self):
        """first[s]: stroke s owns parts first[s]:first[s + 1] (parts come in stroke order)."""
        return np.searchsorted(self.part_stroke, np.arange(len(self) + 1))

    def strokes(self):
        """The strokes as :class:`PanoramaStroke` objects (for scripts and tests)."""
        first = self.parts_of()
        out = []
        for s in range(len(self)):
            parts = [self.layout[self.part_offsets[p]:self.part_offsets[p + 1]]
                     for p in range(first[s], first[s + 1])]
            out.append(PanoramaStroke(
                str(self.stroke_type[s]), int(self.profile[s]), int(self.first_cell[s]),
                int(self.last_cell[s]), int(self.n_cells[s]), int(self.n_core[s]),
                float(self.max_rating[s]), self.xyz[self.offsets[s]:self.offsets[s + 1]],
                parts, float(self.depth[s]), float(self.distance[s])))
        return out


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
    parallel = np.ascontiguousarray(panorama_rating.rate_profiles_at(
        zp.T, view.r, valid.T, params.metric, progress=lambda f: stages.report(0.5 + 0.5 * f),
        kernel=kernel).T)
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
        tables.append(_skyline(view, t0, t1, intervals[2], intervals[3], params, depth))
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
            # Extensions stop at a rating zero or of the opposite sign, or before nodata.
            stops = np.flatnonzero(~(sign * flat > 0))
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
    if params.simplify_tolerance <= 0 or offsets.size < 2:
        return xy, offsets
    parts = [layout.simplify_polyline(xy[offsets[p]:offsets[p + 1]], params.simplify_tolerance,
                                      params.simplify_method) for p in range(offsets.size - 1)]
    lengths = np.array([part.shape[0] for part in parts], dtype=np.int64)
    return np.concatenate(parts), np.concatenate(([0], np.cumsum(lengths)))


def _table(name, profile, first, last, n_cells, n_core, max_rating, view, depth, xyz, offsets,
           points, part_offsets, part_stroke, params):
    layout_xy, part_offsets = _simplified(view, points, part_offsets, params)
    return StrokeTable(np.full(profile.size, name, dtype=object), profile, first, last, n_cells,
                       n_core, np.asarray(max_rating, dtype=np.float64), depth[profile],
                       view.r[profile], xyz, offsets, layout_xy, part_offsets, part_stroke)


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


def _skyline(view, t0, t1, b0, b1, params, depth):
    """The skyline as strokes: one per run of the outline on one ring."""
    ring, k, a, b = skyline_segments(t0, t1, b0, b1)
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
