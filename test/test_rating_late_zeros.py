"""The running bound of SPEC section 1 never falls, late zeros included, in both kernels.

A *late zero* is a point whose area becomes exactly 0 only after neighbours went (common on
integer DEMs: flats, straight slopes).  SPEC section 1: it is rated with the bound (the magnitude
of the previous rating) and the sign of its latest non-zero area, so the ratings of a profile
never fall in elimination order and filtering at t keeps what Visvalingam simplification at t
keeps.  Checked here against

* an independent implementation written in this file: a binary heap with lazy deletion, keys
  (exact |2A| or exact squared distance, index), so ties go lowest index first; it also gives
  the elimination order, along which the kernels' magnitudes must never decrease;
* PyPI ``simplification`` 0.7.12 (``simplify_coords_vw_idx``) on profiles whose eliminations
  meet no tie (besides the harmless ties among the first, collinear zeros);
* real DEM windows of ../shared/data, every cell's magnitude and sign, ties included.
"""
import heapq
import math
from fractions import Fraction

import numpy as np
import pytest

from terrain_sketch.core import rating

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import example, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

AREA, DISTANCE = rating.AREA, rating.DISTANCE


# ---------------------------------------------------------------------------------------------
# the independent heap implementation

def _exact(value):
    value = float(value)
    return int(value) if value.is_integer() else Fraction(value)


def heap_rate_run(z, metric=AREA, spacing=1.0, z_factor=1.0):
    """Ratings of one run of valid cells, the elimination order and which points went as
    late zeros.  Exact keys: twice the area on cell indices (integers for integer z), or the
    squared perpendicular distance in metres as a fraction."""
    z = [_exact(v) for v in z]
    n = len(z)
    s, f = Fraction(spacing), Fraction(z_factor)
    prev, nxt = list(range(-1, n - 1)), list(range(1, n + 1))
    version = [0] * n
    latest_sign = [0] * n
    twice = [0] * n
    heap = []

    def push(b):
        a, c = prev[b], nxt[b]
        t = (z[b] - z[a]) * (c - a) - (z[c] - z[a]) * (b - a)
        twice[b] = t
        if t != 0:
            latest_sign[b] = 1 if t > 0 else -1
        if metric == AREA:
            key = abs(t)
        else:
            key = (t * s * f) ** 2 / ((s * (c - a)) ** 2 + (f * (z[c] - z[a])) ** 2)
        version[b] += 1
        heapq.heappush(heap, (key, b, version[b]))

    for b in range(1, n - 1):
        push(b)
    ratings = [0.0] * n
    order, late = [], [False] * n
    bound = 0.0
    while heap:
        key, b, v = heapq.heappop(heap)
        if v != version[b]:
            continue  # a stale entry: b's area was recomputed since
        version[b] = -1
        if metric == AREA:
            magnitude = abs(twice[b]) / 2
        else:
            a, c = prev[b], nxt[b]
            magnitude = (abs(float(twice[b])) * spacing * z_factor
                         / math.hypot((c - a) * spacing, float(z[c] - z[a]) * z_factor))
        if twice[b] != 0:
            r = latest_sign[b] * max(magnitude, bound)
        elif bound == 0:
            r = 0.0
        else:  # a late zero
            r, late[b] = latest_sign[b] * bound, True
        ratings[b] = float(r)
        bound = abs(ratings[b])
        order.append(b)
        a, c = prev[b], nxt[b]
        nxt[a], prev[c] = c, a
        for m in (a, c):
            if 0 < m < n - 1 and version[m] >= 0:
                push(m)
    if metric == AREA:
        scale = spacing * z_factor  # as the kernels: rate on indices, then scale
        ratings = [r * scale for r in ratings]
    return ratings, order, late


def valid_runs(valid):
    runs, start = [], None
    for i, ok in enumerate(list(valid) + [False]):
        if ok and start is None:
            start = i
        elif not ok and start is not None:
            runs.append((start, i))
            start = None
    return runs


def heap_rate(z, metric=AREA, spacing=1.0, z_factor=1.0):
    """(ratings, elimination orders per run, late-zero mask) of one profile, NaN = nodata."""
    z = np.asarray(z, dtype=float)
    out = np.full(z.size, np.nan)
    late = np.zeros(z.size, bool)
    orders = []
    for start, stop in valid_runs(np.isfinite(z)):
        r, order, lz = heap_rate_run(z[start:stop], metric, spacing, z_factor)
        out[start:stop] = r
        late[start:stop] = lz
        orders.append([start + i for i in order])
    return out, orders, late


