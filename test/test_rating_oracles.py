"""The ratings against outside oracles and the kernel against the reference, cell by cell.

SPEC section 1: filtering a profile at tolerance t keeps the end points and every cell with
|rating| > t, and that must equal
  * Visvalingam (area metric): the kept set of
    simplification.cutil.simplify_coords_vw_idx(coords, t) (PyPI simplification, pinned 0.7.12
    here) on profiles without ties;
  * Douglas-Peucker: rdp.rdp(coords, epsilon=t, algo="iter", return_mask=True) (PyPI rdp 0.8);
with coords = (i * spacing, z * z_factor).  Tolerances are taken strictly between consecutive
distinct |rating| values, so no rating sits on a threshold (where rounding in the oracle's own
arithmetic would decide).
"""
import itertools
import math
from pathlib import Path

import numpy as np
import pytest

import reference
from conftest import KERNELS
from terrain_sketch.core import rating

AREA, DISTANCE, DP = rating.AREA, rating.DISTANCE, rating.DOUGLAS_PEUCKER
METRICS = [AREA, DISTANCE, DP]

REAL_DEMS = {
    # name: (file, spacing in metres, z factor to metres)
    "bigtujunga": ("bigtujunga_crop600.tif", 30.0, 1.0),     # int16 metres
    "msh": ("msh_2_nad83.tif", 10.0, 1.0),                   # float32 metres
    "sanfrancisco": ("sanfranciscos.dem", 30.0, 0.3048),     # feet, nodata collar
}


def _vw_oracle():
    return pytest.importorskip(
        "simplification.cutil",
        reason="PyPI simplification (pinned 0.7.12) is the Visvalingam oracle of SPEC section 1")


def _dp_oracle():
    return pytest.importorskip(
        "rdp", reason="PyPI rdp (pinned 0.8) is the Douglas-Peucker oracle of SPEC section 1")


# ---------------------------------------------------------------------------------------------
# helpers

def rate_kernel(name):
    def rate(profiles, metric, spacing, z_factor):
        return rating.rate_profiles(np.asarray(profiles, dtype=float), metric=metric,
                                    spacing=spacing, z_factor=z_factor, kernel=name)
    return rate


def rate_reference(profiles, metric, spacing, z_factor):
    return reference.rate_profiles_reference(np.asarray(profiles, dtype=float), metric=metric,
                                             spacing=spacing, z_factor=z_factor)


# Both kernels and the reference, each against the oracles.
IMPLS = {"numpy": rate_kernel("numpy"), "numba": rate_kernel("numba"),
         "reference": rate_reference}
IMPL_PARAMS = KERNELS + ["reference"]


def thresholds(ratings, limit=12):
    """Tolerances strictly between consecutive distinct |rating| values of one profile (and
    one above the largest), at most ``limit`` of them spread over the range.  Gaps narrower
    than 1e-9 relative are skipped: there the oracle's rounding, not the semantics, decides."""
    mags = np.unique(np.abs(ratings[1:-1]))
    out = []
    for lo, hi in zip(mags[:-1], mags[1:]):
        if hi - lo > 1e-9 * hi:
            out.append(0.5 * (lo + hi))
    if len(mags):
        if mags[0] > 0:
            out.append(0.5 * mags[0])
        out.append(2.0 * mags[-1] + 1.0)
    out = sorted(out)
    if len(out) > limit:
        out = [out[i] for i in np.linspace(0, len(out) - 1, limit).round().astype(int)]
    return out


def kept_by_rating(ratings, t):
    n = len(ratings)
    return {0, n - 1} | {int(i) for i in np.flatnonzero(np.abs(ratings) > t)}


def coords_of(z, spacing, z_factor):
    n = len(z)
    return np.ascontiguousarray(
        np.column_stack([np.arange(n) * spacing, np.asarray(z, dtype=float) * z_factor]),
        dtype=np.float64)


