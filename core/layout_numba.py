"""``layout.visible_intervals`` compiled (numba): the same t0, t1 bit for bit, much faster.

``layout.visible_intervals`` scans the profiles front to back, each step vectorised over all
intervals; that costs the same for every segment, hidden or not.  The intervals are
independent of each other (each keeps its own upper envelope of the nearer segments), so here
each interval is scanned on its own, intervals in parallel threads, and a segment lying wholly
below the envelope's lowest breakpoint by more than rounding is skipped in O(1): it is hidden
either way and does not change the envelope, so the result is the same.  Everything else is
the NumPy method's arithmetic in the same order (see layout.py for the method), so the
results are identical (tested).  One module serves the sketch's layout (``intervals_range``,
in chunks so that progress is reported) and the panorama.  Imported only when numba is
importable.
"""
import numba
import numpy as np

_MARGIN = 1e-12  # relative: far above the few ulps by which a + slope * t can exceed its ends


@numba.njit(cache=True)
def _interval(y0, y1, ok0, ok1, t0, t1, backwards, out_T, out_O):
    """One interval: y0, y1 the profiles' values at its two cells, front to back (or back to
    front: each profile hidden by the farther ones).  The final envelope (the upper outline of
    all profiles) goes to out_T (breakpoints) and out_O (the profile owning each piece between
    them) when it fits; returns its number of breakpoints (-1: it did not fit)."""
    t0[:] = np.nan  # here, not by the caller: each thread first touches its own memory
    t1[:] = np.nan
    cap = 8
    T = np.zeros(cap)
    V = np.zeros(cap)
    O = np.zeros(cap, dtype=np.int64)  # O[q]: the profile drawn between T[q] and T[q + 1]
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
            O[0] = d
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
            O2 = np.zeros(cap, dtype=np.int64)
            T2[:n] = T[:n]
            V2[:n] = V[:n]
            O2[:n] = O[:n]
            T = T2
            V = V2
            O = O2
        # Keep breakpoints 0..i-1 and j+1..n-1, put t_lo and t_hi between them; the piece
        # from t_hi on is what piece j was, the one before t_lo what piece i-1 was.
        tail = n - 1 - j
        if tail > 0:
            after = O[j]
            O[i + 2:i + 1 + tail] = O[j + 1:n - 1].copy()
            O[i + 1] = after
            T[i + 2:i + 2 + tail] = T[j + 1:n].copy()
            V[i + 2:i + 2 + tail] = V[j + 1:n].copy()
        O[i] = d
        T[i] = t_lo
        T[i + 1] = t_hi
        V[i] = a + slope * t_lo
        V[i + 1] = a + slope * t_hi
        n = new_n
        lowest = np.inf
        for q in range(n):
            if V[q] < lowest:
                lowest = V[q]
    if n > out_T.size:
        return -1
    out_T[:n] = T[:n]
    if n > 1:
        out_O[:n - 1] = O[:n - 1]
    return n


@numba.njit(cache=True, parallel=True)
def _all_intervals(YT, okT, t0T, t1T, backwards, env_T, env_O, env_n):
    for k in numba.prange(YT.shape[0] - 1):
        env_n[k] = _interval(YT[k], YT[k + 1], okT[k], okT[k + 1], t0T[k], t1T[k], backwards,
                             env_T[k], env_O[k])


@numba.njit(cache=True, parallel=True, nogil=True)
def intervals_range(Y, ok, t0, t1, first, stop):
    """Intervals first..stop-1 of a grid as it is (Y, ok: (D, K)), front to back, into t0, t1
    (D, K-1), every entry of those columns written: layout.visible_intervals calls it chunk
    by chunk.  Each interval reads its two columns in place (strided), so nothing is copied
    or transposed."""
    no_T = np.zeros(0)
    no_O = np.zeros(0, dtype=np.int64)
    for k in numba.prange(first, stop):
        _interval(Y[:, k], Y[:, k + 1], ok[:, k], ok[:, k + 1], t0[:, k], t1[:, k], False,
                  no_T, no_O)


