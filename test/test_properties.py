"""Property tests (hypothesis) on core/: invariants the method must keep on any input.

What each property claims, precisely:

* shift: adding an integer constant to an integer profile leaves every rating unchanged,
  bit for bit, for all three metrics (the metrics depend on elevation differences only, and
  differences of integers are exact in float64).
* scale: for the effective-area metric, rating(k z) = k rating(z) exactly when k is a power
  of two (every operation then scales exactly, short of underflow into subnormal numbers, which
  the profiles here avoid); for other k, to 1e-9 relative, on profiles
  where no two candidates ever tie (scaling by k rounds, which can break an exact tie the
  other way), and to 1e-12 of the profile's scale absolutely (the exact zero area of collinear
  cells can round to a tiny non-zero one); and rating(z, z_factor=k) = k rating(z) bit for bit
  for every k, because the core rates raw elevations and scales afterwards (SPEC section 1).
* mirror: reversing a profile reverses its ratings, bit for bit, for all three metrics, on
  profiles without ties in the elimination (Visvalingam: two candidates of equal non-zero
  metric at one step; Douglas-Peucker: two points of equal largest offset in one section).
  With ties it can fail, because the tie rule takes the lowest index, which mirroring turns
  into the highest: test_mirror_fails_with_a_tie shows a profile where it does.  Ties at zero
  are harmless (collinear points rate 0 in any order).
* nested: raising a rating tolerance (or lowering a share) never adds a core cell, and the
  cells covered by p-strokes shrink with the core cells, for every extension rule.
* strokes: every p-stroke holds at least one core cell of its type, its n_core counts exactly
  those, it never covers nodata, p-strokes of a type neither overlap nor touch, and every core
  cell lies in exactly one p-stroke.
* layout: no vertex of a visible piece of profile d lies below a nearer profile (index < d)
  drawn at the same horizontal position, every vertex lies on profile d itself, and every point
  of profile d clearly above all nearer profiles lies on a piece (what is visible is drawn).

Settings are modest (100 examples, no deadline) so the suite stays fast.
"""
from fractions import Fraction

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import assume, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from terrain_sketch.core import corecells, layout, rating, sketch, strokes  # noqa: E402

AREA, DISTANCE, DOUGLAS_PEUCKER = rating.AREA, rating.DISTANCE, rating.DOUGLAS_PEUCKER
METRICS = (AREA, DISTANCE, DOUGLAS_PEUCKER)
PROPERTY = settings(max_examples=100, deadline=None)


def rate(z, metric=AREA, z_factor=1.0, spacing=1.0, kernel=None):
    """Ratings of one profile (NaN = nodata) with the given kernel (each rating property
    runs with both, through the session fixture ``kernel``)."""
    return rating.rate_profiles(np.asarray(z, dtype=np.float64)[None, :], None, metric, spacing,
                                z_factor, kernel=kernel)[0]


# ---------------------------------------------------------------------------------- strategies

def integer_profiles(min_size=3, max_size=40, low=-10_000, high=10_000, gaps=True):
    cell = st.integers(low, high)
    if gaps:
        cell = st.one_of(cell, cell, cell, cell, cell, cell, cell, st.none())
    return st.lists(cell, min_size=min_size, max_size=max_size).map(
        lambda values: np.array([np.nan if v is None else float(v) for v in values]))


# Magnitudes of at least 1e-6 (or 0): scaling by 2**-8 then never underflows into subnormals,
# where halving drops bits.
float_profiles = st.lists(
    st.floats(-5000, 5000, allow_nan=False, width=64).filter(lambda v: v == 0 or abs(v) >= 1e-6),
    min_size=3, max_size=40).map(np.array)


# ---------------------------------------------------------------------------------- ties

def _runs(z):
    """(start, stop) of the runs of valid cells."""
    valid = np.isfinite(z)
    runs, start = [], None
    for i, ok in enumerate(list(valid) + [False]):
        if ok and start is None:
            start = i
        elif not ok and start is not None:
            runs.append((start, i))
            start = None
    return runs


