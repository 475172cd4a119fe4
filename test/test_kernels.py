"""The compiled (numba) and the NumPy rating kernels give bit-identical ratings."""
import numpy as np
import pytest

from terrain_sketch.core import forking, rating

numba = pytest.importorskip("numba", reason="the numba kernel needs numba (python3-numba)")


def assert_bits_equal(a, b):
    """Bit for bit: also the sign of zeros and the NaNs, which assert_array_equal lets pass."""
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(a.view(np.int64), b.view(np.int64))


def both(z, **kw):
    return (rating.rate_profiles(z, kernel="numpy", **kw),
            rating.rate_profiles(z, kernel="numba", **kw))


KINDS = ["integers", "floats", "holes"]


@pytest.mark.parametrize("metric", rating.METRICS)
@pytest.mark.parametrize("kind", KINDS)
def test_random_profiles_identical(metric, kind):
    # A constant seed per case, so that a failure repeats (hash() of a str changes from
    # process to process).
    rng = np.random.default_rng(1000 + 10 * metric + KINDS.index(kind))
    for _ in range(40):
        z = rng.integers(0, 8, (rng.integers(1, 6), rng.integers(1, 60))).astype(float)
        if kind != "integers":
            z = z + rng.random(z.shape)
        if kind == "holes":
            z[rng.random(z.shape) < 0.2] = np.nan
        spacing = rng.uniform(0.5, 40.0, z.shape[0])
        a, b = both(z, metric=metric, spacing=spacing, z_factor=float(rng.uniform(0.2, 3)))
        assert_bits_equal(a, b)


@pytest.mark.parametrize("metric", rating.METRICS)
def test_real_dems_identical(shared_data, metric):
    gdal = pytest.importorskip("osgeo.gdal")
    for name, z_factor in (("bigtujunga_crop600.tif", 1.0), ("sanfranciscos.dem", 0.3048)):
        ds = gdal.Open(str(shared_data / "real" / name))
        band = ds.GetRasterBand(1)
        z = band.ReadAsArray(0, 0, 300, 300).astype(float)
        if band.GetNoDataValue() is not None:
            z[z == band.GetNoDataValue()] = np.nan
        spacing = np.linspace(29.0, 31.0, z.shape[0])  # per-row spacing, as geographic DEMs
        a = rating.rate_dem(z, metric=metric, row_spacing=spacing, col_spacing=30.0,
                            z_factor=z_factor, kernel="numpy")
        b = rating.rate_dem(z, metric=metric, row_spacing=spacing, col_spacing=30.0,
                            z_factor=z_factor, kernel="numba")
        for x, y in zip(a, b):
            assert_bits_equal(x, y)


def test_kernel_chosen_by_environment(monkeypatch):
    monkeypatch.setenv(rating.KERNEL_VARIABLE, "numpy")
    assert rating.choose_kernel() == "numpy"
    monkeypatch.setenv(rating.KERNEL_VARIABLE, "numba")
    assert rating.choose_kernel() == "numba"
    monkeypatch.setenv(rating.KERNEL_VARIABLE, "auto")
    assert rating.choose_kernel() == "numba"
    monkeypatch.delenv(rating.KERNEL_VARIABLE)
    assert rating.choose_kernel() == "numba"
    assert rating.choose_kernel("numpy") == "numpy"  # an explicit choice wins
    monkeypatch.setenv(rating.KERNEL_VARIABLE, "cuda")
    with pytest.raises(ValueError, match="numpy, numba or auto"):
        rating.choose_kernel()


def test_numba_missing_falls_back_to_numpy(monkeypatch):
    monkeypatch.setattr(rating, "numba_available", lambda: False)
    monkeypatch.delenv(rating.KERNEL_VARIABLE, raising=False)
    assert rating.choose_kernel() == "numpy"
    with pytest.raises(ValueError, match="numba"):
        rating.choose_kernel("numba")


@pytest.mark.parametrize("kernel", ["numpy", "numba"])
def test_cancel_stops_each_kernel(kernel):
    z = np.random.default_rng(0).random((400, 400))
    calls = []

    def progress(fraction):
        calls.append(fraction)
        return len(calls) < 3

    with pytest.raises(rating.Cancelled):
        rating.rate_dem(z, progress=progress, kernel=kernel, chunk_cells=20_000)
    assert len(calls) == 3


