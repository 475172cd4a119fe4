"""Compiled kernels of ``panorama_rating`` (numba): the same ratings as its NumPy kernel, bit
for bit (the arithmetic is written in the same order), each profile on its own, profiles in
parallel threads.  Imported only when numba is importable."""
import numba
import numpy as np

from .rating_numba import next_run


@numba.njit(cache=True, inline="always")
def _sign(v):
    if v > 0:
        return 1.0
    if v < 0:
        return -1.0
    return 0.0


@numba.njit(cache=True, inline="always")
def _area(z, x, a, b, c):
    za = z[a]
    xa = x[a]
    return 0.5 * ((z[b] - za) * (x[c] - xa) - (z[c] - za) * (x[b] - xa))


@numba.njit(cache=True, inline="always")
def _key(area, z, x, a, c, use_distance):
    if not use_distance:
        return np.abs(area)
    return 2.0 * np.abs(area) / np.hypot(x[c] - x[a], z[c] - z[a])


@numba.njit(cache=True)
def _block_min(key, start, stop):
    least = np.inf
    for j in range(start, stop):
        if key[j] < least:
            least = key[j]
    return least


@numba.njit(cache=True)
def _vw_run(z, x, lo, hi, use_distance, out):
    """Visvalingam ratings of the run z[lo..hi] into out[lo..hi]."""
    for i in range(lo, hi + 1):
        out[i] = 0.0
    n = hi - lo + 1
    if n < 3:
        return
    zr = z[lo:hi + 1]
    xr = x[lo:hi + 1]
    prev = np.arange(-1, n - 1)
    nxt = np.arange(1, n + 1)
    key = np.full(n, np.inf)
    area = np.zeros(n)
    last = np.zeros(n)
    for j in range(1, n - 1):
        ar = _area(zr, xr, j - 1, j, j + 1)
        area[j] = ar
        last[j] = _sign(ar)
        key[j] = _key(ar, zr, xr, j - 1, j + 1, use_distance)
    block = 4
    while block * block < n:
        block *= 2
    n_blocks = (n + block - 1) // block
    block_min = np.empty(n_blocks)
    for k in range(n_blocks):
        block_min[k] = _block_min(key, k * block, min(n, k * block + block))
    bound = 0.0
    for _ in range(n - 2):
        least = np.inf
        blk = 0
        for k in range(n_blocks):
            if block_min[k] < least:
                least = block_min[k]
                blk = k
        if least == np.inf:
            break  # NaN keys (overflow): nothing sensible left to eliminate
        start = blk * block
        stop = min(n, start + block)
        b = start
        while b < stop - 1 and key[b] != least:
            b += 1
        if key[b] != least:
            break
        ar = area[b]
        s = _sign(ar) if ar != 0 else last[b]
        mag = least if least > bound else bound
        rated = s * mag if mag > 0 else 0.0
        bound = np.abs(rated)
        out[lo + b] = rated
        key[b] = np.inf
        a = prev[b]
        c = nxt[b]
        nxt[a] = c
        prev[c] = a
        for m in (a, c):
            old = key[m]
            if old == np.inf:
                continue  # an end of the run
            ar = _area(zr, xr, prev[m], m, nxt[m])
            area[m] = ar
            if ar != 0:
                last[m] = _sign(ar)
            k2 = _key(ar, zr, xr, prev[m], nxt[m], use_distance)
            key[m] = k2
            other = m // block
            if other != blk:
                if k2 < block_min[other]:
                    block_min[other] = k2
                elif old == block_min[other] and k2 > old:
                    block_min[other] = _block_min(key, other * block,
                                                  min(n, other * block + block))
        block_min[blk] = _block_min(key, start, stop)


@numba.njit(cache=True)
def _dp_run(z, x, lo, hi, out):
    """Douglas-Peucker ratings of the run z[lo..hi], an explicit stack of sections."""
    for i in range(lo, hi + 1):
        out[i] = 0.0
    if hi - lo < 2:
        return
    n = hi - lo + 1
    s_lo = np.empty(n, dtype=np.int64)
    s_hi = np.empty(n, dtype=np.int64)
    s_parent = np.empty(n)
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
            ar = _area(z, x, a, b, c)
            m = np.abs(ar)
            if m > best:
                best = m
                split = b
                best_area = ar
        if best == 0:
            continue  # a straight section: its points stay at 0
        offset = _key(best_area, z, x, a, c, True)
        mag = offset if offset < parent else parent
        out[split] = _sign(best_area) * mag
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


@numba.njit(cache=True, inline="always")
def _rate_line_at(row, x, ok, metric, line):
    """Rate the runs of valid points (ok) of one profile at positions x into line."""
    n = row.shape[0]
    i, j = next_run(ok, 0)
    while i < n:
        if metric == 2:
            _dp_run(row, x, i, j, line)
        else:
            _vw_run(row, x, i, j, metric == 1, line)
        i, j = next_run(ok, j + 1)


@numba.njit(cache=True, parallel=True)
def rate_rows_at(z, x, valid, metric):
    """Ratings of every row of z at positions x (NaN where not valid)."""
    n_rows, n = z.shape
    out = np.full((n_rows, n), np.nan)
    for r in numba.prange(n_rows):
        _rate_line_at(z[r], x, valid[r], metric, out[r])
    return out


@numba.njit(cache=True, parallel=True, nogil=True)
def rate_columns_at_into(z, x, valid, metric, out, first, stop):
    """Columns first..stop-1 of z (profiles down the first axis, at positions x) rated into
    the same columns of out, read and written in place (strided): no transposed copies.  out
    holds NaN where not valid on entry; the runs of valid points are written."""
    for col in numba.prange(first, stop):
        _rate_line_at(z[:, col], x, valid[:, col], metric, out[:, col])
