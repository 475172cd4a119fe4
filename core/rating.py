"""Rating every cell of every profile (SPEC section 1).

A profile is a run of valid cells along one row (or column) of the DEM.  Each interior cell gets
a signed rating; end cells get 0 and invalid cells NaN.

Visvalingam (effective area or perpendicular distance): repeatedly eliminate the point of least
metric (lowest index first on ties) and give it ``sign(A) * max(metric, bound)``, where the
bound is the magnitude of the previous rating and never falls: a point whose area is 0 when it
goes rates 0 only while the bound is 0, and a late zero (an area that became 0 after neighbours
went) is rated with the bound and the sign of its latest non-zero area, so that filtering at any
tolerance keeps exactly what Visvalingam simplification keeps.
Douglas-Peucker: split each section at its point of largest offset and give that point
``sign(A) * min(offset, magnitude of the enclosing section's split point)``.

Both are vectorised across profiles, never looping over cells in Python:

* Visvalingam advances all profiles of a chunk in lockstep, one elimination per profile and
  step.  The least metric of each profile is found through a two-level minimum (blocks of about
  sqrt(n) cells), so a step costs O(sqrt(n)) per profile instead of O(n).  Points whose area is
  exactly zero at the start are removed at once: removing a collinear point never makes another
  point's area zero or non-zero, so the sequential algorithm removes exactly those first,
  while the bound is 0 (they rate 0).
* Douglas-Peucker splits every open section of every profile at once, one tree level per pass.

The kernel keeps each candidate's latest non-zero area (only its sign is used): a recomputed
area of exactly 0 leaves the old one in place, and the zero key puts the point next in line.

Areas are computed on cell indices and raw elevations and scaled afterwards (area metric), so
ties stay exact on integer DEMs.
"""
import contextlib
import os
import threading
from concurrent.futures import ThreadPoolExecutor, wait

import numpy as np

from . import forking
from .errors import Cancelled

AREA, DISTANCE, DOUGLAS_PEUCKER = 0, 1, 2
METRICS = (AREA, DISTANCE, DOUGLAS_PEUCKER)

# Cells handled in one chunk of profiles: bounds the working memory (measured: about 80 bytes
# a cell for the NumPy kernel, 22 for numba, the output included) and, for the compiled
# kernel, the time between two progress reports.
DEFAULT_CHUNK_CELLS = 2_000_000
NUMBA_CHUNK_CELLS = 1_000_000
KERNELS = ("numpy", "numba")
# Largest elevation (times the z factor) and spacing rated: beyond, areas and distances could
# overflow to the infinity (or NaN) the kernels reserve for "not a candidate".
LARGEST_RATABLE = 1e100
KERNEL_VARIABLE = "TERRAIN_SKETCH_KERNEL"
THREADS_VARIABLE = "TERRAIN_SKETCH_THREADS"
# The NumPy kernel splits a chunk between threads only when each gets at least this many
# profiles.  Two threads hand the GIL to each other at each of the 40 or so NumPy calls of a
# step, so a thread must have enough profiles for each call to be worth it: a chunk of 256
# profiles of 2000 cells took 2.1 times as long on two threads as on one, 1000 of 1000 cells
# 1.2 times, 2000 of 1000 cells 0.73-0.88 times (docs/performance.md, "Threads").
MIN_PROFILES_PER_THREAD = 1000
# Where it can (Linux), the NumPy kernel runs each share of a chunk but one in a forked
# process instead (core/forking.py): no GIL is shared, so two shares of 1000 x 1000 ran 1.9
# times as fast as one.  A fork costs 2 ms in a bare Python process, 7 ms in one with QGIS
# loaded; two shares gained nothing at 45,000 cells, 1.13x at 80,000, 1.58x at 500,000
# (docs/performance.md, "The NumPy kernel on two cores"): a share takes at least this many
# profiles and cells.
MIN_PROFILES_PER_PROCESS = 64
MIN_CELLS_PER_PROCESS = 100_000
THREAD_NAME = "terrain-sketch-rating"


