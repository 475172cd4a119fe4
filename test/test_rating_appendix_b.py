"""The thesis's Appendix B artificial DEMs (10 x 10, 10 m cells): facts that follow from how each
DEM is built, plus cell-by-cell agreement of the kernel with the reference, all three metrics.

Mirror-image cells do NOT in general get equal ratings (the lowest index is eliminated first on
ties, and these DEMs are full of ties), so nothing here expects mirror symmetry; only identical
profiles are expected to give identical ratings.
"""
import math

import numpy as np
import pytest

import reference
from conftest import KERNELS
from terrain_sketch.core import rating

METRICS = [rating.AREA, rating.DISTANCE, rating.DOUGLAS_PEUCKER]
CELL = 10.0
FILES = {
    "a": "a_ridge_parallel_to_view.asc",
    "b": "b_ridge_diagonal.asc",
    "c": "c_crater_with_plateau.asc",
}


def read_ascii_grid(path):
    """ESRI ASCII grid -> (array, cellsize); NODATA_value cells become NaN."""
    header = {}
    with open(path) as f:
        lines = f.read().splitlines()
    body = 0
    for body, line in enumerate(lines):
        key, *rest = line.split()
        if key[0].isalpha():
            header[key.lower()] = float(rest[0])
        else:
            break
    z = np.array([[float(v) for v in line.split()] for line in lines[body:] if line.strip()])
    assert z.shape == (int(header["nrows"]), int(header["ncols"]))
    if "nodata_value" in header:
        z[z == header["nodata_value"]] = np.nan
    return z, header["cellsize"]


@pytest.fixture(scope="module")
def dems(shared_data):
    out = {}
    for key, name in FILES.items():
        z, cell = read_ascii_grid(shared_data / "thesis_appendix_b" / name)
        assert cell == CELL and z.shape == (10, 10) and np.all(np.isfinite(z))
        out[key] = z
    return out


def rated(z, metric, impl):
    """(rows, cols) ratings, 10 m cells, by a kernel ("numpy", "numba") or the reference."""
    if impl == "reference":
        return reference.rate_dem_reference(z, metric=metric, row_spacing=CELL, col_spacing=CELL)
    return rating.rate_dem(z, metric=metric, row_spacing=CELL, col_spacing=CELL, kernel=impl)


IMPLS = KERNELS + ["reference"]


def assert_same(got, expected, metric):
    if metric == rating.AREA:       # integer elevations, 10 m cells: exact
        np.testing.assert_array_equal(got, expected)
    else:
        np.testing.assert_allclose(got, expected, rtol=1e-12, atol=0)


@pytest.mark.parametrize("metric", METRICS)
@pytest.mark.parametrize("key", ["a", "b", "c"])
def test_kernel_equals_reference(dems, key, metric, kernel):
    k_rows, k_cols = rated(dems[key], metric, kernel)
    r_rows, r_cols = rated(dems[key], metric, "reference")
    assert k_rows.dtype == np.float64 and k_cols.dtype == np.float64
    assert_same(k_rows, r_rows, metric)
    assert_same(k_cols, r_cols, metric)


# ---------------------------------------------------------------------------------------------
# (a) ridge parallel to the line of sight from the south: every row is
#     [100 100 200 300 400 400 300 200 100 100], every column constant.

@pytest.mark.parametrize("impl", IMPLS)
@pytest.mark.parametrize("metric", METRICS)
def test_a_columns_zero_rows_identical(dems, metric, impl):
    z = dems["a"]
    assert np.all(z == z[0])
    rows, cols = rated(z, metric, impl)
    np.testing.assert_array_equal(cols, np.zeros_like(z))      # constant columns: zero areas
    np.testing.assert_array_equal(rows, np.broadcast_to(rows[0], z.shape))
    assert np.all(rows[:, [0, 9]] == 0)                         # end cells
    assert np.all(rows[:, [4, 5]] > 0)                          # the crest: convex
    assert np.all(rows[:, [1, 8]] < 0)                          # feet of the slopes: concave
    assert np.all(rows[:, [2, 3, 6, 7]] == 0)                   # straight slopes: collinear


