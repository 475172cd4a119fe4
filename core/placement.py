"""Other map layers placed into a sketch: the same projection, the same hidden-line rule (SPEC
section 9).  Pure NumPy.

The frame.  A *placement frame* knows where the view grid lies and how it is drawn; these
members are all ``place_points``, ``drape`` and ``place_lines`` use:

* ``frame_of_map(x, y)``: the continuous view-grid position (u, v) of map points (the DEM's
  CRS): u along the profiles from the viewer's left, v across them from the front edge, in cell
  units, cell k of profile d centred at (k + 0.5, d + 0.5), snapped onto the lattice lines
  within SNAP;
* ``split(xa, ya, xb, yb)``: where ground segments (map coordinates) cross the lattice of cell
  centres, u = k + 0.5 and v = d + 0.5 (*hard*: vertices of the placed line), and lines where
  validity may change (*soft*: the DEM's extent, and for a rotated grid the DEM's own lattice
  near nodata: cut points only), as (segment, s along the ground segment, hard);
* ``ground(u, v, z_own, mode, offset, need_z)``: the elevation each position takes (the DEM's
  strict bilinear value, the feature's own z, or the DEM's plus an offset) and whether it has
  one;
* ``drawn_xy(u, v, z)``: where it is drawn; X must be affine in u (X = x_origin + u *
  x_scale), for the oblique views ``X = X0 + u * cell_along``, ``Y = Y0 + v * separation + VE *
  height_scale * (z - z_min)`` (section 5's formula at the cell centres, and exactly the
  arithmetic core.sketch draws them with);
* ``drawn_y`` (D, K), ``drawn_valid``: the view grid's drawn heights, which hide, as the sketch
  computed them; ``height``: the drawing's height (for the tolerance).

``ObliqueFrame`` is the frame of the four sides and of any azimuth (the rotated grid of
core.azimuth, recomputed from the DEM, not rated).  A panorama frame (core.panorama, SPEC
section 10: rays as u, rings as v) provides the same members; lines are interpolated on the
ground between crossings, so its ``split`` may solve for ring and ray crossings there.

Visibility.  A placed point is hidden exactly when the upper outline, at its X, of the profiles
strictly nearer (d + 0.5 < v) is drawn above its Y by more than ``TOLERANCE`` times the
drawing's height.  Lines are draped: split at every crossing of u = k + 0.5 and v = d + 0.5,
every vertex given its elevation, and the placed line is the polyline through the placed
vertices.  Between two crossings the set of nearer profiles does not change, the placed
segment is straight and so is every nearer profile (all are sampled at the cells' u), so the
outline there is convex (a maximum of lines) and the visible part of the segment is ONE
interval, found exactly from the outline's breakpoints.  The outline comes from a front-to-back
sweep like ``core.layout.visible_intervals``: every segment and point is looked at after the
profiles nearer than it were added to the envelope and before the others are: O(D * K * C)
for the envelope plus O(C) per segment, C the envelope's breakpoints (about ten on real DEMs).
"""
from dataclasses import dataclass

import numpy as np

from . import azimuth, layout, view_record, views

TOLERANCE = 1e-9  # of the drawing's height: outlines above a point by at most this hide nothing
SNAP = 1e-9  # cells: positions this close to a lattice line are taken as on it
DEM_SURFACE, OWN_Z, DEM_PLUS_OFFSET = 0, 1, 2


def _snap_half(values):
    """Positions within SNAP of a lattice line (x.5) put exactly on it."""
    centre = np.floor(values) + 0.5
    return np.where(np.abs(values - centre) < SNAP, centre, values)


# ---------------------------------------------------------------------------------- frames