def check_vw(z, ratings, spacing, z_factor):
    cutil = _vw_oracle()
    coords = coords_of(z, spacing, z_factor)
    for t in thresholds(ratings):
        got = {int(i) for i in cutil.simplify_coords_vw_idx(coords, t)}
        assert got == kept_by_rating(ratings, t), (list(z), spacing, z_factor, t)


def check_dp(z, ratings, spacing, z_factor):
    rdp = _dp_oracle()
    coords = coords_of(z, spacing, z_factor)
    for t in thresholds(ratings, limit=8):
        mask = rdp.rdp(coords, epsilon=t, algo="iter", return_mask=True)
        assert set(np.flatnonzero(mask).tolist()) == kept_by_rating(ratings, t), \
            (list(z), spacing, z_factor, t)


def tie_free(z):
    """True when no two point triples of the profile have equal |A| (nor any |A| = 0), so no
    Visvalingam elimination can meet a tie, whatever the order.  O(n^3): short profiles only."""
    z = np.asarray(z, dtype=float)
    n = len(z)
    if n < 3:
        return True
    a, b, c = np.array(list(itertools.combinations(range(n), 3))).T
    area = np.abs(0.5 * ((z[b] - z[a]) * (c - a) - (z[c] - z[a]) * (b - a)))
    return np.all(area > 0) and len(np.unique(area)) == len(area)


def random_float_profiles(seed, n, count):
    rng = np.random.default_rng(seed)
    scale = rng.choice([1.0, 50.0, 1000.0])
    kind = seed % 3
    if kind == 0:
        z = rng.normal(size=(count, n)) * scale
    elif kind == 1:
        z = rng.uniform(0, scale, size=(count, n))
    else:   # terrain-like: a random walk
        z = np.cumsum(rng.normal(size=(count, n)), axis=1) * scale
    return z


def random_int_profiles(seed, n, count, high):
    rng = np.random.default_rng(seed)
    return rng.integers(0, high, size=(count, n)).astype(float)


def read_real(shared_data, name):
    gdal = pytest.importorskip("osgeo.gdal", reason="GDAL reads the real DEMs")
    fname, spacing, z_factor = REAL_DEMS[name]
    path = Path(shared_data) / "real" / fname
    if not path.exists():
        pytest.skip(f"{path} not found")
    ds = gdal.Open(str(path))
    band = ds.GetRasterBand(1)
    z = band.ReadAsArray().astype(float)
    nodata = band.GetNoDataValue()
    if nodata is not None:
        z[z == nodata] = np.nan
    return z, spacing, z_factor


# ---------------------------------------------------------------------------------------------
# Visvalingam (area metric) vs PyPI simplification

SCALES = [(1.0, 1.0), (30.0, 1.0), (10.0, 0.3048), (2.5, 4.0)]


@pytest.mark.parametrize("impl", IMPL_PARAMS)
@pytest.mark.parametrize("n", [3, 4, 5, 8, 13, 40, 150])
@pytest.mark.parametrize("seed", range(6))
def test_vw_oracle_random_floats(impl, n, seed):
    spacing, z_factor = SCALES[seed % len(SCALES)]
    z = random_float_profiles(seed * 1000 + n, n, 8)
    r = IMPLS[impl](z, AREA, spacing, z_factor)
    for row, rr in zip(z, r):
        check_vw(row, rr, spacing, z_factor)


@pytest.mark.parametrize("impl", IMPL_PARAMS)
@pytest.mark.parametrize("n", [3, 4, 6, 9, 15, 30])
@pytest.mark.parametrize("seed", range(5))
def test_vw_oracle_random_integers_without_ties(impl, n, seed):
    # Integers from a wide range, kept only when tie_free() proves no elimination can tie.
    spacing, z_factor = SCALES[seed % len(SCALES)]
    z = random_int_profiles(seed * 1000 + n, n, 12, 10**7)
    z = z[[tie_free(row) for row in z]]
    assert len(z) >= 6
    r = IMPLS[impl](z, AREA, spacing, z_factor)
    for row, rr in zip(z, r):
        check_vw(row, rr, spacing, z_factor)


