"""Compiled rating kernels (numba), giving the same ratings as rating.py bit for bit.

Imported only when numba is importable.  Each profile is rated on its own; the kernels release
the GIL, and rating.py runs chunks of profiles on several threads at once.  Visvalingam finds
the least metric of a run of valid cells at the root of a tournament tree, lowest index first
on ties, as the NumPy kernel's block minima do.  The arithmetic is written in the same order as
the NumPy kernel so every rating is identical.

The rule is the NumPy kernel's (SPEC section 1): the bound is the magnitude of the previous
rating and never falls; a zero area rates 0 only while the bound is 0, and a late zero is rated
with the bound and the sign of its latest non-zero area (``sign[m]`` is left alone when a
recomputed area is 0).
"""
import numba
import numpy as np


@numba.njit(cache=True, inline="always")
def _area(z, a, b, c):
    za = z[a]
    return 0.5 * ((z[b] - za) * (c - a) - (z[c] - za) * (b - a))


@numba.njit(cache=True, inline="always")
def _sign(x):
    """As np.sign in NumPy: +0.0 for both zeros (numba's np.sign keeps -0.0)."""
    if x > 0:
        return 1.0
    if x < 0:
        return -1.0
    return 0.0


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


@numba.njit(cache=True)
def _vw_run(z, lo, hi, dx, zf, use_distance, out):
    """Rate the run of valid cells z[lo..hi] of one profile into out (unscaled areas).

    The least key (lowest index first on ties) is at the root of a tournament tree.
    """
    for i in range(lo, hi + 1):
        out[i] = 0.0
    n = hi - lo + 1
    if n < 3:
        return
    zr = z[lo:hi + 1]
    # Points of zero area go first, all at once, with rating 0 (see rating.py); the others
    # are linked past them.
    prev = np.empty(n, dtype=np.int64)
    nxt = np.empty(n, dtype=np.int64)
    prev[0] = 0  # the ends' outer links are never followed; set, not left to chance
    nxt[n - 1] = n - 1
    last = 0
    for j in range(1, n):
        if j == n - 1 or _area(zr, j - 1, j, j + 1) != 0:
            prev[j] = last
            nxt[last] = j
            last = j
    key = np.full(n, np.inf)  # infinite for ends and eliminated points
    sign = np.zeros(n)
    count = 0
    j = nxt[0]
    while j != n - 1:
        a = prev[j]
        c = nxt[j]
        ar = _area(zr, a, j, c)
        sign[j] = _sign(ar)
        key[j] = _dist(ar, zr, a, c, dx, zf) if use_distance else np.abs(ar)
        count += 1
        j = c
    # A tournament tree over the keys: node p holds the least key of its two children and
    # where it lies, the left child (lower cells) winning ties, so the root is the least key
    # at the lowest index.  Changing a key updates its log2(n) ancestors: the cost of an
    # elimination grows as log n, not as the block scans' sqrt(n), so time per cell stays
    # flat on long profiles.
    size = 1
    while size < n:
        size *= 2
    tree_key = np.full(2 * size, np.inf)
    tree_at = np.zeros(2 * size, dtype=np.int64)
    for i in range(n):
        tree_key[size + i] = key[i]
        tree_at[size + i] = i
    for p in range(size - 1, 0, -1):
        _pull(tree_key, tree_at, p)
    running = 0.0
    for _ in range(count):
        least = tree_key[1]
        if least == np.inf:
            break  # only if keys overflowed, which rating._prepare rules out
        b = tree_at[1]
        rated = sign[b] * (least if least > running else running)
        running = np.abs(rated)
        out[lo + b] = rated
        key[b] = np.inf
        _set(tree_key, tree_at, size, b, np.inf)
        a = prev[b]
        c = nxt[b]
        nxt[a] = c
        prev[c] = a
        for m in (a, c):
            if key[m] == np.inf:
                continue  # an end
            mp = prev[m]
            mn = nxt[m]
            ar = _area(zr, mp, m, mn)
            if ar != 0:  # a late zero keeps the sign of its latest non-zero area
                sign[m] = _sign(ar)
            k2 = _dist(ar, zr, mp, mn, dx, zf) if use_distance else np.abs(ar)
            key[m] = k2
            _set(tree_key, tree_at, size, m, k2)


