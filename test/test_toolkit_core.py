"""The toolkit's core (profiles, tolerance guide, method comparison, core-cell points) against
hand-worked cases, brute-force recomputation and the sketch itself."""
import numpy as np
import pytest
from osgeo import gdal

from terrain_sketch.core import (compare, corecell_points, corecells, guide, profiles, rating,
                                 sketch, views)

SOUTH, WEST, NORTH, EAST = views.SOUTH, views.WEST, views.NORTH, views.EAST


def grid_for(z, cell=10.0, x0=1000.0, y_top=5000.0):
    return sketch.Grid(z=np.asarray(z, dtype=np.float64),
                       geotransform=(x0, cell, 0.0, y_top, 0.0, -cell),
                       cell_width=cell, cell_height=cell)


@pytest.fixture(scope="module")
def bigtujunga():
    """An 80 x 60 crop of the Big Tujunga SRTM DEM (30 m, UTM) and both ratings."""
    from conftest import SHARED_DATA
    path = SHARED_DATA / "real" / "bigtujunga_crop600.tif"
    if not path.is_file():
        pytest.skip(f"shared test data not found at {path}")
    ds = gdal.Open(str(path))
    z = ds.GetRasterBand(1).ReadAsArray(300, 250, 80, 60).astype(np.float64)
    x0, dx, _, y0, _, dy = ds.GetGeoTransform()
    gt = (x0 + 300 * dx, dx, 0.0, y0 + 250 * dy, 0.0, dy)
    grid = sketch.Grid(z=z, geotransform=gt, cell_width=dx, cell_height=-dy)
    row, col = rating.rate_dem(z, None, rating.AREA, dx, -dy)
    return grid, row, col


# ------------------------------------------------------------------------------ profiles


def test_drawn_heights_by_hand():
    # 3 rows x 4 cols, 10 m cells, lower-left corner (1000, 4970); from the south the front
    # profile is the southern row.  Y = 4970 + (d + 0.5) * 2 + 3 * (z - 100).
    z = [[110, 120, 130, 140],   # north: d = 2
         [100, 100, 100, 100],
         [105, 100, 101, 100]]   # south: d = 0
    drawing = profiles.drawing(grid_for(z), SOUTH, vertical_exaggeration=3.0, separation=2.0)
    assert drawing.separation == 2.0 and drawing.z_min == 100.0
    assert drawing.x0 == 1000.0 and drawing.along == 10.0
    np.testing.assert_allclose(drawing.y[0], [4986.0, 4971.0, 4974.0, 4971.0])
    np.testing.assert_allclose(drawing.y[2], [5005.0, 5035.0, 5065.0, 5095.0])
    # automatic separation: a fifth of the spacing between profiles (north-south: 10 m)
    assert profiles.drawing(grid_for(z), SOUTH, 3.0, 0.0).separation == 2.0


def test_drawn_profiles_every_nth():
    np.testing.assert_array_equal(profiles.drawn_profiles(7, 3), [0, 3, 6])
    np.testing.assert_array_equal(profiles.drawn_profiles(2, 1), [0, 1])
    for bad in (0, -1, 1.5):
        with pytest.raises(ValueError):
            profiles.drawn_profiles(5, bad)


def test_a_profile_left_out_hides_nothing():
    # From the south: front row low, middle row a tall wall, back row in between.  Drawing all
    # three, the wall hides the back row completely; drawing every other one, the back row is
    # only behind the low front row and shows whole.
    z = [[150, 150, 150, 150],   # back (d = 2)
         [900, 900, 900, 900],   # wall (d = 1)
         [100, 100, 100, 100]]   # front (d = 0)
    lines, _ = profiles.profile_lines(grid_for(z), SOUTH, 1, 1.0, 1.0)
    assert [(line.profile, len(line.parts)) for line in lines] == [(0, 1), (1, 1), (2, 0)]
    lines, _ = profiles.profile_lines(grid_for(z), SOUTH, 2, 1.0, 1.0)
    assert [line.profile for line in lines] == [0, 2]
    back = lines[1].parts
    assert len(back) == 1
    # whole back profile, cell centres at X = 1000 + (k + 0.5) * 10, Y = 4970 + 2.5 + 50
    np.testing.assert_allclose(back[0][:, 0], [1005.0, 1015.0, 1025.0, 1035.0])
    np.testing.assert_allclose(back[0][:, 1], 5022.5)