@pytest.mark.parametrize("impl", IMPL_PARAMS)
@pytest.mark.parametrize("name", ["bigtujunga", "msh"])
def test_vw_oracle_real_profiles_perturbed(shared_data, impl, name):
    # Real integer rows are full of exact area ties (flats, constant slopes), and the SPEC only
    # claims agreement "on profiles without ties": simplification's heap breaks ties its own
    # way.  So each profile gets a tiny distinct random offset per cell (< 1 cm, far below the
    # 1 m integer step); that breaks every tie and zero area while keeping the real shape.
    # The ratings are computed on the same perturbed profile that the oracle sees.
    z, spacing, z_factor = read_real(shared_data, name)
    rng = np.random.default_rng(11)
    picks = [z[i] for i in rng.choice(z.shape[0], 3, replace=False)]
    picks += [z[:, j] for j in rng.choice(z.shape[1], 3, replace=False)]
    for prof in picks:
        prof = prof[:300] + rng.uniform(0.0, 0.01, size=min(300, len(prof)))
        rr = IMPLS[impl](prof[None, :], AREA, spacing, z_factor)[0]
        check_vw(prof, rr, spacing, z_factor)


# ---------------------------------------------------------------------------------------------
# Douglas-Peucker vs PyPI rdp (ties are fine here: rdp takes the first index of the largest
# distance, and on integer elevations with integer spacing and z factor 1 its distances tie
# exactly where the |A| do).

@pytest.mark.parametrize("impl", IMPL_PARAMS)
@pytest.mark.parametrize("n", [3, 4, 5, 8, 13, 40, 150])
@pytest.mark.parametrize("seed", range(5))
def test_dp_oracle_random_floats(impl, n, seed):
    spacing, z_factor = SCALES[seed % len(SCALES)]
    z = random_float_profiles(seed * 1000 + n + 7, n, 6)
    r = IMPLS[impl](z, DP, spacing, z_factor)
    for row, rr in zip(z, r):
        check_dp(row, rr, spacing, z_factor)


@pytest.mark.parametrize("impl", IMPL_PARAMS)
@pytest.mark.parametrize("n", [3, 4, 5, 8, 13, 40])
@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("high", [3, 10, 1000])
def test_dp_oracle_random_integers_with_ties(impl, n, seed, high):
    spacing = [1.0, 10.0, 30.0][seed % 3]
    z = random_int_profiles(seed * 1000 + n + high, n, 6, high)
    r = IMPLS[impl](z, DP, spacing, 1.0)
    for row, rr in zip(z, r):
        check_dp(row, rr, spacing, 1.0)


@pytest.mark.parametrize("impl", IMPL_PARAMS)
@pytest.mark.parametrize("name", ["bigtujunga", "msh"])
def test_dp_oracle_real_profiles(shared_data, impl, name):
    z, spacing, z_factor = read_real(shared_data, name)
    rng = np.random.default_rng(12)
    picks = [z[i] for i in rng.choice(z.shape[0], 3, replace=False)]
    picks += [z[:, j] for j in rng.choice(z.shape[1], 3, replace=False)]
    for prof in picks:
        prof = prof[:300]
        rr = IMPLS[impl](prof[None, :], DP, spacing, z_factor)[0]
        check_dp(prof, rr, spacing, z_factor)


