"""Rating profiles whose points are not evenly spaced: the panorama's rays (SPEC section 10).

A ray is a profile through its samples at the ring distances r_i, and the rings are evenly spaced
only up to c / delta; beyond, they grow by r_i * delta each.  ``core.rating`` rates profiles on
cell indices (x_i = i times a spacing), so the rays are rated here, by SPEC section 1's rules
with x in metres directly (no integer grid, so no tie-preserving scaling):

* Visvalingam (effective area, or perpendicular distance 2|A| / |c - a|): repeatedly eliminate
  the interior point of least metric, lowest index first on ties; its rating is
  ``sign(A) * max(metric, bound)``, the bound being the magnitude of the previous rating (it
  never falls); a point whose area is 0 when it goes rates 0 while the bound is 0, and a late
  zero (its area became 0 after neighbours went) gets the bound with the sign of its latest
  non-zero area.
* Douglas-Peucker: split each section at its point of largest offset (first on ties); its rating
  is ``sign(A) * min(offset, magnitude of the point that split the enclosing section)``; straight
  sections keep 0.
* End points of each run of valid points rate 0, invalid points NaN.

All profiles share one set of positions ``x`` (increasing).  Two kernels give the same ratings:
numba (profiles in parallel threads; used when numba imports) and NumPy (all profiles in
lockstep, the least key found through block minima).
"""
import numpy as np

from .errors import Cancelled
from .rating import AREA, DISTANCE, DOUGLAS_PEUCKER, METRICS, choose_kernel

_kernels = None


def _numba_kernels():
    global _kernels
    if _kernels is None:
        from . import panorama_rating_numba
        _kernels = panorama_rating_numba
    return _kernels


def rate_profiles_at(z, x, valid=None, metric=AREA, progress=None, kernel=None):
    """Rate every point of each row of ``z`` (shape (P, n)) at positions ``x`` (n, increasing).

    valid: bool mask (None: the finite values); invalid points split a row into separate
    profiles.  Returns float64 ratings of z's shape: NaN where invalid, 0 at the ends of runs.
    Ratings are in the units of x times z (area) or of x and z (distances: metres).
    progress(fraction) returning False raises errors.Cancelled.
    """
    if metric not in METRICS:
        raise ValueError(f"unknown metric {metric!r}")
    z = np.ascontiguousarray(z, dtype=np.float64)
    x = np.ascontiguousarray(x, dtype=np.float64)
    if z.ndim != 2 or x.shape != (z.shape[1],):
        raise ValueError(f"positions of shape {x.shape} do not match profiles of shape {z.shape}")
    if x.size > 1 and not np.all(np.diff(x) > 0):
        raise ValueError("positions must increase")
    finite = np.isfinite(z)
    valid = finite if valid is None else (np.asarray(valid, dtype=bool) & finite)
    kernel = choose_kernel(kernel)
    if progress is not None and progress(0.0) is False:
        raise Cancelled()
    if kernel == "numba":
        out = _numba_rate(z, x, valid, metric, progress)
    elif metric == DOUGLAS_PEUCKER:
        out = _douglas_peucker(z, x, valid, progress)
    else:
        out = _visvalingam(z, x, valid, metric == DISTANCE, progress)
    if progress is not None and progress(1.0) is False:
        raise Cancelled()
    return out