def test_nodata_splits_a_profile_into_runs():
    z = np.array([[100.0, 110, np.nan, 120, 125, 130]])
    lines, _ = profiles.profile_lines(grid_for(z), SOUTH, 1, 1.0, 1.0)
    assert [(line.first_cell, line.last_cell) for line in lines] == [(0, 1), (3, 5)]
    np.testing.assert_allclose(lines[1].parts[0][:, 0], [1035.0, 1045.0, 1055.0])


@pytest.mark.parametrize("view", [SOUTH, WEST, NORTH, EAST])
def test_every_profile_horizon_equals_the_sketch_horizon(bigtujunga, view):
    """The sketch's horizon is its most distant profile, hidden by all the others: the
    profile drawing of every profile must give exactly the same geometry for it."""
    grid, row, col = bigtujunga
    params = sketch.SketchParams(view=view, vertical_exaggeration=2.0, separation=7.0)
    result = sketch.sketch(grid, row, col, params)
    horizon = [part for s in result.strokes if s.stroke_type == sketch.HORIZON
               for part in s.layout_parts]
    last, = {s.profile for s in result.strokes if s.stroke_type == sketch.HORIZON}
    lines, drawing = profiles.profile_lines(grid, view, 1, 2.0, 7.0)
    assert last == drawing.y.shape[0] - 1  # no nodata here: the grid's last profile
    mine = [part for line in lines if line.profile == last for part in line.parts]
    assert len(horizon) == len(mine) > 0
    for a, b in zip(horizon, mine):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("step", [1, 2, 5])
def test_hidden_lines_against_the_drawn_profiles_only(bigtujunga, step):
    """Brute force on the real crop: every vertex of a drawn part lies on its profile and no
    nearer drawn profile is higher there; every cell centre clearly above all nearer drawn
    profiles is inside a drawn part; and profiles not drawn appear nowhere."""
    grid, _, _ = bigtujunga
    lines, drawing = profiles.profile_lines(grid, SOUTH, step, 3.0, 6.0)
    drawn = profiles.drawn_profiles(drawing.y.shape[0], step)
    assert {line.profile for line in lines} == set(drawn.tolist())
    X = drawing.x0 + (np.arange(drawing.y.shape[1]) + 0.5) * drawing.along
    envelope = np.full(X.size, -np.inf)  # of the nearer drawn profiles, at the cell centres
    covered_any = 0
    for d in drawn:
        parts = [p for line in lines if line.profile == d for p in line.parts]
        nearer_drawn = drawn[drawn < d]
        for part in parts:
            on_profile = np.interp(part[:, 0], X, drawing.y[d])
            np.testing.assert_allclose(part[:, 1], on_profile, rtol=0, atol=1e-6)
            # the nearer drawn profiles' outline, exactly: the highest of them at each X
            for e in nearer_drawn:
                assert np.all(part[:, 1] >= np.interp(part[:, 0], X, drawing.y[e]) - 1e-6)
        clearly_visible = drawing.y[d] > envelope + 1e-3
        covered = np.zeros(X.size, dtype=bool)
        for part in parts:
            covered |= (X >= part[0, 0] - 1e-9) & (X <= part[-1, 0] + 1e-9)
        assert np.all(covered[clearly_visible]), f"profile {d}: visible cells not drawn"
        covered_any += int(covered.sum())
        envelope = np.maximum(envelope, drawing.y[d])
    assert covered_any > 0


# ------------------------------------------------------------------------------ tolerance guide