@numba.njit(cache=True, inline="always")
def _pull(tree_key, tree_at, p):
    """Node p takes the lesser of its children (the left one on ties)."""
    left = 2 * p
    right = left + 1
    if tree_key[left] <= tree_key[right]:
        tree_key[p] = tree_key[left]
        tree_at[p] = tree_at[left]
    else:
        tree_key[p] = tree_key[right]
        tree_at[p] = tree_at[right]


@numba.njit(cache=True, inline="always")
def _set(tree_key, tree_at, size, i, value):
    """Key i becomes ``value``; its ancestors are brought up to date."""
    p = size + i
    tree_key[p] = value
    p >>= 1
    while p >= 1:
        _pull(tree_key, tree_at, p)
        p >>= 1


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
def next_run(valid, i):
    """(first, last) cell of the next run of valid cells of a profile from cell i on; first
    is the profile's length when there is none."""
    n = valid.shape[0]
    while i < n and not valid[i]:
        i += 1
    j = i
    while j + 1 < n and valid[j + 1]:
        j += 1
    return i, j


@numba.njit(cache=True, inline="always")
def _rate_line(z, valid, dx, z_factor, metric, line):
    """Rate one profile (its runs of valid cells) into line, which holds NaN beforehand."""
    n = z.shape[0]
    i, j = next_run(valid, 0)
    while i < n:
        if metric == 2:
            _dp_run(z, i, j, dx, z_factor, line)
        else:
            _vw_run(z, i, j, dx, z_factor, metric == 1, line)
        i, j = next_run(valid, j + 1)
    if metric == 0:
        scale = dx * z_factor
        for k in range(n):
            line[k] = line[k] * scale


@numba.njit(cache=True, nogil=True)
def rate_rows_into(z, valid, spacing, z_factor, metric, first, stop, out):
    """Rate rows first..stop-1 of z (NaN where not valid) into the same rows of out, an array
    of z's shape, as rating.rate_profiles gives them.  It releases the GIL: rating.py runs
    chunks of rows on several threads at once."""
    for r in range(first, stop):
        line = out[r]
        line[:] = np.nan
        _rate_line(z[r], valid[r], spacing[r], z_factor, metric, line)


# Columns gathered (and their ratings scattered) together: one pass over a cache line of the
# grid serves this many columns, where one column at a time would fetch every line again.
COLUMN_GROUP = 8


@numba.njit(cache=True, nogil=True)
def rate_columns_into(z, valid, dx, z_factor, metric, first, stop, out):
    """Rate columns first..stop-1 of z (profiles north to south, dx apart) into the same
    columns of out, an array of z's shape: no transposed copies of the grid.  Columns are
    gathered COLUMN_GROUP at a time into contiguous lines and rated as rows.  It releases
    the GIL, as rate_rows_into."""
    n = z.shape[0]
    group = COLUMN_GROUP
    lines_z = np.empty((group, n))
    lines_valid = np.empty((group, n), dtype=np.bool_)
    lines = np.empty((group, n))
    for c0 in range(first, stop, group):
        m = min(group, stop - c0)
        for i in range(n):
            for k in range(m):
                lines_z[k, i] = z[i, c0 + k]
                lines_valid[k, i] = valid[i, c0 + k]
        for k in range(m):
            line = lines[k]
            line[:] = np.nan
            _rate_line(lines_z[k], lines_valid[k], dx, z_factor, metric, line)
        for i in range(n):
            for k in range(m):
                out[i, c0 + k] = lines[k, i]