def rate_columns_at(z, x, valid=None, metric=AREA, progress=None, kernel=None):
    """``rate_profiles_at`` of the columns of ``z`` (shape (n, P): profile p is z[:, p], at
    positions x of shape (n,)), returned in z's shape: ``rate_profiles_at(z.T, ...).T``, the
    same ratings, without transposed copies of z and of its ratings with numba (a panorama's
    rays are columns of its rings-by-rays grid)."""
    if choose_kernel(kernel) != "numba":
        valid_t = None if valid is None else np.asarray(valid, dtype=bool).T
        return np.ascontiguousarray(rate_profiles_at(np.asarray(z).T, x, valid_t, metric,
                                                     progress, kernel).T)
    if metric not in METRICS:
        raise ValueError(f"unknown metric {metric!r}")
    z = np.asarray(z, dtype=np.float64)
    x = np.ascontiguousarray(x, dtype=np.float64)
    if z.ndim != 2 or x.shape != (z.shape[0],):
        raise ValueError(f"positions of shape {x.shape} do not match profiles of shape "
                         f"{z.T.shape}")
    if x.size > 1 and not np.all(np.diff(x) > 0):
        raise ValueError("positions must increase")
    finite = np.isfinite(z)
    valid = finite if valid is None else (np.asarray(valid, dtype=bool) & finite)
    kernels = _numba_kernels()
    out = np.full(z.shape, np.nan)
    n_cols = z.shape[1]
    step = max(1, int(2_000_000 // max(z.shape[0], 1)))
    for start in range(0, n_cols, step):
        if progress is not None and progress(start / max(n_cols, 1)) is False:
            raise Cancelled()
        kernels.rate_columns_at_into(z, x, valid, metric, out, start, min(n_cols, start + step))
    if progress is not None and progress(1.0) is False:
        raise Cancelled()
    return out


def _numba_rate(z, x, valid, metric, progress):
    kernels = _numba_kernels()
    out = np.empty(z.shape)
    # Chunks of rows, so that progress is reported and a cancel is heard.
    step = max(1, int(2_000_000 // max(z.shape[1], 1)))
    for start in range(0, z.shape[0], step):
        stop = min(z.shape[0], start + step)
        out[start:stop] = kernels.rate_rows_at(z[start:stop], x, valid[start:stop], metric)
        if progress is not None and progress(stop / z.shape[0]) is False:
            raise Cancelled()
    return out


def _block_size(n):
    """A power of two near sqrt(n / 2): each step scans a profile's block minima and refreshes
    a few blocks, a refresh (a gather and an argmin) costing more per cell than the scan."""
    block = 4
    while 2 * block * block < n:
        block *= 2
    return block


def _visvalingam(z, x, valid, use_distance, progress):
    """All profiles in lockstep: each step eliminates one point of every profile that has one.
    Profiles are taken in the order of their number of candidates, most first, so that the
    ones still running are a prefix (slices, not gathers)."""
    n_prof, n = z.shape
    if n < 3 or n_prof == 0:
        return np.where(valid, 0.0, np.nan)
    inner = valid[:, 1:-1] & valid[:, :-2] & valid[:, 2:]
    order = np.argsort(-inner.sum(axis=1), kind="stable")
    rated_rows = _visvalingam_sorted(z[order], x, valid[order], use_distance, progress)
    out = np.empty_like(rated_rows)
    out[order] = rated_rows
    return out


def _visvalingam_sorted(z, x, valid, use_distance, progress):
    n_prof, n = z.shape
    out = np.where(valid, 0.0, np.nan)
    left = np.zeros_like(valid)
    left[:, 1:] = valid[:, :-1]
    right = np.zeros_like(valid)
    right[:, :-1] = valid[:, 1:]
    interior = valid & left & right
    block = _block_size(n)
    n_blocks = -(-n // block)
    width = n_blocks * block
    size = n_prof * width
    zf = np.zeros((n_prof, width))
    zf[:, :n] = np.where(valid, z, 0.0)
    zf = zf.ravel()
    xf = np.zeros(width)
    xf[:n] = x
    cand = np.zeros((n_prof, width), dtype=bool)
    cand[:, :n] = interior
    cand = cand.ravel()
    # Links within runs of valid points (ends link past the run: never followed).
    idx = np.arange(size)
    prev = idx - 1
    nxt = idx + 1
    col = idx % width
    area = np.zeros(size)
    key = np.full(size, np.inf)
    at = np.flatnonzero(cand)
    area[at] = _area(zf, xf, col, at - 1, at, at + 1)
    key[at] = _key(area[at], zf, xf, col, at - 1, at + 1, use_distance)
    last_sign = np.sign(area)
    # The bound is per run of valid points: a run starts where a valid point follows an invalid.
    starts = np.zeros((n_prof, width), dtype=bool)
    starts[:, :n] = valid & ~left
    run_of = np.cumsum(starts.ravel()) - 1
    bound = np.zeros(max(int(run_of[-1]) + 1, 1))
    remaining = np.bincount(idx[cand] // width, minlength=n_prof)
    block_keys = key.reshape(-1, block)
    block_arg = block_keys.argmin(axis=1)
    block_min = block_keys[np.arange(block_keys.shape[0]), block_arg]
    row_blocks = block_min.reshape(n_prof, n_blocks)
    first_block = np.arange(n_prof) * n_blocks
    steps = int(remaining.max()) if n_prof else 0
    neg_remaining = -remaining  # increasing: the profiles are sorted
    for step in range(steps):
        if progress is not None and step % 64 == 0 and progress(step / steps) is False:
            raise Cancelled()
        live = int(np.searchsorted(neg_remaining, -step, side="left"))
        blk = first_block[:live] + row_blocks[:live].argmin(axis=1)
        b = blk * block + block_arg[blk]
        least = block_min[blk]
        run = run_of[b]
        ar = area[b]
        sign = np.where(ar != 0, np.sign(ar), last_sign[b])
        magnitude = np.maximum(least, bound[run])
        # A zero key with a zero bound: rated 0 (sign 0 when it never had an area).
        rated = np.where(magnitude > 0, sign * magnitude, 0.0)
        bound[run] = np.abs(rated)
        out.ravel()[_original(b, width, n)] = rated
        key[b] = np.inf
        a, c = prev[b], nxt[b]
        nxt[a] = c
        prev[c] = a
        nb = np.concatenate((a, c))
        nb_owner = np.concatenate((blk, blk))
        candidate = np.isfinite(key[nb])  # ends and eliminated points are not candidates
        nb, nb_owner = nb[candidate], nb_owner[candidate]
        new_area = _area(zf, xf, col, prev[nb], nb, nxt[nb])
        area[nb] = new_area
        last_sign[nb] = np.where(new_area != 0, np.sign(new_area), last_sign[nb])
        key[nb] = _key(new_area, zf, xf, col, prev[nb], nxt[nb], use_distance)
        nb_block = nb // block
        # b's block and the neighbours' other blocks
        touched = np.concatenate((blk, nb_block[nb_block != nb_owner]))
        rows = block_keys[touched]
        block_arg[touched] = rows.argmin(axis=1)
        block_min[touched] = rows[np.arange(touched.size), block_arg[touched]]
    return out


def _original(flat, width, n):
    """Flat index in the (P, width) padded layout -> flat index in (P, n)."""
    return (flat // width) * n + flat % width


def _area(zf, xf, col, a, b, c):
    """Effective area of b between a and c, positive above the chord (x from the positions)."""
    za = zf[a]
    xa = xf[col[a]]
    return 0.5 * ((zf[b] - za) * (xf[col[c]] - xa) - (zf[c] - za) * (xf[col[b]] - xa))


def _key(area, zf, xf, col, a, c, use_distance):
    if not use_distance:
        return np.abs(area)
    chord = np.hypot(xf[col[c]] - xf[col[a]], zf[c] - zf[a])
    return 2.0 * np.abs(area) / chord


def _douglas_peucker(z, x, valid, progress):
    n_prof, n = z.shape
    out = np.where(valid, 0.0, np.nan)
    if n < 3 or n_prof == 0:
        return out
    zf = np.where(valid, z, 0.0).ravel()
    col = np.tile(np.arange(n), n_prof)
    flat_out = out.ravel()
    left = np.zeros_like(valid)
    left[:, 1:] = valid[:, :-1]
    right = np.zeros_like(valid)
    right[:, :-1] = valid[:, 1:]
    starts = (valid & ~left).ravel()
    stops = (valid & ~right).ravel()
    interior = (valid & left & right).ravel()
    size = zf.size
    cells = np.arange(size)
    pts = np.flatnonzero(interior)
    lo = np.maximum.accumulate(np.where(starts, cells, 0))[pts]
    hi = np.minimum.accumulate(np.where(stops, cells, size)[::-1])[::-1][pts]
    parent = np.full(pts.size, np.inf)
    total = max(pts.size, 1)
    while pts.size:
        if progress is not None and progress(1.0 - pts.size / total) is False:
            raise Cancelled()
        area = _area(zf, x, col, lo, pts, hi)
        mag = np.abs(area)
        first = np.flatnonzero(np.concatenate(([True], lo[1:] != lo[:-1])))
        sec_max = np.maximum.reduceat(mag, first)
        counts = np.diff(np.append(first, pts.size))
        sec_of = np.repeat(np.arange(first.size), counts)
        pos = np.where(mag == sec_max[sec_of], np.arange(pts.size), pts.size)
        split_pos = np.minimum.reduceat(pos, first)
        split = pts[split_pos]
        straight = sec_max == 0
        s_lo, s_hi, s_area = lo[split_pos], hi[split_pos], area[split_pos]
        with np.errstate(invalid="ignore", divide="ignore"):
            offset = _key(s_area, zf, x, col, s_lo, s_hi, True)
        s_mag = np.minimum(offset, parent[split_pos])
        flat_out[split] = np.where(straight, 0.0, np.sign(s_area) * s_mag)
        my_split = split[sec_of]
        alive = (pts != my_split) & ~straight[sec_of]
        before = pts < my_split
        lo = np.where(before, lo, my_split)
        hi = np.where(before, my_split, hi)
        parent = s_mag[sec_of]
        pts, lo, hi, parent = pts[alive], lo[alive], hi[alive], parent[alive]
    return out
