"""The sketch pipeline in core (SPEC sections 2 to 5) on DEMs whose strokes are known by hand."""
import numpy as np
import pytest

from terrain_sketch.core import corecells, rating, sketch, strokes, views
from terrain_sketch.core.errors import Cancelled

NONE, MINIMAL, FULL = strokes.NONE, strokes.MINIMAL, strokes.FULL


def read_asc(path):
    lines = path.read_text().split("\n")
    header = dict(line.split() for line in lines[:6])
    z = np.loadtxt(lines[6:], ndmin=2)
    z[z == float(header["NODATA_value"])] = np.nan
    return z, float(header["cellsize"])


@pytest.fixture(scope="module")
def appendix_b(request):
    from conftest import SHARED_DATA
    folder = SHARED_DATA / "thesis_appendix_b"
    if not folder.is_dir():
        pytest.skip(f"thesis appendix B DEMs not found at {folder}")
    return {p.name[0]: read_asc(p) for p in folder.glob("*.asc")}


def grid_for(z, cell):
    n_rows = z.shape[0]
    return sketch.Grid(z=z, geotransform=(0.0, cell, 0.0, n_rows * cell, 0.0, -cell),
                       cell_width=cell, cell_height=cell)


def run(z, cell, view, tolerances=(1000.0,) * 4, mode=sketch.VALUE, **kw):
    row, col = rating.rate_dem(z, row_spacing=cell, col_spacing=cell)
    params = sketch.SketchParams(view=view, tolerance_mode=mode, tolerances=tolerances, **kw)
    return sketch.sketch(grid_for(z, cell), row, col, params)


def table(result, kind):
    return sorted((s.profile, s.first_cell, s.last_cell) for s in result.strokes
                  if s.stroke_type == kind)


# DEM (a): every row is 100 100 200 300 400 400 300 200 100 100 (a ridge running north-south).
# Worked by hand (10 m cells): the zero-area points 2, 3, 6, 7 go first; then on the remaining
# 0 1 4 5 8 9 the areas are -150, 150, 150, -150 (cells^2 x m); ties go lowest index first:
# cell 1 (-150), cell 4 (recomputed 150), cell 8 (-150), cell 5 (1350).  Times 10 m:
ROW_RATING_A = [0, -1500, 0, 0, 1500, 13500, 0, 0, -1500, 0]


def test_dem_a_ratings_worked_by_hand(appendix_b):
    z, cell = appendix_b["a"]
    row, col = rating.rate_dem(z, row_spacing=cell, col_spacing=cell)
    np.testing.assert_array_equal(row, np.tile(ROW_RATING_A, (10, 1)))
    np.testing.assert_array_equal(col, 0.0)


def test_dem_a_from_the_south_ridge_crest_and_foot(appendix_b):
    z, cell = appendix_b["a"]
    result = run(z, cell, views.SOUTH, horizon=False)
    assert table(result, "+parallel") == [] and table(result, "-parallel") == []
    # +orthogonal: crest cells 4 and 5, extended minimally to the right (east) only.
    assert table(result, "+orthogonal") == [(d, 4, 6) for d in range(10)]
    # -orthogonal: foot cells 1 and 8, extended minimally to the left (west) only.
    assert table(result, "-orthogonal") == sorted([(d, 0, 1) for d in range(10)]
                                                  + [(d, 7, 8) for d in range(10)])


def test_dem_a_from_the_west_is_the_opposite(appendix_b):
    z, cell = appendix_b["a"]
    result = run(z, cell, views.WEST, horizon=False)
    assert table(result, "+orthogonal") == [] and table(result, "-orthogonal") == []
    # Seen from the west the profiles are the columns: the ridge is a silhouette on the
    # profiles through columns 4 and 5, the foot a -parallel stroke through columns 1 and 8,
    # each the whole profile long.
    assert table(result, "+parallel") == [(4, 0, 9), (5, 0, 9)]
    assert table(result, "-parallel") == [(1, 0, 9), (8, 0, 9)]