@pytest.mark.parametrize("impl", IMPLS)
def test_a_row_by_hand(dems, impl):
    z = dems["a"]
    # AREA on indices, row [100 100 200 300 400 400 300 200 100 100]:
    #  A1 = -50, A2 = 0, A3 = 0, A4 = 50, A5 = 50, A6 = 0, A7 = 0, A8 = -50.
    #  zeros, lowest first: i2 -> 0 (A1 becomes A(0,1,3) = -100, A3 = A(1,3,4) = 0);
    #  i3 -> 0 (A1 = A(0,1,4) = -150, A4 = A(1,4,5) = 0.5*(300*4 - 300*3) = 150);
    #  i6 -> 0 (A5 = A(4,5,7) = 100, A7 = A(5,7,8) = 0); i7 -> 0 (A5 = A(4,5,8) = 150,
    #  A8 = A(5,8,9) = 0.5*(-300*4 + 300*3) = -150).
    #  four-way tie |150|: i1 -> -150; A4 = A(0,4,5) = 0.5*(300*5 - 300*4) = 150;
    #  i4 -> 150; A5 = A(0,5,8) = 0.5*(300*8) = 1200; i8 -> -150; A5 = A(0,5,9) = 1350;
    #  i5 -> 1350.  Times 10 m.  (The crest's two cells differ: the tie rule.)
    rows, _ = rated(z, rating.AREA, impl)
    np.testing.assert_array_equal(rows[0], [0, -1500, 0, 0, 1500, 13500, 0, 0, -1500, 0])

    # DISTANCE: the zeros go as above; then i1, i4, i5, i8 all have |A| = 150 on a chord of
    #  40 m x 300 m, d = 2*1500/sqrt(91600) = r: tie, i1 -> -r; i4 = A(0,4,5) = 150 on a
    #  50 m x 300 m chord, d = 3000/sqrt(92500) < r: clamped, i4 -> +r; i5 = A(0,5,8) = 1200
    #  on a flat 80 m chord: d = 300; i8 -> -r; i5 = A(0,5,9) on a flat chord: 300 m.
    r = 3000 / math.sqrt(91600)
    rows, _ = rated(z, rating.DISTANCE, impl)
    np.testing.assert_allclose(rows[0], [0, -r, 0, 0, r, 300, 0, 0, -r, 0], rtol=1e-12)

    # DOUGLAS_PEUCKER: [0,9] is flat at 100: A(0,4,9) = A(0,5,9) = 1350, tie, split at i4,
    #  offset = the height 300 m.  [0,4]: |A| of i1, i2, i3 = 150, 100, 50: split at i1,
    #  offset 2*1500/sqrt(40^2+300^2) = r -> -r; [1,4]: i2, i3 collinear -> 0.
    #  [4,9]: A(4,5,9) = 150, A(4,8,9) = -150 (tie), split at i5, offset
    #  3000/sqrt(50^2+300^2) = q -> +q; [5,9]: split at i8 (|A| = 150), offset r > q:
    #  clamped by its parent -> -q; [5,8]: i6, i7 collinear -> 0.
    q = 3000 / math.sqrt(92500)
    rows, _ = rated(z, rating.DOUGLAS_PEUCKER, impl)
    np.testing.assert_allclose(rows[0], [0, -r, 0, 0, 300, q, 0, 0, -q, 0], rtol=1e-12)


# ---------------------------------------------------------------------------------------------
# (b) a diagonal ridge: z[r, c] = g(c - r) with g(0) = g(1) = 400, g(2) = g(-1) = 300,
#     g(3) = g(-2) = 200, else 100; g(d) = g(1 - d).  Hence column c read north to south,
#     z[r, c] = g(c - r) = g(1 - c + r) = g(r - (c - 1)), is exactly row c - 1 read west to east:
#     identical profiles with the same 10 m spacing, so col_rating[:, c] == row_rating[c - 1, :]
#     for c = 1..9 (whatever the tie rule does).  Row 4 is the row of DEM (a).

