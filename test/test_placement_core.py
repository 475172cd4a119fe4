"""core.placement (SPEC section 9) against truth written out here: the view rule and the
rotated grid's sampling for the frames, a plain bilinear interpolation, the sketch's own
profiles, and a brute-force hidden-line test (the highest nearer profile at each X, found by
looping over the profiles) on a fine sampling of every placed line.

Views: the four sides, two azimuths, a geographic DEM (non-square cells in degrees), DEMs with
nodata holes; the placed copy of every stroke of a sketch must coincide with the stroke as the
sketch drew it, hidden parts included.
"""
import math

import numpy as np
import pytest

SOUTH, WEST, NORTH, EAST, ANY = 0, 1, 2, 3, 4
GT = (500000.0, 30.0, 0.0, 4200000.0, 0.0, -30.0)
GEO_GT = (-71.5, 1 / 1200, 0.0, 44.5, 0.0, -1 / 1200)  # SRTM3 cells
VIEWS = [(SOUTH, None), (WEST, None), (NORTH, None), (EAST, None), (ANY, 225.0),
         (ANY, 30.0)]
IDS = ["south", "west", "north", "east", "az225", "az30"]


def terrain(rows, cols, seed=1):
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:rows, 0:cols]
    return (300 + 80 * np.sin(x / 5.0) * np.cos(y / 6.0) + 40 * np.sin((x + y) / 7.0)
            + rng.normal(0, 4, (rows, cols)))