class ObliqueFrame:
    """The placement frame of an oblique sketch (a side, or any azimuth).

    dem, valid: the raw band and its valid mask, [row, col] (as the sketch read them);
    the other arguments as the view record names them.  The view grid is recomputed here
    exactly as core.sketch and core.azimuth made it."""

    def __init__(self, dem, valid, *, z_factor, geotransform, view, azimuth_deg, cell_width,
                 cell_height, origin, separation, cell_along, vertical_exaggeration,
                 height_scale, z_min):
        self.dem = np.asarray(dem, dtype=np.float64)
        self.valid = np.asarray(valid, dtype=bool) & np.isfinite(self.dem)
        self._all_valid = bool(self.valid.all())
        self.z_factor = float(z_factor)
        self.geotransform = tuple(float(g) for g in geotransform)
        self.view = int(view)
        self.dem_shape = self.dem.shape
        self.origin = (float(origin[0]), float(origin[1]))
        self.separation = float(separation)
        self.cell_along = float(cell_along)
        self.vertical_exaggeration = float(vertical_exaggeration)
        self.height_scale = float(height_scale)
        self.z_min = float(z_min)
        self.rotation = None
        self._invalid_integral = None
        if self.view == view_record.ANY_DIRECTION:
            rot = azimuth.plan(self.dem_shape, self.geotransform, cell_width, cell_height,
                               azimuth_deg)
            self.rotation = rot
            z_raw, ok = azimuth.resample(rot, self.dem, self.valid)
            z_view = np.where(ok, z_raw * self.z_factor, np.nan)[::-1]
            self.to_dem = view_record.rotated_to_dem(rot)
            self._rotated_inverse = view_record.inverse(rot.to_dem)
        else:
            z = np.where(self.valid, self.dem * self.z_factor, np.nan)
            z_view = views.to_view(z, self.view)
            self.to_dem = view_record.side_to_dem(self.view, self.dem_shape)
        self._from_dem = view_record.inverse(self.to_dem)
        self.shape = z_view.shape
        x0, y0 = self.origin
        n_prof = z_view.shape[0]
        # core.sketch's own expression, so profiles are drawn bit for bit as the sketch drew them
        self.drawn_y = (y0 + (np.arange(n_prof)[:, None] + 0.5) * self.separation
                        + self.vertical_exaggeration * self.height_scale * (z_view - self.z_min))
        self.drawn_valid = np.isfinite(self.drawn_y)
        self.x_origin, self.x_scale = x0, self.cell_along
        finite = self.drawn_y[self.drawn_valid]
        self.height = float(finite.max() - finite.min()) if finite.size else 0.0
        g = self.geotransform
        det = g[1] * g[5] - g[2] * g[4]
        self._map_inverse = (g, det)

    @classmethod
    def from_record(cls, record, dem, valid):
        return cls(dem, valid, z_factor=record["dem"]["z_factor"],
                   geotransform=record["dem"]["geotransform"], view=record["view"],
                   azimuth_deg=record["azimuth"], cell_width=record["cell_width"],
                   cell_height=record["cell_height"], origin=record["origin"],
                   separation=record["separation"], cell_along=record["cell_along"],
                   vertical_exaggeration=record["vertical_exaggeration"],
                   height_scale=record["height_scale"], z_min=record["z_min"])

    # -- positions

    def dem_of_map(self, x, y):
        """Fractional DEM (col, row) of map points (the DEM's CRS)."""
        g, det = self._map_inverse
        dx = np.asarray(x, dtype=np.float64) - g[0]
        dy = np.asarray(y, dtype=np.float64) - g[3]
        if g[2] == 0 and g[4] == 0:  # north-up, as every DEM the sketch takes
            return dx / g[1], dy / g[5]
        return (g[5] * dx - g[2] * dy) / det, (-g[4] * dx + g[1] * dy) / det

    def frame_of_map(self, x, y):
        """(u, v) of map points, snapped onto the lattice lines within SNAP."""
        col, row = self.dem_of_map(x, y)
        if self.rotation is not None:
            rc, rr = view_record.apply(self._rotated_inverse, col, row)
            u, v = rc, self.rotation.shape[0] - rr
        else:
            u, v = view_record.apply(self._from_dem, col, row)
        return _snap_half(u), _snap_half(v)

    def dem_position(self, u, v):
        """Fractional DEM (col, row) of frame positions (as core.azimuth samples a rotated
        cell: the same arithmetic, so a rotated cell centre gets its own value bit for bit)."""
        if self.rotation is not None:
            col, row = self.rotation.dem_position(u, self.rotation.shape[0] - np.asarray(v))
        else:
            col, row = view_record.apply(self.to_dem, u, v)
        return azimuth._snapped(col), azimuth._snapped(row)

    def on_dem(self, col, row):
        n_rows, n_cols = self.dem_shape
        return ((col >= -SNAP) & (col <= n_cols + SNAP) & (row >= -SNAP)
                & (row <= n_rows + SNAP))

    def dem_elevation(self, col, row):
        """(z, ok): the DEM's strict bilinear elevation (metres, times the z factor) at DEM
        positions, as core.azimuth.resample computes it: between the four surrounding cell
        centres, clamped onto the outer centres in the half-cell border, valid only where
        every cell of non-zero weight is valid and the position lies on the DEM."""
        col = np.asarray(col, dtype=np.float64)
        row = np.asarray(row, dtype=np.float64)
        n_rows, n_cols = self.dem_shape
        ok = self.on_dem(col, row)
        c0, c1, wx = azimuth._corners(col - 0.5, n_cols)
        r0, r1, wy = azimuth._corners(row - 0.5, n_rows)
        flat = np.where(self.valid, self.dem, 0.0).ravel()
        ok_flat = self.valid.ravel()
        total = np.zeros(col.shape)
        for rows, wr in ((r0, 1.0 - wy), (r1, wy)):
            for cols, wc in ((c0, 1.0 - wx), (c1, wx)):
                w = wr * wc
                used = w > 0
                index = rows.astype(np.int64) * n_cols + cols
                ok &= ~used | ok_flat[index]
                total += np.where(used & ok_flat[index], w * flat[index], 0.0)
        return np.where(ok, total * self.z_factor, np.nan), ok

    def dem_valid(self, col, row):
        """Where ``dem_elevation`` has a value, without computing it."""
        col = np.asarray(col, dtype=np.float64)
        row = np.asarray(row, dtype=np.float64)
        ok = self.on_dem(col, row)
        if self._all_valid:
            return ok
        n_rows, n_cols = self.dem_shape
        c0, c1, wx = azimuth._corners(col - 0.5, n_cols)
        r0, r1, wy = azimuth._corners(row - 0.5, n_rows)
        ok_flat = self.valid.ravel()
        for rows, wr in ((r0, 1.0 - wy), (r1, wy)):
            for cols, wc in ((c0, 1.0 - wx), (c1, wx)):
                ok &= ~(wr * wc > 0) | ok_flat[rows.astype(np.int64) * n_cols + cols]
        return ok

    def ground(self, u, v, z_own=None, mode=DEM_SURFACE, offset=0.0, need_z=True):
        """(z, ok) of frame positions by the ELEVATION mode: the DEM's surface, the feature's
        own z (needs z_own; positions must lie on the DEM's extent) or the DEM's plus offset.
        need_z=False: only ok (z is None)."""
        col, row = self.dem_position(u, v)
        if mode == OWN_Z:
            z = np.asarray(z_own, dtype=np.float64)
            ok = self.on_dem(col, row) & np.isfinite(z)
            return np.where(ok, z, np.nan), ok
        if not need_z:
            return None, self.dem_valid(col, row)
        z, ok = self.dem_elevation(col, row)
        if mode == DEM_PLUS_OFFSET:
            z = z + float(offset)
        return z, ok

    def drawn_xy(self, u, v, z):
        x0, y0 = self.origin
        u = np.asarray(u, dtype=np.float64)
        v = np.asarray(v, dtype=np.float64)
        return (x0 + u * self.cell_along,
                y0 + v * self.separation
                + self.vertical_exaggeration * self.height_scale * (np.asarray(z) - self.z_min))

    # -- draping

    def _near_nodata(self, ca, ra, cb, rb):
        """Segments (DEM positions) with a nodata cell among the cells whose bilinear weights
        they may use."""
        if self._invalid_integral is None:
            invalid = ~self.valid
            self._invalid_integral = np.pad(invalid.cumsum(0).cumsum(1), ((1, 0), (1, 0)))
            self._any_invalid = bool(invalid.any())
        if not self._any_invalid:
            return np.zeros(np.size(ca), bool)
        n_rows, n_cols = self.dem_shape
        c_lo = np.clip(np.floor(np.minimum(ca, cb) - 0.5), 0, n_cols - 1).astype(np.int64)
        c_hi = np.clip(np.floor(np.maximum(ca, cb) - 0.5) + 1, 0, n_cols - 1).astype(np.int64)
        r_lo = np.clip(np.floor(np.minimum(ra, rb) - 0.5), 0, n_rows - 1).astype(np.int64)
        r_hi = np.clip(np.floor(np.maximum(ra, rb) - 0.5) + 1, 0, n_rows - 1).astype(np.int64)
        return _bbox_count(self._invalid_integral, c_lo, c_hi, r_lo, r_hi) > 0

    def split(self, xa, ya, xb, yb):
        """Crossings of ground segments (xa, ya) -> (xb, yb) (map coordinates, arrays) with
        the lines that matter: (segment index, s along the segment in (0, 1), hard) where hard
        crossings are the lattice of cell centres (vertices of the placed line) and soft ones
        may only change validity (the DEM's extent; for a rotated grid also the DEM's lattice
        of cell centres, where bilinear weights and nodata change)."""
        ua, va = self.frame_of_map(xa, ya)
        ub, vb = self.frame_of_map(xb, yb)
        found = [_crossings(ua, ub, 0.5, True), _crossings(va, vb, 0.5, True)]
        ca, ra = self.dem_position(ua, va)
        cb, rb = self.dem_position(ub, vb)
        n_rows, n_cols = self.dem_shape
        near_nodata = self._near_nodata(ca, ra, cb, rb) if self.rotation is not None else None
        for a, b, n in ((ca, cb, n_cols), (ra, rb, n_rows)):
            for edge in (0.0, float(n)):
                found.append(_crossing_of(a, b, edge))
            if near_nodata is not None and near_nodata.any():
                # only where a nodata cell is near: elsewhere validity cannot change there
                idx = np.flatnonzero(near_nodata)
                seg_i, s_i, hard_i = _crossings(a[idx], b[idx], 0.5, False)
                found.append((idx[seg_i], s_i, hard_i))
        seg = np.concatenate([f[0] for f in found])
        s = np.concatenate([f[1] for f in found])
        hard = np.concatenate([f[2] for f in found])
        return seg, s, hard


