"""Hidden-line removal in the vertical-oblique layout (SPEC section 5) and stroke simplification.

Conventions under test (core/layout.py): profile 0 is the front; interval k joins cells k and
k+1 (u = k + 0.5 to k + 1.5), t = 0 at cell k; a point is visible when no nearer profile is
drawn strictly higher at the same u (ties visible); pieces are the closure of the visible set.

The invariant tests compute the envelope of the nearer profiles by brute force (np.interp on
each nearer row, masked where its segment is absent) and never call the clipping code for it.
"""
from pathlib import Path

import numpy as np
import pytest

from terrain_sketch.core import layout
from terrain_sketch.core.errors import Cancelled

NAN = np.nan
REAL_CROP = Path(__file__).resolve().parent.parent.parent / "shared" / "data" / "real" / \
    "bigtujunga_crop600.tif"


def grid(rows):
    return np.array([[NAN if v is None else v for v in r] for r in rows], dtype=float)


def all_pieces(Y, t0, t1, d):
    return layout.visible_pieces(Y, t0, t1, d, 0.5, Y.shape[1] - 0.5)


def assert_pieces(got, expected):
    assert len(got) == len(expected), got
    for g, e in zip(got, expected):
        np.testing.assert_allclose(g, np.array(e, dtype=float), rtol=0, atol=1e-12)


# ---------------------------------------------------------------- hand-built visibility cases

def test_front_hides_back_completely():
    Y = grid([[2, 3, 2, 4],
              [1, 2, 1.5, 3.9]])
    t0, t1 = layout.visible_intervals(Y)
    assert t0.shape == t1.shape == (2, 3)
    assert np.all(np.isnan(t0[1])) and np.all(np.isnan(t1[1]))
    assert all_pieces(Y, t0, t1, 1) == []


def test_front_hides_back_partly_crossing_at_one_third():
    # Front rises 0 -> 3, back is flat at 1: 3t = 1 at t = 1/3; left of it the back shows.
    Y = grid([[0, 3],
              [1, 1]])
    t0, t1 = layout.visible_intervals(Y)
    assert t0[1, 0] == 0.0
    assert t1[1, 0] == pytest.approx(1 / 3, abs=1e-15)
    assert_pieces(all_pieces(Y, t0, t1, 1), [[(0.5, 1), (0.5 + 1 / 3, 1)]])


def test_back_rising_through_front_is_visible_on_the_right():
    # Front flat at 2, back 0 -> 6: visible where 6t >= 2, t >= 1/3; the cut lies on the back.
    Y = grid([[2, 2, 2],
              [0, 6, 7]])
    t0, t1 = layout.visible_intervals(Y)
    assert t0[1, 0] == pytest.approx(1 / 3, abs=1e-15) and t1[1, 0] == 1.0
    assert t0[1, 1] == 0.0 and t1[1, 1] == 1.0
    assert_pieces(all_pieces(Y, t0, t1, 1), [[(0.5 + 1 / 3, 2), (1.5, 6), (2.5, 7)]])


def test_v_shaped_envelope_shows_back_only_in_the_middle():
    # Nearer segments 3 -> 0 and 0 -> 3 cross at t = 1/2 (height 1.5): a V.  The flat back
    # segment at 2 is hidden at both ends and visible where 3 - 3t <= 2 and 3t <= 2.
    Y = grid([[3, 0],
              [0, 3],
              [2, 2]])
    t0, t1 = layout.visible_intervals(Y)
    assert t0[1, 0] == 0.5 and t1[1, 0] == 1.0
    assert t0[2, 0] == pytest.approx(1 / 3, abs=1e-15)
    assert t1[2, 0] == pytest.approx(2 / 3, abs=1e-15)
    assert_pieces(all_pieces(Y, t0, t1, 2), [[(0.5 + 1 / 3, 2), (0.5 + 2 / 3, 2)]])