class Truth:
    """The view written out independently of core.placement: where a DEM position lies in the
    frame, its elevation, its drawn position, and the brute-force outline."""

    def __init__(self, dem, valid, gt, cell_w, cell_h, view, az, ve=3.0, sep=None,
                 origin=(0.0, 0.0)):
        from terrain_sketch.core import azimuth

        self.dem, self.valid, self.gt = dem, valid, gt
        n_rows, n_cols = dem.shape
        self.view, self.rot = view, None
        if view == ANY:
            self.rot = azimuth.plan(dem.shape, gt, cell_w, cell_h, az)
            zr, ok = azimuth.resample(self.rot, dem, valid)
            z_view = np.where(ok, zr, np.nan)[::-1]
            self.along = self.across = self.rot.cell_size
        else:
            z = np.where(valid, dem, np.nan)
            z_view = {SOUTH: z[::-1, :], NORTH: z[:, ::-1], WEST: z.T, EAST: z.T[::-1, ::-1]}[view]
            self.along = cell_w if view in (SOUTH, NORTH) else cell_h
            self.across = cell_h if view in (SOUTH, NORTH) else cell_w
        self.sep = sep if sep else self.across / 5.0
        self.ve, self.origin = ve, origin
        self.z_min = float(np.nanmin(z_view))
        D = z_view.shape[0]
        self.Y = (origin[1] + (np.arange(D)[:, None] + 0.5) * self.sep
                  + ve * (z_view - self.z_min))
        finite = self.Y[np.isfinite(self.Y)]
        self.height = finite.max() - finite.min()

    def frame(self):
        from terrain_sketch.core import placement

        return placement.ObliqueFrame(
            self.dem, self.valid, z_factor=1.0, geotransform=self.gt, view=self.view,
            azimuth_deg=self.rot.azimuth if self.rot else 180.0,
            cell_width=self._cell[0], cell_height=self._cell[1], origin=self.origin,
            separation=self.sep, cell_along=self.along, vertical_exaggeration=self.ve,
            height_scale=1.0, z_min=self.z_min)

    def dem_pos(self, u, v):
        """(col, row) of frame (u, v): SPEC section 2's rule or the rotated grid's sampling."""
        n_rows, n_cols = self.dem.shape
        if self.rot is not None:
            return self.rot.dem_position(u, self.rot.shape[0] - v)
        return {SOUTH: (u, n_rows - v), NORTH: (n_cols - u, v), WEST: (v, u),
                EAST: (n_cols - v, n_rows - u)}[self.view]

    def frame_of_map(self, x, y):
        col = (x - self.gt[0]) / self.gt[1]
        row = (y - self.gt[3]) / self.gt[5]
        # invert dem_pos (affine) numerically from three probes
        c0, r0 = self.dem_pos(0.0, 0.0)
        cu, ru = self.dem_pos(1.0, 0.0)
        cv, rv = self.dem_pos(0.0, 1.0)
        A = np.array([[cu - c0, cv - c0], [ru - r0, rv - r0]], dtype=float)
        u, v = np.linalg.solve(A, np.array([col - c0, row - r0], dtype=float))
        return u, v

    def elevation(self, col, row):
        """Bilinear between the four surrounding cell centres, clamped onto the outer
        centres in the half-cell border; None where a cell of non-zero weight is nodata or
        the position lies off the DEM."""
        n_rows, n_cols = self.dem.shape
        if not (-1e-9 <= col <= n_cols + 1e-9 and -1e-9 <= row <= n_rows + 1e-9):
            return None
        x = min(max(col - 0.5, 0.0), n_cols - 1.0)
        y = min(max(row - 0.5, 0.0), n_rows - 1.0)
        c0, r0 = min(int(math.floor(x)), n_cols - 2), min(int(math.floor(y)), n_rows - 2)
        tx, ty = x - c0, y - r0
        total = 0.0
        for r, wr in ((r0, 1 - ty), (r0 + 1, ty)):
            for c, wc in ((c0, 1 - tx), (c0 + 1, tx)):
                if wr * wc > 1e-9:  # positions within 1e-9 of a centre are on it
                    if not self.valid[r, c]:
                        return None
                    total += wr * wc * self.dem[r, c]
        return total

    def drawn(self, u, v, z):
        return self.origin[0] + u * self.along, self.origin[1] + v * self.sep + self.ve * (
            z - self.z_min)

    def outline(self, u, v):
        """Highest nearer profile (d + 0.5 < v) at u, by looping over them."""
        D, K = self.Y.shape
        best = -np.inf
        for d in range(D):
            if not d + 0.5 < v:
                break
            for k in range(max(int(math.floor(u - 0.5)) - 1, 0), min(int(u) + 1, K - 1)):
                t = u - 0.5 - k
                if -1e-12 <= t <= 1 + 1e-12 and np.isfinite(self.Y[d, k]) \
                        and np.isfinite(self.Y[d, k + 1]):
                    best = max(best, (1 - t) * self.Y[d, k] + t * self.Y[d, k + 1])
        return best

    def hidden(self, u, v, Y):
        return self.outline(u, v) - Y > 1e-9 * self.height

    def drape(self, x, y):
        """Placed sub-segments of a polyline: [(ua, va, Xa, Ya), (ub, vb, Xb, Yb)], split at
        every crossing of u = k + .5 and v = d + .5, those without elevation left out."""
        out = []
        D, K = self.Y.shape
        for i in range(len(x) - 1):
            ua, va = self.frame_of_map(x[i], y[i])
            ub, vb = self.frame_of_map(x[i + 1], y[i + 1])
            cuts = {0.0, 1.0}
            for a, b in ((ua, ub), (va, vb)):
                if a != b:
                    for k in range(-3, max(D, K) + 3):
                        s = (k + 0.5 - a) / (b - a)
                        if 1e-12 < s < 1 - 1e-12:
                            cuts.add(s)
            cuts = sorted(cuts)
            for sa, sb in zip(cuts[:-1], cuts[1:]):
                ends = []
                for s in (sa, sb, 0.5 * (sa + sb)):
                    u, v = ua + s * (ub - ua), va + s * (vb - va)
                    z = self.elevation(*self.dem_pos(u, v))
                    ends.append(None if z is None else (u, v) + self.drawn(u, v, z))
                if None not in ends:
                    out.append(ends[:2])
        return out


def with_cells(truth, cell_w, cell_h):
    truth._cell = (cell_w, cell_h)
    return truth