def _bbox_count(integral, c_lo, c_hi, r_lo, r_hi):
    """Sum of a [row, col] array over cells r_lo..r_hi x c_lo..c_hi (inclusive), from its
    integral image (one row and column of zeros first)."""
    return (integral[r_hi + 1, c_hi + 1] - integral[r_lo, c_hi + 1]
            - integral[r_hi + 1, c_lo] + integral[r_lo, c_lo])


def _crossings(a, b, offset, hard):
    """(segment, s, hard) for every line x = k + offset strictly between a and b."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    first = np.floor(lo - offset) + 1  # smallest k with k + offset > lo
    last = np.ceil(hi - offset) - 1    # largest k with k + offset < hi
    count = np.where(hi > lo, np.maximum(last - first + 1, 0), 0).astype(np.int64)
    seg = np.repeat(np.arange(a.size), count)
    start = np.cumsum(count) - count
    k = first[seg] + (np.arange(seg.size) - start[seg])
    s = (k + offset - a[seg]) / (b[seg] - a[seg])
    return seg, s, np.full(seg.size, hard)


def _crossing_of(a, b, value):
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    hit = np.flatnonzero((np.minimum(a, b) < value) & (value < np.maximum(a, b)))
    return hit, (value - a[hit]) / (b[hit] - a[hit]), np.zeros(hit.size, bool)


# ---------------------------------------------------------------------------------- outline

def _outline_at(env, u, n_intervals):
    """The outline of the profiles in ``env`` at positions u (cell units): on a cell centre
    both neighbouring intervals count (a nearer profile may end there); -inf where none."""
    out = np.full(u.size, -np.inf)
    if n_intervals == 0 or u.size == 0:
        return out
    base = np.floor(u - 0.5)
    t = u - 0.5 - base
    # (the last centre, u = K - 0.5, is t = 1 of the last interval)
    for k, tt in ((base, t), (base - 1, np.where(t == 0, 1.0, np.nan))):
        use = (k >= 0) & (k < n_intervals) & np.isfinite(tt)
        if use.any():
            idx = np.flatnonzero(use)
            out[idx] = np.maximum(out[idx], env.value(k[idx].astype(np.intp), tt[idx]))
    return out


def _vertical_range(E, ya, yb, tol):
    """Visible s-range [s0, s1] of a segment drawn at one X from ya to yb, outline E there."""
    s0 = np.full(E.size, np.nan)
    s1 = np.full(E.size, np.nan)
    flat = ya == yb
    visible_flat = flat & (ya >= E - tol)
    s0[visible_flat], s1[visible_flat] = 0.0, 1.0
    with np.errstate(divide="ignore", invalid="ignore"):
        cross = (E - tol - ya) / (yb - ya)
    up = ~flat & (yb > ya)
    down = ~flat & (yb < ya)
    up_ok = up & (cross <= 1)
    s0[up_ok], s1[up_ok] = np.maximum(cross[up_ok], 0.0), 1.0
    down_ok = down & (cross >= 0)
    s0[down_ok], s1[down_ok] = 0.0, np.minimum(cross[down_ok], 1.0)
    return s0, s1


def _sloped_range(env, k, ta, tb, ya, yb, tol):
    """Visible s-range of segments inside interval k from local t = ta to tb (ta != tb),
    drawn from ya to yb: {E(t) - Y(t) <= tol} is one interval (E convex, Y linear), read off
    the envelope's breakpoints inside the segment and its two ends."""
    flip = ta > tb
    t_lo = np.where(flip, tb, ta)
    t_hi = np.where(flip, ta, tb)
    y_lo = np.where(flip, yb, ya)
    y_hi = np.where(flip, ya, yb)
    n = env.n[k]
    e_lo = env.value(k, t_lo)
    e_hi = env.value(k, t_hi)
    with np.errstate(invalid="ignore"):  # rows without an envelope (-inf) are set apart
        return _sloped_range_of(env, k, n, t_lo, t_hi, y_lo, y_hi, e_lo, e_hi, flip, tol)