def test_v_below_the_back_vertex_hides_everything_lower():
    # Same V; a back segment at 1 lies under the V's bottom (1.5) everywhere.
    Y = grid([[3, 0], [0, 3], [1, 1]])
    t0, _ = layout.visible_intervals(Y)
    assert np.isnan(t0[2, 0])


def test_single_touching_point_is_reported_but_not_a_piece():
    # The V's bottom is at 1.5; a back segment at 1.5 touches it at t = 1/2 only.
    Y = grid([[3, 0], [0, 3], [1.5, 1.5]])
    t0, t1 = layout.visible_intervals(Y)
    assert t0[2, 0] == t1[2, 0] == pytest.approx(0.5, abs=1e-15)
    assert all_pieces(Y, t0, t1, 2) == []


def test_nodata_in_a_nearer_profile_does_not_hide():
    # The front has no segment over intervals 0 and 1 (cell 1 is nodata); only its segment over
    # interval 2 hides the back.  The back's piece ends on cell 2, where the front's end point
    # (5 > 1) covers it: pieces are the closure of the visible set.
    Y = grid([[5, None, 5, 5],
              [1, 1, 1, 1]])
    t0, t1 = layout.visible_intervals(Y)
    np.testing.assert_array_equal(t0[1, :2], [0, 0])
    np.testing.assert_array_equal(t1[1, :2], [1, 1])
    assert np.isnan(t0[1, 2])
    assert np.all(np.isnan(t0[0, :2])) and t0[0, 2] == 0 and t1[0, 2] == 1
    assert_pieces(all_pieces(Y, t0, t1, 1), [[(0.5, 1), (1.5, 1), (2.5, 1)]])


def test_valid_mask_acts_like_nodata():
    Y = grid([[5, 5, 5], [1, 1, 1]])
    mask = np.array([[True, False, True], [True, True, True]])
    t0, t1 = layout.visible_intervals(Y, valid=mask)
    assert np.all(np.isnan(t0[0]))
    np.testing.assert_array_equal(t0[1], [0, 0])
    np.testing.assert_array_equal(t1[1], [1, 1])


def test_nodata_in_the_profile_itself_breaks_it():
    Y = grid([[0, 0, 0, 0, 0],
              [1, 1, None, 1, 1]])
    t0, t1 = layout.visible_intervals(Y)
    assert np.isnan(t0[1, 1]) and np.isnan(t0[1, 2])
    assert_pieces(all_pieces(Y, t0, t1, 1), [[(0.5, 1), (1.5, 1)], [(3.5, 1), (4.5, 1)]])


def test_ties_are_visible():
    # An identical back profile is visible in full; so is one meeting the front at a cell.
    Y = grid([[1, 2, 0, 4],
              [1, 2, 0, 4],
              [2, 2, 0, 4.5]])
    t0, t1 = layout.visible_intervals(Y)
    np.testing.assert_array_equal(t0[1], [0, 0, 0])
    np.testing.assert_array_equal(t1[1], [1, 1, 1])
    # Profile 2 vs envelope 1,2,0,4: above on interval 0, equal at cells 1 and 2 (tie at the
    # ends of interval 1, so all of it), above on interval 2.
    np.testing.assert_array_equal(t0[2], [0, 0, 0])
    np.testing.assert_array_equal(t1[2], [1, 1, 1])


def test_tie_at_a_crossing_end():
    # Front 0 -> 2, back flat 1: equal at t = 1/2, which stays visible.
    Y = grid([[0, 2], [1, 1]])
    t0, t1 = layout.visible_intervals(Y)
    assert t0[1, 0] == 0.0 and t1[1, 0] == 0.5


