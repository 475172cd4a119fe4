"""The vertical-oblique drawing with hidden lines removed exactly (SPEC section 5).

Input is a *view grid* ``Y`` of shape (D, K): the drawn height of every cell in layout units,
``Y[d, k] = Y0 + (d + 0.5) * separation + VE * (z - z_min)``, with d the profile index from the
front (0 nearest the viewer) and k the cell index from the viewer's left.  Profile d is the
polyline through (u, Y[d, k]) with u = k + 0.5 in cell units (the caller maps u to
X = X0 + u * cell_size).  The segment between cells k and k+1 ("interval k") exists only when
both cells are valid; nodata breaks the line and hides nothing.

Hidden lines follow the painter's algorithm: a point of profile d at u is visible exactly when no
nearer profile (index < d) is drawn strictly higher at that u (ties are visible).

Method.  Every profile is sampled at the same positions, so within interval k every profile is
one straight segment, t in [0, 1] (t = 0 at cell k, 1 at cell k+1).  The upper envelope E of the
nearer segments there is a maximum of lines: convex and piecewise linear.  For the segment L of
profile d, L - E is concave, so {t : L(t) >= E(t)} is ONE closed interval (maybe empty), found
exactly from the sign changes of L - E at E's breakpoints.  Updating E to max(E, L) replaces the
breakpoints inside that interval by its two ends.

``visible_intervals`` scans the profiles front to back, each step vectorised over all K-1
intervals; the envelopes live in padded (K-1, C) arrays of breakpoints and values that grow when
an envelope needs more room.  Cost O(D * K * C) time, O(K * C + D * K) memory, where C is the
largest number of breakpoints any envelope reached (at most D + 1, in practice small: a real
1000 x 1000 DEM keeps it around ten).

Geometry returned is the closure of the visible set: where a nearer profile ends at a cell
(nodata after it) a piece of the back profile may start exactly at that cell, whose own point is
covered by the nearer profile's end point.  Isolated visible points (a segment touching the
envelope at one point) are reported by ``visible_intervals`` as t0 == t1 and dropped by
``visible_pieces``.
"""
import heapq

import numpy as np

from .errors import Cancelled
from .rating import grid_and_mask

VISVALINGAM, DOUGLAS_PEUCKER = 0, 1
_METHOD_NAMES = {"visvalingam": VISVALINGAM, "douglas-peucker": DOUGLAS_PEUCKER,
                 "douglas_peucker": DOUGLAS_PEUCKER, "douglaspeucker": DOUGLAS_PEUCKER}

_INITIAL_CAPACITY = 4
# The compiled pass (layout_numba) serves grids from this many segments: below, the NumPy pass
# takes less time than loading the compiled one from numba's cache in a fresh process (0.4-0.6
# s, measured); both give the same intervals bit for bit.
COMPILED_FROM_SEGMENTS = 250_000


