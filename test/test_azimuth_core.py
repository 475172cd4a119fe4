"""Any view direction, depth cueing and depth-dependent detail in core (issue 6).

Oracles: the cardinal views (which the rotated grid must reproduce at 0/90/180/270 degrees), a
scalar bilinear interpolation written here from its definition, the DEM's extent, and a
brute-force envelope of the nearer profiles for the hidden-line invariant.
"""
import math

import numpy as np
import pytest

from terrain_sketch.core import azimuth, corecells, depth, rating, sketch, views

CARDINAL = ((180.0, views.SOUTH), (270.0, views.WEST), (0.0, views.NORTH), (90.0, views.EAST))


def grid_for(z, cell, x0=500000.0, y0=4200000.0):
    n_rows = z.shape[0]
    return sketch.Grid(z=z, geotransform=(x0, cell, 0.0, y0 + n_rows * cell, 0.0, -cell),
                       cell_width=cell, cell_height=cell)


def strokes_table(result):
    return [(s.stroke_type, s.profile, s.first_cell, s.last_cell, s.n_cells, s.n_core,
             s.max_rating) for s in result.strokes]


def read_real(shared_data, name="real/bigtujunga_crop600.tif", window=None):
    gdal = pytest.importorskip("osgeo.gdal")
    ds = gdal.Open(str(shared_data / name))
    band = ds.GetRasterBand(1)
    z = band.ReadAsArray().astype(np.float64)
    nodata = band.GetNoDataValue()
    if nodata is not None:
        z[z == nodata] = np.nan
    gt = list(ds.GetGeoTransform())
    if window is not None:
        r0, r1, c0, c1 = window
        z = z[r0:r1, c0:c1]
        gt[0] += c0 * gt[1]
        gt[3] += r0 * gt[5]
    return z, tuple(gt)


def real_grid(z, gt):
    return sketch.Grid(z=z, geotransform=gt, cell_width=gt[1], cell_height=-gt[5])


# ---------------------------------------------------------------- directions and the grid

def test_azimuths_normalise_and_name_the_sides():
    assert azimuth.normalise(-90) == 270.0 and azimuth.normalise(360) == 0.0
    assert azimuth.normalise(540) == 180.0 and azimuth.normalise(359.5) == 359.5
    assert [azimuth.cardinal_view(a) for a, _ in CARDINAL] == [v for _, v in CARDINAL]
    assert azimuth.cardinal_view(360) == views.NORTH and azimuth.cardinal_view(225) is None
    with pytest.raises(ValueError):
        azimuth.normalise(float("nan"))


@pytest.mark.parametrize("az, right, forward", [
    # From the south: right is east, the line of sight north.  SPEC 2: from the north left is
    # east (right west), from the west left is north (right south), from the east right north.
    (180, (1, 0), (0, 1)), (0, (-1, 0), (0, -1)), (270, (0, -1), (1, 0)), (90, (0, 1), (-1, 0)),
    # From the south-west the viewer looks north-east, right is south-east.
    (225, (math.sqrt(0.5), -math.sqrt(0.5)), (math.sqrt(0.5), math.sqrt(0.5))),
])
def test_directions_by_hand(az, right, forward):
    r, f = azimuth.directions(az)
    np.testing.assert_allclose(r, right, atol=1e-15)
    np.testing.assert_allclose(f, forward, atol=1e-15)


@pytest.mark.parametrize("az, view", CARDINAL)
def test_cardinal_rotation_is_the_dem_reindexed_bit_for_bit(az, view):
    """At multiples of 90 degrees the rotated grid's view from its south is the cardinal view
    grid itself, every value exact (weights 0 and 1), nodata where the DEM has it."""
    rng = np.random.default_rng(int(az))
    z = rng.random((17, 23)) * 1000
    z[4:7, 9:12] = np.nan
    g = grid_for(z, 30.0)
    rot = azimuth.plan(z.shape, g.geotransform, 30.0, 30.0, az)
    values, ok = azimuth.resample(rot, z)
    expected = views.to_view(z, view)
    assert values[::-1].shape == expected.shape
    np.testing.assert_array_equal(values[::-1], expected)
    np.testing.assert_array_equal(ok[::-1], np.isfinite(expected))