def _sloped_range_of(env, k, n, t_lo, t_hi, y_lo, y_hi, e_lo, e_hi, flip, tol):
    T, V = env.T[k], env.V[k]
    cap = env.cap
    q = np.arange(cap)[None, :]
    live = q < n[:, None]
    P = np.where(live, np.clip(T, t_lo[:, None], t_hi[:, None]), t_hi[:, None])
    Ev = np.where(live & (T > t_lo[:, None]) & (T < t_hi[:, None]), V,
                  np.where(live & (T <= t_lo[:, None]), e_lo[:, None], e_hi[:, None]))
    P = np.column_stack((t_lo, P, t_hi))
    Ev = np.column_stack((e_lo, Ev, e_hi))
    span = t_hi - t_lo
    Y = y_lo[:, None] + (y_hi - y_lo)[:, None] * ((P - t_lo[:, None]) / span[:, None])
    g = Ev - Y
    ok = g <= tol
    any_ok = ok.any(axis=1) | (n < 2)
    last_col = P.shape[1] - 1
    i = ok.argmax(axis=1)
    j = last_col - ok[:, ::-1].argmax(axis=1)
    rows = np.arange(k.size)
    im = np.maximum(i - 1, 0)
    jp = np.minimum(j + 1, last_col)
    with np.errstate(divide="ignore", invalid="ignore"):
        lo = np.where(i > 0, P[rows, im] + (P[rows, i] - P[rows, im])
                      * ((g[rows, im] - tol) / (g[rows, im] - g[rows, i])), P[rows, i])
        hi = np.where(j < last_col, P[rows, j] + (P[rows, jp] - P[rows, j])
                      * ((tol - g[rows, j]) / (g[rows, jp] - g[rows, j])), P[rows, j])
    lo = np.where(n < 2, t_lo, lo)
    hi = np.where(n < 2, t_hi, hi)
    s_lo = np.clip((lo - t_lo) / span, 0.0, 1.0)
    s_hi = np.clip((hi - t_lo) / span, 0.0, 1.0)
    # back to the segment's own direction
    s0 = np.where(flip, 1.0 - s_hi, s_lo)
    s1 = np.where(flip, 1.0 - s_lo, s_hi)
    s0 = np.where(any_ok, s0, np.nan)
    s1 = np.where(any_ok, s1, np.nan)
    return s0, s1