def test_oracles_can_fail():
    """The comparison must notice wrong ratings: DP without the parent clamp and Visvalingam
    without the monotone rule both disagree with the oracles on these profiles."""
    cutil, rdp = _vw_oracle(), _dp_oracle()
    # [0, 2, 0, 2, 1]: ratings [0, 2, -2, 1.5, 0]; unclamped i2 would be -1.  At t = 1.7
    # Visvalingam removes i3 only (then the smallest area is 2 > t).
    z = [0, 2, 0, 2, 1]
    got = {int(i) for i in cutil.simplify_coords_vw_idx(coords_of(z, 1.0, 1.0), 1.7)}
    assert got == {0, 1, 2, 4} == kept_by_rating(np.array([0, 2, -2, 1.5, 0]), 1.7)
    assert got != kept_by_rating(np.array([0, 2, -1, 1.5, 0]), 1.7)
    # [0, -3, 1, -3, -1], spacing 3: every rating has magnitude 33/sqrt(145) = 2.7405; without
    # the clamp i2, i3 would be 30/sqrt(85) = 3.254 and 18/sqrt(40) = 2.846, and clamping i3 by
    # i2's offset instead of i2's rating would leave it 2.846 (see test_rating_profiles).
    z, r = [0, -3, 1, -3, -1], 33 / math.sqrt(145)
    mask = rdp.rdp(coords_of(z, 3.0, 1.0), epsilon=2.8, algo="iter", return_mask=True)
    got = set(np.flatnonzero(mask).tolist())
    assert got == {0, 4} == kept_by_rating(np.array([0, -r, r, -r, 0]), 2.8)
    unclamped = np.array([0, -r, 30 / math.sqrt(85), -18 / math.sqrt(40), 0])
    assert got != kept_by_rating(unclamped, 2.8)
    assert got != kept_by_rating(np.array([0, -r, r, -18 / math.sqrt(40), 0]), 2.8)


# ---------------------------------------------------------------------------------------------
# kernel vs reference, cell by cell

def assert_kernel_equals_reference(dem, valid, metric, row_spacing, col_spacing, z_factor,
                                   exact, kernel):
    k_rows, k_cols = rating.rate_dem(dem, valid=valid, metric=metric, row_spacing=row_spacing,
                                     col_spacing=col_spacing, z_factor=z_factor, kernel=kernel)
    r_rows, r_cols = reference.rate_dem_reference(dem, valid=valid, metric=metric,
                                                  row_spacing=row_spacing,
                                                  col_spacing=col_spacing, z_factor=z_factor)
    assert k_rows.dtype == np.float64 and k_cols.dtype == np.float64
    assert k_rows.shape == dem.shape and k_cols.shape == dem.shape
    for got, want, what in ((k_rows, r_rows, "rows"), (k_cols, r_cols, "cols")):
        if exact:
            np.testing.assert_array_equal(got, want, err_msg=what)
        else:
            np.testing.assert_allclose(got, want, rtol=1e-12, atol=0, err_msg=what)


def with_holes(rng, dem, share):
    dem = dem.copy()
    dem[rng.random(dem.shape) < share] = np.nan
    # a block hole, and a row and a column broken into short runs of one and two cells
    r, c = rng.integers(0, dem.shape[0] - 3), rng.integers(0, dem.shape[1] - 3)
    dem[r:r + 3, c:c + 3] = np.nan
    dem[1, ::3] = np.nan
    dem[::3, 1] = np.nan
    return dem


@pytest.mark.parametrize("metric", METRICS)
@pytest.mark.parametrize("seed", range(6))
def test_kernel_equals_reference_random_integer_dems(metric, seed, kernel):
    rng = np.random.default_rng(100 + seed)
    rows, cols = int(rng.integers(3, 30)), int(rng.integers(3, 30))
    high = [3, 20, 3000][seed % 3]
    dem = with_holes(rng, rng.integers(0, high, size=(rows, cols)).astype(float), 0.08) \
        if min(rows, cols) > 3 else rng.integers(0, high, size=(rows, cols)).astype(float)
    row_spacing = rng.uniform(20.0, 35.0, size=rows)          # per row, as for geographic DEMs
    assert_kernel_equals_reference(dem, None, metric, row_spacing, 30.0, 1.0,
                                   exact=(metric == AREA), kernel=kernel)


@pytest.mark.parametrize("metric", METRICS)
@pytest.mark.parametrize("seed", range(6))
def test_kernel_equals_reference_random_float_dems(metric, seed, kernel):
    rng = np.random.default_rng(200 + seed)
    rows, cols = int(rng.integers(4, 30)), int(rng.integers(4, 30))
    dem = with_holes(rng, np.cumsum(rng.normal(size=(rows, cols)), axis=1) * 40.0, 0.05)
    valid = np.isfinite(dem) & (rng.random(dem.shape) > 0.03)    # an explicit mask as well
    row_spacing = rng.uniform(20.0, 35.0, size=rows)
    assert_kernel_equals_reference(dem, valid, metric, row_spacing, 27.5, 0.3048, exact=False,
                                   kernel=kernel)