def test_profile_zero_fully_visible():
    rng = np.random.default_rng(7)
    Y = rng.normal(size=(5, 40)) * 10
    Y[0, [3, 17, 18]] = NAN
    t0, t1 = layout.visible_intervals(Y)
    seg = np.isfinite(Y[0, :-1]) & np.isfinite(Y[0, 1:])
    np.testing.assert_array_equal(t0[0][seg], 0.0)
    np.testing.assert_array_equal(t1[0][seg], 1.0)
    assert np.all(np.isnan(t0[0][~seg]) & np.isnan(t1[0][~seg]))


def test_many_envelope_breakpoints_grow_the_storage():
    # Tangents to y = t^2 at p: L_p(t) = 2 p t - p^2.  In any insertion order a new tangent is
    # visible between its intersections with the nearest tangents already in, at (p + q) / 2.
    # 40 of them need far more breakpoints than the initial capacity.
    rng = np.random.default_rng(3)
    p = rng.permutation(np.linspace(0.0125, 0.9875, 40))
    Y = np.column_stack((-p ** 2, 2 * p - p ** 2))
    t0, t1 = layout.visible_intervals(Y)
    for d in range(len(p)):
        before = p[:d]
        left = before[before < p[d]]
        right = before[before > p[d]]
        lo = (p[d] + left.max()) / 2 if left.size else 0.0
        hi = (p[d] + right.min()) / 2 if right.size else 1.0
        assert t0[d, 0] == pytest.approx(lo, abs=1e-12)
        assert t1[d, 0] == pytest.approx(hi, abs=1e-12)


def test_intervals_are_independent_and_shapes_degenerate():
    # One profile column with a single cell: no intervals at all.
    t0, t1 = layout.visible_intervals(np.ones((3, 1)))
    assert t0.shape == (3, 0)
    t0, t1 = layout.visible_intervals(np.ones((0, 5)))
    assert t0.shape == (0, 4)
    with pytest.raises(ValueError):
        layout.visible_intervals(np.ones(4))
    with pytest.raises(ValueError):
        layout.visible_intervals(np.ones((2, 3)), valid=np.ones((3, 2), dtype=bool))


def test_progress_can_cancel():
    calls = []
    layout.visible_intervals(np.zeros((10, 4)), progress=lambda f: calls.append(f))
    assert calls[0] == 0.0 and calls[-1] == 1.0
    with pytest.raises(Cancelled):
        layout.visible_intervals(np.zeros((10, 4)), progress=lambda f: False)


# ---------------------------------------------------------------- visible_pieces

@pytest.fixture
def bump():
    # Front 0,0,2,2,0,0 hides the flat back (1) from u = 2.0 (half way up 0 -> 2 on interval 1)
    # to u = 4.0 (half way down on interval 3).
    Y = grid([[0, 0, 2, 2, 0, 0],
              [1, 1, 1, 1, 1, 1]])
    t0, t1 = layout.visible_intervals(Y)
    return Y, t0, t1


def test_stroke_hidden_in_the_middle_gives_two_pieces(bump):
    Y, t0, t1 = bump
    assert_pieces(layout.visible_pieces(Y, t0, t1, 1, 0.5, 5.5),
                  [[(0.5, 1), (1.5, 1), (2.0, 1)], [(4.0, 1), (4.5, 1), (5.5, 1)]])


def test_stroke_between_midpoints(bump):
    Y, t0, t1 = bump
    assert_pieces(layout.visible_pieces(Y, t0, t1, 1, 1.0, 5.0),
                  [[(1.0, 1), (1.5, 1), (2.0, 1)], [(4.0, 1), (4.5, 1), (5.0, 1)]])
    # The front: a midpoint's height is the mean of its two cells (SPEC section 4).
    assert_pieces(layout.visible_pieces(Y, t0, t1, 0, 1.0, 3.0),
                  [[(1.0, 0), (1.5, 0), (2.5, 2), (3.0, 2)]])