def visible_ranges(frame, ua, va, ya, ub, vb, yb):
    """The visible part [s0, s1] (NaN: hidden) of placed segments from (ua, va) drawn at
    height ya to (ub, vb) drawn at yb, each inside one cell of the lattice (between
    consecutive crossings); a point is a segment with a == b.

    The front-to-back sweep of the module text: each segment is judged after the profiles
    strictly nearer than it (d + 0.5 < v at its middle) were added to the envelope."""
    ua, va, ya, ub, vb, yb = (np.asarray(x, dtype=np.float64) for x in (ua, va, ya, ub, vb, yb))
    drawn_y = frame.drawn_y
    D, K = drawn_y.shape
    M = max(K - 1, 0)
    N = ua.size
    s0 = np.zeros(N)
    s1 = np.ones(N)
    if N == 0:
        return s0, s1
    tol = TOLERANCE * frame.height
    um = 0.5 * (ua + ub)
    vm = 0.5 * (va + vb)
    nearer = np.clip(np.ceil(vm - 0.5), 0, D).astype(np.int64)
    vertical = np.abs(ub - ua) <= 1e-12
    base = np.floor(um - 0.5)
    inside = (base >= 0) & (base < M)
    sloped = ~vertical & inside
    k_all = np.clip(base, 0, max(M - 1, 0)).astype(np.intp)
    ta = ua - 0.5 - k_all
    tb = ub - 0.5 - k_all
    valid = frame.drawn_valid
    Yz = np.where(valid, drawn_y, 0.0)
    seg_ok = valid[:, :-1] & valid[:, 1:]
    order = np.argsort(nearer, kind="stable")
    bounds = np.searchsorted(nearer[order], np.arange(D + 2))
    top = int(nearer.max())
    env = layout.Envelope(M)
    for d in range(top + 1):
        sel = order[bounds[d]:bounds[d + 1]]
        if sel.size and d > 0 and M > 0:
            vq = sel[vertical[sel]]
            if vq.size:
                E = _outline_at(env, ua[vq], M)
                s0[vq], s1[vq] = _vertical_range(E, ya[vq], yb[vq], tol)
            sq = sel[sloped[sel]]
            if sq.size:
                s0[sq], s1[sq] = _sloped_range(env, k_all[sq], np.clip(ta[sq], 0, 1),
                                               np.clip(tb[sq], 0, 1), ya[sq], yb[sq], tol)
        if d < D and d < top and M > 0:
            env.add(Yz[d, :-1], Yz[d, 1:] - Yz[d, :-1], seg_ok[d])
    return s0, s1