def test_left_and_right_are_the_viewers(appendix_b):
    """+orthogonal extends minimally to the viewer's right: east from the south, west from
    the north (SPEC section 2), so on the map the two strokes cover different columns."""
    z, cell = appendix_b["a"]
    for view, columns in ((views.SOUTH, {4, 5, 6}), (views.NORTH, {3, 4, 5})):
        result = run(z, cell, view, horizon=False)
        ridge = [s for s in result.strokes if s.stroke_type == "+orthogonal"]
        assert len(ridge) == 10
        for s in ridge:
            centre_cols = {int(np.floor(x / cell)) for x in s.map_xyz[:, 0]
                           if abs(x / cell % 1 - 0.5) < 1e-9}
            assert centre_cols == columns, (view, centre_cols)


def test_dem_b_strokes_lie_on_the_diagonal_ridge(appendix_b):
    """DEM (b): z[r, c] depends on c - r only, with the crest at c - r in {0, 1}.  Rows and
    columns both cross the ridge, so the convex core cells of both directions lie on the crest
    and the concave ones at its feet, never on the slopes between."""
    z, cell = appendix_b["b"]
    offset = np.arange(10)[None, :] - np.arange(10)[:, None]  # c - r
    crest = np.isin(offset, (0, 1))
    row, col = rating.rate_dem(z, row_spacing=cell, col_spacing=cell)
    for r in (row, col):
        assert np.all(crest[r > 0]), "convex cells off the crest"
        assert np.all(~crest[r < 0])
        assert np.all(r[crest & (z == 400)] >= 0)
    result = run(z, cell, views.SOUTH, tolerances=(100.0,) * 4)
    for s in result.strokes:
        if s.stroke_type in ("+parallel", "+orthogonal"):
            row_index = 9 - s.profile
            cols = np.arange(s.first_cell, s.last_cell + 1)
            assert crest[row_index, cols].any()


def test_dem_c_west_view_mirrors_the_south_view(appendix_b):
    """DEM (c) equals its transpose, so its column rating is its row rating transposed and the
    profiles seen from the west are those seen from the south, front and back exchanged:
    stroke (d, first, last) from the west is stroke (9 - d, first, last) from the south."""
    z, cell = appendix_b["c"]
    assert np.array_equal(z, z.T)
    south = run(z, cell, views.SOUTH, tolerances=(50.0,) * 4, horizon=False)
    west = run(z, cell, views.WEST, tolerances=(50.0,) * 4, horizon=False)
    for kind in corecells.TYPES:
        mirrored = sorted((9 - d, a, b) for d, a, b in table(south, kind))
        assert table(west, kind) == mirrored, kind
    assert any(table(south, kind) for kind in corecells.TYPES)


def test_dem_c_plateau_is_convex_and_the_crater_floor_concave(appendix_b):
    """Across the crater (the profiles through its centre) the plateau cells are convex and the
    floor concave; the tolerance picks the strongest of them."""
    z, cell = appendix_b["c"]
    row, _ = rating.rate_dem(z, row_spacing=cell, col_spacing=cell)
    centre = row[4]  # 300 200 100 300 400 400 300 100 200 300
    assert centre[2] < 0 and centre[7] < 0
    assert centre[3] > 0 and centre[4] > 0 and centre[5] > 0 and centre[6] > 0
    assert centre[1] == 0 and centre[8] == 0  # 300, 200, 100 are collinear


@pytest.mark.parametrize("view", views.VIEWS)
def test_share_mode_selects_the_share(view):
    """The core-cell count is the achievable count nearest to the share.  Ratings tie often
    (the monotone rule clamps many cells to the same value), so the share is not always hit
    exactly; the brute-force search below tries every distinct rating as the tolerance."""
    rng = np.random.default_rng(view)
    z = rng.random((40, 30)) * 100.0
    z[5:9, 10:14] = np.nan
    shares = (2.5, 0.9, 1.0, 1.3)
    result = run(z, 10.0, view, tolerances=shares, mode=sketch.SHARE)
    row, col = rating.rate_dem(z, row_spacing=10.0, col_spacing=10.0)
    orth, par = views.orthogonal_and_parallel(row, col, view)
    n_valid = np.isfinite(z).sum()
    exact = 0
    for i, (stats, share) in enumerate(zip(result.stats, shares)):
        r = par if corecells.USES_PARALLEL[i] else orth
        m = corecells.SIGNS[i] * r[np.isfinite(r)]
        target = round(share / 100 * n_valid)
        achievable = {int(np.count_nonzero(m > t)) for t in np.unique(np.append(m[m >= 0], 0))}
        best = min(abs(c - target) for c in achievable)
        assert abs(stats.n_core - target) == best, stats
        assert stats.n_core == np.count_nonzero(m > stats.tolerance)
        assert stats.core_share == pytest.approx(100.0 * stats.n_core / n_valid)
        exact += stats.n_core == target
    assert exact >= 2