def test_stroke_between_cell_centres(bump):
    Y, t0, t1 = bump
    assert_pieces(layout.visible_pieces(Y, t0, t1, 1, 1.5, 4.5),
                  [[(1.5, 1), (2.0, 1)], [(4.0, 1), (4.5, 1)]])
    assert_pieces(layout.visible_pieces(Y, t0, t1, 0, 2.5, 3.5), [[(2.5, 2), (3.5, 2)]])


def test_stroke_starting_on_a_cut_point_drops_the_single_point(bump):
    Y, t0, t1 = bump
    assert_pieces(layout.visible_pieces(Y, t0, t1, 1, 2.0, 4.5), [[(4.0, 1), (4.5, 1)]])
    assert layout.visible_pieces(Y, t0, t1, 1, 2.2, 3.8) == []
    assert layout.visible_pieces(Y, t0, t1, 1, 1.2, 1.2) == []
    assert layout.visible_pieces(Y, t0, t1, 1, 3.0, 1.0) == []


def test_stroke_range_is_clipped_to_the_profile(bump):
    Y, t0, t1 = bump
    assert_pieces(layout.visible_pieces(Y, t0, t1, 1, -3.0, 1.0), [[(0.5, 1), (1.0, 1)]])
    assert_pieces(layout.visible_pieces(Y, t0, t1, 1, 5.0, 99.0), [[(5.0, 1), (5.5, 1)]])


def test_touching_visible_parts_continue_one_piece():
    # Interval 0 is visible whole and interval 1 from t = 0, so they continue one piece through
    # the cell centre u = 1.5; the gap (1/3 < t on interval 1, t < 2/3 on interval 2) splits.
    Y = grid([[0, 0, 2, 0],
              [0.5, 0.5, 1, 0.5]])
    t0, t1 = layout.visible_intervals(Y)
    # Back vs front on interval 1: 0.5 + 0.5t >= 2t for t <= 1/3; interval 2: 1 - 0.5t >= 2 - 2t
    # for t >= 2/3.
    assert t1[1, 1] == pytest.approx(1 / 3) and t0[1, 2] == pytest.approx(2 / 3)
    pieces = all_pieces(Y, t0, t1, 1)
    assert_pieces(pieces, [[(0.5, 0.5), (1.5, 0.5), (1.5 + 1 / 3, 0.5 + 0.5 / 3)],
                           [(2.5 + 2 / 3, 1 - 0.5 * 2 / 3), (3.5, 0.5)]])
    assert_pieces(all_pieces(Y, t0, t1, 0), [[(0.5, 0), (1.5, 0), (2.5, 2), (3.5, 0)]])


def test_horizon_is_the_last_profile(bump):
    Y, t0, t1 = bump
    assert_pieces(layout.horizon_pieces(Y, t0, t1),
                  [[(0.5, 1), (1.5, 1), (2.0, 1)], [(4.0, 1), (4.5, 1), (5.5, 1)]])
    Y1 = grid([[0, 1, 2]])
    a, b = layout.visible_intervals(Y1)
    assert_pieces(layout.horizon_pieces(Y1, a, b), [[(0.5, 0), (1.5, 1), (2.5, 2)]])


# ---------------------------------------------------------------- the invariant, brute force