# ---------------------------------------------------------------------------------- points

@dataclass
class PlacedPoints:
    placed: np.ndarray  # bool: had an elevation (and lay on the DEM)
    visible: np.ndarray  # bool (False where not placed)
    x: np.ndarray  # layout X (NaN where not placed)
    y: np.ndarray
    z: np.ndarray  # the elevation used


def place_points(frame, x, y, z_own=None, mode=DEM_SURFACE, offset=0.0):
    """Points (map coordinates in the DEM's CRS) placed into the sketch, and which are
    visible (SPEC section 9)."""
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    u, v = frame.frame_of_map(x, y)
    z, ok = frame.ground(u, v, z_own, mode, offset)
    X, Y = frame.drawn_xy(u, v, z)
    visible = np.zeros(x.size, bool)
    idx = np.flatnonzero(ok)
    if idx.size:
        s0, _ = visible_ranges(frame, u[idx], v[idx], Y[idx], u[idx], v[idx], Y[idx])
        visible[idx] = np.isfinite(s0)
    return PlacedPoints(ok, visible, np.where(ok, X, np.nan), np.where(ok, Y, np.nan), z)


# ---------------------------------------------------------------------------------- lines

@dataclass
class Draped:
    """Polylines on the ground after draping: vertices (u, v, z) of runs over valid ground;
    run r is vertices offsets[r]:offsets[r + 1] and belongs to input part part[r]."""
    u: np.ndarray
    v: np.ndarray
    z: np.ndarray
    offsets: np.ndarray
    part: np.ndarray
    cut: np.ndarray  # per input part: some of it had no elevation (off the DEM, nodata)
    placed: np.ndarray  # per input part: some of it is placed