def test_share_table_is_the_share_mode(bigtujunga):
    grid, row, col = bigtujunga
    shares = [0.1, 0.9, 1.0, 1.3, 2.5, 10.0]
    for view in (SOUTH, WEST):
        rows = guide.share_table(row, col, view, shares)
        assert len(rows) == 4 * len(shares)
        orthogonal, parallel = views.orthogonal_and_parallel(row, col, view)
        n_valid = row.size
        for r in rows:
            i = corecells.TYPES.index(r.stroke_type)
            rating_used = parallel if corecells.USES_PARALLEL[i] else orthogonal
            assert r.tolerance == corecells.tolerance_for_share(
                rating_used, corecells.SIGNS[i], r.share)
            # independently: the cells strictly beyond the tolerance on the type's side
            magnitude = corecells.SIGNS[i] * rating_used
            assert r.n_core == int(np.sum(magnitude > r.tolerance))
            assert r.core_share == pytest.approx(100.0 * r.n_core / n_valid)
            # the share is met as nearly as the cells allow (at most a cell off here)
            assert abs(r.n_core - r.share / 100.0 * n_valid) <= 1


def test_share_table_agrees_with_the_sketch(bigtujunga):
    grid, row, col = bigtujunga
    result = sketch.sketch(grid, row, col, sketch.SketchParams(view=WEST))
    rows = {r.stroke_type: r for r in guide.share_table(row, col, WEST, [2.5, 0.9, 1.0, 1.3])
            if r.share == corecells.THESIS_SHARES[corecells.TYPES.index(r.stroke_type)]}
    for stats in result.stats:
        assert rows[stats.stroke_type].tolerance == stats.tolerance
        assert rows[stats.stroke_type].n_core == stats.n_core


def test_distribution_counts_zeros_on_both_sides():
    # one row: ratings along it are 0 at the ends; a symmetric bump has +/- ratings
    row = np.array([[0.0, -5.0, 7.0, 0.0, -2.0, 0.0]])
    col = np.zeros_like(row)
    d = guide.distributions(row, col, SOUTH)
    by_type = {x.stroke_type: x for x in d}
    np.testing.assert_array_equal(by_type["+orthogonal"].magnitudes, [7.0, 0.0, 0.0, 0.0])
    np.testing.assert_array_equal(by_type["-orthogonal"].magnitudes, [5.0, 2.0, 0.0, 0.0, 0.0])
    assert by_type["+parallel"].magnitudes.size == 6 and by_type["+parallel"].n_valid == 6


def test_curve_counts_cells_strictly_above(bigtujunga):
    _, row, col = bigtujunga
    for d in guide.distributions(row, col, SOUTH):
        x, y = guide.curve(d, max_points=200)
        assert x.size > 50 and np.all(np.diff(x) <= 0)  # largest tolerance first
        for value, share in zip(x[::17], y[::17]):
            assert share == pytest.approx(100.0 * np.sum(d.magnitudes > value) / d.n_valid)
        assert y[0] == 0.0  # nothing above the largest magnitude


def test_parse_shares():
    assert guide.parse_shares("2.5, 0.9;1,1, 0") == [0.0, 0.9, 1.0, 2.5]
    for bad, message in (("", "no shares"), ("1, x", "'x'"), ("150", "between 0 and 100"),
                         ("-1", "between 0 and 100")):
        with pytest.raises(ValueError, match=message):
            guide.parse_shares(bad)


# ------------------------------------------------------------------------------ comparison


@pytest.fixture(scope="module")
def three_metrics(bigtujunga):
    grid, _, _ = bigtujunga
    return grid, {m: rating.rate_dem(grid.z, None, m, 30.0, 30.0) for m in (0, 1, 2)}


def test_share_mode_gives_every_method_the_same_core_cells_count(three_metrics):
    grid, ratings = three_metrics
    params = sketch.SketchParams(view=SOUTH)
    comparison = compare.compare(grid, ratings, params)
    assert comparison.n_valid == grid.z.size
    rows = compare.table(comparison)
    assert len(rows) == 3 * 5
    for stroke_type in corecells.TYPES:
        counts = {r.n_core for r in rows if r.stroke_type == stroke_type}
        assert len(counts) == 1, (stroke_type, counts)
    # each method's numbers are its own sketch's statistics
    for metric in (0, 1, 2):
        own = sketch.sketch(grid, *ratings[metric], params)
        mine = [r for r in rows if r.metric == metric]
        for stats, r in zip(own.stats, mine):
            assert (r.stroke_type, r.tolerance, r.n_core, r.n_strokes, r.n_cells) == (
                stats.stroke_type, stats.tolerance, stats.n_core, stats.n_strokes,
                stats.n_stroke_cells)
        total = mine[-1]
        assert total.stroke_type == compare.TOTAL
        assert total.n_cells == sum(s.n_stroke_cells for s in own.stats)
        assert total.cell_share == pytest.approx(100.0 * total.n_cells / grid.z.size)
    # the methods do choose different cells (else the comparison would show nothing)
    assert len({r.n_cells for r in rows if r.stroke_type == compare.TOTAL}) > 1