def test_share_mode_counts_nearest_with_ties():
    rating_values = np.array([[5.0, 5.0, 5.0, 3.0, 1.0, -1.0, 0.0, 2.0, 2.0, 4.0]])
    # 20 % of 10 cells = 2, but the top value is tied three times: no tolerance selects 2.
    tol = corecells.tolerance_for_share(rating_values, 1, 20.0)
    assert np.count_nonzero(rating_values > tol) == 3
    assert tol == 4.0  # 3 cells (off by 1) beats a tolerance of 5 giving 0 (off by 2)
    assert corecells.tolerance_for_share(rating_values, 1, 100.0) == 0.0
    assert corecells.tolerance_for_share(rating_values, -1, 10.0) == 0.0


def test_extension_rules_on_one_profile():
    r = np.array([[0, 1, 5, 6, 1, -1, 2, 9, 0, 3, 8, 0.0]])
    core = r > 4
    cases = {
        (NONE, NONE): [(2, 3), (7, 7), (10, 10)],
        (NONE, MINIMAL): [(2, 4), (7, 8), (10, 11)],
        (NONE, FULL): [(2, 5), (7, 8), (10, 11)],
        (MINIMAL, NONE): [(1, 3), (6, 7), (9, 10)],
        (MINIMAL, MINIMAL): [(1, 4), (6, 11)],  # [6, 8] and [9, 11] touch: merged
        (FULL, NONE): [(0, 3), (5, 10)],
        (FULL, FULL): [(0, 11)],
    }
    for (left, right), expected in cases.items():
        found = strokes.find_strokes(r, 1, core, left, right)
        got = list(zip(found["first_cell"].tolist(), found["last_cell"].tolist()))
        assert got == expected, (left, right)
    found = strokes.find_strokes(r, 1, core, FULL, FULL)
    assert found["n_core"].tolist() == [4] and found["max_rating"].tolist() == [9.0]


def test_extension_never_enters_nodata_and_negative_types():
    r = np.array([[0, 1, 5, np.nan, 6, 1, 7, 0]])
    found = strokes.find_strokes(r, 1, r > 4, FULL, FULL)
    assert list(zip(found["first_cell"], found["last_cell"])) == [(0, 2), (4, 7)]
    neg = -r
    found = strokes.find_strokes(neg, -1, neg < -4, MINIMAL, MINIMAL)
    assert list(zip(found["first_cell"], found["last_cell"])) == [(1, 2), (4, 7)]
    assert found["max_rating"].tolist() == [-5.0, -7.0]


def test_stroke_vertices_run_through_midpoints():
    z = np.array([[10.0, 20.0, 40.0, np.nan, 50.0, 60.0]])
    u, h = strokes.stroke_vertices(z, 0, 1, 2)
    assert u.tolist() == [1.0, 1.5, 2.5] and h.tolist() == [15.0, 20.0, 40.0]
    u, h = strokes.stroke_vertices(z, 0, 4, 4)
    assert u.tolist() == [4.5, 5.0] and h.tolist() == [50.0, 55.0]


def test_south_view_with_cell_separation_is_a_plan_oblique_map():
    """With separation = cell size the south view's layout lines up with the DEM: a visible
    vertex at a cell centre, lowered by VE * (z - z_min), is that cell's centre on the map."""
    rng = np.random.default_rng(3)
    z = np.round(rng.random((25, 20)) * 50.0)
    cell, ve = 30.0, 2.0
    result = run(z, cell, views.SOUTH, tolerances=(1.0,) * 4, separation=cell,
                 vertical_exaggeration=ve)
    checked = 0
    for s in result.strokes:
        centres = {round(x, 6): (y, h) for x, y, h in s.map_xyz}
        for part in s.layout_parts:
            for x, y in part:
                if round(x, 6) in centres and abs(x / cell % 1 - 0.5) < 1e-9:
                    map_y, h = centres[round(x, 6)]
                    assert y - ve * (h - np.nanmin(z)) == pytest.approx(map_y)
                    checked += 1
    assert checked > 100