@pytest.mark.parametrize("metric", METRICS)
@pytest.mark.parametrize("name", ["bigtujunga", "msh", "sanfrancisco"])
def test_kernel_equals_reference_real_crops(shared_data, metric, name, kernel):
    z, spacing, z_factor = read_real(shared_data, name)
    rng = np.random.default_rng(300 + metric)
    # a 50 x 70 crop at a random place, and for the USGS DEM one across its nodata collar
    r, c = rng.integers(0, z.shape[0] - 50), rng.integers(0, z.shape[1] - 70)
    crops = [z[r:r + 50, c:c + 70]]
    if name == "sanfrancisco":
        crops.append(z[-50:, :70])
        assert np.isnan(crops[-1]).any() and np.isfinite(crops[-1]).any()
    for crop in crops:
        exact = metric == AREA and z_factor == 1.0 and np.all(crop[np.isfinite(crop)] % 1 == 0)
        assert_kernel_equals_reference(crop, None, metric, spacing, spacing, z_factor, exact,
                                       kernel)
        # per-row spacing (as if geographic) on the same crop
        row_spacing = spacing * np.cos(np.radians(np.linspace(40.0, 40.5, crop.shape[0])))
        assert_kernel_equals_reference(crop, None, metric, row_spacing, spacing, z_factor,
                                       exact=False, kernel=kernel)


def test_kernel_equals_reference_full_real_rows(shared_data, kernel):
    # whole 600-cell rows and columns of the integer SRTM crop, exact for the area metric
    z, spacing, _ = read_real(shared_data, "bigtujunga")
    idx = [0, 299, 599]
    for metric in METRICS:
        k = rating.rate_profiles(z[idx], metric=metric, spacing=spacing, kernel=kernel)
        r = reference.rate_profiles_reference(z[idx], metric=metric, spacing=spacing)
        if metric == AREA:
            np.testing.assert_array_equal(k, r)
        else:
            np.testing.assert_allclose(k, r, rtol=1e-12, atol=0)
        k = rating.rate_profiles(z[:, idx].T, metric=metric, spacing=spacing, kernel=kernel)
        r = reference.rate_profiles_reference(z[:, idx].T, metric=metric, spacing=spacing)
        np.testing.assert_allclose(k, r, rtol=1e-12, atol=0)


def test_kernel_equals_reference_small_integer_profiles_hypothesis(kernel):
    """Tiny integer profiles with nodata: the most ties and zero areas per cell; hypothesis
    shrinks any disagreement to a minimal profile."""
    hyp = pytest.importorskip("hypothesis", reason="hypothesis shrinks a disagreement")
    st = pytest.importorskip("hypothesis.strategies")

    level = st.integers(0, 2).map(float)
    cell = st.one_of(level, level, level, st.just(math.nan))

    @hyp.settings(max_examples=2000, deadline=None, derandomize=True, database=None)
    @hyp.given(st.lists(cell, min_size=1, max_size=10), st.sampled_from(METRICS),
               st.sampled_from([1.0, 10.0]))
    @hyp.example([0.0, 1.0, 0.0, 0.0, 0.0], AREA, 1.0)      # a zero area arising late
    @hyp.example([0.0, 0.0, 0.0, 0.0, 1.0, 0.0], AREA, 1.0)  # a late zero kept (bound 1)
    @hyp.example([0.0, 1.0, 1.0, 1.0, 0.0], AREA, 1.0)      # ties
    def prop(z, metric, spacing):
        k = rating.rate_profiles(np.array([z]), metric=metric, spacing=spacing,
                                 kernel=kernel)[0]
        r = np.array(reference.rate_profile(z, metric, spacing))
        if metric == AREA:
            np.testing.assert_array_equal(k, r)
        else:
            np.testing.assert_allclose(k, r, rtol=1e-12, atol=0)

    prop()