def eliminations_meet_a_tie(z):
    """Whether some elimination of an integer profile chooses among equal least |A| (ties
    among the first zeros excepted: collinear points rate 0 in any order)."""
    for start, stop in valid_runs(np.isfinite(z)):
        zz = [int(v) for v in z[start:stop]]
        alive, bound = list(range(len(zz))), 0
        while len(alive) > 2:
            keys = [abs((zz[b] - zz[a]) * (c - a) - (zz[c] - zz[a]) * (b - a))
                    for a, b, c in zip(alive, alive[1:], alive[2:])]
            low = min(keys)
            if keys.count(low) > 1 and (low > 0 or bound > 0):
                return True
            bound = max(bound, low)
            del alive[1 + keys.index(low)]
    return False


def test_heap_implementation_by_hand():
    """The implementation of this file on test_rating_profiles' hand-worked late zeros."""
    for z, want in (([0, 0, 0, 0, 1, 0], [0, 0, 0, -1, 1, 0]),
                    ([0, 0, 0, 3, 1, 1, 2], [0, 0, -2.5, 2.5, -2.5, -0.5, 0]),
                    ([0, -1, -2, -3, -4, -4, -7, -7], [0, 0, 0, 0, 1.5, 1.5, -1.5, 0])):
        ratings, orders, late = heap_rate(z)
        assert ratings.tolist() == want
        assert late.sum() == 1
    r = 16 / math.sqrt(104)
    ratings, _, late = heap_rate([0, 5, 2, 15], DISTANCE)
    np.testing.assert_allclose(ratings, [0, r, -r, 0], rtol=1e-15)
    assert late.tolist() == [False, True, False, False]


# ---------------------------------------------------------------------------------------------
# a property over integer random walks with flats

# Steps of a random walk, 0 most often (flats); repeated values follow.
steps = st.lists(st.sampled_from([0, 0, 0, 1, -1, 2, -2, 3]), min_size=2, max_size=60)
# Tie-free profiles with late zeros: [0, 0, 0, 0, 1, 0] (cell 3, see test_rating_profiles)
# and one with two.
TIE_FREE_LATE_ZEROS = ([0, 0, 0, 1, -1], [-2, 1, 0, 2, 1, 1, 1, 1, 0, 2])


def walk(start, step_list):
    return start + np.concatenate(([0], np.cumsum(step_list))).astype(float)


def thresholds(magnitudes):
    """Tolerances between consecutive distinct magnitudes, and one above the largest."""
    m = np.unique(magnitudes)
    return [0.5 * (lo + hi) for lo, hi in zip(m[:-1], m[1:])] + [m[-1] + 1.0]


def test_the_examples_are_tie_free_and_have_late_zeros():
    """So that the simplification part of the property below runs on late zeros."""
    for step_list in TIE_FREE_LATE_ZEROS:
        z = walk(0, step_list)
        assert not eliminations_meet_a_tie(z)
        assert heap_rate(z)[2].any()


@settings(max_examples=300, deadline=None, derandomize=True, database=None)
@given(st.integers(-50, 50), steps, st.sampled_from([1.0, 30.0]))
@example(0, TIE_FREE_LATE_ZEROS[0], 1.0)
@example(0, TIE_FREE_LATE_ZEROS[1], 30.0)
def test_ratings_never_fall_and_filter_as_simplification(kernel, start, step_list, spacing):
    z = walk(start, step_list)
    ours = rating.rate_profiles(z[None, :], metric=AREA, spacing=spacing, kernel=kernel)[0]
    want, orders, late = heap_rate(z, AREA, spacing)
    # Every cell, magnitude and sign, ties included.
    np.testing.assert_array_equal(ours, want)
    # In elimination order the magnitudes never decrease.
    for order in orders:
        assert np.all(np.diff(np.abs(ours[order])) >= 0), (z.tolist(), order)
    if eliminations_meet_a_tie(z):
        return  # simplification's heap breaks ties its own way
    cutil = pytest.importorskip("simplification.cutil")
    coords = np.ascontiguousarray(np.column_stack((np.arange(z.size) * spacing, z)))
    for t in thresholds(np.abs(ours)):
        kept = {int(i) for i in cutil.simplify_coords_vw_idx(coords, t)}
        assert kept == {0, z.size - 1} | set(np.flatnonzero(np.abs(ours) > t).tolist()), \
            (z.tolist(), t)


# ---------------------------------------------------------------------------------------------
# real DEM windows: every cell's magnitude and sign