@pytest.mark.parametrize("holes", [False, True])
def test_long_profiles_with_plateaus_identical(holes):
    """Profiles long enough for many blocks in both kernels' two-level minima, from integer
    random walks: many ties, flats and exact zeros that appear late in the elimination."""
    rng = np.random.default_rng(7 + holes)
    z = np.cumsum(rng.integers(-1, 2, (6, 5000)), axis=1).astype(float)
    if holes:
        z[rng.random(z.shape) < 0.01] = np.nan
    for metric in (rating.AREA, rating.DISTANCE):
        a, b = both(z, metric=metric, spacing=30.0)
        assert_bits_equal(a, b)


@pytest.mark.parametrize("kernel", ["numpy", "numba"])
def test_long_profile_matches_the_reference(kernel):
    import reference
    rng = np.random.default_rng(11)
    z = np.cumsum(rng.integers(-2, 3, 700), axis=0).astype(float)
    z[[100, 101, 350]] = np.nan
    for metric in (rating.AREA, rating.DISTANCE):
        ours = rating.rate_profiles(z[None, :], metric=metric, spacing=2.0, kernel=kernel)[0]
        want = np.array(reference.rate_profile(z, metric, spacing=2.0))
        if metric == rating.AREA:  # exact; distances round differently in the reference
            np.testing.assert_array_equal(ours, want)
        else:
            np.testing.assert_allclose(ours, want, rtol=1e-12, atol=0)


def test_zeros_are_rated_plus_zero_by_both_kernels():
    """-0.0 elevations and areas that round to -0.0 (subnormals) give +0 ratings in both
    kernels, as NumPy's sign gives (numba's own np.sign keeps -0.0)."""
    for z in ([[0.0, -0.0, 0.0]], [[0.0, 0.0, 5e-324]], [[0.0, -0.0, -0.0, -0.0, -1.0, 0.0]]):
        for metric in rating.METRICS:
            a, b = both(np.array(z), metric=metric)
            assert_bits_equal(a, b)
            assert not np.signbit(a[a == 0]).any()


@pytest.mark.parametrize("kernel", ["numpy", "numba"])
@pytest.mark.parametrize("metric", rating.METRICS)
def test_threads_give_the_same_bits(kernel, metric, monkeypatch):
    """Rows, columns and chunks rated on several threads: each profile is rated on its own,
    so the ratings are the same bit for bit whatever the number of threads (the NumPy kernel
    splits a chunk between threads from MIN_PROFILES_PER_THREAD profiles each, made small
    here so that chunks of 115 profiles are split too; forked shares: test_forking.py)."""
    monkeypatch.setenv(forking.VARIABLE, "0")  # threads, not forked processes
    monkeypatch.setattr(rating, "MIN_PROFILES_PER_THREAD", 16)
    rng = np.random.default_rng(2000 + metric)
    z = np.cumsum(rng.integers(-2, 3, (260, 210)), axis=1).astype(float)
    z[rng.random(z.shape) < 0.02] = np.nan
    spacing = rng.uniform(20.0, 35.0, z.shape[0])
    one = rating.rate_dem(z, metric=metric, row_spacing=spacing, col_spacing=30.0,
                          kernel=kernel, threads=1)
    for threads, chunk_cells in ((2, None), (3, None), (3, 30_000)):
        many = rating.rate_dem(z, metric=metric, row_spacing=spacing, col_spacing=30.0,
                               kernel=kernel, threads=threads, chunk_cells=chunk_cells)
        for a, b in zip(one, many):
            assert_bits_equal(a, b)


def test_numpy_threads_are_used_and_cancelled(monkeypatch):
    """The NumPy kernel runs a chunk on several threads when each gets at least
    MIN_PROFILES_PER_THREAD profiles (fewer, on the caller's thread: two threads would be
    slower), and a cancel from the progress callback (called in the caller's thread only)
    stops them all (where forking is off: test_forking.py has the forked shares)."""
    import threading

    monkeypatch.setenv(forking.VARIABLE, "0")
    seen = set()
    real = rating._visvalingam

    def spying(*args, **kwargs):
        seen.add(threading.get_ident())
        return real(*args, **kwargs)

    monkeypatch.setattr(rating, "_visvalingam", spying)
    z = np.random.default_rng(4).random((400, 300))  # one chunk of 700 profiles
    assert 700 < 2 * rating.MIN_PROFILES_PER_THREAD
    rating.rate_dem(z, kernel="numpy", threads=2)
    assert seen == {threading.get_ident()}
    seen.clear()
    monkeypatch.setattr(rating, "MIN_PROFILES_PER_THREAD", 64)
    callers = set()

    def progress(fraction):
        callers.add(threading.get_ident())
        return True

    rating.rate_dem(z, progress=progress, kernel="numpy", threads=2)
    assert len(seen) == 2 and threading.get_ident() not in seen
    assert callers == {threading.get_ident()}
    before = threading.active_count()
    calls = []

    def cancel(fraction):
        calls.append(fraction)
        return len(calls) < 3

    with pytest.raises(rating.Cancelled):
        rating.rate_dem(z, progress=cancel, kernel="numpy", threads=2)
    assert threading.active_count() == before  # the workers have ended