def available_cores():
    """Cores this process may run on (its CPU affinity), at least 1."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


def numba_available():
    try:
        from . import rating_numba  # noqa: F401
    except Exception:  # noqa: BLE001 -- numba missing or broken: the NumPy kernel serves
        return False
    return True


def choose_kernel(kernel=None):
    """The kernel to run: ``kernel``, else $TERRAIN_SKETCH_KERNEL, else auto (numba if
    importable, otherwise numpy)."""
    kernel = (kernel or os.environ.get(KERNEL_VARIABLE) or "auto").strip().lower()
    if kernel == "auto":
        return "numba" if numba_available() else "numpy"
    if kernel not in KERNELS:
        raise ValueError(f"{KERNEL_VARIABLE} must be numpy, numba or auto, not {kernel!r}")
    if kernel == "numba" and not numba_available():
        raise ValueError("the numba kernel was asked for but numba cannot be imported")
    return kernel


def rate_profiles(z, valid=None, metric=AREA, spacing=1.0, z_factor=1.0, progress=None,
                  chunk_cells=None, kernel=None, threads=None, pool=None):
    """Rate every cell of each row of ``z`` (shape (P, n)).

    valid: bool mask of the same shape (None: all finite cells); invalid cells split a row
    into separate profiles.  spacing: metres between neighbouring cells, a scalar or one value
    per row.  Returns float64 ratings of the same shape, NaN where invalid, 0 at profile ends.
    progress(fraction) is called now and then; returning False raises errors.Cancelled.
    kernel: "numpy", "numba" or None (see choose_kernel); both give identical ratings.
    threads: how many threads rate profiles at once (None: available_cores()); the ratings
    are the same bit for bit whatever the number.  pool: a thread_pool(threads)'s pool, for
    calls in a row (None: threads started for this call alone).
    """
    z, valid, spacing = _prepare(z, valid, spacing, metric, z_factor)
    kernel, threads = choose_kernel(kernel), _threads(threads)
    if kernel == "numba":
        out = np.empty(z.shape)
        _numba_in_chunks(_numba_row_tasks(z, valid, spacing, metric, float(z_factor), out,
                                          chunk_cells), progress, threads, pool)
        return out
    out = np.full(z.shape, np.nan)
    _rate_in_chunks([(z, valid, spacing, out)], metric, float(z_factor), progress, chunk_cells,
                    threads, pool)
    return out


def rate_columns(z, valid=None, metric=AREA, spacing=1.0, z_factor=1.0, progress=None,
                 chunk_cells=None, kernel=None, threads=None, pool=None):
    """Rate every cell of each column of ``z`` (shape (n, P)), profiles running from the first
    row to the last, ``spacing`` (one value) apart: rate_profiles(z.T, ...).T, without
    transposed copies of the grid in the compiled kernel.  Returns a C-contiguous array of
    z's shape."""
    spacing = _column_spacing(spacing)
    kernel = choose_kernel(kernel)
    if kernel != "numba":
        return np.ascontiguousarray(rate_profiles(
            np.asarray(z).T, None if valid is None else np.asarray(valid).T, metric, spacing,
            z_factor, progress, chunk_cells, kernel, threads, pool).T)
    z, valid, spacing = _prepare_columns(z, valid, spacing, metric, z_factor)
    out = np.empty(z.shape)
    _numba_in_chunks(_numba_column_tasks(z, valid, spacing, metric, float(z_factor), out,
                                         chunk_cells), progress, _threads(threads), pool)
    return out


def _column_spacing(spacing):
    """The one spacing of columns as a float64 array of no dimension, or ValueError."""
    spacing = np.asarray(spacing, dtype=np.float64)
    if spacing.ndim != 0:
        raise ValueError("the spacing of columns must be a single value")
    return spacing


def _prepare_columns(z, valid, spacing, metric, z_factor):
    """_prepare for rating the columns of z: (z, valid, their one spacing as a float)."""
    spacing = _column_spacing(spacing)
    z, valid, _ = _prepare(z, valid, 1.0, metric, z_factor)
    _check_spacing(spacing)
    return z, valid, float(spacing)


@contextlib.contextmanager
def thread_pool(threads):
    """Rating threads for several calls in a row: ``with thread_pool(n) as pool:``, then
    ``pool=pool`` (and threads=n) in each rate_profiles and rate_columns call, so that the
    threads start once, not once a call (rate_strips makes one for all its strips;
    docs/performance.md).  The pool is None for one thread: calls with threads=1 rate on the
    caller's thread."""
    threads = _threads(threads)
    if threads <= 1:
        yield None
        return
    pool = ThreadPoolExecutor(threads, thread_name_prefix=THREAD_NAME)
    try:
        yield pool
    finally:
        pool.shutdown(wait=True)  # each call has waited for its own pieces


@contextlib.contextmanager
def _pool_for(pool, threads):
    """``pool`` (a thread_pool's) as it is, else a thread_pool of ``threads`` (more than one)
    for one call."""
    if pool is not None:
        yield pool
        return
    with thread_pool(threads) as own:
        yield own


