"""From core cells to p-strokes (SPEC section 4), for one stroke type in one view.

Works on view grids ([d, k]: profile from the front, cell from the viewer's left).  Strings of
consecutive core cells are extended to the left and right, the extended strings that overlap or
touch are merged, and each p-stroke becomes a polyline along its profile through the midpoints
before its first and after its last cell.  All vectorised over the whole grid.
"""
import numpy as np

NONE, MINIMAL, FULL = 0, 1, 2
EXTENSIONS = (NONE, MINIMAL, FULL)


def _shift(a, step, fill):
    """a shifted along k: out[:, k] = a[:, k - step], ``fill`` where that is off the grid."""
    out = np.full_like(a, fill)
    if step > 0:
        out[:, step:] = a[:, :-step]
    else:
        out[:, :step] = a[:, -step:]
    return out


def _reach(start, stopper, barrier, extension, direction):
    """Where the extension of strings starting (flat index ``start``) ends, in one direction.

    direction -1 is to the viewer's left, +1 to the right.  ``full`` runs over cells of the
    type's sign up to and including the first stopper (rating zero or of the opposite sign),
    never into a barrier (nodata) and never past the profile's end.
    """
    n_prof, n = stopper.shape
    k = start % n
    if extension == NONE:
        return start
    if extension == MINIMAL:
        nxt = start + direction
        inside = (k + direction >= 0) & (k + direction < n)
        ok = inside.copy()
        ok[inside] = ~barrier.ravel()[nxt[inside]]
        return np.where(ok, nxt, start)
    if extension != FULL:
        raise ValueError(f"unknown extension rule {extension!r}")
    mark = (stopper | barrier).ravel()
    size = mark.size
    idx = np.arange(size)
    row_start = (start // n) * n
    if direction < 0:
        last_mark = np.maximum.accumulate(np.where(mark, idx, -1))
        j = np.where(start > 0, last_mark[np.maximum(start - 1, 0)], -1)
        found = j >= row_start
        jj = np.where(found, j, 0)
        return np.where(found, np.where(barrier.ravel()[jj], jj + 1, jj), row_start)
    next_mark = np.minimum.accumulate(np.where(mark, idx, size)[::-1])[::-1]
    row_end = row_start + n - 1
    j = np.where(start < size - 1, next_mark[np.minimum(start + 1, size - 1)], size)
    found = j <= row_end
    jj = np.where(found, j, 0)
    return np.where(found, np.where(barrier.ravel()[jj], jj - 1, jj), row_end)


def find_strokes(rating, sign, core, extend_left, extend_right):
    """The p-strokes of one type.

    rating: view grid of the ratings the type uses (NaN at nodata); sign: +1 or -1; core: its
    core-cell mask.  Returns a dict of equal-length arrays: ``profile``, ``first_cell``,
    ``last_cell`` (inclusive, from the viewer's left), ``n_cells``, ``n_core`` and
    ``max_rating`` (signed rating of largest magnitude among the stroke's core cells).
    """
    n_prof, n = rating.shape
    valid = np.isfinite(rating)
    core = core & valid
    with np.errstate(invalid="ignore"):
        stopper = valid & (sign * rating <= 0)
    barrier = ~valid
    flat_core = core.ravel()
    starts = np.flatnonzero(core & ~_shift(core, 1, False))
    ends = np.flatnonzero(core & ~_shift(core, -1, False))
    lo = _reach(starts, stopper, barrier, extend_left, -1)
    hi = _reach(ends, stopper, barrier, extend_right, +1)

    # Merge the extended strings that overlap or touch: mark their cells, take the runs.
    cover = np.zeros(n_prof * (n + 1), dtype=np.int64)
    row = lo // n
    np.add.at(cover, lo + row, 1)
    np.add.at(cover, hi + row + 1, -1)
    covered = np.cumsum(cover).reshape(n_prof, n + 1)[:, :n] > 0
    first = np.flatnonzero(covered & ~_shift(covered, 1, False))
    last = np.flatnonzero(covered & ~_shift(covered, -1, False))

    core_count = np.concatenate(([0], np.cumsum(flat_core)))
    n_core = core_count[last + 1] - core_count[first]
    magnitude = np.where(flat_core, np.abs(np.nan_to_num(rating.ravel())), 0.0)
    if first.size:
        bounds = np.empty(2 * first.size, dtype=np.int64)
        bounds[0::2] = first
        bounds[1::2] = last + 1
        max_mag = np.maximum.reduceat(np.append(magnitude, 0.0), bounds)[0::2]
    else:
        max_mag = np.zeros(0)
    return {
        "profile": first // n,
        "first_cell": first % n,
        "last_cell": last % n,
        "n_cells": last - first + 1,
        "n_core": n_core,
        "max_rating": sign * max_mag,
    }


def stroke_vertices(z_view, profile, first, last):
    """Vertices (u, z) of one p-stroke along its profile.

    u is in cell units from the viewer's left (cell k's centre at k + 0.5).  The stroke runs
    from the midpoint between cells first-1 and first to the midpoint between last and last+1,
    or from the end cell itself where the profile ends (grid edge or nodata); a midpoint's
    elevation is the mean of its two cells.
    """
    line = z_view[profile]
    n = line.size
    u = np.arange(first, last + 1) + 0.5
    z = line[first:last + 1]
    if first > 0 and np.isfinite(line[first - 1]):
        u = np.concatenate(([float(first)], u))
        z = np.concatenate(([0.5 * (line[first - 1] + line[first])], z))
    if last < n - 1 and np.isfinite(line[last + 1]):
        u = np.concatenate((u, [last + 1.0]))
        z = np.concatenate((z, [0.5 * (line[last] + line[last + 1])]))
    return u, z


def stroke_vertices_many(z_view, profile, first, last):
    """``stroke_vertices`` for many strokes at once: (u, z, offsets), stroke i's vertices
    being u[offsets[i]:offsets[i + 1]] (and z likewise)."""
    profile = np.asarray(profile, dtype=np.int64)
    first = np.asarray(first, dtype=np.int64)
    last = np.asarray(last, dtype=np.int64)
    n = z_view.shape[1]
    inside_left = first > 0
    inside_right = last < n - 1
    has_left = inside_left.copy()
    has_left[inside_left] = np.isfinite(z_view[profile[inside_left], first[inside_left] - 1])
    has_right = inside_right.copy()
    has_right[inside_right] = np.isfinite(z_view[profile[inside_right], last[inside_right] + 1])
    counts = (last - first + 1) + has_left + has_right
    offsets = np.concatenate(([0], np.cumsum(counts)))
    owner = np.repeat(np.arange(first.size), counts)
    j = np.arange(owner.size) - offsets[owner]
    cell = first[owner] + j - has_left[owner]
    u = cell + 0.5
    rows = profile[owner]
    z = z_view[rows, np.clip(cell, 0, n - 1)]
    left_mid = offsets[:-1][has_left]
    u[left_mid] = first[has_left]
    z[left_mid] = 0.5 * (z_view[profile[has_left], first[has_left] - 1]
                         + z_view[profile[has_left], first[has_left]])
    right_mid = offsets[1:][has_right] - 1
    u[right_mid] = last[has_right] + 1.0
    z[right_mid] = 0.5 * (z_view[profile[has_right], last[has_right]]
                          + z_view[profile[has_right], last[has_right] + 1])
    return u, z, offsets