def test_threads_that_run_are_capped():
    cores = rating.available_cores()
    assert rating.threads_that_run(1) == 1
    assert rating.threads_that_run(10 * cores) == cores
    with pytest.raises(ValueError, match="at least 1"):
        rating.rate_dem(np.zeros((3, 3)), threads=0)


@pytest.mark.parametrize("kernel", ["numpy", "numba"])
@pytest.mark.parametrize("metric", rating.METRICS)
def test_rate_columns_is_rate_profiles_of_the_transpose(kernel, metric):
    """Columns rated in place (the compiled kernel gathers them COLUMN_GROUP at a time, here
    37 columns: groups that do not divide them) give rate_profiles(z.T).T bit for bit."""
    rng = np.random.default_rng(3000 + metric)
    z = np.cumsum(rng.integers(-2, 3, (90, 37)), axis=0).astype(float)
    z[rng.random(z.shape) < 0.03] = np.nan
    want = rating.rate_profiles(z.T, metric=metric, spacing=25.0, z_factor=0.7,
                                kernel="numpy").T
    got = rating.rate_columns(z, metric=metric, spacing=25.0, z_factor=0.7, kernel=kernel)
    assert got.shape == z.shape and got.flags.c_contiguous
    assert_bits_equal(got, want)
    with pytest.raises(ValueError, match="single value"):
        rating.rate_columns(z, spacing=np.full(37, 25.0), kernel=kernel)


@pytest.mark.parametrize("kernel", ["numpy", "numba"])
def test_rated_parts_cover_the_ratings_once_and_are_final(kernel):
    """rate_dem's rated(axis, first, ratings) hands over every row and every column exactly
    once, each part already equal to what rate_dem returns (so a caller may write it at
    once), rows before columns; the compiled kernel in parts of part_profiles profiles."""
    rng = np.random.default_rng(41)
    z = np.cumsum(rng.integers(-3, 4, (70, 45)), axis=1).astype(float)
    z[5, 7:20] = np.nan
    parts = []
    rows, cols = rating.rate_dem(z, row_spacing=10.0, col_spacing=12.0, kernel=kernel,
                                 threads=2, part_profiles=16,
                                 rated=lambda axis, first, r: parts.append((axis, first,
                                                                            r.copy())))
    assert [p[0] for p in parts] == sorted(p[0] for p in parts)  # rows first
    seen = {0: np.zeros(70, int), 1: np.zeros(45, int)}
    for axis, first, ratings in parts:
        if axis == 0:
            assert ratings.shape[1] == 45
            assert_bits_equal(ratings, rows[first:first + len(ratings)])
            seen[0][first:first + len(ratings)] += 1
        else:
            assert ratings.shape[0] == 70
            assert_bits_equal(ratings, cols[:, first:first + ratings.shape[1]])
            seen[1][first:first + ratings.shape[1]] += 1
    assert (seen[0] == 1).all() and (seen[1] == 1).all()
    if kernel == "numba":
        assert [len(p[2]) if p[0] == 0 else p[2].shape[1] for p in parts] == \
            [16, 16, 16, 16, 6, 16, 16, 13]
    want = rating.rate_dem(z, row_spacing=10.0, col_spacing=12.0, kernel="numpy", threads=1)
    assert_bits_equal(rows, want[0])
    assert_bits_equal(cols, want[1])