def visible_intervals(Y, valid=None, backwards=False):
    """As ``layout.visible_intervals`` (without progress): (t0, t1) of shape (D, K-1).

    backwards: the profiles in the other order, the last one nearest: the same as
    ``layout.visible_intervals(Y[::-1], valid[::-1])`` turned back, without the copies."""
    from .layout import view_grid

    Y, valid = view_grid(Y, valid)
    D, K = Y.shape
    M = max(K - 1, 0)
    t0T = np.full((M, D), np.nan)
    t1T = np.full((M, D), np.nan)
    if D and M:
        # Intervals run along the second axis: transposed, each interval's profiles are
        # contiguous in memory.
        _all_intervals(np.ascontiguousarray(Y.T), np.ascontiguousarray(valid.T), t0T, t1T,
                       bool(backwards), *_no_outline(M))
    return t0T.T, t1T.T


def _no_outline(M):
    return np.zeros((M, 0)), np.zeros((M, 0), dtype=np.int64), np.zeros(M, dtype=np.int64)


def visible_intervals_transposed(YT, validT, backwards=False):
    """``visible_intervals`` of Y = YT.T given YT (K, D) and validT (finite values only):
    contiguous arrays, or the transposed views of Y and its mask (each interval then reads
    its two columns of Y in place, without a transposed copy)."""
    K, D = YT.shape
    M = max(K - 1, 0)
    t0T = np.empty((M, D))  # every entry is written by the kernel
    t1T = np.empty((M, D))
    if D and M:
        _all_intervals(YT, validT, t0T, t1T, bool(backwards), *_no_outline(M))
    return t0T.T, t1T.T


OUTLINE_CAPACITY = 32  # breakpoints of an interval's final envelope kept (more: recomputed)


def visible_intervals_and_outline(YT, validT):
    """``visible_intervals_transposed`` and the upper outline of all profiles: (t0, t1,
    (interval, profile, lo, hi)) where the outline is given as the pieces of segments it runs
    on, sorted by profile then interval, each [lo, hi] (t along the interval) of positive
    length.  Intervals whose final envelope has more than OUTLINE_CAPACITY breakpoints are
    done again from the back (the pieces visible from both sides)."""
    K, D = YT.shape
    M = max(K - 1, 0)
    t0T = np.empty((M, D))
    t1T = np.empty((M, D))
    env_T = np.empty((M, OUTLINE_CAPACITY))
    env_O = np.empty((M, OUTLINE_CAPACITY), dtype=np.int64)
    env_n = np.zeros(M, dtype=np.int64)
    if D and M:
        _all_intervals(YT, validT, t0T, t1T, False, env_T, env_O, env_n)
    n = np.maximum(env_n, 0)
    q = np.arange(OUTLINE_CAPACITY - 1)[None, :]
    piece = q < (n - 1)[:, None]
    k, qq = np.nonzero(piece)
    lo, hi, owner = env_T[k, qq], env_T[k, qq + 1], env_O[k, qq]
    overflow = np.flatnonzero(env_n < 0)
    if overflow.size:
        # Rare: an envelope too rich to keep; those intervals from the back, as in
        # panorama.skyline_segments: visible from both sides.
        cols = np.unique(np.concatenate((overflow, overflow + 1)))
        sub_t0, sub_t1 = visible_intervals_transposed(
            np.ascontiguousarray(YT[cols]), np.ascontiguousarray(validT[cols]))
        back0, back1 = visible_intervals_transposed(
            np.ascontiguousarray(YT[cols]), np.ascontiguousarray(validT[cols]), True)
        at = np.searchsorted(cols, overflow)
        for j, kk in zip(at.tolist(), overflow.tolist()):
            a0, a1, c0, c1 = sub_t0[:, j], sub_t1[:, j], back0[:, j], back1[:, j]
            both = np.isfinite(a0) & np.isfinite(c0)
            ring = np.flatnonzero(both)
            l_, h_ = np.fmax(a0[ring], c0[ring]), np.fmin(a1[ring], c1[ring])
            keep = l_ < h_
            k = np.concatenate((k, np.full(int(keep.sum()), kk)))
            owner = np.concatenate((owner, ring[keep]))
            lo = np.concatenate((lo, l_[keep]))
            hi = np.concatenate((hi, h_[keep]))
    keep = hi > lo
    k, owner, lo, hi = k[keep], owner[keep], lo[keep], hi[keep]
    order = np.lexsort((k, owner))
    return t0T.T, t1T.T, (k[order], owner[order], lo[order], hi[order])