class Envelope:
    """Upper envelopes of the profiles added so far, front to back, one per interval k between
    cells k and k + 1: padded (M, cap) arrays of breakpoints T (local t in [0, 1], increasing,
    T[:, 0] = 0, T[:, n-1] = 1) and values V, n in use (0: no nearer segment yet).  Shared by
    visible_intervals and core.placement."""

    def __init__(self, n_intervals):
        self.M = n_intervals
        self.cap = _INITIAL_CAPACITY
        self.T = np.zeros((self.M, self.cap))
        self.V = np.zeros((self.M, self.cap))
        self.n = np.zeros(self.M, np.intp)
        self._rows = np.arange(self.M)

    def add(self, a, slope, seg):
        """The profile with segments L(t) = a + slope t where seg is True: (vis, t_lo, t_hi),
        its visible [t_lo, t_hi] on each interval where vis, then E becomes max(E, L)."""
        T, V, n, cap, rows = self.T, self.V, self.n, self.cap, self._rows
        q = np.arange(cap)[None, :]
        inside = q < n[:, None]
        f = a[:, None] + slope[:, None] * T - V       # L - E at the breakpoints (concave)
        ok = (f >= 0) & inside                        # >=: ties are visible
        empty = n == 0
        i = ok.argmax(axis=1)                         # first breakpoint on or above E
        j = np.where(empty, -1, cap - 1 - ok[:, ::-1].argmax(axis=1))  # last one
        vis = seg & (ok.any(axis=1) | empty)

        # L - E is linear between breakpoints, so the interval's ends are where it crosses 0:
        # between i-1 and i (f < 0 <= f) and between j and j+1 (f >= 0 > f).  Reading the ends
        # off the breakpoint signs (first/last, not all sign changes) stays one interval even
        # if rounding makes f a hair non-concave.
        im = np.maximum(i - 1, 0)
        jc = np.maximum(j, 0)
        jp = np.minimum(jc + 1, cap - 1)
        f_i, f_im, f_j, f_jp = f[rows, i], f[rows, im], f[rows, jc], f[rows, jp]
        T_i, T_im, T_j, T_jp = T[rows, i], T[rows, im], T[rows, jc], T[rows, jp]
        with np.errstate(divide="ignore", invalid="ignore"):
            t_lo = np.where(i > 0, T_im + (T_i - T_im) * (f_im / (f_im - f_i)), T_i)
            t_hi = np.where(j < n - 1, T_j + (T_jp - T_j) * (f_j / (f_j - f_jp)), T_j)
        t_lo = np.where(empty, 0.0, t_lo)
        t_hi = np.where(empty, 1.0, t_hi)

        # max(E, L): keep breakpoints 0..i-1 and j+1..n-1, put t_lo, t_hi between them.
        # A single touching point (t_lo == t_hi) leaves E as it is.
        upd = vis & (t_hi > t_lo)
        if not upd.any():
            return vis, t_lo, t_hi
        new_n = i + 2 + (n - 1 - j)
        need = int(new_n[upd].max())
        if need > cap:
            grow = max(need, 2 * cap) - cap
            T = np.pad(T, ((0, 0), (0, grow)))
            V = np.pad(V, ((0, 0), (0, grow)))
            cap += grow
            q = np.arange(cap)[None, :]
        src = np.clip(np.where(q < i[:, None], q, q + (j - i - 1)[:, None]), 0, cap - 1)
        T_new = np.take_along_axis(T, src, axis=1)
        V_new = np.take_along_axis(V, src, axis=1)
        at_lo = q == i[:, None]
        at_hi = q == (i + 1)[:, None]
        T_new = np.where(at_lo, t_lo[:, None], np.where(at_hi, t_hi[:, None], T_new))
        V_new = np.where(at_lo, (a + slope * t_lo)[:, None],
                         np.where(at_hi, (a + slope * t_hi)[:, None], V_new))
        self.T = np.where(upd[:, None], T_new, T)
        self.V = np.where(upd[:, None], V_new, V)
        self.n = np.where(upd, new_n, n)
        self.cap = cap
        return vis, t_lo, t_hi

    def value(self, k, t):
        """E_k(t) for intervals k (valid indices) and local t in [0, 1]; -inf where interval k
        has no segment yet."""
        T, V, n = self.T[k], self.V[k], self.n[k]
        q = np.arange(self.cap)[None, :]
        count = np.sum((T <= t[:, None]) & (q < n[:, None]), axis=1)
        j = np.clip(count - 1, 0, np.maximum(n - 2, 0))
        rows = np.arange(k.size)
        t_j, t_n = T[rows, j], T[rows, np.minimum(j + 1, self.cap - 1)]
        v_j, v_n = V[rows, j], V[rows, np.minimum(j + 1, self.cap - 1)]
        with np.errstate(divide="ignore", invalid="ignore"):
            value = np.where(t_n > t_j, v_j + (v_n - v_j) * ((t - t_j) / (t_n - t_j)), v_j)
        return np.where(n >= 2, value, -np.inf)


def view_grid(Y, valid=None):
    """(Y as float64, the valid mask: ``valid`` and finite), both (D, K), or ValueError."""
    return grid_and_mask(Y, valid, "view grid")