def _brute_envelope(Y, valid, owner, u, use_left, use_right):
    """Max over profiles nearer than ``owner`` of their height at ``u`` (-inf where none).

    A nearer profile counts when the segment it has on the allowed side of u exists: at a cell
    centre u = k + 0.5 the left segment is k-1 and the right one k; elsewhere both are the one
    containing u.  One np.interp per nearer row over all queries behind it.
    """
    D, K = Y.shape
    centres = np.arange(K) + 0.5
    filled = np.where(valid, Y, 0.0)
    seg = valid[:, :-1] & valid[:, 1:]
    s_right = np.floor(u - 0.5).astype(int)
    s_left = np.ceil(u - 0.5).astype(int) - 1
    ok_r = use_right & (s_right >= 0) & (s_right <= K - 2)
    ok_l = use_left & (s_left >= 0) & (s_left <= K - 2)
    s_right = np.clip(s_right, 0, K - 2)
    s_left = np.clip(s_left, 0, K - 2)
    order = np.argsort(owner, kind="stable")
    inv = np.empty_like(order)
    inv[order] = np.arange(order.size)
    own, uu = owner[order], u[order]
    sr, sl, okr, okl = s_right[order], s_left[order], ok_r[order], ok_l[order]
    env = np.full(u.size, -np.inf)
    for dn in range(D - 1):
        q = np.searchsorted(own, dn, side="right")   # queries of profiles behind dn
        if q == own.size:
            break
        v = np.interp(uu[q:], centres, filled[dn])
        drawn = (okr[q:] & seg[dn, sr[q:]]) | (okl[q:] & seg[dn, sl[q:]])
        env[q:] = np.where(drawn, np.maximum(env[q:], v), env[q:])
    return env[inv]


def check_invariant(Y, valid=None, samples_per_profile=400, seed=0):
    Y = np.asarray(Y, dtype=float)
    valid = np.isfinite(Y) if valid is None else (valid & np.isfinite(Y))
    D, K = Y.shape
    t0, t1 = layout.visible_intervals(Y, valid)
    centres = np.arange(K) + 0.5
    filled = np.where(valid, Y, 0.0)
    seg = valid[:, :-1] & valid[:, 1:]
    span = float(np.nanmax(Y[valid]) - np.nanmin(Y[valid])) or 1.0
    tol = 1e-9 * max(span, float(np.abs(Y[valid]).max()))
    margin = 1e-6 * span

    owners, us, ys, left, right = [], [], [], [], []
    starts_by_profile = []
    for d in range(D):
        pieces = all_pieces(Y, t0, t1, d)
        starts_by_profile.append(np.array([[p[0, 0], p[-1, 0]] for p in pieces]).reshape(-1, 2))
        for p in pieces:
            n = p.shape[0]
            assert n >= 2 and np.all(np.diff(p[:, 0]) > 0)
            # (3) every vertex on its profile; every edge inside one existing segment.
            np.testing.assert_allclose(p[:, 1], np.interp(p[:, 0], centres, filled[d]),
                                       rtol=0, atol=tol)
            mid = 0.5 * (p[1:, 0] + p[:-1, 0])
            s = np.floor(mid - 0.5).astype(int)
            assert np.all(seg[d, s])
            assert np.all(p[1:, 0] <= s + 1.5 + 1e-12) and np.all(p[:-1, 0] >= s + 0.5 - 1e-12)
            # Vertices (one-sided at the ends: pieces are closures) and edge midpoints.
            qu = np.concatenate((p[:, 0], mid))
            qy = np.concatenate((p[:, 1], 0.5 * (p[1:, 1] + p[:-1, 1])))
            is_first = np.zeros(qu.size, bool)
            is_first[0] = True
            is_last = np.zeros(qu.size, bool)
            is_last[n - 1] = True
            owners.append(np.full(qu.size, d))
            us.append(qu)
            ys.append(qy)
            left.append(~is_first)
            right.append(~is_last)
    if owners:
        owner = np.concatenate(owners)
        env = _brute_envelope(Y, valid, owner, np.concatenate(us),
                              np.concatenate(left), np.concatenate(right))
        y = np.concatenate(ys)
        # (1) nothing returned lies below a nearer profile.
        bad = y < env - tol
        assert not bad.any(), (owner[bad][:5], np.concatenate(us)[bad][:5], y[bad][:5],
                               env[bad][:5])

    # (2) completeness, and soundness between vertices: sample each profile at random u.
    rng = np.random.default_rng(seed)
    su = rng.uniform(0.5, K - 0.5, size=(D, samples_per_profile)).ravel()
    sd = np.repeat(np.arange(D), samples_per_profile)
    s = np.clip(np.floor(su - 0.5).astype(int), 0, K - 2)
    exists = seg[sd, s]
    su, sd, s = su[exists], sd[exists], s[exists]
    sy = (filled[sd, s] + (su - s - 0.5) * (filled[sd, s + 1] - filled[sd, s]))
    both = np.ones(su.size, bool)
    env = _brute_envelope(Y, valid, sd, su, both, both)
    inside = np.zeros(su.size, bool)
    for d in range(D):
        sel = np.flatnonzero(sd == d)
        spans = starts_by_profile[d]
        if spans.size == 0 or sel.size == 0:
            continue
        i = np.searchsorted(spans[:, 0], su[sel], side="right") - 1
        ok = i >= 0
        inside[sel[ok]] = su[sel[ok]] <= spans[i[ok], 1]
    clearly_visible = sy > env + margin
    clearly_hidden = sy < env - margin
    assert np.all(inside[clearly_visible]), np.flatnonzero(clearly_visible & ~inside)[:5]
    assert not np.any(inside[clearly_hidden])
    # The test must exercise both outcomes to mean anything.
    return clearly_visible.sum(), clearly_hidden.sum()


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_invariant_random_walks(seed):
    rng = np.random.default_rng(seed)
    D, K = 40, 60
    Y = rng.normal(size=(D, K)).cumsum(axis=1) + 0.3 * np.arange(D)[:, None]
    vis, hid = check_invariant(Y, seed=seed)
    assert vis > 100 and hid > 100


