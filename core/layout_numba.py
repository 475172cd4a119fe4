"""``layout.visible_intervals`` compiled (numba): the same t0, t1 bit for bit, much faster.

``layout.visible_intervals`` scans the profiles front to back, each step vectorised over all
intervals; that costs the same for every segment, hidden or not.  The intervals are
independent of each other (each keeps its own upper envelope of the nearer segments), so here
each interval is scanned on its own, intervals in parallel threads, and a segment lying wholly
below the envelope's lowest breakpoint by more than rounding is skipped in O(1): it is hidden
either way and does not change the envelope, so the result is the same.  Everything else is
the NumPy method's arithmetic in the same order (see layout.py for the method), so the
results are identical (tested).  Imported only when numba is importable.
"""
import numba
import numpy as np

_MARGIN = 1e-12  # relative: far above the few ulps by which a + slope * t can exceed its ends


@numba.njit(cache=True)
def _interval(y0, y1, ok0, ok1, t0, t1, backwards):
    """One interval: y0, y1 the profiles' values at its two cells, front to back (or back to
    front: each profile hidden by the farther ones)."""
    cap = 8
    T = np.zeros(cap)
    V = np.zeros(cap)
    n = 0
    lowest = np.inf
    D = y0.size
    for e in range(D):
        d = D - 1 - e if backwards else e
        if not (ok0[d] and ok1[d]):
            continue
        a = y0[d]
        slope = y1[d] - a
        if n == 0:
            t0[d] = 0.0
            t1[d] = 1.0
            T[0] = 0.0
            T[1] = 1.0
            V[0] = a + slope * 0.0
            V[1] = a + slope * 1.0
            n = 2
            lowest = min(V[0], V[1])
            continue
        top = max(a, a + slope)
        if top + _MARGIN * (abs(a) + abs(slope)) < lowest:
            continue  # below every breakpoint: hidden, the envelope unchanged
        i = -1
        j = -1
        for q in range(n):
            f = a + slope * T[q] - V[q]
            if f >= 0:
                if i < 0:
                    i = q
                j = q
        if i < 0:
            continue
        if i > 0:
            f_im = a + slope * T[i - 1] - V[i - 1]
            f_i = a + slope * T[i] - V[i]
            t_lo = T[i - 1] + (T[i] - T[i - 1]) * (f_im / (f_im - f_i))
        else:
            t_lo = T[i]
        if j < n - 1:
            f_j = a + slope * T[j] - V[j]
            f_jp = a + slope * T[j + 1] - V[j + 1]
            t_hi = T[j] + (T[j + 1] - T[j]) * (f_j / (f_j - f_jp))
        else:
            t_hi = T[j]
        t0[d] = t_lo
        t1[d] = t_hi
        if not t_hi > t_lo:
            continue  # a single touching point leaves the envelope as it is
        new_n = i + 2 + (n - 1 - j)
        if new_n > cap:
            cap = max(new_n, 2 * cap)
            T2 = np.zeros(cap)
            V2 = np.zeros(cap)
            T2[:n] = T[:n]
            V2[:n] = V[:n]
            T = T2
            V = V2
        # Keep breakpoints 0..i-1 and j+1..n-1, put t_lo and t_hi between them.
        tail = n - 1 - j
        if tail > 0:
            T[i + 2:i + 2 + tail] = T[j + 1:n].copy()
            V[i + 2:i + 2 + tail] = V[j + 1:n].copy()
        T[i] = t_lo
        T[i + 1] = t_hi
        V[i] = a + slope * t_lo
        V[i + 1] = a + slope * t_hi
        n = new_n
        lowest = np.inf
        for q in range(n):
            if V[q] < lowest:
                lowest = V[q]


@numba.njit(cache=True, parallel=True)
def _all_intervals(YT, okT, t0T, t1T, backwards):
    for k in numba.prange(YT.shape[0] - 1):
        _interval(YT[k], YT[k + 1], okT[k], okT[k + 1], t0T[k], t1T[k], backwards)


def visible_intervals(Y, valid=None, backwards=False):
    """As ``layout.visible_intervals`` (without progress): (t0, t1) of shape (D, K-1).

    backwards: the profiles in the other order, the last one nearest: the same as
    ``layout.visible_intervals(Y[::-1], valid[::-1])`` turned back, without the copies."""
    Y = np.asarray(Y, dtype=np.float64)
    if Y.ndim != 2:
        raise ValueError(f"expected a 2-D view grid, got {Y.ndim} dimensions")
    finite = np.isfinite(Y)
    valid = finite if valid is None else (np.asarray(valid, dtype=bool) & finite)
    if valid.shape != Y.shape:
        raise ValueError(f"valid mask of shape {valid.shape} does not match {Y.shape}")
    D, K = Y.shape
    M = max(K - 1, 0)
    t0T = np.full((M, D), np.nan)
    t1T = np.full((M, D), np.nan)
    if D and M:
        # Intervals run along the second axis: transposed, each interval's profiles are
        # contiguous in memory.
        _all_intervals(np.ascontiguousarray(Y.T), np.ascontiguousarray(valid.T), t0T, t1T,
                       bool(backwards))
    return t0T.T, t1T.T


def visible_intervals_transposed(YT, validT, backwards=False):
    """``visible_intervals`` of Y = YT.T given YT (K, D) and validT (finite values only)
    contiguous, as the caller may keep them for several passes."""
    K, D = YT.shape
    M = max(K - 1, 0)
    t0T = np.full((M, D), np.nan)
    t1T = np.full((M, D), np.nan)
    if D and M:
        _all_intervals(YT, validT, t0T, t1T, bool(backwards))
    return t0T.T, t1T.T