def rate_strips(strips, cells, metric=AREA, z_factor=1.0, progress=None, kernel=None,
                threads=None, pool=None):
    """Rate strips of a DEM one after another, as rate_profiles and rate_columns would.

    strips: an iterable of (axis, z, valid, spacing, rated): the rows of z (axis 0; spacing
    a scalar or one value per row) or its columns (axis 1; one spacing); rated(ratings) is
    called in this thread with each strip's ratings (z's shape), in order, once they are
    final.  cells: the cells of all strips, for the progress (fractions of all of them).
    With the compiled kernel on more than one thread, the next strip is taken from
    ``strips`` and its profiles handed to the threads before this strip's last ones end, so
    that no thread waits while this one reads, checks or hands out strips; the ratings are
    the same bit for bit.  So a strip's arrays must stay as they are until its rated() is
    called: the next strip is taken before that.  Otherwise each strip is rated when taken.
    pool: as rate_profiles (None: one pool for all the strips).
    """
    kernel, threads = choose_kernel(kernel), _threads(threads)
    if kernel == "numba" and threads > 1:
        parts = (_numba_strip(axis, z, valid, spacing, metric, float(z_factor), rated)
                 for axis, z, valid, spacing, rated in strips)
        _numba_in_chunks(parts, progress, threads, pool, total=cells)
        return
    total, done = max(1, cells), 0
    with _pool_for(pool, threads) as pool:  # one pool for all the strips
        for axis, z, valid, spacing, rated in strips:
            size = np.size(z)

            def strip_progress(fraction, done=done, size=size):
                return progress is None or progress((done + fraction * size) / total)

            rate = rate_columns if axis else rate_profiles
            rated(rate(z, valid, metric, spacing, z_factor, strip_progress, kernel=kernel,
                       threads=threads, pool=pool))
            done += size
    if progress is not None and progress(1.0) is False:
        raise Cancelled()


def _numba_strip(axis, z, valid, spacing, metric, z_factor, rated):
    """One part (see _numba_in_chunks) rating the rows (axis 0) or columns (axis 1) of a
    strip with the compiled kernel; its finished() calls rated(ratings)."""
    if axis:
        z, valid, spacing = _prepare_columns(z, valid, spacing, metric, z_factor)
        make = _numba_column_tasks
    else:
        z, valid, spacing = _prepare(z, valid, spacing, metric, z_factor)
        make = _numba_row_tasks
    out = np.empty(z.shape)
    parts = make(z, valid, spacing, metric, z_factor, out, None, max(1, z.shape[axis]))
    pieces = [piece for _, part_pieces, _ in parts for piece in part_pieces]
    return out.size, pieces, lambda: rated(out)


def rate_dem(dem, valid=None, metric=AREA, row_spacing=1.0, col_spacing=1.0, z_factor=1.0,
             progress=None, chunk_cells=None, kernel=None, threads=None, rated=None,
             part_profiles=None):
    """Row and column ratings of a DEM (rows west to east, columns north to south).

    row_spacing: scalar or one value per row (geographic DEMs); col_spacing: scalar.
    Returns (row_rating, col_rating), each float64 of the DEM's shape, NaN where invalid.
    rated(axis, first, ratings), if given, is called with each part of the ratings as soon as
    it is final, so that a caller can write it while the rest is rated: axis 0, the ratings
    of rows first, first + 1, ... (row_rating[first:...]); axis 1, of columns first, ...
    (col_rating[:, first:...]).  The compiled kernel rates part_profiles rows (then columns)
    at a time, a number or (rows, columns) (None: about chunk_cells cells); the NumPy kernel
    rates all at once, in lockstep, and gives two parts, the rows and the columns.
    """
    dem, valid, row_spacing = _prepare(dem, valid, row_spacing, metric, z_factor)
    col_spacing = np.asarray(col_spacing, dtype=np.float64)
    if col_spacing.ndim != 0:
        raise ValueError("col_spacing must be a single value")
    _check_spacing(col_spacing)
    kernel, threads = choose_kernel(kernel), _threads(threads)
    if kernel == "numba":
        # Rows, then columns, each a chunk of profiles at a time on every thread; the
        # columns are read and written in place.
        row_rating, col_rating = np.empty(dem.shape), np.empty(dem.shape)
        # One C-ordered copy of a strided DEM (a view), shared by the rows and the columns.
        dem, valid = np.ascontiguousarray(dem), np.ascontiguousarray(valid)
        part_rows, part_columns = np.broadcast_to(
            np.array(part_profiles if part_profiles is not None else 0, dtype=int), (2,))
        tasks = _numba_row_tasks(dem, valid, row_spacing, metric, float(z_factor), row_rating,
                                 chunk_cells, int(part_rows) or None, rated)
        tasks += _numba_column_tasks(dem, valid, float(col_spacing), metric, float(z_factor),
                                     col_rating, chunk_cells, int(part_columns) or None, rated)
        _numba_in_chunks(tasks, progress, threads)
        return row_rating, col_rating
    row_rating = np.full(dem.shape, np.nan)
    col_rating_t = np.full(dem.shape[::-1], np.nan)
    jobs = [(dem, valid, row_spacing, row_rating),
            (dem.T, valid.T, np.full(dem.shape[1], float(col_spacing)), col_rating_t)]
    _rate_in_chunks(jobs, metric, float(z_factor), progress, chunk_cells, threads)
    # In C order, as the compiled kernel gives it (callers scan and write it row by row).
    col_rating = np.ascontiguousarray(col_rating_t.T)
    del col_rating_t
    if rated is not None:
        rated(0, 0, row_rating)
        rated(1, 0, col_rating)
    return row_rating, col_rating