def _twice_area(z, a, b, c):
    """2A on cell indices, exact (z holds integers)."""
    za, zb, zc = Fraction(z[a]), Fraction(z[b]), Fraction(z[c])
    return (zb - za) * (c - a) - (zc - za) * (b - a)


def _key(z, a, b, c, metric):
    twice = abs(_twice_area(z, a, b, c))
    if metric == AREA:
        return twice
    chord = (c - a) ** 2 + (Fraction(z[c]) - Fraction(z[a])) ** 2
    return twice * twice / chord  # the squared distance orders as the distance does


def has_tie(z, metric):
    """Whether the elimination of an integer profile meets a tie that the tie rule decides."""
    for start, stop in _runs(z):
        if metric == DOUGLAS_PEUCKER:
            sections = [(start, stop - 1)]
            while sections:
                a, c = sections.pop()
                if c - a < 2:
                    continue
                offsets = [abs(_twice_area(z, a, b, c)) for b in range(a + 1, c)]
                top = max(offsets)
                if top > 0 and offsets.count(top) > 1:
                    return True
                b = a + 1 + offsets.index(top)
                sections += [(a, b), (b, c)]
            continue
        alive = list(range(start, stop))
        bound = 0
        while len(alive) > 2:
            keys = [_key(z, alive[i - 1], alive[i], alive[i + 1], metric)
                    for i in range(1, len(alive) - 1)]
            low = min(keys)
            # Ties among the first zeros are harmless (collinear points rate 0 in any order);
            # two late zeros (bound > 0) are rated in turn, so their order matters.
            if (low > 0 or bound > 0) and keys.count(low) > 1:
                return True
            bound = max(bound, low)
            del alive[1 + keys.index(low)]
    return False


# ---------------------------------------------------------------------------------- shift, scale


@PROPERTY
@given(integer_profiles(), st.integers(-10**6, 10**6), st.sampled_from(METRICS))
def test_adding_a_constant_changes_no_rating(kernel, z, constant, metric):
    np.testing.assert_array_equal(rate(z + constant, metric, kernel=kernel),
                                  rate(z, metric, kernel=kernel))


@PROPERTY
@given(float_profiles, st.integers(-8, 8))
def test_scaling_by_a_power_of_two_scales_area_ratings_exactly(kernel, z, exponent):
    k = 2.0 ** exponent
    np.testing.assert_array_equal(rate(k * z, kernel=kernel), k * rate(z, kernel=kernel))


@PROPERTY
@given(integer_profiles(gaps=False), st.floats(0.01, 100.0))
def test_scaling_by_any_factor_scales_area_ratings(kernel, z, k):
    assume(not has_tie(z, AREA))
    # Collinear cells have area exactly 0, which k * z can round to about 1e-16 of the scale.
    scale = k * (np.abs(z).max() + 1) * z.size
    np.testing.assert_allclose(rate(k * z, kernel=kernel), k * rate(z, kernel=kernel),
                               rtol=1e-9, atol=1e-12 * scale)


@PROPERTY
@given(integer_profiles(), st.floats(0.01, 100.0))
def test_z_factor_scales_area_ratings_bit_for_bit(kernel, z, k):
    """Ties stay exact whatever the z factor: the core rates raw z and scales the result."""
    np.testing.assert_array_equal(rate(z, z_factor=k, kernel=kernel), k * rate(z, kernel=kernel))


# ---------------------------------------------------------------------------------- mirror


@PROPERTY
@given(integer_profiles(), st.sampled_from(METRICS))
def test_mirrored_profile_has_mirrored_ratings(kernel, z, metric):
    assume(not has_tie(z, metric))
    np.testing.assert_array_equal(rate(z[::-1], metric, kernel=kernel),
                                  rate(z, metric, kernel=kernel)[::-1])