def drape(frame, x, y, offsets, z_own=None, mode=DEM_SURFACE, offset=0.0):
    """Drape polylines (map coordinates in the DEM's CRS; part i is x[offsets[i]:offsets[i +
    1]]) on the frame's lattice: vertices at every crossing of the lattice of cell centres, the
    parts without elevation cut away (exactly at the DEM's extent and, in a rotated view, at
    the DEM's lattice where nodata begins)."""
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    offsets = np.asarray(offsets, dtype=np.int64)
    n_parts = offsets.size - 1
    own = None if z_own is None else np.asarray(z_own, dtype=np.float64)
    counts = np.diff(offsets)
    owner = np.repeat(np.arange(n_parts), counts)
    a = np.flatnonzero(owner[:-1] == owner[1:]) if x.size else np.zeros(0, np.int64)
    b = a + 1
    seg, s, hard = frame.split(x[a], y[a], x[b], y[b])
    # Entries, ordered along each part: every segment's start vertex (s = 0), its crossings
    # (0 < s < 1), and the part's last vertex.  Positions are interpolated on the ground (the
    # segment is straight there) and then put into the frame, snapped onto the lattice.
    last = (offsets[1:] - 1)[counts > 0]
    e_from = np.concatenate((a, a[seg], last))
    e_to = np.concatenate((b, b[seg], last))
    e_s = np.concatenate((np.zeros(a.size), s, np.zeros(last.size)))
    e_hard = np.concatenate((np.ones(a.size, bool), hard, np.ones(last.size, bool)))
    order = np.lexsort((e_s, e_from))
    e_from, e_to, e_s, e_hard = e_from[order], e_to[order], e_s[order], e_hard[order]
    ex = np.where(e_s == 0, x[e_from], x[e_from] + e_s * (x[e_to] - x[e_from]))
    ey = np.where(e_s == 0, y[e_from], y[e_from] + e_s * (y[e_to] - y[e_from]))
    eu, ev = frame.frame_of_map(ex, ey)
    epart = owner[e_from] if e_from.size else np.zeros(0, np.int64)
    ez_own = None
    if own is not None:
        ez_own = np.where(e_s == 0, own[e_from], own[e_from] + e_s * (own[e_to] - own[e_from]))
    # One entry per position in a row (repeated input vertices, crossings at a lattice
    # corner); the one kept is hard if any of them was.
    keep = np.ones(eu.size, bool)
    if eu.size:
        keep[1:] = ~((epart[1:] == epart[:-1]) & (eu[1:] == eu[:-1]) & (ev[1:] == ev[:-1]))
    group = np.cumsum(keep) - 1
    ehard = np.zeros(int(keep.sum()), bool)
    np.logical_or.at(ehard, group, e_hard)
    eu, ev, ex, ey, epart = eu[keep], ev[keep], ex[keep], ey[keep], epart[keep]
    ez_own = None if ez_own is None else ez_own[keep]
    ez, eok = frame.ground(eu, ev, ez_own, mode, offset)
    # Pieces between consecutive entries of a part: good when both ends and the middle have
    # an elevation (between crossings validity does not change inside a piece).
    piece = np.flatnonzero(epart[:-1] == epart[1:]) if eu.size else np.zeros(0, np.int64)
    mz_own = None if ez_own is None else 0.5 * (ez_own[piece] + ez_own[piece + 1])
    mu, mv = frame.frame_of_map(0.5 * (ex[piece] + ex[piece + 1]),
                                0.5 * (ey[piece] + ey[piece + 1]))
    _, mok = frame.ground(mu, mv, mz_own, mode, offset, need_z=False)
    good = mok & eok[piece] & eok[piece + 1]
    cut = np.zeros(n_parts, bool)
    cut[epart[piece[~good]]] = True
    cut[np.flatnonzero(counts < 2)] = True  # a line of one vertex has nothing to place
    next_good = np.zeros(eu.size, bool)  # the piece starting at this entry is good
    prev_good = np.zeros(eu.size, bool)  # the piece ending here is good
    next_good[piece[good]] = True
    prev_good[piece[good] + 1] = True
    starts_run = next_good & ~prev_good
    ends_run = prev_good & ~next_good
    # Soft entries inside a run are not vertices of the placed line.
    idx = np.flatnonzero((next_good | prev_good) & (ehard | starts_run | ends_run))
    offsets_out = np.append(np.flatnonzero(starts_run[idx]), idx.size)
    part_out = epart[idx][offsets_out[:-1]]
    placed = np.zeros(n_parts, bool)
    placed[part_out] = True
    return Draped(eu[idx], ev[idx], ez[idx], offsets_out, part_out, cut, placed)


