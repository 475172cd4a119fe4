"""Compiled sampling of the panorama (numba): the same values as ``panorama``'s NumPy code bit
for bit (the same arithmetic in the same order), rings in parallel threads.  Imported only when
numba is importable."""
import math

import numba
import numpy as np

_SNAP = 1e-9


@numba.njit(cache=True, inline="always")
def _snapped(p):
    centre = math.floor(p) + 0.5
    return centre if abs(p - centre) < _SNAP else p


@numba.njit(cache=True, inline="always")
def _corner(x, n):
    x = min(max(x, 0.0), n - 1.0)
    i0 = min(math.floor(x), max(n - 2, 0))
    return int(i0), int(min(i0 + 1, n - 1)), x - i0


@numba.njit(cache=True, inline="always")
def _bilinear(z, good, col, row):
    n_rows, n_cols = z.shape
    col = _snapped(col)
    row = _snapped(row)
    if not (col >= -_SNAP and col <= n_cols + _SNAP and row >= -_SNAP and row <= n_rows + _SNAP):
        return np.nan
    c0, c1, wx = _corner(col - 0.5, n_cols)
    r0, r1, wy = _corner(row - 0.5, n_rows)
    total = 0.0
    ok = True
    for rr, wr in ((r0, 1.0 - wy), (r1, wy)):
        for cc, wc in ((c0, 1.0 - wx), (c1, wx)):
            w = wr * wc
            if good[rr, cc]:
                total += w * z[rr, cc]
            else:
                total += w * 0.0
                if w > 0:
                    ok = False
    return total if ok else np.nan


@numba.njit(cache=True, parallel=True)
def sample_rings(z, good, node_col, node_row, index, weight, out_z, first):
    """Rings first .. first + len(out_z) - 1: the elevations."""
    n_out, n_rays = out_z.shape
    width = index.shape[1]
    for k in numba.prange(n_out):
        i = first + k
        for j in range(n_rays):
            col = 0.0
            row = 0.0
            for m in range(width):
                col += weight[i, m] * node_col[index[i, m], j]
            for m in range(width):
                row += weight[i, m] * node_row[index[i, m], j]
            out_z[k, j] = _bilinear(z, good, col, row)