def test_invariant_rough_noise_with_nodata():
    rng = np.random.default_rng(11)
    D, K = 50, 50
    Y = rng.normal(size=(D, K)) * 3 + 0.1 * np.arange(D)[:, None]
    Y[rng.random((D, K)) < 0.08] = NAN
    Y[10:14, 20:30] = NAN
    vis, hid = check_invariant(Y, seed=11)
    assert vis > 100 and hid > 100


def test_invariant_integer_grid_with_many_ties():
    # Small integers and zero separation: exact ties between profiles everywhere.
    rng = np.random.default_rng(5)
    Y = rng.integers(0, 4, size=(30, 40)).astype(float)
    Y[rng.random(Y.shape) < 0.05] = NAN
    vis, hid = check_invariant(Y, seed=5)
    assert vis > 1000 and hid > 1000


def test_invariant_mask_instead_of_nan():
    rng = np.random.default_rng(8)
    Y = rng.normal(size=(25, 30)).cumsum(axis=1)
    mask = rng.random(Y.shape) > 0.1
    vis, hid = check_invariant(Y, valid=mask, seed=8)
    assert vis > 1000 and hid > 1000


def test_invariant_real_dem_small_separation():
    if not REAL_CROP.is_file():
        pytest.skip(f"real DEM crop not found at {REAL_CROP}")
    gdal = pytest.importorskip("osgeo.gdal")
    ds = gdal.Open(str(REAL_CROP))
    band = ds.GetRasterBand(1)
    z = band.ReadAsArray().astype(float)
    nodata = band.GetNoDataValue()
    if nodata is not None:
        z[z == nodata] = NAN
    cell = abs(ds.GetGeoTransform()[1])
    # View from the south: the DEM's last row is the front profile.  2 m separation on 30 m
    # cells as in the thesis's sketches (section 5), VE 1; a 200-row band keeps it quick.
    z = z[::-1][:200]
    separation = 2.0 * cell / 30.0
    Y = 100.0 + (np.arange(z.shape[0])[:, None] + 0.5) * separation + (z - np.nanmin(z))
    vis, hid = check_invariant(Y, samples_per_profile=300)
    assert vis > 1000 and hid > 1000


# ---------------------------------------------------------------- simplify_polyline

ZIG = [(0, 0), (1, 1), (2, 0), (3, 0.2), (4, 0)]