def test_numba_pieces_run_on_several_threads_and_a_cancel_stops_them(monkeypatch):
    """The compiled kernel's pieces really go to several threads (not this one), and a
    cancel drops the pieces not begun: fewer are rated than there are."""
    import threading
    import time

    from terrain_sketch.core import rating_numba

    seen, count = set(), []
    real = rating_numba.rate_rows_into

    def spying(*args):  # and slow enough that a cancel comes while most are queued
        seen.add(threading.get_ident())
        count.append(1)
        time.sleep(0.005)
        return real(*args)

    monkeypatch.setattr(rating_numba, "rate_rows_into", spying)
    monkeypatch.setattr(rating, "PIECE_CELLS", 2_000)  # 8 rows a piece (a multiple of 8)
    z = np.random.default_rng(5).random((400, 200))
    rating.rate_profiles(z, kernel="numba", threads=2)
    assert len(count) == 50 and len(seen) == 2 and threading.get_ident() not in seen
    count.clear()
    calls = []

    def cancel(fraction):
        calls.append(fraction)
        return len(calls) < 3

    with pytest.raises(rating.Cancelled):
        rating.rate_profiles(z, kernel="numba", threads=2, progress=cancel)
    assert len(count) < 25
    done = len(count)
    time.sleep(0.1)
    assert len(count) == done  # the pieces begun have ended: nothing runs on


@pytest.mark.parametrize("kernel", ["numpy", "numba"])
def test_a_thread_pool_serves_calls_in_a_row(kernel, monkeypatch):
    """thread_pool(n) starts its threads once for many calls (a DEM rated in strips), gives
    the ratings of one thread bit for bit, stays usable after a cancelled call (whose pieces
    begun have ended by then), and ends its threads on exit; for one thread it is None."""
    import threading
    import time

    from terrain_sketch.core import rating_numba

    if rating.available_cores() < 2:
        pytest.skip("one core: the rating runs on the caller's thread")
    monkeypatch.setenv(forking.VARIABLE, "0")  # the NumPy kernel's threads, not its forks
    monkeypatch.setattr(rating, "MIN_PROFILES_PER_THREAD", 16)  # split these small strips
    monkeypatch.setattr(rating, "PIECE_CELLS", 8 * 120)
    started, running = [], []
    real_start = threading.Thread.start

    def recording_start(thread):
        started.append(thread.name)
        return real_start(thread)

    def slowed(real, seconds):  # so that a cancel comes while pieces run or wait
        def slow(*args):
            running.append(1)
            try:
                time.sleep(seconds)
                return real(*args)
            finally:
                running.pop()
        return slow

    monkeypatch.setattr(threading.Thread, "start", recording_start)
    monkeypatch.setattr(rating_numba, "rate_rows_into",
                        slowed(rating_numba.rate_rows_into, 0.002))
    monkeypatch.setattr(rating, "_visvalingam", slowed(rating._visvalingam, 0.1))
    rng = np.random.default_rng(77)
    strips = [np.cumsum(rng.integers(-3, 4, (64, 120)), axis=1).astype(float) for _ in range(3)]
    alone = [rating.rate_profiles(z, kernel=kernel, threads=1) for z in strips]
    alone_columns = rating.rate_columns(strips[0], spacing=30.0, kernel=kernel, threads=1)
    with rating.thread_pool(1) as pool:
        assert pool is None
    assert started == []
    before = threading.active_count()
    with rating.thread_pool(2) as pool:
        for z, want in zip(strips, alone):
            assert_bits_equal(rating.rate_profiles(z, kernel=kernel, threads=2, pool=pool),
                              want)
        assert_bits_equal(rating.rate_columns(strips[0], spacing=30.0, kernel=kernel,
                                              threads=2, pool=pool), alone_columns)
        calls = []
        with pytest.raises(rating.Cancelled):
            rating.rate_profiles(strips[1], kernel=kernel, threads=2, pool=pool,
                                 progress=lambda fraction: calls.append(fraction) or
                                 len(calls) < 2)
        assert running == []  # nothing of the cancelled call runs on
        assert_bits_equal(rating.rate_profiles(strips[2], kernel=kernel, threads=2, pool=pool),
                          alone[2])
    # One pool's threads (a second starts only when the first is busy), each started once.
    assert started and len(set(started)) == len(started)
    assert set(started) <= {f"{rating.THREAD_NAME}_0", f"{rating.THREAD_NAME}_1"}
    assert threading.active_count() == before


