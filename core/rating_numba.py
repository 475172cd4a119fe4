"""Compiled rating kernels (numba), giving the same ratings as rating.py bit for bit.

Imported only when numba is importable.  Each profile is rated on its own, profiles in
parallel threads.  Visvalingam keeps one binary heap of (metric, index) per run of valid cells
with lazy deletion; ordering by (metric, index) is the tie rule, lowest index first.  The
arithmetic is written in the same order as the NumPy kernel so every rating is identical.
"""
import numba
import numpy as np


@numba.njit(cache=True, inline="always")
def _area(z, a, b, c):
    za = z[a]
    return 0.5 * ((z[b] - za) * (c - a) - (z[c] - za) * (b - a))


@numba.njit(cache=True)
def _gcd(a, b):
    a = abs(a)
    b = abs(b)
    while b:
        a, b = b, a % b
    return a


@numba.njit(cache=True)
def _dist(area, z, a, c, dx, zf):
    """As rating._distance: chords reduced by gcd(cells, rise) so exact ties stay ties."""
    cells = c - a
    rise = z[c] - z[a]
    g = 1
    if rise == np.rint(rise) and abs(rise) < 2.0 ** 52:
        g = _gcd(cells, np.int64(rise))
    along = dx * (cells / g)
    up = zf * (rise / g)
    return (np.abs(2.0 * area) / g * dx * zf) / np.sqrt(along * along + up * up)


@numba.njit(cache=True, inline="always")
def _less(k1, i1, k2, i2):
    return k1 < k2 or (k1 == k2 and i1 < i2)


@numba.njit(cache=True)
def _push(hk, hi, size, k, i):
    pos = size
    while pos > 0:
        parent = (pos - 1) >> 1
        if _less(k, i, hk[parent], hi[parent]):
            hk[pos] = hk[parent]
            hi[pos] = hi[parent]
            pos = parent
        else:
            break
    hk[pos] = k
    hi[pos] = i
    return size + 1


@numba.njit(cache=True)
def _pop(hk, hi, size):
    """Remove the top; returns the new size (the top was read by the caller)."""
    size -= 1
    k = hk[size]
    i = hi[size]
    pos = 0
    while True:
        child = 2 * pos + 1
        if child >= size:
            break
        if child + 1 < size and _less(hk[child + 1], hi[child + 1], hk[child], hi[child]):
            child += 1
        if _less(hk[child], hi[child], k, i):
            hk[pos] = hk[child]
            hi[pos] = hi[child]
            pos = child
        else:
            break
    if size > 0:
        hk[pos] = k
        hi[pos] = i
    return size


@numba.njit(cache=True)
def _vw_run(z, lo, hi, dx, zf, use_distance, out):
    """Rate the run of valid cells z[lo..hi] of one profile into out (unscaled areas)."""
    for i in range(lo, hi + 1):
        out[i] = 0.0
    n = hi - lo + 1
    if n < 3:
        return
    # Points of zero area go first, all at once, with rating 0 (see rating.py).
    keep = np.ones(n, dtype=np.bool_)
    for i in range(lo + 1, hi):
        if _area(z, i - 1, i, i + 1) == 0:
            keep[i - lo] = False
    prev = np.empty(n, dtype=np.int64)
    nxt = np.empty(n, dtype=np.int64)
    last = lo
    for i in range(lo + 1, hi + 1):
        if keep[i - lo]:
            prev[i - lo] = last
            nxt[last - lo] = i
            last = i
    key = np.empty(n, dtype=np.float64)
    sign = np.zeros(n, dtype=np.float64)
    alive = np.zeros(n, dtype=np.bool_)
    hk = np.empty(3 * n, dtype=np.float64)
    hidx = np.empty(3 * n, dtype=np.int64)
    size = 0
    for i in range(lo + 1, hi):
        if keep[i - lo]:
            a = prev[i - lo]
            c = nxt[i - lo]
            ar = _area(z, a, i, c)
            sign[i - lo] = np.sign(ar)
            k = _dist(ar, z, a, c, dx, zf) if use_distance else np.abs(ar)
            key[i - lo] = k
            alive[i - lo] = True
            size = _push(hk, hidx, size, k, i)
    running = 0.0
    while size > 0:
        k = hk[0]
        b = hidx[0]
        size = _pop(hk, hidx, size)
        if not alive[b - lo] or key[b - lo] != k:
            continue
        rated = sign[b - lo] * (k if k > running else running)
        running = np.abs(rated)
        out[b] = rated
        alive[b - lo] = False
        a = prev[b - lo]
        c = nxt[b - lo]
        nxt[a - lo] = c
        prev[c - lo] = a
        for m in (a, c):
            if alive[m - lo]:
                mp = prev[m - lo]
                mn = nxt[m - lo]
                ar = _area(z, mp, m, mn)
                sign[m - lo] = np.sign(ar)
                k2 = _dist(ar, z, mp, mn, dx, zf) if use_distance else np.abs(ar)
                key[m - lo] = k2
                size = _push(hk, hidx, size, k2, m)


@numba.njit(cache=True)
def _dp_run(z, lo, hi, dx, zf, out):
    """Douglas-Peucker ratings of the run z[lo..hi], an explicit stack of sections."""
    for i in range(lo, hi + 1):
        out[i] = 0.0
    if hi - lo < 2:
        return
    n = hi - lo + 1
    s_lo = np.empty(n, dtype=np.int64)
    s_hi = np.empty(n, dtype=np.int64)
    s_parent = np.empty(n, dtype=np.float64)
    top = 0
    s_lo[0] = lo
    s_hi[0] = hi
    s_parent[0] = np.inf
    top = 1
    while top > 0:
        top -= 1
        a = s_lo[top]
        c = s_hi[top]
        parent = s_parent[top]
        best = -1.0
        split = -1
        best_area = 0.0
        for b in range(a + 1, c):
            ar = _area(z, a, b, c)
            m = np.abs(ar)
            if m > best:
                best = m
                split = b
                best_area = ar
        if best == 0:
            continue  # a straight section: its points stay at 0
        offset = _dist(best_area, z, a, c, dx, zf)
        mag = offset if offset < parent else parent
        out[split] = np.sign(best_area) * mag
        if split - a >= 2:
            s_lo[top] = a
            s_hi[top] = split
            s_parent[top] = mag
            top += 1
        if c - split >= 2:
            s_lo[top] = split
            s_hi[top] = c
            s_parent[top] = mag
            top += 1


@numba.njit(cache=True, parallel=True)
def rate_rows(z, valid, spacing, z_factor, metric):
    """Ratings of every row of z (NaN where not valid), as rating.rate_profiles gives them."""
    n_rows, n = z.shape
    out = np.full((n_rows, n), np.nan)
    for r in numba.prange(n_rows):
        row = z[r]
        line = out[r]
        dx = spacing[r]
        i = 0
        while i < n:
            if not valid[r, i]:
                i += 1
                continue
            j = i
            while j + 1 < n and valid[r, j + 1]:
                j += 1
            if metric == 2:
                _dp_run(row, i, j, dx, z_factor, line)
            else:
                _vw_run(row, i, j, dx, z_factor, metric == 1, line)
            i = j + 1
        if metric == 0:
            scale = dx * z_factor
            for k in range(n):
                line[k] = line[k] * scale
    return out