def test_mirror_fails_with_a_tie(kernel):
    """[0, 4, 0, 1, 0]: the two ends of the tie rule.  Areas 4, -1.5, 0.5 at first; after
    cell 3 goes (0.5) cells 1 and 2 have |A| 2 and 2 (cell 2 now between 1 and 4): the lowest
    index, cell 1, goes first.  Mirrored, the tie falls the other way."""
    z = np.array([0.0, 4.0, 0.0, 1.0, 0.0])
    assert has_tie(z, AREA)
    forward, backward = rate(z, kernel=kernel), rate(z[::-1], kernel=kernel)[::-1]
    assert not np.array_equal(forward, backward)


# ---------------------------------------------------------------------------------- nested

rating_grids = st.integers(1, 8).flatmap(lambda rows: st.integers(2, 14).flatmap(
    lambda cols: st.lists(st.one_of(st.integers(-50, 50).map(float), st.just(np.nan)),
                          min_size=rows * cols, max_size=rows * cols).map(
        lambda values: np.array(values).reshape(rows, cols))))
signs = st.sampled_from((1, -1))
extensions = st.sampled_from(strokes.EXTENSIONS)


def covered(found, shape):
    mask = np.zeros(shape, dtype=bool)
    for d, first, last in zip(found["profile"], found["first_cell"], found["last_cell"]):
        mask[d, first:last + 1] = True
    return mask


@PROPERTY
@given(rating_grids, signs, st.floats(0, 40), st.floats(0, 40), extensions, extensions)
def test_raising_the_tolerance_shrinks_core_cells_and_strokes(r, sign, t1, t2, left, right):
    low, high = min(t1, t2), max(t1, t2)
    core_low = corecells.core_mask(r, sign, low)
    core_high = corecells.core_mask(r, sign, high)
    assert not (core_high & ~core_low).any()
    cover_low = covered(strokes.find_strokes(r, sign, core_low, left, right), r.shape)
    cover_high = covered(strokes.find_strokes(r, sign, core_high, left, right), r.shape)
    assert not (cover_high & ~cover_low).any()


@PROPERTY
@given(rating_grids, signs, st.floats(0, 100), st.floats(0, 100))
def test_a_larger_share_never_loses_a_core_cell(r, sign, s1, s2):
    small, large = min(s1, s2), max(s1, s2)
    t_small = corecells.tolerance_for_share(r, sign, small)
    t_large = corecells.tolerance_for_share(r, sign, large)
    assert t_large <= t_small
    assert not (corecells.core_mask(r, sign, t_small)
                & ~corecells.core_mask(r, sign, t_large)).any()


# ---------------------------------------------------------------------------------- strokes


@PROPERTY
@given(rating_grids, signs, st.floats(0, 40), extensions, extensions)
def test_every_stroke_holds_a_core_cell_of_its_type(r, sign, tolerance, left, right):
    core = corecells.core_mask(r, sign, tolerance)
    found = strokes.find_strokes(r, sign, core, left, right)
    seen = np.zeros(r.shape, dtype=int)
    for j in range(found["profile"].size):
        d, first, last = (int(found[key][j]) for key in ("profile", "first_cell", "last_cell"))
        cells = slice(first, last + 1)
        assert first <= last and found["n_cells"][j] == last - first + 1
        assert core[d, cells].sum() >= 1
        assert found["n_core"][j] == core[d, cells].sum()
        assert np.isfinite(r[d, cells]).all(), "a stroke never covers nodata"
        strongest = r[d, cells][core[d, cells]]
        assert found["max_rating"][j] == strongest[np.argmax(np.abs(strongest))]
        assert sign * found["max_rating"][j] > tolerance
        seen[d, cells] += 1
        # merged: the cells just outside are not in another stroke of this type
        for outside in (first - 1, last + 1):
            if 0 <= outside < r.shape[1]:
                others = (found["profile"] == d) & (found["first_cell"] <= outside) & \
                    (found["last_cell"] >= outside)
                assert not others.any(), "strokes that touch must have been merged"
    assert (seen <= 1).all()
    assert (seen[core] == 1).all(), "every core cell lies in exactly one stroke"