@pytest.mark.parametrize("tol, kept", [
    # Areas: p1 = 1, p2 = 0.6, p3 = 0.2.  Removing p3 raises p2 to A((1,1),(2,0),(4,0)) = 1.
    (0.1, [0, 1, 2, 3, 4]),
    (0.2, [0, 1, 2, 4]),        # area <= tolerance goes (kept means area > tolerance)
    (0.7, [0, 1, 2, 4]),        # p2's recomputed area 1 keeps it (0.6 alone would not)
    (1.0, [0, 4]),              # tie p1 = p2 = 1: p1 first, then p2's area is 0
])
def test_visvalingam_known(tol, kept):
    pts = np.array(ZIG, dtype=float)
    np.testing.assert_array_equal(layout.simplify_indices(pts, tol, "visvalingam"), kept)
    np.testing.assert_array_equal(layout.simplify_polyline(pts, tol, 0), pts[kept])


@pytest.mark.parametrize("tol, kept", [
    # Chord (0,0)-(4,0): offsets 1, 0, 0.2 -> split at p1.  Chord (1,1)-(4,0): p2 at
    # 2/sqrt(10) = 0.632, p3 at 0.4/sqrt(10) = 0.126.  Chord (2,0)-(4,0): p3 at 0.2.
    (0.1, [0, 1, 2, 3, 4]),
    (0.5, [0, 1, 2, 4]),
    (0.7, [0, 1, 4]),
    (1.0, [0, 4]),              # offset must exceed the tolerance
])
def test_douglas_peucker_known(tol, kept):
    pts = np.array(ZIG, dtype=float)
    np.testing.assert_array_equal(layout.simplify_indices(pts, tol, "douglas-peucker"), kept)
    np.testing.assert_array_equal(layout.simplify_polyline(pts, tol, 1), pts[kept])


def test_simplify_x_scale_enters_the_metric():
    pts = np.array(ZIG, dtype=float)
    # Doubling x doubles every area: p3's 0.2 becomes 0.4 > 0.3.
    np.testing.assert_array_equal(layout.simplify_indices(pts, 0.3, 0), [0, 1, 2, 4])
    np.testing.assert_array_equal(layout.simplify_indices(pts, 0.3, 0, x_scale=2.0),
                                  [0, 1, 2, 3, 4])


@pytest.mark.parametrize("method", [0, 1])
def test_simplify_keeps_ends_and_a_nested_subset(method):
    rng = np.random.default_rng(42 + method)
    for _ in range(20):
        n = int(rng.integers(2, 60))
        pts = np.column_stack((np.sort(rng.uniform(0, 50, n)), rng.normal(size=n).cumsum()))
        previous = np.arange(n)
        for tol in (0.0, 0.05, 0.3, 1.0, 5.0, 1e9):
            idx = layout.simplify_indices(pts, tol, method)
            assert idx[0] == 0 and idx[-1] == n - 1
            assert np.all(np.diff(idx) > 0)
            assert set(idx) <= set(previous)     # larger tolerance, fewer points
            out = layout.simplify_polyline(pts, tol, method)
            np.testing.assert_array_equal(out, pts[idx])
            previous = idx
        assert list(previous) == ([0] if n == 1 else [0, n - 1])


def test_simplified_visible_piece_stays_on_its_profile(bump):
    Y, t0, t1 = bump
    for p in layout.visible_pieces(Y, t0, t1, 0, 0.5, 5.5):
        out = layout.simplify_polyline(p, 0.3, "douglas-peucker")
        assert all(any(np.array_equal(v, w) for w in p) for v in out)