def read_window(shared_data, name, rows, cols):
    gdal = pytest.importorskip("osgeo.gdal", reason="GDAL reads the real DEMs")
    path = shared_data / "real" / name
    if not path.exists():
        pytest.skip(f"{path} not found")
    ds = gdal.Open(str(path))
    band = ds.GetRasterBand(1)
    z = band.ReadAsArray().astype(float)
    nodata = band.GetNoDataValue()
    if nodata is not None:
        z[z == nodata] = np.nan
    return z[rows, cols], ds.GetGeoTransform(), z.shape


def window_spacing(name, geotransform, shape, rows):
    """(row spacing per row of the window, column spacing, z factor)."""
    if name.endswith(".hgt"):
        from terrain_sketch.core import spacing
        row_spacing, col_spacing = spacing.geographic_spacing(
            geotransform[3], geotransform[1], -geotransform[5], shape[0])
        return row_spacing[rows], col_spacing, 1.0
    if name == "sanfranciscos.dem":
        return np.full(rows.stop - rows.start, 30.0), 30.0, 0.3048  # elevations in feet
    return np.full(rows.stop - rows.start, 30.0), 30.0, 1.0


WINDOWS = {
    # projected, metres, integers
    "bigtujunga": ("bigtujunga_crop600.tif", slice(150, 350), slice(200, 400)),
    # projected, elevations in feet, across the nodata collar
    "sanfrancisco": ("sanfranciscos.dem", slice(266, 466), slice(0, 200)),
    # geographic, spacing per row
    "white_mountains": ("N44W072.hgt", slice(400, 600), slice(500, 700)),
}


@pytest.fixture(scope="module", params=list(WINDOWS))
def window_expected(request, shared_data):
    """A real DEM window and the heap implementation's row and column ratings of it."""
    name, rows, cols = WINDOWS[request.param]
    z, geotransform, shape = read_window(shared_data, name, rows, cols)
    row_spacing, col_spacing, z_factor = window_spacing(name, geotransform, shape, rows)
    if request.param == "sanfrancisco":
        assert np.isnan(z).any() and np.isfinite(z).sum() > z.size // 2
    by_row = [heap_rate(r, AREA, s, z_factor) for r, s in zip(z, row_spacing)]
    by_col = [heap_rate(c, AREA, col_spacing, z_factor) for c in z.T]
    row_expected = np.array([ratings for ratings, _, _ in by_row])
    col_expected = np.array([ratings for ratings, _, _ in by_col]).T
    late = sum(int(lz.sum()) for _, _, lz in by_row + by_col)
    return z, row_spacing, col_spacing, z_factor, row_expected, col_expected, late


def test_real_windows_every_cell_as_the_heap(window_expected, kernel):
    z, row_spacing, col_spacing, z_factor, row_expected, col_expected, late = window_expected
    rows, cols = rating.rate_dem(z, metric=AREA, row_spacing=row_spacing,
                                 col_spacing=col_spacing, z_factor=z_factor, kernel=kernel)
    # Late zeros are common on integer DEMs (the issue found 0.3-0.5 % of the cells rated
    # differently): the window must hold some, or this test proves little.
    assert late > 20
    np.testing.assert_array_equal(rows, row_expected)
    np.testing.assert_array_equal(cols, col_expected)


@pytest.fixture(scope="module", params=list(WINDOWS))
def distance_window_expected(request, shared_data):
    """A 60-row band of each window and the heap's distance ratings of it."""
    file, rows, cols = WINDOWS[request.param]
    rows = slice(rows.start, rows.start + 60)
    z, geotransform, shape = read_window(shared_data, file, rows, cols)
    row_spacing, col_spacing, z_factor = window_spacing(file, geotransform, shape, rows)
    want_rows = np.array([heap_rate(r, DISTANCE, s, z_factor)[0]
                          for r, s in zip(z, row_spacing)])
    want_cols = np.array([heap_rate(c, DISTANCE, col_spacing, z_factor)[0] for c in z.T]).T
    return z, row_spacing, col_spacing, z_factor, want_rows, want_cols


def test_real_windows_distance_metric_as_the_heap(distance_window_expected, kernel):
    """The distance metric: signs exact, magnitudes to rounding (the heap orders by exact
    squared distances, the kernels by floats made so that exact ties stay ties)."""
    z, row_spacing, col_spacing, z_factor, want_rows, want_cols = distance_window_expected
    ours_rows, ours_cols = rating.rate_dem(z, metric=DISTANCE, row_spacing=row_spacing,
                                           col_spacing=col_spacing, z_factor=z_factor,
                                           kernel=kernel)
    for ours, want in ((ours_rows, want_rows), (ours_cols, want_cols)):
        np.testing.assert_array_equal(np.sign(ours), np.sign(want))
        np.testing.assert_allclose(ours, want, rtol=1e-12, atol=0)