def strips_of(rng, count=5):
    """(axis, z, valid, spacing) strips: rows with a spacing per row, columns with one."""
    strips = []
    for k in range(count):
        z = np.cumsum(rng.integers(-3, 4, (24 + k, 90 - 7 * k)), axis=1).astype(float)
        z[rng.random(z.shape) < 0.03] = np.nan
        axis = k % 2
        spacing = 20.0 if axis else rng.uniform(10, 40, z.shape[0])
        strips.append((axis, z, np.isfinite(z), spacing))
    return strips


@pytest.mark.parametrize("kernel", ["numpy", "numba"])
@pytest.mark.parametrize("threads", [1, 2])
@pytest.mark.parametrize("metric", rating.METRICS)
def test_rate_strips_rates_each_strip_as_alone(kernel, threads, metric, monkeypatch):
    """rate_strips gives each strip, in order and once, what rate_profiles (rows) or
    rate_columns (columns) gives it alone, bit for bit, on one thread and on two (where the
    next strip is queued before this one ends), in the caller's thread, and progress that
    never goes back."""
    import threading

    monkeypatch.setattr(rating, "PIECE_CELLS", 8 * 90)  # pieces of 8 profiles: many a strip
    strips = strips_of(np.random.default_rng(31 + metric))
    want = [(rating.rate_columns if axis else rating.rate_profiles)(
        z, valid, metric, spacing, 1.5, kernel="numba", threads=1)
        for axis, z, valid, spacing in strips]
    got, fractions, where = [], [], set()

    def rated(ratings, k):
        where.add(threading.get_ident())
        got.append((k, ratings))

    given = [(axis, z, valid, spacing, lambda r, k=k: rated(r, k))
             for k, (axis, z, valid, spacing) in enumerate(strips)]
    rating.rate_strips(iter(given), sum(z.size for _, z, _, _ in strips), metric, 1.5,
                       progress=lambda f: fractions.append(f), kernel=kernel, threads=threads)
    assert [k for k, _ in got] == list(range(len(strips)))
    assert where == {threading.get_ident()}
    for (_, ratings), expected in zip(got, want):
        assert_bits_equal(ratings, expected)
    assert fractions == sorted(fractions) and fractions[-1] == 1.0


class GatedPieces:
    """The compiled kernel's row pieces, recorded by the strip they rate (the strips' z
    arrays, registered by index); the pieces of gated strips wait until the module's
    ``wait`` is called (rating's cancel and error path; at most 10 s), so that which pieces
    begin before a cancel does not depend on the machine's speed."""

    def __init__(self, monkeypatch):
        import threading

        from terrain_sketch.core import rating_numba

        self.strip_of, self.begun, self.gated = {}, [], set()
        self.gate = threading.Event()
        self.before_piece = None  # called with (strip, start, stop, rows) before each piece
        real, real_wait = rating_numba.rate_rows_into, rating.wait

        def piece(z, valid, spacing, z_factor, metric, start, stop, out):
            strip = self.strip_of[id(z)]
            self.begun.append(strip)
            if self.before_piece is not None:
                self.before_piece(strip, start, stop, z.shape[0])
            if strip in self.gated:
                self.gate.wait(timeout=10.0)  # (a bound, so that a broken rate_strips fails)
            return real(z, valid, spacing, z_factor, metric, start, stop, out)

        def opening_wait(futures, *args, **kwargs):
            self.gate.set()
            return real_wait(futures, *args, **kwargs)

        monkeypatch.setattr(rating_numba, "rate_rows_into", piece)
        monkeypatch.setattr(rating, "wait", opening_wait)
        monkeypatch.setattr(rating, "PIECE_CELLS", 8 * 100)  # 64 rows: 8 pieces a strip

    def strips(self, count, log, fail_at=None):
        """``count`` strips of 64 x 100 made as asked for (no other reference to them), each
        logged ("taken", k) when taken and ("rated", k) when handed on rated."""
        rng = np.random.default_rng(8)
        for k in range(count):
            if k == fail_at:
                raise OSError(f"strip {k} unreadable")
            z = rng.random((64, 100))
            self.strip_of[id(z)] = k
            log.append(("taken", k))
            yield 0, z, None, 1.0, lambda r, k=k: log.append(("rated", k))