def test_simplify_short_and_bad_input():
    assert layout.simplify_polyline(np.zeros((0, 2)), 1.0, 0).shape == (0, 2)
    one = np.array([[1.0, 2.0]])
    np.testing.assert_array_equal(layout.simplify_polyline(one, 1.0, 1), one)
    two = np.array([[0.0, 0.0], [1.0, 5.0]])
    np.testing.assert_array_equal(layout.simplify_polyline(two, 100.0, 0), two)
    with pytest.raises(ValueError):
        layout.simplify_polyline(two, 1.0, "bogus")
    with pytest.raises(ValueError):
        layout.simplify_polyline(two, 1.0, 7)
    with pytest.raises(ValueError):
        layout.simplify_polyline(two, -1.0, 0)
    with pytest.raises(ValueError):
        layout.simplify_polyline(np.zeros((3, 3)), 1.0, 0)


# ---------------------------------------------------------------- the compiled hidden-line pass


def both_passes(monkeypatch, Y, valid=None):
    """visible_intervals with the NumPy pass and with the compiled one (core/layout_numba),
    whatever the grid's size."""
    monkeypatch.setattr(layout, "COMPILED_FROM_SEGMENTS", 0)
    out = []
    for kernel in ("numpy", "numba"):
        monkeypatch.setenv("TERRAIN_SKETCH_KERNEL", kernel)
        out.append(layout.visible_intervals(Y, valid))
    return out


def assert_same_bits(a, b):
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x.view(np.int64), y.view(np.int64))


def test_compiled_hidden_lines_are_the_numpy_ones(monkeypatch):
    """Bit for bit (NaNs and signed zeros included) on random walks, noise with nodata and a
    mask, and small integers with exact ties between profiles everywhere."""
    pytest.importorskip("numba")
    rng = np.random.default_rng(31)
    grids = []
    for trial in range(40):
        D, K = int(rng.integers(1, 50)), int(rng.integers(2, 60))
        Y = rng.normal(size=(D, K)).cumsum(axis=1) + 0.3 * np.arange(D)[:, None]
        if trial % 4 == 0:
            Y = rng.integers(0, 4, size=(D, K)).astype(float)
        if trial % 3 == 0:
            Y[rng.random(Y.shape) < 0.1] = NAN
        grids.append((Y, rng.random(Y.shape) > 0.1 if trial % 5 == 0 else None))
    for Y, valid in grids:
        numpy_pass, compiled = both_passes(monkeypatch, Y, valid)
        assert_same_bits(numpy_pass, compiled)
    assert sum(np.isfinite(t0).sum() for t0, _ in [both_passes(monkeypatch, *g)[1]
                                                  for g in grids[:5]]) > 100


def test_compiled_hidden_lines_on_a_real_dem(monkeypatch):
    pytest.importorskip("numba")
    if not REAL_CROP.is_file():
        pytest.skip(f"real DEM crop not found at {REAL_CROP}")
    gdal = pytest.importorskip("osgeo.gdal")
    dataset = gdal.Open(str(REAL_CROP))  # kept while its band is read
    z = dataset.GetRasterBand(1).ReadAsArray().astype(float)[::-1][:300]
    Y = 100.0 + (np.arange(z.shape[0])[:, None] + 0.5) * 2.0 + 3.0 * (z - z.min())
    numpy_pass, compiled = both_passes(monkeypatch, Y)
    assert_same_bits(numpy_pass, compiled)
    hidden = np.isnan(compiled[0]).mean()
    assert 0.2 < hidden < 0.99  # a real test: much is hidden, not everything


def test_compiled_hidden_lines_report_progress_and_cancel(monkeypatch):
    pytest.importorskip("numba")
    monkeypatch.setenv("TERRAIN_SKETCH_KERNEL", "numba")
    monkeypatch.setattr(layout, "COMPILED_FROM_SEGMENTS", 0)
    Y = np.random.default_rng(2).normal(size=(50, 300)).cumsum(axis=1)
    seen = []
    layout.visible_intervals(Y, progress=lambda f: seen.append(f))
    assert len(seen) >= 50 and seen == sorted(seen) and seen[-1] == 1.0
    with pytest.raises(Cancelled):
        layout.visible_intervals(Y, progress=lambda f: f < 0.5)