def bilinear_oracle(z, col_f, row_f):
    """Bilinear interpolation on cell centres at fractional DEM (col, row), from the definition:
    positions clamped onto the outer centres; None when outside the extent or when a cell of
    non-zero weight is nodata."""
    n_rows, n_cols = z.shape
    if not (0 <= col_f <= n_cols and 0 <= row_f <= n_rows):
        return None
    x = min(max(col_f - 0.5, 0.0), n_cols - 1.0)
    y = min(max(row_f - 0.5, 0.0), n_rows - 1.0)
    i, j = min(int(math.floor(y)), n_rows - 2), min(int(math.floor(x)), n_cols - 2)
    fy, fx = y - i, x - j
    total = 0.0
    for di, wy in ((0, 1 - fy), (1, fy)):
        for dj, wx in ((0, 1 - fx), (1, fx)):
            if wy * wx > 0:
                v = z[i + di, j + dj]
                if not math.isfinite(v):
                    return None
                total += wy * wx * v
    return total


@pytest.mark.parametrize("az", [30.0, 135.0, 200.0, 301.7])
def test_resampling_is_bilinear_with_strict_nodata(az):
    rng = np.random.default_rng(7)
    z = rng.random((19, 26)) * 100
    z[rng.random(z.shape) < 0.05] = np.nan
    g = grid_for(z, 10.0)
    rot = azimuth.plan(z.shape, g.geotransform, 10.0, 10.0, az)
    values, ok = azimuth.resample(rot, z)
    n_rows, n_cols = rot.shape
    checked = 0
    for r in range(n_rows):
        for c in range(n_cols):
            col_f, row_f = rot.dem_position(c + 0.5, r + 0.5)
            want = bilinear_oracle(z, float(col_f), float(row_f))
            if want is None:
                assert not ok[r, c] and np.isnan(values[r, c])
            else:
                assert ok[r, c] and values[r, c] == pytest.approx(want, rel=1e-12, abs=1e-9)
                checked += 1
    # About as many valid cells as the DEM (same cell size), minus those next to voids.
    assert 0.7 * np.isfinite(z).sum() < checked < 1.1 * z.size


def test_rotated_geotransform_is_the_inverse_rotation():
    """The rotated grid's geotransform takes a cell centre to the map point whose DEM position
    ``dem_position`` gives, and moves one cell along the viewer's right per column and one cell
    towards the viewer per row."""
    z = np.zeros((10, 12))
    g = grid_for(z, 25.0, x0=1000.0, y0=2000.0)
    rot = azimuth.plan(z.shape, g.geotransform, 25.0, 25.0, 225.0)
    x0, a, b, y0, c, e = rot.geotransform
    s = 25.0 * math.sqrt(0.5)
    np.testing.assert_allclose((a, c), (s, -s), atol=1e-9)      # right: south-east
    np.testing.assert_allclose((b, e), (-s, -s), atol=1e-9)     # next row: towards the viewer
    for col, row in ((0.5, 0.5), (3.5, 7.5), (10.0, 2.0)):
        cf, rf = rot.dem_position(col, row)
        gx, gy = g.geotransform[0] + cf * 25.0, g.geotransform[3] - rf * 25.0
        assert x0 + col * a + row * b == pytest.approx(gx)
        assert y0 + col * c + row * e == pytest.approx(gy)


# ---------------------------------------------------------------- the rotated sketch

@pytest.mark.parametrize("az, view", CARDINAL)
def test_cardinal_azimuths_through_the_resampling_equal_the_sides_exactly(az, view):
    """Without ties in the ratings (real-valued elevations) the rotated path at 0/90/180/270
    degrees gives the cardinal sketch stroke for stroke, on the map and in the layout."""
    rng = np.random.default_rng(11)
    z = rng.random((21, 28)) * 80 + np.linspace(0, 40, 28)[None, :]
    z[8:10, 5:9] = np.nan
    g = grid_for(z, 10.0)
    params = sketch.SketchParams(tolerance_mode=sketch.SHARE, horizon=False)
    row, col = rating.rate_dem(z, row_spacing=10.0, col_spacing=10.0)
    want = sketch.sketch(g, row, col, sketch.SketchParams(
        view=view, tolerance_mode=sketch.SHARE, horizon=False))
    got = azimuth.sketch_rotated(g, z, np.isfinite(z), params, az).result
    # Ratings along columns and along rows may differ in the last bit (the kernel's order of
    # operations), nothing else.
    assert [t[:-1] for t in strokes_table(got)] == [t[:-1] for t in strokes_table(want)]
    np.testing.assert_allclose([t[-1] for t in strokes_table(got)],
                               [t[-1] for t in strokes_table(want)], rtol=1e-12)
    assert len(want.strokes) > 20
    for a, b in zip(got.strokes, want.strokes):
        np.testing.assert_array_equal(a.map_xyz, b.map_xyz)
        assert len(a.layout_parts) == len(b.layout_parts)
        for p, q in zip(a.layout_parts, b.layout_parts):
            np.testing.assert_array_equal(p, q)