def test_rate_strips_takes_the_next_strip_before_this_one_ends(monkeypatch):
    """On two threads with the compiled kernel, the next strip is taken (read, checked by the
    caller) before this one's last piece is rated: the caller's work between strips leaves
    no thread idle.  A strip's arrays are let go once it is rated, before the strip after
    next is taken."""
    import threading
    import weakref

    pieces = GatedPieces(monkeypatch)
    log, taken = [], {k: threading.Event() for k in range(6)}
    last_waited = {}

    def before_piece(strip, start, stop, rows):
        if stop == rows and strip + 1 in taken:  # a strip's last piece
            last_waited[strip] = taken[strip + 1].wait(timeout=2.0)

    pieces.before_piece = before_piece
    alive = []

    def strips():
        for item in pieces.strips(6, log):
            k = len(alive)
            taken[k].set()
            if k >= 2:  # strip k - 2, rated, is no longer held by anyone
                assert alive[k - 2]() is None
            alive.append(weakref.ref(item[1]))
            yield item

    rating.rate_strips(strips(), 6 * 6400, kernel="numba", threads=2)
    assert [k for what, k in log if what == "rated"] == list(range(6))
    # each strip's last piece found the next strip taken, not waiting for it in vain
    assert last_waited == {k: True for k in range(5)}


def test_rate_strips_cancel_drops_the_queued_strip(monkeypatch):
    """A cancel (progress returning False) drops the pieces not yet begun, of the strip
    rated and of the one queued behind it; no strip is handed on; those begun have ended
    when it comes out."""
    pieces = GatedPieces(monkeypatch)
    pieces.gated = {1}  # strip 0 runs free; strip 1's pieces wait for the cancel
    calls, log = [], []

    def progress(fraction):  # cancels at the second report: two of strip 0's pieces rated
        calls.append(fraction)
        return len(calls) < 2

    with pytest.raises(rating.Cancelled):
        rating.rate_strips(pieces.strips(6, log), 6 * 6400, progress=progress,
                           kernel="numba", threads=2)
    assert [k for what, k in log if what == "taken"] == [0, 1]
    assert [k for what, k in log if what == "rated"] == []
    # of strip 1's eight pieces, at most the two that two threads could begin ran
    assert pieces.begun.count(1) <= 2


@pytest.mark.parametrize("where", ["strips", "rated"])
def test_rate_strips_raises_the_callers_error_and_stops(where, monkeypatch):
    """An error of the caller's (its strips, say an unreadable strip, or its rated, say a
    full disk) comes out of rate_strips as it is, with the pieces of the strip queued behind
    dropped (at most the two begun by two threads ran)."""
    pieces = GatedPieces(monkeypatch)
    queued = 1 if where == "strips" else 2  # the strip queued when the error comes
    pieces.gated = {queued}
    log = []

    def rated_failing(strips):
        for axis, z, valid, spacing, rated in strips:
            k = pieces.strip_of[id(z)]
            yield axis, z, valid, spacing, (
                lambda r, rated=rated, k=k: (rated(r), k == 1 and 1 / 0))

    strips = pieces.strips(4, log, fail_at=2 if where == "strips" else None)
    if where == "rated":
        strips = rated_failing(strips)
    with pytest.raises(OSError if where == "strips" else ZeroDivisionError):
        rating.rate_strips(strips, 4 * 6400, kernel="numba", threads=2)
    assert [k for what, k in log if what == "rated"] == ([0] if where == "strips" else [0, 1])
    assert pieces.begun.count(queued) <= 2
    assert queued + 1 not in pieces.begun


def test_a_list_of_parts_is_queued_whole():
    """_numba_in_chunks queues every piece of a list of parts (a DEM of one strip) before the
    first part is finished, so that the threads rate on while the caller waits for the
    writer; an iterable (rate_strips) is taken one part ahead."""
    from concurrent.futures import Future

    class Pool:  # runs each piece when submitted, recording the order
        def __init__(self):
            self.submitted = []

        def submit(self, piece):
            self.submitted.append(piece)
            future = Future()
            future.set_result(piece())
            return future

    def parts(pool, seen):
        return [(10, [lambda: None] * 3,
                 lambda i=i: seen.append((i, len(pool.submitted)))) for i in range(4)]

    pool, seen = Pool(), []
    rating._numba_in_chunks(parts(pool, seen), None, 2, pool=pool)
    assert seen == [(i, 12) for i in range(4)]
    pool, seen = Pool(), []
    rating._numba_in_chunks(iter(parts(pool, seen)), None, 2, pool=pool, total=40)
    assert seen == [(0, 6), (1, 9), (2, 12), (3, 12)]