@pytest.mark.parametrize("impl", IMPLS)
@pytest.mark.parametrize("metric", METRICS)
def test_b_columns_are_rows_shifted(dems, metric, impl):
    z = dems["b"]
    for c in range(1, 10):
        np.testing.assert_array_equal(z[:, c], z[c - 1, :])
    rows, cols = rated(z, metric, impl)
    for c in range(1, 10):
        np.testing.assert_array_equal(cols[:, c], rows[c - 1, :])
    rows_a, _ = rated(dems["a"], metric, impl)
    np.testing.assert_array_equal(z[4], dems["a"][0])
    np.testing.assert_array_equal(rows[4], rows_a[0])
    np.testing.assert_array_equal(cols[:, 5], rows_a[0])


@pytest.mark.parametrize("impl", IMPLS)
@pytest.mark.parametrize("metric", METRICS)
def test_b_crest_positive_and_ends_zero(dems, metric, impl):
    # In every row and column each interior 400 cell has at most one 400 neighbour, so any chord
    # through its current neighbours passes strictly below it: A > 0, rating > 0.  Every cell of
    # the lowest value 100 lies on or above no chord: rating <= 0.
    z = dems["b"]
    for ratings, profiles in zip(rated(z, metric, impl), (z, z.T)):
        ratings = ratings if profiles is z else ratings.T
        assert np.all(ratings[:, [0, 9]] == 0)
        interior = np.zeros(z.shape, bool)
        interior[:, 1:9] = True
        assert np.all(ratings[(profiles == 400) & interior] > 0)
        assert np.all(ratings[profiles == 100] <= 0)


# ---------------------------------------------------------------------------------------------
# (c) a crater with a plateau in its centre.  z equals its transpose, so the column ratings are
#     the row ratings transposed; rows r and 9 - r are identical profiles (and so are columns),
#     so they get identical ratings.  Mirror images within a row do not (see the module text).

@pytest.mark.parametrize("impl", IMPLS)
@pytest.mark.parametrize("metric", METRICS)
def test_c_transpose_and_identical_rows(dems, metric, impl):
    z = dems["c"]
    np.testing.assert_array_equal(z, z.T)
    np.testing.assert_array_equal(z, z[::-1])
    rows, cols = rated(z, metric, impl)
    np.testing.assert_array_equal(cols, rows.T)
    np.testing.assert_array_equal(rows, rows[::-1])
    np.testing.assert_array_equal(rows[[0, 9]], 0)                  # constant rim rows
    # row 4 [300 200 100 300 400 400 300 100 200 300]: the 400s are strict maxima with at
    # most one 400 neighbour -> positive; the 100s are strict minima -> negative.
    assert np.all(rows[4, [4, 5]] > 0)
    assert np.all(rows[4, [2, 7]] < 0)


@pytest.mark.parametrize("impl", IMPLS)
def test_c_row_1_by_hand(dems, impl):
    # row 1 [300 200 200 200 200 200 200 200 200 300], AREA on indices:
    #  A1 = 200 - (300+200)/2 = -50, A2..A7 = 0, A8 = -50.  Zeros lowest first: i2..i7 -> 0
    #  (each stays collinear with its 200 neighbours), while A1 grows: A(0,1,k) = -50 (k - 1).
    #  Left: i1 = A(0,1,8) = 0.5*(-100*8 + 100*1) = -350; i8 = A(1,8,9) = 0.5*(0 - 100*7) = -350.
    #  tie: i1 -> -350; i8 = A(0,8,9) = 0.5*(-100*9 - 0) = -450 -> -450.  Times 10 m.
    z = dems["c"]
    rows, cols = rated(z, rating.AREA, impl)
    expected = [0, -3500, 0, 0, 0, 0, 0, 0, -4500, 0]
    np.testing.assert_array_equal(rows[1], expected)
    np.testing.assert_array_equal(rows[8], expected)
    np.testing.assert_array_equal(cols[:, 1], expected)
    assert rows[1, 1] != rows[1, 8]         # mirror cells differ: the tie rule, not an error