def threads_that_run(threads):
    """How many threads asking for ``threads`` gives, with either kernel (each runs its own
    threads): no more than the cores this process may use."""
    return max(1, min(int(threads), available_cores()))


def _threads(threads):
    if threads is None:
        return available_cores()
    threads = int(threads)
    if threads < 1:
        raise ValueError(f"threads must be at least 1, not {threads}")
    return threads


def grid_and_mask(z, valid=None, what="array"):
    """(z as float64, the valid mask: ``valid`` and finite), both 2-D of one shape, or
    ValueError (``what`` names z in the message)."""
    z = np.asarray(z, dtype=np.float64)
    if z.ndim != 2:
        raise ValueError(f"expected a 2-D {what}, got {z.ndim} dimensions")
    finite = np.isfinite(z)
    valid = finite if valid is None else (np.asarray(valid, dtype=bool) & finite)
    if valid.shape != z.shape:
        raise ValueError(f"valid mask of shape {valid.shape} does not match {z.shape}")
    return z, valid


def _prepare(z, valid, spacing, metric, z_factor):
    if metric not in METRICS:
        raise ValueError(f"unknown metric {metric!r}; use 0 (area), 1 (distance) or 2 "
                         "(Douglas-Peucker)")
    z, valid = grid_and_mask(z, valid)
    spacing = np.broadcast_to(np.asarray(spacing, dtype=np.float64), (z.shape[0],))
    _check_spacing(spacing)
    if not (np.isfinite(z_factor) and z_factor > 0):
        raise ValueError(f"z factor must be a positive number, got {z_factor!r}")
    extreme = max(np.max(z, where=valid, initial=0.0), -np.min(z, where=valid, initial=0.0))
    if extreme * max(z_factor, 1.0) > LARGEST_RATABLE:
        # Areas and distances of such values overflow to infinity, which the kernels
        # reserve for "not a candidate".
        raise ValueError(f"elevations beyond {LARGEST_RATABLE:g} cannot be rated; "
                         "is an undeclared nodata value in the DEM?")
    return z, valid, spacing


def _check_spacing(spacing):
    if not np.all(np.isfinite(spacing) & (spacing > 0)):
        raise ValueError("spacing must be positive and finite")
    if np.any(spacing > LARGEST_RATABLE):
        # Chords and distances of such spacings overflow (see LARGEST_RATABLE).
        raise ValueError(f"spacing beyond {LARGEST_RATABLE:g} m cannot be rated")