def test_value_mode_matches_the_reference_counts(three_metrics):
    grid, ratings = three_metrics
    tolerances = (20000.0, 60000.0, 60000.0, 40000.0)  # effective areas, m^2
    params = sketch.SketchParams(view=WEST, tolerance_mode=sketch.VALUE, tolerances=tolerances)
    comparison = compare.compare(grid, ratings, params, reference=0)
    orthogonal, parallel = views.orthogonal_and_parallel(*ratings[0], WEST)
    expected = []
    for i, sign in enumerate(corecells.SIGNS):
        used = parallel if corecells.USES_PARALLEL[i] else orthogonal
        expected.append(int(np.sum(sign * used > tolerances[i])))
    assert min(expected) > 0
    for metric, result in comparison.results.items():
        got = [s.n_core for s in result.stats]
        if metric == 0:
            assert got == expected
            assert [s.tolerance for s in result.stats] == list(tolerances)
        else:
            # the distance metrics' ratings are real numbers: no ties, exact counts
            assert got == expected, (metric, got, expected)


# ------------------------------------------------------------------------------ core-cell points


@pytest.mark.parametrize("view", [SOUTH, WEST, NORTH, EAST])
def test_core_cell_points_by_brute_force(bigtujunga, view):
    """Loop over the DEM's cells with SPEC section 2's rule written out here: from south or
    north orthogonal = row rating, from west or east orthogonal = column rating."""
    grid, row, col = bigtujunga
    params = sketch.SketchParams(view=view, tolerance_mode=sketch.VALUE,
                                 tolerances=(30000.0, 90000.0, 90000.0, 60000.0))
    found = corecell_points.core_cells(grid, row, col, params)
    result = sketch.sketch(grid, row, col, params)
    x0, dx, _, y0, _, dy = grid.geotransform
    orth, par = (row, col) if view in (SOUTH, NORTH) else (col, row)
    for cells, stats, sign, uses_parallel, tol in zip(found, result.stats, corecells.SIGNS,
                                                     corecells.USES_PARALLEL,
                                                     params.tolerances):
        assert cells.stroke_type == stats.stroke_type
        assert cells.profile.size == stats.n_core > 0
        want = set()
        for r in range(row.shape[0]):
            for c in range(row.shape[1]):
                value = par[r, c] if uses_parallel else orth[r, c]
                if sign * value > tol:
                    want.add((r, c))
        assert set(zip(cells.row.tolist(), cells.col.tolist())) == want
        np.testing.assert_allclose(cells.x, x0 + (cells.col + 0.5) * dx)
        np.testing.assert_allclose(cells.y, y0 + (cells.row + 0.5) * dy)
        np.testing.assert_array_equal(cells.z, grid.z[cells.row, cells.col])
        np.testing.assert_array_equal(cells.orthogonal, orth[cells.row, cells.col])
        np.testing.assert_array_equal(cells.parallel, par[cells.row, cells.col])
        np.testing.assert_array_equal(cells.rating, par[cells.row, cells.col] if uses_parallel
                                      else orth[cells.row, cells.col])
        assert np.all(sign * cells.rating > tol)


def test_core_cell_points_leave_out_types_not_drawn(bigtujunga):
    grid, row, col = bigtujunga
    params = sketch.SketchParams(draw=(False, True, False, True))
    found = corecell_points.core_cells(grid, row, col, params)
    assert [c.stroke_type for c in found] == ["+orthogonal", "-parallel"]