# ---------------------------------------------------------------------------------- layout

view_grids = st.integers(1, 6).flatmap(lambda rows: st.integers(2, 12).flatmap(
    lambda cols: st.lists(st.one_of(st.floats(-100, 100, allow_nan=False), st.just(np.nan)),
                          min_size=rows * cols, max_size=rows * cols).map(
        lambda values: np.array(values).reshape(rows, cols))))


def profile_at(row, u):
    """(height, is an end) of a drawn profile at position u (cell k's centre at k + 0.5):
    NaN where nothing is drawn (nodata, or a lone valid cell); "an end" where u is a cell on
    one side of which the line stops."""
    k = u - 0.5
    if k == int(k):  # a cell centre
        k = int(k)
        left = k > 0 and np.isfinite(row[k - 1])
        right = k < row.size - 1 and np.isfinite(row[k + 1])
        if not np.isfinite(row[k]) or not (left or right):
            return np.nan, False
        return row[k], left != right
    k = int(np.floor(k))
    if k < 0 or k + 1 >= row.size or not (np.isfinite(row[k]) and np.isfinite(row[k + 1])):
        return np.nan, False
    t = u - (k + 0.5)
    return (1 - t) * row[k] + t * row[k + 1], False


def check_never_below_nearer(Y, pieces, d):
    """Vertices lie on profile d; no point of a piece (vertices, and midpoints between them)
    is below a nearer profile, except a vertex exactly where a nearer profile's line ends: the
    layout returns the closure of the visible set (core/layout.py), so a piece may start at
    the end point of a nearer line that covers that one point."""
    scale = max(1.0, float(np.nanmax(np.abs(Y)))) if np.isfinite(Y).any() else 1.0
    eps = 1e-9 * scale
    for piece in pieces:
        mids = 0.5 * (piece[1:] + piece[:-1])
        # a sliver's midpoint can round onto its end (no float between): that is a vertex
        mids = mids[(mids[:, 0] != piece[1:, 0]) & (mids[:, 0] != piece[:-1, 0])]
        for (u, y), is_vertex in [(p, True) for p in piece] + [(p, False) for p in mids]:
            if is_vertex:
                own, _ = profile_at(Y[d], u)
                assert abs(own - y) <= eps, "vertex off its profile"
            for nearer in range(d):
                h, end = profile_at(Y[nearer], u)
                if h > y + eps:
                    assert is_vertex and end, (u, y, nearer, h)


def check_visible_is_drawn(Y, pieces, d, lo, hi, samples=64):
    """The other direction: every point of profile d in [lo, hi] that is clearly above all
    nearer profiles (or has none in front of it) lies on a piece.  Checked at the cell
    centres, the midpoints and evenly spaced points of [lo, hi].  (Points within a hair of a
    nearer profile are left out: there the closure, ties and isolated points decide.)"""
    if hi - lo < 1e-9:
        return  # a single point: pieces of no length are not drawn
    scale = max(1.0, float(np.nanmax(np.abs(Y)))) if np.isfinite(Y).any() else 1.0
    eps = 1e-7 * scale
    K = Y.shape[1]
    us = np.concatenate((np.arange(K) + 0.5, np.arange(1, K), np.linspace(lo, hi, samples)))
    us = us[(us >= lo) & (us <= hi)]
    spans = [(piece[0, 0], piece[-1, 0]) for piece in pieces]
    for u in us:
        own, _ = profile_at(Y[d], u)
        if not np.isfinite(own):
            continue
        # Only points with drawn line beside them within [lo, hi]: a lone cell, or a line
        # that meets [lo, hi] in one point, draws nothing.
        if not any(lo <= u + step <= hi and np.isfinite(profile_at(Y[d], u + step)[0])
                   for step in (-1e-6, 1e-6)):
            continue
        nearer = [profile_at(Y[n], u)[0] for n in range(d)]
        nearer = [h for h in nearer if np.isfinite(h)]
        if nearer and own <= max(nearer) + eps:
            continue
        assert any(a - 1e-12 <= u <= b + 1e-12 for a, b in spans), \
            ("visible but not drawn", d, u, own, max(nearer) if nearer else None)