def visible_intervals(Y, valid=None, progress=None):
    """Visible parameter range [t0, t1] of every segment of every profile.

    Y: (D, K) float view grid, profile 0 at the front; valid: optional bool mask (None: the
    finite cells; a given mask is combined with finiteness).  Returns (t0, t1), float64 arrays
    of shape (D, K-1): for profile d and interval k (cells k to k+1) the visible points are
    t in [t0, t1], t = 0 at cell k.  Both are NaN when the segment is absent (nodata) or
    entirely hidden; t0 == t1 marks a single visible point.
    progress(fraction) is called now and then; returning False raises errors.Cancelled.
    """
    Y, valid = view_grid(Y, valid)
    D, K = Y.shape
    M = max(K - 1, 0)
    t0 = np.full((D, M), np.nan)
    t1 = np.full((D, M), np.nan)
    if D == 0 or M == 0:
        return t0, t1

    seg = valid[:, :-1] & valid[:, 1:]
    Yz = np.where(valid, Y, 0.0)  # keeps NaN out of the arithmetic; absent segments are masked
    if D * M >= COMPILED_FROM_SEGMENTS and _compiled():
        return _compiled_intervals(Y, valid, progress)
    envelope = Envelope(M)
    report_every = max(1, D // 100)

    for d in range(D):
        if progress is not None and d % report_every == 0 and progress(d / D) is False:
            raise Cancelled()
        a = Yz[d, :-1]
        vis, t_lo, t_hi = envelope.add(a, Yz[d, 1:] - a, seg[d])
        t0[d] = np.where(vis, t_lo, np.nan)
        t1[d] = np.where(vis, t_hi, np.nan)

    if progress is not None and progress(1.0) is False:
        raise Cancelled()
    return t0, t1


def _compiled():
    """Whether the compiled hidden-line pass (layout_numba) runs: when the rating kernel
    chosen ($TERRAIN_SKETCH_KERNEL, core.rating.choose_kernel) is numba."""
    from . import rating

    try:
        return rating.choose_kernel() == "numba"
    except ValueError:
        return False


def _compiled_intervals(Y, valid, progress):
    """visible_intervals by layout_numba, bit for bit the same, in chunks of intervals so that
    progress is reported (and a cancel seen) between them."""
    from .layout_numba import intervals_range

    D, K = Y.shape
    M = K - 1
    t0 = np.empty((D, M))  # every entry is written by the kernel
    t1 = np.empty((D, M))
    chunks = min(M, 64)
    bounds = np.linspace(0, M, chunks + 1).round().astype(np.int64)
    for c in range(chunks):
        if progress is not None and progress(c / chunks) is False:
            raise Cancelled()
        intervals_range(Y, valid, t0, t1, bounds[c], bounds[c + 1])
    if progress is not None and progress(1.0) is False:
        raise Cancelled()
    return t0, t1


def visible_pieces(Y, t0, t1, d, u_start, u_end):
    """Visible parts of profile d between positions u_start <= u_end (cell units).

    Returns a list of (N, 2) float64 arrays of (u, Y) vertices, left to right: each piece
    follows the profile exactly, with a vertex at every cell centre inside it and at its two
    ends (cut points interpolated linearly on the profile).  Visible sub-intervals that touch
    at a cell (t1 == 1 then t0 == 0) continue one piece; pieces of a single point are dropped.
    The range is clipped to the profile, [0.5, K - 0.5].
    """
    K = Y.shape[1]
    M = K - 1
    lo = max(float(u_start), 0.5)
    hi = min(float(u_end), K - 0.5)
    if M < 1 or not hi > lo:
        return []
    # Intervals overlapping (lo, hi) with positive length: interval k spans [k + 0.5, k + 1.5].
    k0 = min(max(int(np.floor(lo - 0.5)), 0), M - 1)
    k1 = min(max(int(np.ceil(hi - 0.5)) - 1, 0), M - 1)
    ks = np.arange(k0, k1 + 1)
    base = ks + 0.5
    a = np.maximum(t0[d, k0:k1 + 1], lo - base)
    b = np.minimum(t1[d, k0:k1 + 1], hi - base)
    keep = a < b            # drops NaN (absent or hidden) and single points
    ks, a, b = ks[keep], a[keep], b[keep]
    if ks.size == 0:
        return []
    joins = (ks[1:] == ks[:-1] + 1) & (b[:-1] == 1.0) & (a[1:] == 0.0)
    starts = np.concatenate(([True], ~joins))
    # Vertices: each interval contributes its start (only when it starts a piece) and its end;
    # inside a piece an interval's end is the cell centre where the next one begins.
    t = np.column_stack((a, b)).ravel()
    kk = np.repeat(ks, 2)
    first = np.column_stack((starts, np.zeros_like(starts))).ravel()
    use = np.column_stack((starts, np.ones_like(starts))).ravel()
    t, kk, first = t[use], kk[use], first[use]
    row = Y[d]
    u = kk + 0.5 + t
    # (1 - t) a + t b is exact at the cell centres (t = 0 or 1), so pieces meet the profile's
    # own vertices bit for bit.
    y = (1.0 - t) * row[kk] + t * row[kk + 1]
    # A sliver shorter than the rounding of u would repeat a vertex: drop the repeat.
    dup = np.zeros(u.size, dtype=bool)
    dup[1:] = (u[1:] == u[:-1]) & ~first[1:]
    pts = np.column_stack((u, y))[~dup]
    first = first[~dup]
    pieces = np.split(pts, np.flatnonzero(first)[1:])
    return [p for p in pieces if p.shape[0] >= 2]


def visible_pieces_many(Y, t0, t1, d, u_start, u_end):
    """``visible_pieces`` for many strokes at once, as flat arrays.

    d, u_start, u_end: equal-length arrays, one entry per stroke.  Returns (points, offsets,
    stroke): points (N, 2) of (u, Y); piece i is points[offsets[i]:offsets[i + 1]] and belongs
    to stroke[i].  Pieces come in stroke order, left to right, exactly as ``visible_pieces``
    gives them stroke by stroke.
    """
    K = Y.shape[1]
    M = K - 1
    d = np.asarray(d, dtype=np.int64)
    lo = np.maximum(np.asarray(u_start, dtype=np.float64), 0.5)
    hi = np.minimum(np.asarray(u_end, dtype=np.float64), K - 0.5)
    empty = (np.zeros((0, 2)), np.zeros(1, dtype=np.int64), np.zeros(0, dtype=np.int64))
    if M < 1 or d.size == 0:
        return empty
    k0 = np.clip(np.floor(lo - 0.5).astype(np.int64), 0, M - 1)
    k1 = np.clip(np.ceil(hi - 0.5).astype(np.int64) - 1, 0, M - 1)
    count = np.where(hi > lo, k1 - k0 + 1, 0)
    # One row per (stroke, interval) pair, in stroke order.
    stroke = np.repeat(np.arange(d.size), count)
    starts_of = np.cumsum(count) - count
    ks = k0[stroke] + (np.arange(stroke.size) - starts_of[stroke])
    base = ks + 0.5
    a = np.maximum(t0[d[stroke], ks], lo[stroke] - base)
    b = np.minimum(t1[d[stroke], ks], hi[stroke] - base)
    keep = a < b            # drops NaN (absent or hidden) and single points
    stroke, ks, a, b = stroke[keep], ks[keep], a[keep], b[keep]
    if ks.size == 0:
        return empty
    joins = ((stroke[1:] == stroke[:-1]) & (ks[1:] == ks[:-1] + 1)
             & (b[:-1] == 1.0) & (a[1:] == 0.0))
    starts = np.concatenate(([True], ~joins))
    t = np.column_stack((a, b)).ravel()
    kk = np.repeat(ks, 2)
    owner = np.repeat(stroke, 2)
    first = np.column_stack((starts, np.zeros_like(starts))).ravel()
    use = np.column_stack((starts, np.ones_like(starts))).ravel()
    t, kk, first, owner = t[use], kk[use], first[use], owner[use]
    rows = d[owner]
    u = kk + 0.5 + t
    y = (1.0 - t) * Y[rows, kk] + t * Y[rows, kk + 1]
    dup = np.zeros(u.size, dtype=bool)
    dup[1:] = (u[1:] == u[:-1]) & ~first[1:]
    u, y, first, owner = u[~dup], y[~dup], first[~dup], owner[~dup]
    offsets = np.append(np.flatnonzero(first), u.size)
    long_enough = np.diff(offsets) >= 2
    # Drop single-point pieces by keeping only the points of the longer ones.
    piece_of_point = np.cumsum(first) - 1
    kept_points = long_enough[piece_of_point]
    lengths = np.diff(offsets)[long_enough]
    points = np.column_stack((u[kept_points], y[kept_points]))
    new_offsets = np.concatenate(([0], np.cumsum(lengths)))
    return points, new_offsets, owner[offsets[:-1][long_enough]]


def horizon_pieces(Y, t0, t1):
    """Visible parts of the most distant profile (d = D-1) over its whole length."""
    D, K = Y.shape
    if D == 0:
        return []
    return visible_pieces(Y, t0, t1, D - 1, 0.5, K - 0.5)


def simplify_polyline(points, tolerance, method=VISVALINGAM, x_scale=1.0):
    """Simplified polyline: a subset of ``points`` (rows (x, y)) with both end points kept.

    Keeping a subset means every vertex still lies on its profile, so the hidden-line result
    stays valid.  Metrics are in layout units, on (x * x_scale, y): pass points in layout
    units, or (u, Y) with x_scale = cell size.
    method 0 / "visvalingam": Visvalingam-Whyatt; tolerance is an effective AREA (half base
      times height, layout units squared); points are eliminated smallest area first (lowest
      index on ties) while that area is <= tolerance, i.e. kept points have area > tolerance,
      the convention of core.rating.
    method 1 / "douglas-peucker": tolerance is a DISTANCE (layout units) from the chord line;
      a section is split at its farthest point (first on ties) while that offset > tolerance.
    """
    pts = np.asarray(points, dtype=np.float64)
    return pts[simplify_indices(pts, tolerance, method, x_scale)]


def simplify_parts(points, offsets, tolerance, method=VISVALINGAM):
    """Each polyline points[offsets[i]:offsets[i + 1]] simplified (simplify_polyline; none
    when tolerance <= 0): (points, offsets) of the simplified polylines, in the same order."""
    if tolerance <= 0 or len(offsets) < 2:
        return points, offsets
    parts = [simplify_polyline(points[a:b], tolerance, method)
             for a, b in zip(offsets[:-1].tolist(), offsets[1:].tolist())]
    lengths = np.fromiter((len(part) for part in parts), dtype=np.int64, count=len(parts))
    return np.concatenate(parts), np.concatenate(([0], np.cumsum(lengths)))


def simplify_indices(points, tolerance, method=VISVALINGAM, x_scale=1.0):
    """Sorted indices of the vertices ``simplify_polyline`` keeps."""
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise ValueError(f"expected points of shape (N, 2), got {pts.shape}")
    if isinstance(method, str):
        key = method.strip().lower()
        if key not in _METHOD_NAMES:
            raise ValueError(f"unknown simplification method {method!r}")
        method = _METHOD_NAMES[key]
    if method not in (VISVALINGAM, DOUGLAS_PEUCKER):
        raise ValueError(f"unknown simplification method {method!r}; "
                         "use 0 (Visvalingam) or 1 (Douglas-Peucker)")
    tolerance = float(tolerance)
    if not np.isfinite(tolerance) or tolerance < 0:
        raise ValueError(f"tolerance must be a non-negative number, got {tolerance!r}")
    n = pts.shape[0]
    if n <= 2:
        return np.arange(n)
    x = pts[:, 0] * float(x_scale)
    y = pts[:, 1]
    if method == VISVALINGAM:
        return _visvalingam_keep(x, y, tolerance)
    return _douglas_peucker_keep(x, y, tolerance)


def _area(x, y, a, b, c):
    return 0.5 * abs((x[b] - x[a]) * (y[c] - y[a]) - (x[c] - x[a]) * (y[b] - y[a]))


def _visvalingam_keep(x, y, tolerance):
    # A heap with lazy deletion: O(n log n), fine for one stroke at a time.
    n = x.size
    prev = list(range(-1, n - 1))
    nxt = list(range(1, n + 1))
    area = [0.0] * n
    heap = []
    for b in range(1, n - 1):
        area[b] = _area(x, y, b - 1, b, b + 1)
        heap.append((area[b], b))
    heapq.heapify(heap)
    alive = [True] * n
    while heap:
        ar, b = heapq.heappop(heap)
        if not alive[b] or ar != area[b]:
            continue            # stale entry
        if ar > tolerance:
            break
        alive[b] = False
        a, c = prev[b], nxt[b]
        nxt[a], prev[c] = c, a
        for m in (a, c):
            if 0 < m < n - 1:
                area[m] = _area(x, y, prev[m], m, nxt[m])
                heapq.heappush(heap, (area[m], m))
    return np.flatnonzero(alive)


def _douglas_peucker_keep(x, y, tolerance):
    n = x.size
    keep = np.zeros(n, dtype=bool)
    keep[0] = keep[-1] = True
    stack = [(0, n - 1)]
    while stack:
        a, c = stack.pop()
        if c - a < 2:
            continue
        inner = np.arange(a + 1, c)
        dx, dy = x[c] - x[a], y[c] - y[a]
        base = np.hypot(dx, dy)
        if base > 0:
            off = np.abs(dx * (y[inner] - y[a]) - dy * (x[inner] - x[a])) / base
        else:           # closed section: distance to the shared end point
            off = np.hypot(x[inner] - x[a], y[inner] - y[a])
        m = int(off.argmax())
        if off[m] > tolerance:
            b = a + 1 + m
            keep[b] = True
            stack.append((b, c))
            stack.append((a, b))
    return np.flatnonzero(keep)