def test_nodata_never_in_strokes():
    rng = np.random.default_rng(5)
    z = rng.random((30, 30)) * 100
    z[rng.random(z.shape) < 0.1] = np.nan
    for view in views.VIEWS:
        result = run(z, 10.0, view, tolerances=(5.0,) * 4, mode=sketch.SHARE)
        zv = views.to_view(z, view)
        for s in result.strokes:
            assert np.isfinite(zv[s.profile, s.first_cell:s.last_cell + 1]).all()
            assert np.isfinite(s.map_xyz).all()


def test_batched_geometry_equals_stroke_by_stroke():
    """The sketch builds all strokes of a type at once; that must give exactly what the
    one-stroke functions give (which the layout and stroke tests check by hand)."""
    from terrain_sketch.core import layout
    rng = np.random.default_rng(11)
    for trial in range(60):
        n_prof, n = rng.integers(1, 10), rng.integers(2, 14)
        z = rng.random((n_prof, n)) * 3 + np.arange(n_prof)[:, None] * 0.3
        z[rng.random(z.shape) < 0.15] = np.nan
        if trial % 3 == 0:
            z = np.round(z * 2) / 2
        found = strokes.find_strokes(z - 1.5, 1, z - 1.5 > 0.5, rng.integers(0, 3),
                                     rng.integers(0, 3))
        d, first, last = found["profile"], found["first_cell"], found["last_cell"]
        u, h, offsets = strokes.stroke_vertices_many(z, d, first, last)
        t0, t1 = layout.visible_intervals(z)
        points, piece_offsets, owner = layout.visible_pieces_many(
            z, t0, t1, d, u[offsets[:-1]], u[offsets[1:] - 1])
        pieces = [(owner[p], points[piece_offsets[p]:piece_offsets[p + 1]])
                  for p in range(owner.size)]
        expected = []
        for i in range(d.size):
            eu, eh = strokes.stroke_vertices(z, d[i], first[i], last[i])
            assert np.array_equal(eu, u[offsets[i]:offsets[i + 1]])
            assert np.array_equal(eh, h[offsets[i]:offsets[i + 1]])
            expected += [(i, p) for p in layout.visible_pieces(z, t0, t1, d[i], eu[0], eu[-1])]
        assert len(pieces) == len(expected)
        for (i, p), (j, q) in zip(pieces, expected):
            assert i == j and np.array_equal(p, q)