def stroke_cover(result, shape):
    """Per stroke type, the view-grid cells its strokes cover."""
    out = {}
    for s in result.strokes:
        m = out.setdefault(s.stroke_type, np.zeros(shape, bool))
        m[s.profile, s.first_cell:s.last_cell + 1] = True
    return out


@pytest.mark.parametrize("az, view", CARDINAL[1:])
def test_cardinal_azimuths_on_a_real_dem_jittered_are_exact(shared_data, az, view):
    """A real DEM with its ties broken (a jitter of a millimetre): the rotated path at 0/90/270
    degrees is the north/east/west sketch stroke for stroke."""
    z, gt = read_real(shared_data, window=(100, 260, 200, 380))
    z = z + np.random.default_rng(0).uniform(-1e-3, 1e-3, z.shape)
    g = real_grid(z, gt)
    row, col = rating.rate_dem(z, row_spacing=g.cell_width, col_spacing=g.cell_height)
    want = sketch.sketch(g, row, col, sketch.SketchParams(view=view))
    got = azimuth.sketch_rotated(g, z, np.isfinite(z), sketch.SketchParams(), az).result
    assert [t[:-1] for t in strokes_table(got)] == [t[:-1] for t in strokes_table(want)]
    assert len(want.strokes) > 500


@pytest.mark.parametrize("az, view", CARDINAL[1:])
def test_cardinal_azimuths_on_a_real_dem_up_to_tie_breaking(shared_data, az, view):
    """On the integer elevations themselves the ratings tie, and the rotated grid is rated from
    the viewer's left while the cardinal views reuse the DEM's west-east and north-south
    ratings: reversed profiles break ties the other way (about a fifth of the cells here get
    another rating under the monotone rule).  Core-cell counts still agree within 1 % and the
    strokes cover mostly the same cells."""
    z, gt = read_real(shared_data, window=(100, 260, 200, 380))
    g = real_grid(z, gt)
    row, col = rating.rate_dem(z, row_spacing=g.cell_width, col_spacing=g.cell_height)
    want = sketch.sketch(g, row, col, sketch.SketchParams(view=view))
    got = azimuth.sketch_rotated(g, z, np.isfinite(z), sketch.SketchParams(), az).result
    for a, b in zip(got.stats, want.stats):
        assert abs(a.n_core - b.n_core) <= max(2, 0.01 * b.n_core), (a, b)
    shape = views.to_view(z, view).shape
    ours, theirs = stroke_cover(got, shape), stroke_cover(want, shape)
    assert ours.keys() == theirs.keys()
    for kind in theirs:
        overlap = (ours[kind] & theirs[kind]).sum() / (ours[kind] | theirs[kind]).sum()
        assert overlap > 0.6, (kind, overlap)
    assert np.array_equal(ours[sketch.HORIZON], theirs[sketch.HORIZON])


def test_a_hair_off_the_east_is_close_to_the_east(shared_data):
    """89.9 degrees samples between the cells (up to 0.3 cells off at the far side): the sketch
    changes a little, not wholesale."""
    z, gt = read_real(shared_data, window=(100, 260, 200, 380))
    g = real_grid(z, gt)
    row, col = rating.rate_dem(z, row_spacing=g.cell_width, col_spacing=g.cell_height)
    east = sketch.sketch(g, row, col, sketch.SketchParams(view=views.EAST))
    near = azimuth.sketch_rotated(g, z, np.isfinite(z), sketch.SketchParams(), 89.9).result
    for a, b in zip(near.stats, east.stats):
        assert abs(a.n_core - b.n_core) <= 0.05 * b.n_core, (a, b)