@PROPERTY
@given(view_grids, st.data())
def test_layout_is_exactly_the_visible_parts(Y, data):
    t0, t1 = layout.visible_intervals(Y)
    K = Y.shape[1]
    for d in range(Y.shape[0]):
        lo = data.draw(st.floats(0.5, K - 0.5))
        hi = data.draw(st.floats(lo, K - 0.5))
        pieces = layout.visible_pieces(Y, t0, t1, d, lo, hi)
        check_never_below_nearer(Y, pieces, d)
        check_visible_is_drawn(Y, pieces, d, lo, hi)


def test_the_layout_checks_fail_on_a_wrong_layout():
    """Both directions notice a wrong answer: everything drawn (nothing hidden) fails the
    first, nothing drawn behind the front profile fails the second."""
    Y = np.array([[0.0, 5.0, 0.0, 0.0], [1.0, 1.0, 1.0, 9.0]])
    t0, t1 = layout.visible_intervals(Y)
    whole = [np.column_stack((np.arange(4) + 0.5, Y[1]))]
    with pytest.raises(AssertionError):
        check_never_below_nearer(Y, whole, 1)
    with pytest.raises(AssertionError):
        check_visible_is_drawn(Y, [], 1, 0.5, 3.5)
    right = layout.visible_pieces(Y, t0, t1, 1, 0.5, 3.5)
    check_never_below_nearer(Y, right, 1)
    check_visible_is_drawn(Y, right, 1, 0.5, 3.5)


@PROPERTY
@given(st.integers(3, 9), st.integers(3, 9), st.integers(0, 10_000), st.sampled_from((0, 1, 2, 3)),
       st.floats(0.5, 30.0))
def test_sketch_layout_never_below_nearer_profiles(rows, cols, seed, view, separation):
    """End to end through core.sketch: every layout part of every stroke (and the horizon)."""
    from terrain_sketch.core import views

    rng = np.random.default_rng(seed)
    z = np.round(rng.normal(100, 20, (rows, cols)))
    z[rng.random((rows, cols)) < 0.1] = np.nan
    assume(np.isfinite(z).sum() >= 3)
    row_rating, col_rating = rating.rate_dem(z, None, AREA, 10.0, 10.0)
    grid = sketch.Grid(z=z, geotransform=(0.0, 10.0, 0.0, 0.0, 0.0, -10.0), cell_width=10.0,
                       cell_height=10.0)
    params = sketch.SketchParams(view=view, separation=separation, vertical_exaggeration=3.0)
    result = sketch.sketch(grid, row_rating, col_rating, params)
    z_view = views.to_view(z, view)
    Y = (grid.lower_left()[1] + (np.arange(z_view.shape[0])[:, None] + 0.5) * separation
         + 3.0 * (z_view - np.nanmin(z)))
    x0 = grid.lower_left()[0]
    for stroke in result.strokes:
        pieces = [np.column_stack(((part[:, 0] - x0) / 10.0, part[:, 1]))
                  for part in stroke.layout_parts]
        check_never_below_nearer(Y, pieces, stroke.profile)
        # SPEC section 4: a stroke runs from the midpoint before its first cell to the one
        # after its last, or from the end cell where the profile ends; the horizon from the
        # first to the last cell centre.
        line = z_view[stroke.profile]
        first, last = stroke.first_cell, stroke.last_cell
        lo, hi = first + 0.5, last + 0.5
        if stroke.stroke_type != sketch.HORIZON:
            lo = first if first > 0 and np.isfinite(line[first - 1]) else lo
            hi = last + 1.0 if last + 1 < line.size and np.isfinite(line[last + 1]) else hi
        check_visible_is_drawn(Y, pieces, stroke.profile, lo, hi)
        if stroke.stroke_type != sketch.HORIZON:
            assert stroke.n_core >= 1