@pytest.mark.parametrize("view", [views.SOUTH, views.WEST])
@pytest.mark.parametrize("simplify", [0.0, 2.0])
def test_each_stroke_of_the_table_keeps_its_own_geometry(view, simplify):
    """The sketch keeps its strokes as columns (StrokeTable), all types in one.  Stroke by
    stroke, they must carry their own vertices and visible parts, as the one-stroke
    functions make them, and their type's depth; the objects give back the same table."""
    from terrain_sketch.core import layout
    rng = np.random.default_rng(5)
    z = np.cumsum(rng.normal(0, 5, (30, 40)), axis=1) + rng.normal(0, 3, (30, 40))
    z[rng.random(z.shape) < 0.05] = np.nan
    row, col = rating.rate_dem(z, row_spacing=10.0, col_spacing=10.0)
    params = sketch.SketchParams(view=view, tolerance_mode=sketch.SHARE,
                                 tolerances=(8.0, 6.0, 6.0, 8.0), simplify_tolerance=simplify)
    grid = grid_for(z, 10.0)
    stage = sketch.SketchView(grid, row, col, params)
    result = stage.result(params)
    kinds = [s.stroke_type for s in result.strokes]
    assert set(kinds) == set(corecells.TYPES) | {sketch.HORIZON}
    assert kinds == sorted(kinds, key=(list(corecells.TYPES) + [sketch.HORIZON]).index)
    zv = views.to_view(z, view)
    for s in result.strokes:
        u, h = strokes.stroke_vertices(zv, s.profile, s.first_cell, s.last_cell)
        if s.stroke_type == sketch.HORIZON:  # from the first to the last cell centre
            u = np.arange(s.first_cell, s.last_cell + 1) + 0.5
            h = zv[s.profile, s.first_cell:s.last_cell + 1]
        assert np.array_equal(s.map_xyz, sketch._map_xyz(grid, view, np.full(u.size, s.profile),
                                                         u, h))
        assert type(s.profile) is int and type(s.max_rating) is float
        expected = [layout.simplify_polyline(
            np.column_stack((stage.x0 + p[:, 0] * stage.along, p[:, 1])), simplify)
            if simplify else np.column_stack((stage.x0 + p[:, 0] * stage.along, p[:, 1]))
            for p in layout.visible_pieces(stage.drawn_y, stage.t0, stage.t1, s.profile, u[0],
                                           u[-1])]
        assert len(s.layout_parts) == len(expected)
        assert all(np.array_equal(a, b) for a, b in zip(s.layout_parts, expected))
        assert s.depth == stage.profile_depth[s.profile]
    for i, name in enumerate(corecells.TYPES):  # each type's attributes, as found
        found, mine = stage.type_geometry(i, params).found, result.table.stroke_type == name
        for column in ("profile", "first_cell", "last_cell", "n_cells", "n_core", "max_rating"):
            assert np.array_equal(getattr(result.table, column)[mine], found[column]), column
    again = sketch.StrokeTable.of_strokes(result.strokes)
    for name in sketch.StrokeTable.COLUMNS + ("xyz", "offsets", "layout", "part_offsets",
                                              "part_stroke"):
        assert np.array_equal(getattr(again, name), getattr(result.table, name)), name
    twice = sketch.StrokeTable.concatenate([result.table, sketch.StrokeTable.empty(),
                                            result.table])
    assert [(s.stroke_type, s.profile, s.first_cell) for s in twice.strokes()] == \
        [(s.stroke_type, s.profile, s.first_cell) for s in result.strokes] * 2
    assert all(np.array_equal(a, b) for s, t in zip(twice.strokes(), result.strokes * 2)
               for a, b in zip(s.layout_parts + [s.map_xyz], t.layout_parts + [t.map_xyz]))


def test_horizon_is_the_farthest_profile_with_elevations():
    """A nodata collar leaves the grid's last rows empty: the horizon is the farthest row
    that has elevations, from the south row 1 here (row 0, the northern edge, is empty)."""
    rng = np.random.default_rng(2)
    z = rng.random((12, 10)) * 50
    z[0, :] = np.nan
    z[1, :3] = np.nan
    result = run(z, 10.0, views.SOUTH, tolerances=(1.0,) * 4, mode=sketch.SHARE)
    horizon = [s for s in result.strokes if s.stroke_type == sketch.HORIZON]
    assert [(s.profile, s.first_cell, s.last_cell) for s in horizon] == [(10, 3, 9)]
    y_row1 = 12 * 10.0 - 1.5 * 10.0  # centre of row 1 on the map
    assert np.allclose(horizon[0].map_xyz[:, 1], y_row1)


def test_progress_moves_through_the_hidden_lines_and_cancels_there():
    """The hidden-line pass is the sketch's longest step on a big DEM: its progress lies
    between 5 % and 30 %, and a cancel there stops the sketch."""
    rng = np.random.default_rng(5)
    z = np.cumsum(rng.normal(0, 3, (300, 40)), axis=0)
    row, col = rating.rate_dem(z, row_spacing=30.0, col_spacing=30.0)
    params = sketch.SketchParams(view=views.SOUTH, tolerance_mode=sketch.VALUE,
                                 tolerances=(1e4,) * 4)
    seen = []
    sketch.sketch(grid_for(z, 30.0), row, col, params, progress=seen.append)
    inside = [f for f in seen if 0.05 < f < 0.3]
    assert len(inside) >= 10 and inside == sorted(inside)

    def cancel_in_hidden_lines(fraction):
        return not 0.1 < fraction < 0.3

    with pytest.raises(Cancelled):
        sketch.sketch(grid_for(z, 30.0), row, col, params, progress=cancel_in_hidden_lines)