def inside_extent(xy, gt, shape, slack=1e-6):
    x0, dx, _, y0, _, dy = gt
    x1, y1 = x0 + shape[1] * dx, y0 + shape[0] * dy
    return ((xy[:, 0] >= min(x0, x1) - slack) & (xy[:, 0] <= max(x0, x1) + slack)
            & (xy[:, 1] >= min(y0, y1) - slack) & (xy[:, 1] <= max(y0, y1) + slack))


@pytest.mark.parametrize("az", [135.0, 30.0, 250.0])
def test_rotated_strokes_stay_on_the_dem_at_their_elevation(shared_data, az):
    """Every vertex of every stroke (and of the horizon) carried back to the map lies inside the
    DEM's extent, and its z is the DEM's bilinear elevation at that map point (so position and
    height were carried back consistently)."""
    z, gt = read_real(shared_data, window=(0, 150, 0, 200))
    g = real_grid(z, gt)
    done = azimuth.sketch_rotated(g, z, np.isfinite(z), sketch.SketchParams(), az)
    assert len(done.result.strokes) > 100
    x0, dx, _, y0, _, dy = gt
    checked = 0
    for s in done.result.strokes:
        xyz = s.map_xyz
        assert inside_extent(xyz, gt, z.shape).all(), s
        for x, y, h in xyz[:: max(1, len(xyz) // 4)]:
            # Stroke ends are midpoints between two cells (their mean elevation): check z at
            # the rotated grid's cell centres.
            want = bilinear_oracle(z, (x - x0) / dx, (y - y0) / dy)
            if want is not None and _at_a_cell_centre(done, x, y):
                assert h == pytest.approx(want, rel=1e-9)
                checked += 1
    assert checked > 200


@pytest.mark.parametrize("az", [40.0, 160.0])
def test_rotated_strokes_never_stand_on_nodata(shared_data, az):
    """The San Francisco South DEM has a collar of nodata: every stroke vertex at a cell
    centre of the rotated grid lies in a valid DEM cell (the strict nodata rule)."""
    z, gt = read_real(shared_data, name="real/sanfranciscos.dem")
    assert np.isnan(z).sum() > 1000
    g = real_grid(z * 0.3048, gt)
    done = azimuth.sketch_rotated(g, z, np.isfinite(z), sketch.SketchParams(), az,
                                  z_factor=0.3048)
    x0, dx, _, y0, _, dy = gt
    checked = 0
    for s in done.result.strokes:
        for x, y, h in s.map_xyz:
            if _at_a_cell_centre(done, x, y):
                r, c = int((y - y0) // dy), int((x - x0) // dx)
                assert np.isfinite(z[r, c]), (s.stroke_type, x, y)
                checked += 1
    assert checked > 5000


def _at_a_cell_centre(done, x, y):
    """Is the map point (x, y) a cell centre of the rotated grid?"""
    x0, a, b, y0, c, e = done.rotation.geotransform
    det = a * e - b * c
    col = ((x - x0) * e - (y - y0) * b) / det
    row = ((y - y0) * a - (x - x0) * c) / det
    return abs(col % 1 - 0.5) < 1e-6 and abs(row % 1 - 0.5) < 1e-6


def drawn_heights(done, params):
    """The layout height of every cell of the rotated grid's view grid (SPEC section 5)."""
    zv = views.to_view(done.grid.z, views.SOUTH)
    x0, y0 = done.grid.lower_left()
    d = np.arange(zv.shape[0])[:, None]
    return zv, x0, (y0 + (d + 0.5) * done.result.separation
                    + params.vertical_exaggeration * (zv - np.nanmin(zv)))


@pytest.mark.parametrize("az", [135.0, 30.0])
def test_hidden_line_invariant_in_the_rotated_frame(shared_data, az):
    """Brute force on the rotated grid: a layout vertex of profile d is never below a nearer
    profile drawn at the same X (visible), and a point of a stroke's profile drawn strictly
    above every nearer profile is covered by one of the stroke's layout parts (nothing visible
    is dropped)."""
    z, gt = read_real(shared_data, window=(300, 420, 250, 400))
    g = real_grid(z, gt)
    params = sketch.SketchParams(separation=2.0)
    done = azimuth.sketch_rotated(g, z, np.isfinite(z), params, az)
    zv, x0, Y = drawn_heights(done, params)
    h = done.grid.cell_width
    u = np.arange(zv.shape[1]) + 0.5

    def envelope(d, X):
        """Highest nearer profile (index < d) at layout X, -inf where none is drawn."""
        best = np.full(np.shape(X), -np.inf)
        k = (np.asarray(X) - x0) / h - 0.5
        k0 = np.floor(k).astype(int)
        t = k - k0
        ok = (k0 >= 0) & (k0 + 1 < zv.shape[1])
        k0c = np.clip(k0, 0, zv.shape[1] - 2)
        for e in range(d):
            y = (1 - t) * Y[e, k0c] + t * Y[e, k0c + 1]
            best = np.where(ok & np.isfinite(y), np.maximum(best, y), best)
        return best

    rng = np.random.default_rng(1)
    sample = [s for s in done.result.strokes if s.stroke_type != sketch.HORIZON]
    sample = [sample[i] for i in rng.choice(len(sample), size=min(150, len(sample)),
                                            replace=False)]
    visible = hidden = 0
    for s in sample:
        for part in s.layout_parts:
            # Inside each segment: a part may end touching the end of a nearer profile that
            # stops there (nodata beyond: the footprint's edge), the closure of layout.py.
            a, b = part[:-1], part[1:]
            inner = np.concatenate([a + f * (b - a) for f in (0.01, 0.5, 0.99)])
            env = envelope(s.profile, inner[:, 0])
            assert np.all(inner[:, 1] >= env - 1e-6), s
        # Points along the stroke's range of its profile, away from cut points.
        lo, hi = s.first_cell + 0.5, s.last_cell + 0.5
        us = rng.uniform(lo, hi, size=60) if hi > lo else np.array([lo])
        X = x0 + us * h
        y = np.interp(us, u, Y[s.profile])
        env = envelope(s.profile, X)
        for xi, yi, ei in zip(X, y, env):
            if yi > ei + 1e-6:
                visible += 1
                assert any(p[0, 0] - 1e-9 <= xi <= p[-1, 0] + 1e-9 for p in s.layout_parts), s
            elif yi < ei - 1e-6:
                hidden += 1
    assert visible > 200 and hidden > 200


def test_rotated_horizon_runs_along_the_back_edge(shared_data):
    """The horizon of a rotated view passes through the farthest valid cell of each column of
    the rotated grid (its back edge), not along one row, which would be a corner's stub."""
    z, gt = read_real(shared_data, window=(0, 120, 0, 160))
    g = real_grid(z, gt)
    done = azimuth.sketch_rotated(g, z, np.isfinite(z), sketch.SketchParams(), 225.0)
    horizon = [s for s in done.result.strokes if s.stroke_type == sketch.HORIZON]
    assert len(horizon) == 1
    valid_view = np.isfinite(views.to_view(done.grid.z, views.SOUTH))
    cols = np.flatnonzero(valid_view.any(axis=0))
    assert (horizon[0].first_cell, horizon[0].last_cell) == (cols[0], cols[-1])
    farthest = valid_view.shape[0] - 1 - np.argmax(valid_view[::-1], axis=0)
    col_f, row_f = views.grid_position(views.SOUTH, done.grid.z.shape, farthest[cols],
                                       cols + 0.5)
    x0, a, b, y0, c, e = done.rotation.geotransform
    np.testing.assert_allclose(horizon[0].map_xyz[:, 0], x0 + col_f * a + row_f * b)
    np.testing.assert_allclose(horizon[0].map_xyz[:, 1], y0 + col_f * c + row_f * e)
    assert horizon[0].layout_parts, "the back edge is the top of the drawing somewhere"
    # Everything else is nearer: where the horizon is drawn, no profile is drawn higher.
    zv, x0, Y = drawn_heights(done, sketch.SketchParams())
    h = done.grid.cell_width
    for part in horizon[0].layout_parts:
        a, b = part[:-1], part[1:]
        inner = np.concatenate([a + f * (b - a) for f in (0.01, 0.5, 0.99)])
        k = (inner[:, 0] - x0) / h - 0.5
        k0 = np.clip(np.floor(k).astype(int), 0, zv.shape[1] - 2)
        t = k - k0
        every = (1 - t) * Y[:, k0] + t * Y[:, k0 + 1]
        assert np.all(inner[:, 1] >= np.nanmax(every, axis=0) - 1e-6)


def test_back_edge_horizon_is_the_back_profile_on_a_full_dem():
    rng = np.random.default_rng(4)
    z = rng.random((15, 18)) * 50
    g = grid_for(z, 10.0)
    row, col = rating.rate_dem(z, row_spacing=10.0, col_spacing=10.0)
    plain = sketch.sketch(g, row, col, sketch.SketchParams())
    edge = sketch.sketch(g, row, col, sketch.SketchParams(horizon_back_edge=True))
    (a,), (b,) = ([s for s in r.strokes if s.stroke_type == sketch.HORIZON]
                  for r in (plain, edge))
    assert (a.profile, a.first_cell, a.last_cell) == (b.profile, b.first_cell, b.last_cell)
    np.testing.assert_array_equal(a.map_xyz, b.map_xyz)
    for p, q in zip(a.layout_parts, b.layout_parts):
        np.testing.assert_array_equal(p, q)
    assert strokes_table(plain) == strokes_table(edge)


def test_rating_is_cached_per_azimuth():
    rng = np.random.default_rng(2)
    z = rng.random((20, 20)) * 100
    g = grid_for(z, 10.0)
    cache = azimuth.RatingCache()
    args = (g, z, np.isfinite(z), sketch.SketchParams())
    first = azimuth.sketch_rotated(*args, 225.0, cache=cache, cache_key="dem")
    again = azimuth.sketch_rotated(*args, 225.0 + 360.0, cache=cache, cache_key="dem")
    other = azimuth.sketch_rotated(*args, 135.0, cache=cache, cache_key="dem")
    assert (first.cached, again.cached, other.cached) == (False, True, False)
    assert strokes_table(first.result) == strokes_table(again.result)
    assert again.row_rating is first.row_rating and len(cache) == 2
    assert not first.row_rating.flags.writeable
    uncached = azimuth.sketch_rotated(*args, 225.0)
    assert not uncached.cached and strokes_table(uncached.result) == strokes_table(first.result)


def test_rating_cache_keeps_to_its_budget():
    cache = azimuth.RatingCache(max_entries=3, max_bytes=3000)
    block = lambda: (np.zeros(125),)  # noqa: E731 -- 1000 bytes
    for key in "abc":
        cache.put(key, block())
    assert len(cache) == 3
    cache.get("a")                      # a is now the most recently used
    cache.put("d", block())             # evicts b
    assert cache.get("b") is None and cache.get("a") is not None
    cache.put("big", (np.zeros(1000),))  # over the whole budget: not kept
    assert cache.get("big") is None and len(cache) == 3


# ---------------------------------------------------------------- depth

def test_profile_depth_by_hand():
    valid = np.zeros((6, 3), dtype=bool)
    valid[1:5, 1] = True  # profiles 1..4 hold cells; 0 and 5 are empty corners
    np.testing.assert_allclose(depth.profile_depth(valid), [0, 0, 1 / 3, 2 / 3, 1, 1])
    assert depth.profile_depth(np.ones((1, 4), bool)).tolist() == [0.0]
    np.testing.assert_allclose(depth.raised_tolerance(100.0, [0, 0.5, 1], 2.0), [100, 200, 300])
    with pytest.raises(ValueError):
        depth.raised_tolerance(1.0, [0.0], -1.0)


@pytest.mark.parametrize("az", [None, 225.0])
def test_depth_is_monotone_with_profile_order(shared_data, az):
    z, gt = read_real(shared_data, window=(0, 120, 0, 160))
    g = real_grid(z, gt)
    params = sketch.SketchParams()
    if az is None:
        row, col = rating.rate_dem(z, row_spacing=g.cell_width, col_spacing=g.cell_height)
        result = sketch.sketch(g, row, col, params)
    else:
        result = azimuth.sketch_rotated(g, z, np.isfinite(z), params, az).result
    pairs = sorted((s.profile, s.depth) for s in result.strokes
                   if s.stroke_type != sketch.HORIZON)
    depths = [dp for _, dp in pairs]
    assert depths == sorted(depths) and 0.0 <= depths[0] and depths[-1] <= 1.0
    assert depths[0] < 0.15 and depths[-1] > 0.85
    by_profile = {}
    for p, dp in pairs:
        assert by_profile.setdefault(p, dp) == dp  # one depth per profile
    assert all(s.depth == 1.0 for s in result.strokes if s.stroke_type == sketch.HORIZON)


def test_depth_dependent_detail_thins_the_back_not_the_front(shared_data):
    """tol(d) = tol (1 + s depth(d)): the front profile keeps its core cells, every profile keeps
    a subset of them, the back loses most, and the counts are those of the raised tolerance."""
    z, gt = read_real(shared_data, window=(0, 200, 0, 200))
    g = real_grid(z, gt)
    row, col = rating.rate_dem(z, row_spacing=g.cell_width, col_spacing=g.cell_height)
    orth, par = views.orthogonal_and_parallel(row, col, views.SOUTH)
    flat = sketch.sketch(g, row, col, sketch.SketchParams(horizon=False))
    deep = sketch.sketch(g, row, col, sketch.SketchParams(horizon=False, depth_detail=3.0))
    dep = depth.profile_depth(np.isfinite(orth))
    n = z.shape[0]
    for i, (a, b) in enumerate(zip(flat.stats, deep.stats)):
        assert a.tolerance == b.tolerance  # the share sets the front's tolerance
        r = par if corecells.USES_PARALLEL[i] else orth
        sign = corecells.SIGNS[i]
        base = sign * r > a.tolerance
        raised = sign * r > a.tolerance * (1 + 3.0 * dep)[:, None]
        assert b.n_core == raised.sum() < a.n_core
        assert np.array_equal(base[0], raised[0]) and not np.any(raised & ~base)
        kept = [raised[q].sum() / max(base[q].sum(), 1)
                for q in (slice(0, n // 4), slice(n // 4, n // 2), slice(n // 2, 3 * n // 4),
                          slice(3 * n // 4, n))]
        assert kept[0] > kept[-1], kept
        assert raised[-1].sum() <= base[-1].sum()
    n_back = lambda r: sum(1 for s in r.strokes if s.depth > 0.75)  # noqa: E731
    assert n_back(deep) < n_back(flat)


def test_depth_detail_on_homogeneous_terrain_keeps_a_falling_share():
    """Rows repeat every 8 profiles, so every band of 8 profiles holds the same row ratings:
    the share of the orthogonal core cells kept falls band by band towards the back."""
    rng = np.random.default_rng(21)
    z = np.tile(rng.random((8, 40)) * 100, (8, 1))
    g = grid_for(z, 10.0)
    row, col = rating.rate_dem(z, row_spacing=10.0, col_spacing=10.0)
    orth, _ = views.orthogonal_and_parallel(row, col, views.SOUTH)
    params = sketch.SketchParams(tolerance_mode=sketch.SHARE, tolerances=(2.5, 10.0, 10.0, 1.3),
                                 horizon=False, depth_detail=1.0)
    result = sketch.sketch(g, row, col, params)
    dep = depth.profile_depth(np.isfinite(orth))
    for i in (1, 2):  # +orthogonal, -orthogonal
        sign, tol = corecells.SIGNS[i], result.stats[i].tolerance
        raised = sign * orth > tol * (1 + dep)[:, None]
        per_band = raised.reshape(8, 8, -1).sum(axis=(1, 2))
        assert per_band.sum() == result.stats[i].n_core
        assert np.all(np.diff(per_band) <= 0) and per_band[-1] < per_band[0], per_band


def test_depth_detail_zero_is_the_thesis_sketch():
    rng = np.random.default_rng(9)
    z = rng.random((20, 25)) * 100
    g = grid_for(z, 10.0)
    row, col = rating.rate_dem(z, row_spacing=10.0, col_spacing=10.0)
    a = sketch.sketch(g, row, col, sketch.SketchParams())
    b = sketch.sketch(g, row, col, sketch.SketchParams(depth_detail=0.0))
    assert strokes_table(a) == strokes_table(b)
    for s in a.strokes:
        assert s.depth == pytest.approx(s.profile / 19)