def _rate_in_chunks(jobs, metric, z_factor, progress, chunk_cells, threads=1, pool=None):
    """Rate the rows of each job (z, valid, spacing, out), a chunk of rows at a time, with
    the NumPy kernel.

    Rows of all jobs (a DEM's rows and its columns) share chunks, padded with invalid cells
    to the longest, so the lockstep kernel takes max(n) steps instead of n_rows + n_cols.
    """
    if chunk_cells is None:
        chunk_cells = DEFAULT_CHUNK_CELLS
    jobs = [job for job in jobs if job[0].size]
    if not jobs:
        return
    width = max(job[0].shape[1] for job in jobs)
    # (job, first row, last row + 1) pieces, grouped into chunks of at most chunk_cells.
    per_chunk = max(1, chunk_cells // width)
    chunks, current, used = [], [], 0
    for j, job in enumerate(jobs):
        start, n_rows = 0, job[0].shape[0]
        while start < n_rows:
            take = min(n_rows - start, per_chunk - used)
            current.append((j, start, start + take))
            used += take
            start += take
            if used == per_chunk:
                chunks.append(current)
                current, used = [], 0
    if current:
        chunks.append(current)
    total = sum(job[0].size for job in jobs)
    done = 0
    for pieces in chunks:
        n_rows = sum(stop - start for _, start, stop in pieces)
        size = sum((stop - start) * jobs[j][0].shape[1] for j, start, stop in pieces)

        def report(fraction, done=done, size=size):
            if progress is not None and progress((done + fraction * size) / total) is False:
                raise Cancelled()

        report(0.0)
        j, start, stop = pieces[0]
        z, valid, spacing, _ = jobs[j]
        if len(pieces) == 1 and z.shape[1] == width and z.flags.c_contiguous \
                and valid.flags.c_contiguous:
            # One job's rows as they are: no padded copy needed.
            zc, vc = z[start:stop], valid[start:stop]
            sc = np.ascontiguousarray(spacing[start:stop])
        else:
            zc = np.zeros((n_rows, width))
            vc = np.zeros((n_rows, width), dtype=bool)
            sc = np.empty(n_rows)
            row = 0
            for j, start, stop in pieces:
                z, valid, spacing, _ = jobs[j]
                n = z.shape[1]
                zc[row:row + stop - start, :n] = z[start:stop]
                vc[row:row + stop - start, :n] = valid[start:stop]
                sc[row:row + stop - start] = spacing[start:stop]
                row += stop - start
        rated = _numpy_rows(zc, vc, sc, z_factor, metric, report, threads, pool)
        row = 0
        for j, start, stop in pieces:
            out = jobs[j][3]
            out[start:stop] = rated[row:row + stop - start, :out.shape[1]]
            row += stop - start
        done += size
    if progress is not None and progress(1.0) is False:
        raise Cancelled()


def _numba_row_tasks(z, valid, spacing, metric, z_factor, out, chunk_cells,
                     part_profiles=None, rated=None):
    """The parts of rating the rows of z into out with the compiled kernel (see
    _numba_in_chunks): part_profiles rows a part (None: about chunk_cells cells); once a part
    is rated, rated(0, its first row, its ratings) is called."""
    from .rating_numba import rate_rows_into

    z, valid = np.ascontiguousarray(z), np.ascontiguousarray(valid)
    spacing = np.ascontiguousarray(spacing)
    n_rows, n = z.shape

    def rate(start, stop):
        return lambda: rate_rows_into(z, valid, spacing, z_factor, metric, start, stop, out)

    return [_part(n, start, stop, rate, rated and (lambda a=start, b=stop: rated(0, a, out[a:b])))
            for start, stop in _chunks(n_rows, n, chunk_cells, part_profiles)]


def _numba_column_tasks(z, valid, spacing, metric, z_factor, out, chunk_cells,
                        part_profiles=None, rated=None):
    """The parts of rating the columns of z into out (as _numba_row_tasks; rated gets axis 1
    and out[:, first:...])."""
    from .rating_numba import rate_columns_into

    z, valid = np.ascontiguousarray(z), np.ascontiguousarray(valid)
    n, n_cols = z.shape

    def rate(start, stop):
        return lambda: rate_columns_into(z, valid, spacing, z_factor, metric, start, stop, out)

    return [_part(n, start, stop, rate,
                  rated and (lambda a=start, b=stop: rated(1, a, out[:, a:b])))
            for start, stop in _chunks(n_cols, n, chunk_cells, part_profiles)]


# Profiles of n cells handed to a thread at a time: about this many cells, a multiple of 8
# profiles (so that threads rating neighbouring columns share no cache line of the output).
# Small pieces keep every thread busy to the end of a part, whatever else runs beside.
PIECE_CELLS = 32_768


def _part(n, start, stop, rate, finished):
    """(cells, pieces, finished) of profiles start..stop-1 of n cells: rate(a, b) gives the
    callable rating profiles a..b-1."""
    per_piece = max(8, PIECE_CELLS // max(n, 1) // 8 * 8)
    pieces = [rate(a, min(stop, a + per_piece)) for a in range(start, stop, per_piece)]
    return (stop - start) * n, pieces, finished


def _chunks(n_profiles, n, chunk_cells, part_profiles):
    """(first, stop) of chunks of ``part_profiles`` profiles of n cells (None: about
    chunk_cells cells a chunk)."""
    if not n:
        return []
    per_chunk = part_profiles or max(1, (chunk_cells or NUMBA_CHUNK_CELLS) // n)
    return [(start, min(n_profiles, start + per_chunk))
            for start in range(0, n_profiles, per_chunk)]


def _numba_in_chunks(parts, progress, threads, pool=None, total=None):
    """Rate ``parts`` ((cells, pieces, finished) each) with the compiled kernel on
    ``threads`` threads.

    The pieces of the parts are queued in order and each thread takes the next as it gets
    free, so a thread slowed by other work (the output's writer) leaves the rest to the
    others instead of holding up the end of a part.  parts: a list (total None), whose
    pieces are all queued at once (so that the threads rate on while this thread waits for
    the writer), or, ``total`` given (their cells), any iterable of parts, taken one ahead:
    the next part is taken, and its pieces queued, while the part before is rated, so that
    the threads go on rating while this thread makes it (rate_strips: reads and checks a
    strip).  finished() (if not None) is called, and progress reported, in this thread as
    each part is rated, in order.  The kernel releases the GIL; each profile is rated on its
    own, so the ratings are the same bit for bit on any number of threads.  A cancel
    (progress returning False) or an error (of the kernel, of finished() or of ``parts``)
    drops the pieces not yet begun and waits for the others.  pool: a thread_pool's (None:
    one for this call)."""
    listed = total is None
    if listed:
        parts = list(parts)
        total = sum(cells for cells, _, _ in parts)
        alone = threads <= 1 or sum(len(pieces) for _, pieces, _ in parts) <= 1
    else:
        alone = threads <= 1
    total = max(1, total)
    done = 0

    def report(fraction):
        if progress is not None and progress(fraction) is False:
            raise Cancelled()

    if alone:
        for cells, pieces, finished in parts:
            report(done / total)
            for piece in pieces:
                piece()
            if finished is not None:
                finished()
            done += cells
        report(1.0)
        return
    source = iter(parts)
    with _pool_for(pool, threads) as pool:
        queued = []  # (part, its futures): begun, not yet finished

        def queue_next():
            part = next(source, None)
            if part is None:
                return False
            futures = []
            queued.append((part, futures))  # first, so that a failed submit is waited for
            futures.extend(pool.submit(piece) for piece in part[1])
            return True

        try:
            while queue_next() and listed:
                pass
            while queued:
                queue_next()  # behind this part's pieces, before they end
                part, futures = queued[0]
                cells, finished = part[0], part[2]
                del part  # an iterable's: its pieces hold the strip's arrays, let them go
                for k, future in enumerate(futures):
                    future.result()
                    report((done + cells * (k + 1) / len(futures)) / total)
                del queued[0], futures
                if finished is not None:
                    finished()
                del finished
                done += cells
        except BaseException:
            every = [future for _, futures in queued for future in futures]
            for future in every:
                future.cancel()
            wait(every)  # the pieces begun write into the caller's arrays: let them end
            raise
    report(1.0)


def _numpy_rows(z, valid, spacing, z_factor, metric, report, threads, pool=None):
    """The NumPy kernel on the rows of one chunk, split into ``threads`` shares run at once.

    Where it can (forking.available(): Linux), each share but the first runs in a forked
    process, since threads hand the GIL to each other at each NumPy call; elsewhere in
    threads, NumPy releasing the GIL inside its loops.  Profiles do not depend on each other,
    so the ratings are those of one share, bit for bit.  report(fraction) is called from this
    thread only; when it raises (a cancel) the children are killed, the threads stop at their
    next step.  pool: a thread_pool's (None: one for this call)."""
    def rate(rows, progress):
        if metric == DOUGLAS_PEUCKER:
            return _douglas_peucker(z[rows], valid[rows], spacing[rows], z_factor, progress)
        return _visvalingam(z[rows], valid[rows], spacing[rows], z_factor, metric == DISTANCE,
                            progress)

    n_rows = z.shape[0]
    forked = forking.available()
    if forked:
        parts = min(threads, n_rows // MIN_PROFILES_PER_PROCESS, z.size // MIN_CELLS_PER_PROCESS)
    else:
        parts = min(threads, n_rows // MIN_PROFILES_PER_THREAD)
    if parts <= 1:
        return rate(slice(None), report)
    bounds = np.linspace(0, n_rows, parts + 1).round().astype(int)
    if forked:
        shares = [((stop - start, z.shape[1]),
                   lambda progress, rows=slice(start, stop): rate(rows, progress))
                  for start, stop in zip(bounds[:-1], bounds[1:])]
        return np.concatenate(forking.run(shares, report))
    fractions = [0.0] * parts
    stop = threading.Event()

    def work(i):
        def progress(fraction):
            fractions[i] = fraction
            if stop.is_set():
                raise Cancelled()
        return rate(slice(bounds[i], bounds[i + 1]), progress)

    with _pool_for(pool, parts) as pool:
        futures = [pool.submit(work, i) for i in range(parts)]
        try:
            pending = futures
            while pending:
                _, pending = wait(futures, timeout=0.05)
                report(sum(fractions) / parts)
        except BaseException:
            stop.set()
            wait(futures)
            raise
        return np.concatenate([future.result() for future in futures])


def _signed_area(z, a, b, c):
    """Effective area of b between a and c (flat indices), positive above the chord.

    Flat indices within one row differ by the cell offset, so they serve as x directly."""
    za, zb, zc = z.take(a), z.take(b), z.take(c)
    # In place, with the cell offsets as floats (exact): the same operations as
    # 0.5 * ((zb - za) * (c - a) - (zc - za) * (b - a)), without temporaries.
    zb -= za
    zb *= np.subtract(c, a, dtype=np.float64)
    zc -= za
    zc *= np.subtract(b, a, dtype=np.float64)
    zb -= zc
    zb *= 0.5
    return zb


def _distance(area, z, a, c, dx, z_factor):
    """Perpendicular distance in metres of a point with raw area ``area`` from chord a-c.

    Distances that are equal in exact arithmetic must tie (lowest index first), not be
    ordered by rounding.  They are when the chords point the same way (or are mirrored, as
    on both flanks of a ridge): dividing the chord by g = gcd(cells, rise) for integer
    rises, and twice the area by the same g (it divides it exactly), makes the square root
    the same float for all such chords.
    """
    cells = c - a
    rise = z[c] - z[a]
    g = np.ones_like(cells)
    integral = (rise == np.rint(rise)) & (np.abs(rise) < 2.0 ** 52)
    g[integral] = np.gcd(cells[integral], rise[integral].astype(np.int64))
    along = dx * (cells / g)
    up = z_factor * (rise / g)
    return (np.abs(2.0 * area) / g * dx * z_factor) / np.sqrt(along * along + up * up)


def _runs(valid):
    """Flat masks of the interior, first and last cells of the runs of valid cells."""
    left = np.zeros_like(valid)
    left[:, 1:] = valid[:, :-1]
    right = np.zeros_like(valid)
    right[:, :-1] = valid[:, 1:]
    return (valid & left & right).ravel(), (valid & ~left).ravel(), (valid & ~right).ravel()


def _block_size(n):
    """Cells per block of the two-level minimum, a power of two near sqrt(n / BLOCK_RATIO):
    an elimination scans one profile's block minima and refreshes a block or three, and a
    block's refresh (a row gather and an argmin) costs more per cell than the scan."""
    block = 4
    while block * block * BLOCK_RATIO < n:
        block *= 2
    return block


BLOCK_RATIO = 2


def _visvalingam(z, valid, spacing, z_factor, use_distance, report):
    n_prof, n = z.shape
    zc = np.where(valid, z, 0.0)
    # First areas by slicing: for a cell and its two neighbours _signed_area is exactly this.
    area0 = np.zeros((n_prof, n))
    inner = np.zeros((n_prof, n), dtype=bool)
    if n >= 3:
        inner[:, 1:-1] = valid[:, 1:-1] & valid[:, :-2] & valid[:, 2:]
        area0[:, 1:-1] = 0.5 * ((zc[:, 1:-1] - zc[:, :-2]) * 2 - (zc[:, 2:] - zc[:, :-2]))
    cand0 = inner & (area0 != 0)
    # Ends and points of zero area keep +0 (no -0.0, as in the numba kernel).
    area0[~cand0] = 0.0
    # Each step eliminates one point of every live profile.  Ordering the profiles by their
    # number of candidates (interior points of non-zero area) makes the live ones a prefix,
    # so per-step work on them is slicing rather than gathering.
    remaining = cand0.sum(axis=1)
    order = np.argsort(-remaining, kind="stable")
    remaining = remaining[order]
    row_spacing = spacing
    spacing = spacing[order]

    block = _block_size(n)
    n_blocks = -(-n // block)
    width = n_blocks * block

    def padded(a, fill):  # rows in order, padded to whole blocks with never-candidates
        p = np.full((n_prof, width), fill, dtype=a.dtype)
        p[:, :n] = a[order]
        return p

    zf = padded(zc, 0.0).ravel()
    vp = padded(valid, False)
    # The signed area of each candidate; the rating of each eliminated point replaces it.
    area = padded(area0, 0.0).ravel()
    cand = padded(cand0, False)
    dropped = padded(inner, False) & ~cand  # interior points of zero area: rated 0 at once
    del zc, area0, cand0, inner
    size = zf.size
    starts = vp.copy()
    starts[:, 1:] &= ~vp[:, :-1]
    # With at most one run of valid cells per profile (no nodata inside), the monotone bound
    # is per profile and needs no lookup.
    split = bool(n_prof) and int(starts.sum(axis=1).max()) > 1
    run_of = np.cumsum(starts.ravel()) - 1 if split else None
    running = np.zeros(int(run_of[-1]) + 1 if split else n_prof)
    del starts

    # Link the surviving points (ends and non-zero interior points) past the removed zeros:
    # links[i] = (previous, next), together so that one gather fetches both.
    keep = (vp & ~dropped).ravel()
    idx = np.arange(size)
    links = np.empty((size, 2), dtype=np.intp)
    prev, nxt = links[:, 0], links[:, 1]
    prev[0] = -1
    np.maximum.accumulate(np.where(keep, idx, -1)[:-1], out=prev[1:])
    nxt[-1] = size
    nxt[:-1] = np.minimum.accumulate(np.where(keep, idx, size)[:0:-1])[::-1]
    del keep, idx
    # Only candidates next to a removed zero have other neighbours than the adjacent cells.
    beside = np.zeros_like(dropped)
    beside[:, 1:] = dropped[:, :-1]
    beside[:, :-1] |= dropped[:, 1:]
    fix = np.flatnonzero(cand & beside)
    del beside, dropped
    area[fix] = _signed_area(zf, prev[fix], fix, nxt[fix])
    cand = cand.ravel()

    key = np.full(size, np.inf)  # infinite for all but the live candidates
    if use_distance:
        at = np.flatnonzero(cand)
        key[at] = _distance(area[at], zf, prev[at], nxt[at], spacing[at // width], z_factor)
        del at
    else:
        np.abs(area, out=key, where=cand)
    del cand
    # Two-level minimum: each block keeps its least key and the cell holding it (the lowest
    # on ties).  A step costs some 40 NumPy calls on arrays of one or two values a live
    # profile; its time follows the size of those arrays (values gathered and scattered all
    # over the chunk's arrays), not the number of calls (docs/performance.md).
    block_keys = key.reshape(-1, block)
    block_min = block_keys.min(axis=1)
    block_at = np.arange(0, size, block) + block_keys.argmin(axis=1)
    row_block_min = block_min.reshape(n_prof, n_blocks)

    steps = int(remaining[0]) if n_prof else 0
    live_at = np.searchsorted(-remaining, -np.arange(steps), side="left").tolist()
    first_block = np.arange(n_prof) * n_blocks
    for step in range(steps):
        if step % 64 == 0:
            report(step / max(steps, 1))
        live = live_at[step]
        row_block = first_block[:live] + row_block_min[:live].argmin(axis=1)
        b = block_at[row_block]
        # Monotone rule, per run of valid cells: the magnitude is the least key or the
        # bound, whichever is larger; the sign is the latest non-zero area's.
        if split:
            run = run_of[b]
            bound = np.maximum(block_min[row_block], running[run])
            running[run] = bound
        else:
            bound = running[:live]
            np.maximum(block_min[row_block], bound, out=bound)
        area[b] = np.copysign(bound, area[b])
        key[b] = np.inf
        neighbours = links.take(b, axis=0)
        a, c = neighbours[:, 0], neighbours[:, 1]
        nxt[a] = c
        prev[c] = a
        # Recompute the two neighbours that are candidates (ends and eliminated points have
        # infinite keys); nb interleaves them, a then c for each profile.
        nb = neighbours.ravel()
        neighbour = key[nb] != np.inf
        nb = nb[neighbour]
        nb_links = links.take(nb, axis=0)
        nb_prev, nb_next = nb_links[:, 0], nb_links[:, 1]
        new_area = _signed_area(zf, nb_prev, nb, nb_next)
        if use_distance:
            key[nb] = _distance(new_area, zf, nb_prev, nb_next, spacing[nb // width], z_factor)
        else:
            key[nb] = np.abs(new_area)
        # area[] serves only for its sign: a late zero keeps its latest non-zero area, whose
        # sign its rating takes (SPEC section 1; its key, 0, puts it next in line).
        late = new_area == 0
        if late.any():
            new_area[late] = area[nb[late]]
        area[nb] = new_area
        # Refresh b's block and the other blocks the neighbours lie in (a and c never share
        # one, b lies between them; profiles never share blocks, so no block comes twice).
        nb_block = nb // block
        other = nb_block != np.repeat(row_block, 2)[neighbour]
        blocks = np.concatenate((row_block, nb_block[other]))
        at = blocks * block + block_keys.take(blocks, axis=0).argmin(axis=1)
        block_at[blocks] = at
        block_min[blocks] = key.take(at)

    area[~vp.ravel()] = np.nan
    # Back to the callers' order: a row gather with the inverse permutation.
    inverse = np.empty_like(order)
    inverse[order] = np.arange(n_prof)
    ratings = area.reshape(n_prof, width).take(inverse, axis=0)[:, :n]
    if not use_distance:
        ratings *= row_spacing[:, None] * z_factor
    return ratings


def _douglas_peucker(z, valid, spacing, z_factor, report):
    n_prof, n = z.shape
    zf = z.ravel()
    vflat = valid.ravel()
    interior, starts, stops = _runs(valid)
    out = np.where(vflat, 0.0, np.nan)
    size = zf.size
    cells = np.arange(size)
    # Each interior point belongs to the open section (lo, hi) it lies in; sections are
    # contiguous, so sorted points form one group per section.
    pts = np.flatnonzero(interior)
    lo = np.maximum.accumulate(np.where(starts, cells, 0))[pts]
    hi = np.minimum.accumulate(np.where(stops, cells, size)[::-1])[::-1][pts]
    parent = np.full(pts.size, np.inf)
    dx_cell = np.repeat(spacing, n)
    total = max(pts.size, 1)
    while pts.size:
        report(1.0 - pts.size / total)
        area = _signed_area(zf, lo, pts, hi)
        mag = np.abs(area)
        first = np.flatnonzero(np.concatenate(([True], lo[1:] != lo[:-1])))
        sec_max = np.maximum.reduceat(mag, first)
        counts = np.diff(np.append(first, pts.size))
        sec_of = np.repeat(np.arange(first.size), counts)
        is_max = mag == sec_max[sec_of]
        pos = np.where(is_max, np.arange(pts.size), pts.size)
        split_pos = np.minimum.reduceat(pos, first)
        split = pts[split_pos]
        # A section whose largest offset is zero is straight: its points all stay at 0.
        straight = sec_max == 0
        s_lo, s_hi, s_area = lo[split_pos], hi[split_pos], area[split_pos]
        offset = _distance(s_area, zf, s_lo, s_hi, dx_cell[split], z_factor)
        s_mag = np.minimum(offset, parent[split_pos])
        out[split] = np.where(straight, 0.0, np.sign(s_area) * s_mag)
        # Points go to the left or right half of their section's split.
        my_split = split[sec_of]
        alive = (pts != my_split) & ~straight[sec_of]
        left = pts < my_split
        lo = np.where(left, lo, my_split)
        hi = np.where(left, my_split, hi)
        parent = s_mag[sec_of]
        pts, lo, hi, parent = pts[alive], lo[alive], hi[alive], parent[alive]
    return out.reshape(n_prof, n)