@dataclass
class PlacedLines:
    """Placed polylines in layout coordinates, cut into visible and hidden pieces: piece p is
    xy[offsets[p]:offsets[p + 1]], of input part part[p], visible[p]."""
    xy: np.ndarray
    offsets: np.ndarray
    part: np.ndarray
    visible: np.ndarray
    cut: np.ndarray  # per input part: some of it had no elevation
    placed: np.ndarray  # per input part: something of it was placed


def place_lines(frame, x, y, offsets, z_own=None, mode=DEM_SURFACE, offset=0.0,
                keep_hidden=False):
    """Polylines (map coordinates in the DEM's CRS) draped, placed and cut into their visible
    pieces (and hidden ones with keep_hidden), SPEC section 9."""
    draped = drape(frame, x, y, offsets, z_own, mode, offset)
    X, Y = frame.drawn_xy(draped.u, draped.v, draped.z)
    n_v = draped.u.size
    run_of = np.repeat(np.arange(draped.offsets.size - 1), np.diff(draped.offsets))
    a = np.flatnonzero(run_of[:-1] == run_of[1:]) if n_v else np.zeros(0, np.int64)
    b = a + 1
    s0, s1 = visible_ranges(frame, draped.u[a], draped.v[a], Y[a], draped.u[b], draped.v[b],
                            Y[b])
    # intervals of each segment: hidden [0, s0], visible [s0, s1], hidden [s1, 1]
    hidden_all = ~np.isfinite(s0)
    s0f = np.where(hidden_all, 1.0, s0)
    s1f = np.where(hidden_all, 1.0, s1)
    lo = np.column_stack((np.zeros(a.size), s0f, s1f))
    hi = np.column_stack((s0f, s1f, np.ones(a.size)))
    flag = np.tile(np.array([False, True, False]), (a.size, 1))
    seg = np.repeat(np.arange(a.size), 3)
    lo, hi, flag = lo.ravel(), hi.ravel(), flag.ravel()
    keep = hi > lo
    if not keep_hidden:
        keep &= flag
    seg, lo, hi, flag = seg[keep], lo[keep], hi[keep], flag[keep]
    if seg.size == 0:
        return PlacedLines(np.zeros((0, 2)), np.zeros(1, np.int64), np.zeros(0, np.int64),
                           np.zeros(0, bool), draped.cut, draped.placed)
    run = run_of[a[seg]]
    cont = np.zeros(seg.size, bool)
    cont[1:] = ((run[1:] == run[:-1]) & (flag[1:] == flag[:-1]) & (hi[:-1] == 1.0)
                & (lo[1:] == 0.0) & (seg[1:] == seg[:-1] + 1)) | (
        (seg[1:] == seg[:-1]) & (flag[1:] == flag[:-1]) & (lo[1:] == hi[:-1]))
    starts = ~cont
    # vertices: each interval's start when it starts a piece, and its end
    t = np.column_stack((lo, hi)).ravel()
    sg = np.repeat(seg, 2)
    use = np.column_stack((starts, np.ones(seg.size, bool))).ravel()
    first = np.column_stack((starts, np.zeros(seg.size, bool))).ravel()
    t, sg, first = t[use], sg[use], first[use]
    ia, ib = a[sg], b[sg]
    px = np.where(t == 0, X[ia], np.where(t == 1, X[ib], X[ia] + t * (X[ib] - X[ia])))
    py = np.where(t == 0, Y[ia], np.where(t == 1, Y[ib], Y[ia] + t * (Y[ib] - Y[ia])))
    piece_start = np.flatnonzero(first)
    offsets_out = np.append(piece_start, px.size)
    piece_seg = sg[piece_start]
    piece_flag = flag[starts]
    part = draped.part[run_of[a[piece_seg]]]
    return PlacedLines(np.column_stack((px, py)), offsets_out, part, piece_flag, draped.cut,
                       draped.placed)