def test_hidden_lines_clip_the_profiles_behind_a_peak():
    """A peak on the front profile hides the middle of the two flat profiles behind it;
    worked by hand from SPEC section 5 (view from the south, 10 m cells, separation 10,
    VE 1, z_min 0, Y0 0): the layout holds the visible parts only, cut where they meet the
    peak's flanks."""
    z = np.array([[0, 0, 0, 0, 0],      # d = 2, the horizon: Y = 25
                  [0, 0, 0, 0, 0],      # d = 1: Y = 15
                  [0, 0, 50, 0, 0.0]])  # d = 0, the front: Y = [5, 5, 55, 5, 5]
    result = run(z, 10.0, views.SOUTH, tolerances=(1.0,) * 4, separation=10.0,
                 vertical_exaggeration=1.0)
    parts = {(s.stroke_type, s.profile): [p.tolist() for p in s.layout_parts]
             for s in result.strokes}
    # The front's flanks: Y = 5 + 50 (u - 1.5) on [1.5, 2.5], 55 - 50 (u - 2.5) on [2.5, 3.5].
    # They cross Y = 15 at u = 1.7 and 3.3, Y = 25 at u = 1.9 and 3.1 (X = 10 u).
    # Column 2 read north to south is [0, 0, 50]: its middle cell (d = 1) has area
    # 0.5 * (0 * 2 - 50 * 1) = -25, rating -250, a -parallel core cell; full extension takes
    # in cells 1 and 3 (rating 0), so the stroke runs from u = 1.0 to 4.0 along Y = 15.
    assert parts[("-parallel", 1)] == [[[10.0, 15.0], [15.0, 15.0], [17.0, 15.0]],
                                       [[33.0, 15.0], [35.0, 15.0], [40.0, 15.0]]]
    # The horizon, cell centre to cell centre (u = 0.5 to 4.5).
    assert parts[("horizon", 2)] == [[[5.0, 25.0], [15.0, 25.0], [19.0, 25.0]],
                                     [[31.0, 25.0], [35.0, 25.0], [45.0, 25.0]]]
    # Nothing hides the front: its strokes are whole.  Row [0, 0, 50, 0, 0]: A1 = A3 = -25
    #   go first (cell 1 -> -250; A3 = A(2,3,4) = -25 -> cell 3 -> -250), then cell 2 with
    #   A(0,2,4) = 0.5 * (50 * 4) = 100 -> 1000.  +orthogonal: cell 2, extended minimally to
    #   the right, from the midpoint u = 2.0 (Y 30) to u = 4.0.
    assert parts[("+orthogonal", 0)] == [[[20.0, 30.0], [25.0, 55.0], [35.0, 5.0],
                                          [40.0, 5.0]]]


def test_share_tolerance_prefilter_changes_nothing():
    """On big grids (a panorama's millions of samples) the share's boundary is found among
    the largest magnitudes only, found from a sample: the tolerance is the full partition's,
    ties, NaN and zeros included, and when every magnitude kept is the boundary's value."""
    rng = np.random.default_rng(11)
    grids = [rng.normal(size=(400, 1000)),
             rng.integers(-40, 40, size=(700, 700)).astype(float),
             np.round(rng.exponential(size=(500, 600)) * 4) * rng.choice([-1.0, 1.0], (500, 600))]
    holes = rng.normal(size=(600, 600))
    holes[rng.random(holes.shape) < 0.3] = np.nan
    holes[rng.random(holes.shape) < 0.2] = 0.0
    grids.append(holes)
    plateau = np.concatenate((np.full(100, 5.0), np.full(200000, 3.0),
                              rng.random(299900)))  # the boundary value fills the prefilter
    grids.append(plateau.reshape(500, 1000))
    prefiltered = 0
    for values in grids:
        for sign in (1, -1):
            magnitude = sign * values[np.isfinite(values)]
            magnitude = magnitude[magnitude > 0]
            n_valid = int(np.isfinite(values).sum())
            for share in (0.01, 0.2, 1.0, 2.5, 7.0, 30.0):
                target = int(round(share / 100.0 * n_valid))
                if not 0 < target < magnitude.size:
                    continue
                full = corecells._share_boundary(magnitude, target, None)
                assert corecells.tolerance_for_share(values, sign, share) == full
                prefiltered += corecells._prefilter_floor(magnitude, target) is not None
    assert prefiltered >= 20  # the fast path was taken, not only the full one