def make_truth(view, az, nodata=False, geographic=False, rows=30, cols=40, seed=3):
    dem = terrain(rows, cols, seed)
    valid = np.ones(dem.shape, bool)
    if nodata:
        valid[5:9, 10:15] = False
        valid[20, 30] = False
        valid[:, -2:] = False
    if geographic:
        from terrain_sketch.core import spacing

        rs, cs = spacing.geographic_spacing(GEO_GT[3], GEO_GT[1], -GEO_GT[5], rows)
        cell_w, cell_h, gt = float(rs[rows // 2]), cs, GEO_GT
    else:
        cell_w, cell_h, gt = 30.0, 30.0, GT
    truth = Truth(dem, valid, gt, cell_w, cell_h, view, az, origin=(250000.0, 4100000.0))
    return with_cells(truth, cell_w, cell_h)


def random_map_points(truth, n, rng, margin=3.0):
    rows, cols = truth.dem.shape
    col = rng.uniform(-margin, cols + margin, n)
    row = rng.uniform(-margin, rows + margin, n)
    gt = truth.gt
    return gt[0] + col * gt[1], gt[3] + row * gt[5]


# ------------------------------------------------------------------------------ points

@pytest.mark.parametrize("nodata, geographic", [(False, False), (True, False), (True, True)],
                         ids=["plain", "nodata", "geographic"])
@pytest.mark.parametrize("view, az", VIEWS, ids=IDS)
def test_points_against_brute_force(view, az, nodata, geographic):
    from terrain_sketch.core import placement

    truth = make_truth(view, az, nodata, geographic)
    frame = truth.frame()
    rng = np.random.default_rng(view * 7 + int(nodata))
    x, y = random_map_points(truth, 400, rng)
    got = placement.place_points(frame, x, y)
    n_visible = n_hidden = 0
    for i in range(x.size):
        u, v = truth.frame_of_map(x[i], y[i])
        z = truth.elevation(*truth.dem_pos(u, v))
        assert got.placed[i] == (z is not None), (i, u, v)
        if z is None:
            assert not got.visible[i]
            continue
        X, Y = truth.drawn(u, v, z)
        assert got.x[i] == pytest.approx(X, abs=1e-6)
        assert got.y[i] == pytest.approx(Y, abs=1e-6)
        margin = truth.outline(u, v) - Y
        if abs(margin - 1e-9 * truth.height) < 1e-6:
            continue  # a tie within rounding: either answer is right
        assert got.visible[i] == (not truth.hidden(u, v, Y)), (i, u, v, margin)
        n_visible += got.visible[i]
        n_hidden += not got.visible[i]
    assert n_visible > 30 and n_hidden > 30


def test_points_on_profiles_and_between_them():
    """A point on profile d is judged against profiles 0..d-1 only (its own profile does not
    hide it), a point just behind it against 0..d as well."""
    from terrain_sketch.core import placement

    dem = np.full((5, 4), 100.0)
    dem[3, :] = 200.0  # a wall: row 3 is profile 1 from the south
    truth = with_cells(Truth(dem, np.ones(dem.shape, bool), GT, 30.0, 30.0, SOUTH, None), 30, 30)
    frame = truth.frame()
    x = np.array([GT[0] + 2.0 * 30] * 3)
    # v = 1.5 (on the wall's profile), 1.6 and 2.5 (behind it), as map y
    y = GT[3] - (5 - np.array([1.5, 1.6, 2.5])) * 30
    got = placement.place_points(frame, x, y)
    assert got.placed.all()
    assert list(got.visible) == [True, False, False]
    # floated high enough (own z), the one behind shows again
    got = placement.place_points(frame, x, y, z_own=np.array([200.0, 0.0, 260.0]),
                                 mode=placement.OWN_Z)
    assert list(got.visible) == [True, False, True]


def test_the_tolerance_is_one_billionth_of_the_drawing_height():
    """Hidden exactly when the outline is above by more than 1e-9 of the drawing's height:
    points floated (own z) to just below the front profile."""
    from terrain_sketch.core import placement

    dem = np.full((4, 5), 100.0)
    dem[0, :] = 400.0  # the back row: the drawing is 3 x 300 + 3 x 6 high
    truth = with_cells(Truth(dem, np.ones(dem.shape, bool), GT, 30.0, 30.0, SOUTH, None), 30, 30)
    frame = truth.frame()
    height = truth.height
    assert frame.height == height
    v = 2.5  # behind profiles 0 and 1 (both at 100 m), in front of the back one
    front = truth.outline(2.5, v)
    assert front == truth.Y[1, 2]
    # Y = Y0 + v sep + VE (z - z_min): the z that puts the point at front - below
    for below, visible in ((0.5e-9, True), (0.9e-9, True), (1.5e-9, False), (5e-9, False)):
        z = 100.0 + (front - below * height - truth.origin[1] - v * truth.sep) / 3.0
        x = np.array([GT[0] + 2.5 * 30])
        y = np.array([GT[3] - (4 - v) * 30])
        got = placement.place_points(frame, x, y, z_own=np.array([z]), mode=placement.OWN_Z)
        assert got.y[0] == pytest.approx(front - below * height, abs=1e-10 * height)
        assert got.visible[0] == visible, below
        # the same for a line across the view at that height
        xs = np.array([GT[0] + 1.2 * 30, GT[0] + 3.7 * 30])
        line = placement.place_lines(frame, xs, np.repeat(y, 2), np.array([0, 2]),
                                     z_own=np.array([z, z]), mode=placement.OWN_Z,
                                     keep_hidden=True)
        assert list(line.visible) == [visible], below


def test_a_nearer_profile_ending_at_a_cell_hides_what_is_behind_that_cell():
    """At a cell centre both neighbouring intervals count: a nearer profile that ends there
    (nodata after it) hides a point straight behind that cell."""
    from terrain_sketch.core import placement

    dem = np.full((4, 5), 100.0)
    valid = np.ones(dem.shape, bool)
    dem[3, :3] = 300.0  # profile 0 (the south row) high on cells 0..2 ...
    valid[3, 3:] = False  # ... and nodata after cell 2: it ends at u = 2.5
    truth = with_cells(Truth(dem, valid, GT, 30.0, 30.0, SOUTH, None), 30, 30)
    frame = truth.frame()
    x = GT[0] + np.array([2.5, 2.5, 2.6, 3.5]) * 30
    y = GT[3] - (4 - np.array([1.5, 2.5, 1.5, 1.5])) * 30
    got = placement.place_points(frame, x, y)
    assert got.placed.all()
    # (beside that cell, at u = 2.6, nothing nearer is drawn any more)
    assert list(got.visible) == [False, False, True, True]
    # a line along the line of sight through that centre: hidden where profile 0 is above
    line = placement.place_lines(frame, x[:2], y[:2], np.array([0, 2]), keep_hidden=True)
    assert not line.visible.any()


def test_elevation_modes():
    from terrain_sketch.core import placement

    truth = make_truth(SOUTH, None)
    frame = truth.frame()
    rng = np.random.default_rng(5)
    x, y = random_map_points(truth, 50, rng, margin=-1)
    base = placement.place_points(frame, x, y)
    lifted = placement.place_points(frame, x, y, mode=placement.DEM_PLUS_OFFSET, offset=100.0)
    np.testing.assert_allclose(lifted.y - base.y, 3.0 * 100.0)
    assert lifted.visible.sum() > base.visible.sum()
    own = placement.place_points(frame, x, y, z_own=base.z + 100.0, mode=placement.OWN_Z)
    np.testing.assert_allclose(own.y, lifted.y)
    np.testing.assert_array_equal(own.visible, lifted.visible)
    # own z is placed over nodata (it needs no DEM value) but not off the DEM
    truth = make_truth(SOUTH, None, nodata=True)
    frame = truth.frame()
    x, y = random_map_points(truth, 300, rng)
    col = (x - GT[0]) / 30.0
    row = (y - GT[3]) / -30.0
    on = (col >= 0) & (col <= 40) & (row >= 0) & (row <= 30)
    own = placement.place_points(frame, x, y, z_own=np.full(x.size, 500.0),
                                 mode=placement.OWN_Z)
    np.testing.assert_array_equal(own.placed, on)
    dem_based = placement.place_points(frame, x, y)
    assert dem_based.placed.sum() < own.placed.sum()


# ------------------------------------------------------------------------------ lines

def pieces(parts):
    """A PlacedLines of visible pieces from a list of (N, 2) arrays."""
    from terrain_sketch.core import placement

    parts = [np.asarray(p) for p in parts]
    return placement.PlacedLines(
        np.concatenate(parts) if parts else np.zeros((0, 2)),
        np.cumsum([0] + [len(p) for p in parts]), np.zeros(len(parts), int),
        np.ones(len(parts), bool), None, None)


def distance_to_pieces(placed, points, flag):
    best = np.full(len(points), np.inf)
    for p in range(placed.offsets.size - 1):
        if placed.visible[p] != flag:
            continue
        pts = placed.xy[placed.offsets[p]:placed.offsets[p + 1]]
        for a, b in zip(pts[:-1], pts[1:]):
            ab = b - a
            length = ab @ ab
            t = np.clip(((points - a) @ ab) / length, 0, 1) if length > 0 else 0.0
            q = a + np.outer(t, ab) if length > 0 else a
            best = np.minimum(best, np.hypot(*(points - q).T))
    return best


@pytest.mark.parametrize("nodata, geographic", [(False, False), (True, False), (True, True)],
                         ids=["plain", "nodata", "geographic"])
@pytest.mark.parametrize("view, az", VIEWS, ids=IDS)
def test_lines_against_brute_force_fine_sampling(view, az, nodata, geographic):
    """Every sample of the independently draped line lies on a visible piece exactly when
    the brute-force outline does not hide it, and on a hidden piece otherwise."""
    from terrain_sketch.core import placement

    truth = make_truth(view, az, nodata, geographic)
    frame = truth.frame()
    rng = np.random.default_rng(11 + view)
    x, y = random_map_points(truth, 7, rng)
    placed = placement.place_lines(frame, x, y, np.array([0, 7]), keep_hidden=True)
    samples, visible = [], []
    for (ua, va, Xa, Ya), (ub, vb, Xb, Yb) in truth.drape(x, y):
        for f in np.linspace(0.02, 0.98, 25):
            X, Y = Xa + f * (Xb - Xa), Ya + f * (Yb - Ya)
            u, v = ua + f * (ub - ua), va + f * (vb - va)
            margin = truth.outline(u, v) - Y
            if abs(margin - 1e-9 * truth.height) < 1e-7 * truth.height:
                continue
            samples.append((X, Y))
            visible.append(not truth.hidden(u, v, Y))
    samples, visible = np.array(samples), np.array(visible)
    assert visible.sum() > 50 and (~visible).sum() > 50
    on_visible = distance_to_pieces(placed, samples, True)
    on_hidden = distance_to_pieces(placed, samples, False)
    scale = 1e-7 * truth.height
    assert np.all(on_visible[visible] < scale)
    assert np.all(on_hidden[~visible] < scale)
    # and nothing placed where the truth has no ground: every piece vertex is on a sample
    # line (the draped polyline)
    allsamples = []
    for (ua, va, Xa, Ya), (ub, vb, Xb, Yb) in truth.drape(x, y):
        for f in np.linspace(0, 1, 9):
            allsamples.append((Xa + f * (Xb - Xa), Ya + f * (Yb - Ya)))
    allsamples = np.array(allsamples)
    for p in range(placed.offsets.size - 1):
        pts = placed.xy[placed.offsets[p]:placed.offsets[p + 1]]
        mid = 0.5 * (pts[:-1] + pts[1:])
        d = np.min(np.hypot(mid[:, None, 0] - allsamples[None, :, 0],
                            mid[:, None, 1] - allsamples[None, :, 1]), axis=1)
        assert np.all(d < 5 * truth.along), "a piece away from the draped line"


def test_visible_only_is_the_visible_part_of_keep_hidden():
    from terrain_sketch.core import placement

    truth = make_truth(ANY, 225.0, nodata=True)
    frame = truth.frame()
    rng = np.random.default_rng(2)
    x, y = random_map_points(truth, 30, rng)
    offsets = np.array([0, 10, 20, 30])
    both = placement.place_lines(frame, x, y, offsets, keep_hidden=True)
    visible = placement.place_lines(frame, x, y, offsets)
    assert visible.visible.all() and not both.visible.all()
    keep = np.flatnonzero(both.visible)
    assert len(keep) == visible.offsets.size - 1
    for j, p in enumerate(keep):
        np.testing.assert_array_equal(both.xy[both.offsets[p]:both.offsets[p + 1]],
                                      visible.xy[visible.offsets[j]:visible.offsets[j + 1]])
    # pieces of one part alternate visible and hidden, and meet end to start
    for p in range(both.offsets.size - 2):
        if both.part[p] == both.part[p + 1]:
            end = both.xy[both.offsets[p + 1] - 1]
            start = both.xy[both.offsets[p + 1]]
            if np.array_equal(end, start):
                assert both.visible[p] != both.visible[p + 1]


def test_a_line_is_cut_exactly_at_the_dem_edge_and_at_nodata():
    from terrain_sketch.core import placement

    truth = make_truth(SOUTH, None, nodata=True)
    frame = truth.frame()
    # a row through the hole rows 5..8, cols 10..14 (north-up): row centre 6.5, from off
    # the DEM's west edge to the east
    x = np.array([GT[0] - 100.0, GT[0] + 41 * 30.0])
    y = np.array([GT[3] - 6.5 * 30] * 2)
    draped = placement.drape(frame, x, y, np.array([0, 2]))
    assert draped.cut[0] and draped.placed[0]
    runs = [draped.u[draped.offsets[r]:draped.offsets[r + 1]]
            for r in range(draped.offsets.size - 1)]
    # u = col in the south view: the DEM's west edge (u = 0) to the last centre before the
    # hole (col 9 at 9.5), then from the first centre after it (15.5) to the last valid
    # column's centre (37.5: the last two columns are nodata)
    assert [(r[0], r[-1]) for r in runs] == [(0.0, 9.5), (15.5, 37.5)]
    np.testing.assert_array_equal(runs[1], np.arange(15.5, 38.0))


# ------------------------------------------------------------------------------ the sketch itself

@pytest.mark.parametrize("nodata", [False, True], ids=["plain", "nodata"])
@pytest.mark.parametrize("view, az", VIEWS, ids=IDS)
def test_a_placed_copy_of_every_stroke_coincides_with_the_stroke(view, az, nodata):
    """The strokes of core.sketch (or core.azimuth), their map polylines placed back into
    the sketch: what is visible coincides with the stroke's layout parts, and at cell centres
    the placed vertices are the sketch's vertices."""
    from terrain_sketch.core import azimuth, placement, rating, sketch, view_record

    truth = make_truth(view, az, nodata, rows=36, cols=44, seed=8)
    dem, valid = truth.dem, truth.valid
    grid = sketch.Grid(np.where(valid, dem, np.nan), GT, 30.0, 30.0,
                       origin=truth.origin)
    params = sketch.SketchParams(view=view if view != ANY else SOUTH)
    if view == ANY:
        done = azimuth.sketch_rotated(grid, dem, valid, params, az)
        result = done.result
    else:
        rr, cr = rating.rate_dem(dem, valid, 0, 30.0, 30.0, 1.0)
        result = sketch.sketch(grid, rr, cr, params)
    record = view_record.sketch_record(
        grid, dem, valid, view=params.view, azimuth_deg=az, separation=result.separation,
        z_min=result.z_min, vertical_exaggeration=params.vertical_exaggeration,
        dem_source="x", band=1, z_factor=1.0, dem_crs="", dem_crs_authid="", layout_crs="",
        layout_crs_authid="")
    frame = placement.ObliqueFrame.from_record(record, dem, valid)
    np.testing.assert_array_equal(frame.drawn_y, truth.Y, "the frame draws the sketch's Y")
    strokes = [s for s in result.strokes if s.stroke_type != sketch.HORIZON]
    assert len(strokes) > 20
    xy = np.concatenate([s.map_xyz[:, :2] for s in strokes])
    offsets = np.concatenate(([0], np.cumsum([len(s.map_xyz) for s in strokes])))
    placed = placement.place_lines(frame, xy[:, 0], xy[:, 1], offsets, keep_hidden=True)
    centre_hits = checked = 0
    for i, stroke in enumerate(strokes):
        mine = [placed.xy[placed.offsets[p]:placed.offsets[p + 1]]
                for p in np.flatnonzero((placed.part == i) & placed.visible)]
        theirs = stroke.layout_parts
        d = stroke.profile
        # Along the stroke's profile: the same parts visible.  In a rotated view the stroke's
        # end vertices (midpoints between cells, the mean of two resampled cells) are not the
        # DEM's bilinear value there, so only the stretch between its first and last cell
        # centre is the same line.
        first, last = stroke.first_cell + 0.5, stroke.last_cell + 0.5
        if view != ANY:
            ends = placement.place_points(frame, stroke.map_xyz[[0, -1], 0],
                                          stroke.map_xyz[[0, -1], 1])
            u_ends = (ends.x - truth.origin[0]) / truth.along
            first, last = float(u_ends.min()), float(u_ends.max())
        if last <= first:
            continue
        # (not at the ends: where a nearer profile ends at a cell, both drawings start the
        # piece behind it at that cell, the closure core.layout documents)
        u = first + (last - first) * (np.arange(60) + 0.5) / 60
        k = np.clip(np.floor(u - 0.5).astype(int), 0, truth.Y.shape[1] - 2)
        t = u - 0.5 - k
        Y = (1 - t) * truth.Y[d, k] + t * truth.Y[d, k + 1]
        X = truth.origin[0] + u * truth.along
        pts = np.column_stack((X, Y))
        on_mine = distance_to_pieces(pieces(mine), pts, True) < 1e-6
        on_theirs = distance_to_pieces(pieces(theirs), pts, True) < 1e-6
        for j in range(u.size):
            margin = truth.outline(u[j], d + 0.5) - Y[j]
            if abs(margin) < 1e-7 * truth.height:
                continue  # a near tie: the sketch's rule and the tolerance may differ
            assert on_mine[j] == on_theirs[j] == (margin <= 0), (i, d, u[j], margin)
            checked += 1
        # cell centres: the same numbers
        for part in mine:
            for Xc, Yc in part:
                kc = (Xc - truth.origin[0]) / truth.along - 0.5
                if kc == round(kc):
                    assert Yc == pytest.approx(truth.Y[d, int(kc)], abs=1e-9)
                    centre_hits += 1
    assert checked > 500
    assert centre_hits > 50
