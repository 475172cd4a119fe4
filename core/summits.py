"""Summits of a DEM and their topographic prominence (for labelling a sketch).

A *summit* is a cell, or a flat connected region of cells of one elevation, higher than all
its neighbours (8-connected; nodata cells and the DEM's edge are no neighbours).  A flat summit
is represented by one cell: the first of its cells in row-major order (the north-westernmost
row first).  Its *prominence* is its elevation minus the highest *col* on any path to higher
ground within the DEM (the path's lowest cell, the highest such over all paths).  A summit with
no higher ground reachable (the DEM's highest, or the highest of a region cut off by nodata)
has as prominence its height above the lowest valid cell: of the whole DEM for the highest
summit, of its own region for the highest of another region.

Exact, by union-find over the valid cells in order of decreasing elevation (row-major order
on equal elevations): a cell with no processed neighbour starts a component whose peak it is;
a cell joining components is their col: every component but the one with the highest peak
(equal peaks: the one processed first) ends there, and its peak's prominence is its elevation
minus this cell's.  The first cell of a flat summit starts its component, the others join it
(a cell that starts a component on a flat that later meets higher ground or an earlier cell of
the same flat ends with prominence 0, and is no summit).  Compiled with numba when it is
importable, the same code in plain Python otherwise.
"""
from dataclasses import dataclass

import numpy as np

ROW_STEP = np.array([-1, -1, -1, 0, 0, 1, 1, 1], dtype=np.int64)  # the 8 neighbours
COL_STEP = np.array([-1, 0, 1, -1, 1, -1, 0, 1], dtype=np.int64)


def _find(parent, i):
    root = i
    while parent[root] != root:
        root = parent[root]
    while parent[i] != root:  # path compression
        following = parent[i]
        parent[i] = root
        i = following
    return root


def _make_kernel(find):
    def kernel(z, order, n_rows, n_cols, prominence):
        """Fill prominence[cell] for every peak (NaN stays elsewhere); z: flat elevations,
        order: the valid cells, highest first (row-major on ties)."""
        n = z.size
        parent = np.full(n, -1, np.int64)
        peak = np.full(n, -1, np.int64)  # per root: its peak cell
        lowest = np.zeros(n)  # per root: its lowest elevation
        position = np.full(n, -1, np.int64)  # of each cell in order
        for p in range(order.size):
            position[order[p]] = p
        for p in range(order.size):
            cell = order[p]
            parent[cell] = cell
            peak[cell] = cell
            lowest[cell] = z[cell]
            r = cell // n_cols
            c = cell - r * n_cols
            for k in range(8):
                nr = r + ROW_STEP[k]
                nc = c + COL_STEP[k]
                if nr < 0 or nr >= n_rows or nc < 0 or nc >= n_cols:
                    continue
                other = nr * n_cols + nc
                if parent[other] < 0:  # not processed yet, or nodata
                    continue
                ra = find(parent, cell)
                rb = find(parent, other)
                if ra == rb:
                    continue
                pa = peak[ra]
                pb = peak[rb]
                if z[pa] > z[pb] or (z[pa] == z[pb] and position[pa] < position[pb]):
                    winner, loser = ra, rb
                else:
                    winner, loser = rb, ra
                lost = peak[loser]
                prominence[lost] = z[lost] - z[cell]  # this cell is its highest col
                parent[loser] = winner
                if lowest[loser] < lowest[winner]:
                    lowest[winner] = lowest[loser]
        # Peaks of components that never met higher ground: above their lowest cell ...
        for p in range(order.size):
            cell = order[p]
            if parent[cell] == cell:
                prominence[peak[cell]] = z[peak[cell]] - lowest[cell]
        # ... and the highest summit above the DEM's lowest valid cell.
        if order.size:
            prominence[order[0]] = z[order[0]] - z[order[order.size - 1]]
        return prominence
    return kernel


_python_kernel = _make_kernel(_find)
try:
    import numba

    _compiled_kernel = numba.njit(cache=True)(_make_kernel(numba.njit(cache=True)(_find)))
except ImportError:  # numba is optional
    _compiled_kernel = None


@dataclass
class Summits:
    """Summits ranked by prominence (1 = most prominent; ties: higher first, then row-major)."""
    row: np.ndarray
    col: np.ndarray
    elevation: np.ndarray  # metres, times the z factor
    prominence: np.ndarray  # metres
    rank: np.ndarray


def prominences(z, valid=None, compiled=None):
    """Prominence of every summit cell (NaN elsewhere and at nodata), [row, col], in z's units.

    compiled: True for the numba kernel, False for plain Python, None: numba if importable."""
    z = np.asarray(z, dtype=np.float64)
    if z.ndim != 2:
        raise ValueError(f"expected a 2-D DEM, got {z.ndim} dimensions")
    valid = np.isfinite(z) if valid is None else (np.asarray(valid, bool) & np.isfinite(z))
    flat = np.where(valid, z, 0.0).ravel()
    cells = np.flatnonzero(valid.ravel())
    order = cells[np.argsort(-flat[cells], kind="stable")]
    prominence = np.full(flat.size, np.nan)
    use_compiled = (_compiled_kernel is not None) if compiled is None else compiled
    if use_compiled:
        if _compiled_kernel is None:
            raise ValueError("the compiled summits kernel needs numba")
        _compiled_kernel(flat, order.astype(np.int64), z.shape[0], z.shape[1], prominence)
    else:
        _python_kernel(flat, order.astype(np.int64), z.shape[0], z.shape[1], prominence)
    prominence[prominence <= 0] = np.nan  # starts of flats that met higher ground: no summits
    return prominence.reshape(z.shape)


def summits(z, valid=None, min_prominence=0.0, z_factor=1.0, compiled=None):
    """The DEM's summits with prominence >= min_prominence (metres), ranked.

    z: raw elevations (times z_factor they are metres); prominence is computed on the raw
    values (exact ties on integer DEMs) and scaled."""
    z = np.asarray(z, dtype=np.float64)
    z_factor = float(z_factor)
    if not z_factor > 0:
        raise ValueError("z_factor must be greater than 0")
    prominence = prominences(z, valid, compiled) * z_factor
    keep = np.isfinite(prominence) & (prominence >= float(min_prominence))
    rows, cols = np.nonzero(keep)
    elevation = z[rows, cols] * z_factor
    prom = prominence[rows, cols]
    index = rows * z.shape[1] + cols
    order = np.lexsort((index, -elevation, -prom))
    rows, cols, elevation, prom = rows[order], cols[order], elevation[order], prom[order]
    return Summits(rows, cols, elevation, prom, np.arange(1, rows.size + 1))
