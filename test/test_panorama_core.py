"""The panorama in core (SPEC section 10), against truth computed here independently.

Oracles: PyPI-free but independent code in this file -- PROJ's geodesics (pyproj.Geod, Karney's
algorithm) for the ground frame; a fine ray march of the DEM (a bilinear interpolation written
here from its definition, every 10 m along each ray) for the skyline; the closed-form horizon of
a flat earth-sized plain for the curvature drop; a running maximum of elevation angles along each
ray for the hidden-line rule; brute-force Visvalingam and Douglas-Peucker for the ray ratings;
the sketch's own ``strokes.find_strokes`` and ``layout.visible_intervals`` for their faster
twins.
"""
import math
import os
from pathlib import Path

import numpy as np
import pytest

from terrain_sketch.core import (corecells, geodesic, layout, panorama, panorama_rating, rating,
                                 strokes, view_record)

pyproj = pytest.importorskip("pyproj")
GEOD = pyproj.Geod(ellps="WGS84")
REPO = Path(__file__).resolve().parent.parent
MOSAIC = "N43E006_N43E007_mosaic.tif"
CHEIRON = (6.969166666666667, 43.815)  # the highest cell of the Cime du Cheiron, 1758 m


def shared_real(name):
    """A file of ../shared/data/real (or $TERRAIN_SKETCH_SHARED_DATA/real), else skip."""
    for base in (REPO.parent / "shared" / "data", os.environ.get("TERRAIN_SKETCH_SHARED_DATA")):
        if base and (Path(base) / "real" / name).exists():
            return Path(base) / "real" / name
    pytest.skip(f"shared test data {name} not found (../shared/data/real)")


def read_dem(path):
    gdal = pytest.importorskip("osgeo.gdal")
    ds = gdal.Open(str(path))
    band = ds.GetRasterBand(1)
    raw = band.ReadAsArray().astype(np.float64)
    nodata = band.GetNoDataValue()
    valid = np.isfinite(raw) if nodata is None else (raw != nodata)
    return raw, valid, tuple(ds.GetGeoTransform())


# -------------------------------------------------------------------------- synthetic DEMs

def geographic_dem(z, lon0=7.0, lat0=44.0, cell_deg=1 / 1200):
    """z on a geographic grid whose north-west corner is (lon0, lat0)."""
    gt = (lon0, cell_deg, 0.0, lat0, 0.0, -cell_deg)
    return z, panorama.GroundFrame(gt, z.shape)


def hills(shape, peaks, base=200.0):
    """Gaussian hills: peaks = [(row, col, height, width in cells)]."""
    rr, cc = np.mgrid[0:shape[0], 0:shape[1]] + 0.5
    z = np.full(shape, base)
    for r, c, h, w in peaks:
        z += h * np.exp(-((rr - r) ** 2 + (cc - c) ** 2) / (2.0 * w * w))
    return z


def run(z, frame, cell=None, **kw):
    kw.setdefault("observer", frame.xy(z.shape[1] / 2.0, z.shape[0] / 2.0))
    params = panorama.PanoramaParams(**kw)
    if cell is None:
        gt = frame.geotransform

        def cell(o):
            return panorama.geographic_cell_size(o.lat, gt[1], gt[5])
    return panorama.panorama(z, frame, params, cell, (0.0, 0.0))


def bilinear_here(z, col, row):
    """Bilinear between cell centres, written from its definition (scalar): NaN off the DEM's
    extent or if any of the four cells of non-zero weight is nodata; in the half-cell border
    beyond the outer cell centres the position is clamped onto them (SPEC section 10: as the
    azimuth views)."""
    n_rows, n_cols = z.shape
    if not (0 <= col <= n_cols and 0 <= row <= n_rows):
        return float("nan")
    x, y = min(max(col - 0.5, 0.0), n_cols - 1.0), min(max(row - 0.5, 0.0), n_rows - 1.0)
    c0, r0 = min(int(math.floor(x)), n_cols - 2), min(int(math.floor(y)), n_rows - 2)
    fx, fy = x - c0, y - r0
    total = 0.0
    for dr, wr in ((0, 1 - fy), (1, fy)):
        for dc, wc in ((0, 1 - fx), (1, fx)):
            w = wr * wc
            if w > 0:
                v = z[r0 + dr, c0 + dc]
                if not math.isfinite(v):
                    return float("nan")
                total += w * v
    return total


# -------------------------------------------------------------------------- geodesics

def test_geodesics_match_proj():
    rng = np.random.default_rng(4)
    n = 2000
    lon0, lat0 = 7.0, 43.8
    az = rng.uniform(0, 360, n)
    dist = rng.uniform(0, 400e3, n)
    lon, lat, back = geodesic.direct(lon0, lat0, az, dist)
    plon, plat, pback = GEOD.fwd(np.full(n, lon0), np.full(n, lat0), az, dist)
    assert np.abs(lon - plon).max() < 1e-9 and np.abs(lat - plat).max() < 1e-9
    assert np.abs((back - (pback + 180.0) + 180.0) % 360.0 - 180.0).max() < 1e-7
    d, a = geodesic.inverse(lon0, lat0, plon, plat)
    assert np.abs(d - dist).max() < 1e-4
    far = dist > 1.0
    assert np.abs((a[far] - az[far] + 180.0) % 360.0 - 180.0).max() < 1e-6


# -------------------------------------------------------------------------- rays and rings

def test_rays_and_rings_follow_the_spec():
    theta = panorama.ray_azimuths(10.0, 90.0, 0.5)
    assert theta.size == 180
    assert theta[0] == pytest.approx(10.0 - 45.0 + 0.25) and theta[-1] == pytest.approx(54.75)
    r = panorama.ring_distances(60.0, 50000.0, 30.0, math.radians(0.5))
    step = np.diff(r)
    expected = np.maximum(30.0, r[:-1] * math.radians(0.5))
    assert np.allclose(step, expected) and r[-1] <= 50000.0 < r[-1] + max(30, r[-1] * 0.0087)
    # evenly spaced up to c / step, then geometric
    assert np.all(step[r[:-1] < 30.0 / math.radians(0.5)] == 30.0)
    assert panorama.ray_count(360.0, 0.05) == 7200 and panorama.ray_count(1.0, 0.3) == 3


def test_samples_lie_on_the_rings_and_rays_of_the_ground_frame():
    """Every sample at its ring distance and ray azimuth from the observer (PROJ's geodesic),
    though positions are interpolated between exact node rings."""
    z, frame = geographic_dem(hills((600, 900), [(300, 450, 800, 40)]))
    res = run(z, frame, azimuth=45.0, field_of_view=60.0, angular_step=0.2)
    v = res.view
    rings = np.arange(v.r.size)
    col, row = v.positions.of_rings(rings)
    lon, lat = frame.xy(col, row)
    o = v.observer
    az, _, dist = GEOD.inv(np.full(lon.size, o.lon), np.full(lon.size, o.lat), lon.ravel(),
                           lat.ravel())
    assert np.abs(dist - np.repeat(v.r, v.theta.size)).max() < 1e-4
    assert np.abs((az % 360 - np.tile(v.theta, v.r.size) + 180) % 360 - 180).max() < 1e-8


def test_samples_take_the_strict_bilinear_value():
    z, frame = geographic_dem(hills((120, 160), [(60, 80, 500, 10)]))
    z[40:44, 100:104] = np.nan
    rng = np.random.default_rng(0)
    col = rng.uniform(-1, 161, 4000)
    row = rng.uniform(-1, 121, 4000)
    got = panorama.bilinear(z, col, row)
    want = np.array([bilinear_here(z, c, r) for c, r in zip(col, row)])
    inner = (col >= 0) & (col <= 160) & (row >= 0) & (row <= 120)
    assert np.array_equal(np.isnan(got[inner]), np.isnan(want[inner]))
    ok = inner & np.isfinite(want)
    assert np.abs(got[ok] - want[ok]).max() < 1e-9
    assert np.all(np.isnan(got[(col < 0) | (col > 160) | (row < 0) | (row > 120)]))


def test_the_compiled_sampler_gives_the_same_values():
    pytest.importorskip("numba")
    z, frame = geographic_dem(hills((300, 400), [(150, 200, 900, 30)]))
    z[10:30, 10:40] = np.nan
    theta = panorama.ray_azimuths(0.0, 360.0, 0.5)
    r = panorama.ring_distances(100.0, 30000.0, 80.0, math.radians(0.5))
    pos = panorama.sample_positions(frame, 7.08, 43.93, theta, r)
    a = panorama.sample_grid(z, pos, r, 6.8e-8, 600.0, kernel="numba")
    b = panorama.sample_grid(z, pos, r, 6.8e-8, 600.0, kernel="numpy")
    assert np.array_equal(a[0], b[0], equal_nan=True) and np.array_equal(a[1], b[1],
                                                                         equal_nan=True)


# -------------------------------------------------------------------------- the observer

def test_observer_snaps_to_the_highest_cell_within_the_radius():
    z, frame = geographic_dem(hills((200, 200), [(100, 100, 600, 8)]))
    z[103, 96] = 2000.0  # a spike 4 to 5 cells (about 300 m) from the centre
    x, y = frame.xy(100.0, 100.0)
    o = panorama.locate_observer(z, frame, x, y, 1.7, 0.0)
    assert not o.snapped and o.ground == pytest.approx(bilinear_here(z, 100.0, 100.0))
    o = panorama.locate_observer(z, frame, x, y, 1.7, 200.0)
    assert (o.row, o.col) != (103.5, 96.5)  # beyond 200 m
    o = panorama.locate_observer(z, frame, x, y, 1.7, 500.0)
    assert o.snapped and (o.row, o.col) == (103.5, 96.5)
    assert o.ground == 2000.0 and o.eye == pytest.approx(2001.7)


def test_observer_outside_or_on_nodata_is_refused_by_name():
    z, frame = geographic_dem(hills((100, 100), [(50, 50, 300, 10)]))
    z[40:60, 40:60] = np.nan
    with pytest.raises(panorama.PanoramaError) as outside:
        panorama.locate_observer(z, frame, *frame.xy(-3.0, 50.0), 1.7)
    assert outside.value.parameter == "OBSERVER" and "outside" in str(outside.value)
    with pytest.raises(panorama.PanoramaError) as nodata:
        panorama.locate_observer(z, frame, *frame.xy(50.0, 50.0), 1.7)
    assert nodata.value.parameter == "OBSERVER" and "nodata" in str(nodata.value)
    # the snap radius may reach valid ground
    o = panorama.locate_observer(z, frame, *frame.xy(50.0, 50.0), 1.7, 1500.0)
    assert o.snapped and math.isfinite(o.ground)


@pytest.mark.parametrize("change, name", [
    ({"field_of_view": 0.0}, "FIELD_OF_VIEW"), ({"field_of_view": 361.0}, "FIELD_OF_VIEW"),
    ({"angular_step": 0.0}, "ANGULAR_STEP"), ({"angular_step": 250.0}, "ANGULAR_STEP"),
    ({"min_distance": 5000.0, "max_distance": 4000.0}, "MIN_DISTANCE"),
    ({"vertical_exaggeration": 0.0}, "VERTICAL_EXAGGERATION"),
    ({"refraction": 1.0}, "REFRACTION"), ({"snap_radius": -1.0}, "SNAP_RADIUS"),
    ({"azimuth": float("nan")}, "AZIMUTH")])
def test_bad_parameters_are_refused_by_name(change, name):
    with pytest.raises(panorama.PanoramaError) as error:
        panorama.check_params(panorama.PanoramaParams(observer=(0.0, 0.0), **change))
    assert error.value.parameter == name and name in str(error.value)


def test_a_minimum_distance_beyond_the_dem_is_refused():
    z, frame = geographic_dem(hills((100, 100), [(50, 50, 300, 10)]))
    with pytest.raises(panorama.PanoramaError) as error:
        run(z, frame, min_distance=500e3)
    assert error.value.parameter == "MIN_DISTANCE"


# -------------------------------------------------------------------------- curvature

def test_curvature_drop_at_a_known_distance():
    """A sample's elevation angle is atan2(z - r^2 (1 - k) / 2R - h0, r): 682.8 m at 100 km with
    k = 0.13 (NOTES.md)."""
    drop = panorama.apparent_elevation(0.0, 100e3, 0.13)
    assert drop == pytest.approx(-100e3 ** 2 * 0.87 / (2 * 6371e3)) and -683 < drop < -682.5
    z, frame = geographic_dem(np.zeros((3000, 3000)), lon0=7.0, lat0=45.0)
    res = run(z, frame, observer_height=100.0, field_of_view=10.0, angular_step=1.0,
              max_distance=100e3, draw=(False, False, False, True))
    v = res.view
    want = np.arctan2(-v.r ** 2 * 0.87 / (2 * 6371e3) - 100.0, v.r)
    assert np.abs(v.alpha - want[:, None]).max() < 1e-12


def test_a_flat_plain_is_hidden_beyond_its_horizon():
    """On a flat plain the eye at h sees the ground out to sqrt(2 R h / (1 - k)) (the horizon
    with refraction) and nothing beyond: there the rings drop below the nearer ones."""
    z, frame = geographic_dem(np.zeros((1000, 1000)), lon0=7.0, lat0=45.0, cell_deg=1 / 120)
    h = 50.0
    res = run(z, frame, observer_height=h, field_of_view=4.0, angular_step=1.0,
              max_distance=60e3, min_distance=500.0, draw=(False, False, False, True))
    v = res.view
    t0, _ = layout.visible_intervals(v.alpha, v.valid)
    seen = np.isfinite(t0[:, 1])
    horizon = math.sqrt(2 * 6371e3 * h / 0.87)  # 26.9 km
    assert seen[v.r < horizon - 200].all() and not seen[v.r > horizon + 200].any()
    sky = [s for s in res.strokes if s.stroke_type == panorama.SKYLINE]
    assert sky and all(abs(s.distance - horizon) < 300 for s in sky)


# -------------------------------------------------------------------------- hidden lines

def test_visibility_at_the_rays_is_the_line_of_sight():
    """At each ray, a ring's sample is visible exactly when no nearer ring's sample on that ray
    is higher: the running maximum of the elevation angle (ties visible)."""
    z, frame = geographic_dem(hills((500, 500), [(250, 250, 600, 30), (180, 330, 900, 20),
                                                (320, 160, 700, 25)]))
    res = run(z, frame, observer=frame.xy(250, 250), field_of_view=360.0, angular_step=1.0)
    v = res.view
    t0, t1 = layout.visible_intervals(v.alpha, v.valid)
    a = np.where(v.valid, v.alpha, -np.inf)
    before = np.vstack((np.full((1, a.shape[1]), -np.inf), np.maximum.accumulate(a, axis=0)[:-1]))
    los = v.valid & (a >= before)
    # a sample is drawn visible when a visible segment starts or ends on it
    J = v.theta.size
    starts = np.zeros_like(los)
    starts[:, :-1] = np.isfinite(t0) & (t0 == 0.0)
    ends = np.zeros_like(los)
    ends[:, 1:] = np.isfinite(t1) & (t1 == 1.0)
    drawn = starts | ends
    has_segment = np.zeros_like(los)
    has_segment[:, :-1] |= v.valid[:, :-1] & v.valid[:, 1:]
    has_segment[:, 1:] |= v.valid[:, :-1] & v.valid[:, 1:]
    assert np.array_equal(drawn[has_segment], los[has_segment])
    assert 0.005 < los[has_segment].mean() < 0.95 and J == 360


def test_compiled_hidden_lines_equal_the_sketch_s():
    pytest.importorskip("numba")
    from terrain_sketch.core import layout_numba
    rng = np.random.default_rng(7)
    for trial in range(40):
        D, K = int(rng.integers(1, 30)), int(rng.integers(2, 40))
        Y = rng.normal(size=(D, K)).cumsum(axis=1) - np.linspace(0, 3, D)[:, None]
        if trial % 3 == 0:
            Y = np.round(Y)
        ok = rng.random((D, K)) > 0.1
        a = layout.visible_intervals(Y, ok)
        b = layout_numba.visible_intervals(Y, ok)
        c = layout.visible_intervals(Y[::-1], ok[::-1])
        d = layout_numba.visible_intervals(Y, ok, backwards=True)
        for x, y in ((a[0], b[0]), (a[1], b[1]), (c[0][::-1], d[0]), (c[1][::-1], d[1])):
            assert np.array_equal(x, y, equal_nan=True)


# -------------------------------------------------------------------------- the skyline

def ray_march_skyline(z, frame, observer, theta, r_max, refraction=0.13, step=10.0,
                      also=()):
    """The highest elevation angle along each ray, every ``step`` metres and at the distances
    ``also`` (PROJ's geodesics, bilinear written here): the independent skyline."""
    dist = np.union1d(np.arange(step, r_max + step / 2, step), np.asarray(also, dtype=float))
    out = np.full(theta.size, -np.inf)
    for j, az in enumerate(theta):
        lon, lat, _ = GEOD.fwd(np.full(dist.size, observer.lon), np.full(dist.size, observer.lat),
                               np.full(dist.size, az), dist)
        col, row = frame.colrow(lon, lat)
        zz = np.array([bilinear_here(z, c, r) for c, r in zip(col, row)])
        zp = zz - dist ** 2 * (1 - refraction) / (2 * 6371e3)
        a = np.arctan2(zp - observer.eye, dist)
        if np.isfinite(a).any():
            out[j] = np.nanmax(a)
    return out


def skyline_at_rays(res):
    """The skyline's elevation angle at each ray (NaN where it has none)."""
    v = res.view
    out = np.full(v.theta.size, np.nan)
    F, ve, (_, y0) = v.focal_length, v.vertical_exaggeration, v.layout_origin
    for s in res.strokes:
        if s.stroke_type != panorama.SKYLINE:
            continue
        for part in s.layout_parts:
            u = (part[:, 0] - v.layout_x(0.0)) / (F * v.step_rad)
            centre = np.abs(u - np.round(u - 0.5) - 0.5) < 1e-6
            j = np.round(u[centre] - 0.5).astype(int)
            out[j] = np.fmax(out[j], (part[centre, 1] - y0) / (F * ve))
    return out


def test_skyline_matches_a_fine_ray_march_on_smooth_hills():
    z, frame = geographic_dem(hills((700, 700), [(350, 350, 300, 15), (200, 470, 1400, 40),
                                                (520, 220, 1100, 60), (120, 150, 1800, 50)]))
    res = run(z, frame, observer=frame.xy(350, 350), angular_step=0.5, max_distance=25e3)
    v = res.view
    sky = skyline_at_rays(res)[::4]
    march = ray_march_skyline(z, frame, v.observer, v.theta[::4], v.r[-1], also=v.r)
    assert np.isfinite(sky).all()
    # the march passes through the rings' samples too, and finds the peaks between them
    assert np.all(sky <= march + 1e-9)
    assert np.abs(sky - march).max() < math.radians(0.01)


@pytest.mark.parametrize("azimuth", [0.0, 135.0, 260.0])
def test_skyline_of_a_real_summit_matches_a_fine_ray_march(azimuth):
    """From the Cime du Cheiron at the default angular step (rings one cell apart out to
    90 km): every 10th ray against a march every 20 m."""
    raw, valid, gt = read_dem(shared_real(MOSAIC))
    z = np.where(valid, raw, np.nan)
    frame = panorama.GroundFrame(gt, z.shape)
    res = run(z, frame, observer=CHEIRON, azimuth=azimuth, field_of_view=40.0,
              max_distance=40e3, draw=(True, False, False, False))
    v = res.view
    sky = skyline_at_rays(res)[::10]
    march = ray_march_skyline(z, frame, v.observer, v.theta[::10], v.r[-1], step=20.0,
                              also=v.r)
    diff = np.degrees(march - sky)
    assert np.isfinite(diff).all()
    # the march passes through the rings' samples too: it is never lower
    assert np.all(diff > -1e-7)
    # and finds a little more between rings one cell (79 m) apart
    assert np.median(diff) < 0.01 and diff.max() < 0.1


def test_skyline_is_split_where_it_passes_to_another_ring():
    z, frame = geographic_dem(hills((500, 500), [(250, 250, 200, 10), (150, 250, 1500, 30),
                                                (100, 330, 1900, 20)]))
    res = run(z, frame, observer=frame.xy(250, 250), azimuth=0.0, field_of_view=90.0,
              angular_step=0.5)
    sky = [s for s in res.strokes if s.stroke_type == panorama.SKYLINE]
    assert len(sky) > 3 and len({s.profile for s in sky}) > 3
    for s in sky:
        assert s.distance == res.view.r[s.profile] and len(s.layout_parts) == 1
        # a piece's ground vertices all lie on its ring
        lon, lat = s.map_xyz[:, 0], s.map_xyz[:, 1]
        o = res.view.observer
        _, _, d = GEOD.inv(np.full(lon.size, o.lon), np.full(lon.size, o.lat), lon, lat)
        assert np.abs(d - s.distance).max() < 1e-3
    # pieces tile the view: sorted by X, each starts where the previous ends
    parts = sorted((s.layout_parts[0] for s in sky), key=lambda p: p[0, 0])
    for a, b in zip(parts[:-1], parts[1:]):
        assert b[0, 0] == pytest.approx(a[-1, 0], abs=1e-6)


# -------------------------------------------------------------------------- directions

def test_a_high_point_appears_at_its_bearing_right_of_a_smaller_azimuth():
    """Two peaks east-north-east (60 degrees) and east-south-east (110 degrees) of the observer:
    each skyline maximum sits at X = x_P + F (theta - A), the one of larger azimuth to the
    right."""
    shape = (800, 800)
    z0, frame = geographic_dem(np.zeros(shape))
    centre = (400.0, 400.0)
    o_lon, o_lat = frame.xy(centre[1], centre[0])
    peaks = []
    for bearing in (60.0, 110.0):
        lon, lat, _ = GEOD.fwd(o_lon, o_lat, bearing, 15000.0)
        c, r = frame.colrow(lon, lat)
        peaks.append((float(r), float(c), 2500.0, 6))
    z = hills(shape, peaks, base=0.0)
    res = run(z, frame, observer=(o_lon, o_lat), azimuth=90.0, field_of_view=120.0,
              angular_step=0.25)
    v = res.view
    sky = skyline_at_rays(res)
    x = v.layout_x(np.arange(v.theta.size) + 0.5)
    found = []
    for bearing in (60.0, 110.0):
        near = np.abs(v.theta - bearing) < 5
        j = np.flatnonzero(near)[np.nanargmax(sky[near])]
        found.append(x[j])
        want = v.layout_origin[0] + v.focal_length * math.radians(bearing - 90.0)
        assert abs(x[j] - want) <= v.focal_length * math.radians(0.25) + 1e-6
    assert found[1] > found[0]


def test_a_full_circle_has_its_seam_behind_the_azimuth():
    """A peak straight behind (A + 180): split by the seam, its two halves at the drawing's two
    edges at the same height; rays start half a step after the seam."""
    shape = (600, 600)
    z0, frame = geographic_dem(np.zeros(shape))
    o_lon, o_lat = frame.xy(300.0, 300.0)
    lon, lat, _ = GEOD.fwd(o_lon, o_lat, 180.0, 10000.0)  # behind, due south
    c, r = frame.colrow(lon, lat)
    z = hills(shape, [(float(r), float(c), 1500.0, 8)], base=0.0)
    res = run(z, frame, observer=(o_lon, o_lat), azimuth=0.0, angular_step=0.5)
    v = res.view
    assert v.theta[0] == pytest.approx(-179.75) and v.theta[-1] == pytest.approx(179.75)
    sky = skyline_at_rays(res)
    assert sky[0] == pytest.approx(sky[-1], abs=1e-6) and sky[0] > np.nanmedian(sky) + 0.02
    xs = np.concatenate([p[:, 0] for s in res.strokes for p in s.layout_parts])
    half = v.focal_length * math.pi
    assert xs.min() >= v.layout_origin[0] - half - 1e-6 and xs.max() <= v.layout_origin[0] + half


# -------------------------------------------------------------------------- ratings, strokes

def brute_visvalingam(z, x, distance=False):
    n = len(z)
    out = np.zeros(n)
    alive = list(range(n))
    last = {}
    bound = 0.0

    def area(a, b, c):
        return 0.5 * ((z[b] - z[a]) * (x[c] - x[a]) - (z[c] - z[a]) * (x[b] - x[a]))

    for p in range(1, n - 1):
        last[p] = np.sign(area(p - 1, p, p + 1))
    while len(alive) > 2:
        best = None
        for q in range(1, len(alive) - 1):
            a_, b_, c_ = alive[q - 1], alive[q], alive[q + 1]
            A = area(a_, b_, c_)
            key = 2 * abs(A) / np.hypot(x[c_] - x[a_], z[c_] - z[a_]) if distance else abs(A)
            if best is None or key < best[0]:
                best = (key, q, A)
        key, q, A = best
        b_ = alive[q]
        sign = np.sign(A) if A != 0 else last[b_]
        m = max(key, bound)
        out[b_] = sign * m if m > 0 else 0.0
        bound = abs(out[b_])
        del alive[q]
        for qq in (q - 1, q):
            if 0 < qq < len(alive) - 1:
                A2 = area(alive[qq - 1], alive[qq], alive[qq + 1])
                if A2 != 0:
                    last[alive[qq]] = np.sign(A2)
    return out


def brute_douglas_peucker(z, x):
    out = np.zeros(len(z))

    def split(a, c, parent):
        best, at, best_area = -1.0, None, 0.0
        for b in range(a + 1, c):
            A = 0.5 * ((z[b] - z[a]) * (x[c] - x[a]) - (z[c] - z[a]) * (x[b] - x[a]))
            if abs(A) > best:
                best, at, best_area = abs(A), b, A
        if at is None or best == 0:
            return
        m = min(2.0 * best / np.hypot(x[c] - x[a], z[c] - z[a]), parent)
        out[at] = np.sign(best_area) * m
        split(a, at, m)
        split(at, c, m)

    split(0, len(z) - 1, math.inf)
    return out


@pytest.mark.parametrize("kernel", ["numpy", "numba"])
@pytest.mark.parametrize("metric", [rating.AREA, rating.DISTANCE, rating.DOUGLAS_PEUCKER])
def test_ray_ratings_at_uneven_positions_match_brute_force(kernel, metric):
    if kernel == "numba":
        pytest.importorskip("numba")
    rng = np.random.default_rng(11 + metric)
    for trial in range(25):
        n = int(rng.integers(3, 40))
        z = rng.normal(size=(5, n)).cumsum(axis=1)
        if trial % 3 == 0:  # integer walks: flats, ties and late zeros
            z = np.round(z * 2)
        x = np.cumsum(rng.uniform(0.3, 4.0, n))
        valid = rng.random((5, n)) > 0.1
        got = panorama_rating.rate_profiles_at(z, x, valid, metric, kernel=kernel)
        want = np.full(z.shape, np.nan)
        for p in range(5):
            i = 0
            while i < n:
                if not valid[p, i]:
                    i += 1
                    continue
                j = i
                while j + 1 < n and valid[p, j + 1]:
                    j += 1
                run_z, run_x = z[p, i:j + 1], x[i:j + 1]
                want[p, i:j + 1] = (brute_douglas_peucker(run_z, run_x)
                                    if metric == rating.DOUGLAS_PEUCKER
                                    else brute_visvalingam(run_z, run_x,
                                                           metric == rating.DISTANCE))
                i = j + 1
        assert np.array_equal(got, want, equal_nan=True)


def test_ray_ratings_at_even_positions_keep_what_the_sketch_s_kernel_keeps():
    rng = np.random.default_rng(3)
    z = rng.normal(size=(40, 300)).cumsum(axis=1) * 10
    x = np.arange(300) * 90.0
    ours = panorama_rating.rate_profiles_at(z, x)
    theirs = rating.rate_profiles(z, spacing=90.0)
    assert np.allclose(ours, theirs, rtol=1e-9, atol=1e-6)


def test_sparse_strokes_equal_the_sketch_s():
    rng = np.random.default_rng(2)
    for trial in range(200):
        shape = (int(rng.integers(1, 8)), int(rng.integers(1, 30)))
        r = rng.normal(size=shape)
        r[rng.random(shape) < 0.1] = np.nan
        r[rng.random(shape) < 0.1] = 0.0
        sign = 1 if trial % 2 else -1
        core = corecells.core_mask(r, sign, abs(rng.normal()) * 0.5)
        for left in strokes.EXTENSIONS:
            for right in strokes.EXTENSIONS:
                a = strokes.find_strokes(r, sign, core, left, right)
                b = panorama.find_strokes(r, sign, core, left, right)
                for key in a:
                    assert np.array_equal(a[key], b[key]) and a[key].dtype == b[key].dtype, key


def test_shares_count_the_valid_samples_and_strokes_run_along_rings():
    z, frame = geographic_dem(hills((500, 500), [(250, 250, 600, 30), (180, 330, 900, 20)]))
    z[:, 400:] = np.nan
    res = run(z, frame, observer=frame.xy(250, 250), angular_step=1.0)
    n_valid = int(res.view.valid.sum())
    for stats, share in zip(res.stats, panorama.PANORAMA_SHARES):
        assert abs(stats.n_core - share / 100 * n_valid) <= 0.002 * n_valid + 1
    o = res.view.observer
    for s in res.strokes[:: max(1, len(res.strokes) // 200)]:
        lon, lat = s.map_xyz[:, 0], s.map_xyz[:, 1]
        az, _, d = GEOD.inv(np.full(lon.size, o.lon), np.full(lon.size, o.lat), lon, lat)
        assert np.abs(d - s.distance).max() < 1e-3
        assert np.isfinite(s.map_xyz[:, 2]).all()


def test_stroke_elevations_are_the_dem_s_at_ray_centres():
    z, frame = geographic_dem(hills((400, 400), [(200, 200, 600, 30), (100, 300, 900, 20)]))
    res = run(z, frame, observer=frame.xy(200, 200), angular_step=1.0)
    checked = 0
    for s in res.strokes[::50]:
        for lon, lat, zz in s.map_xyz:
            col, row = frame.colrow(lon, lat)
            if math.isfinite(bilinear_here(z, col, row)):
                want = bilinear_here(z, col, row)
                # ray centres exactly; midpoints are the mean of their two samples
                if abs(zz - want) < 1e-6:
                    checked += 1
    assert checked > 100


def test_cancel_stops_the_panorama():
    from terrain_sketch.core.errors import Cancelled
    z, frame = geographic_dem(hills((300, 300), [(150, 150, 600, 30)]))
    params = panorama.PanoramaParams(observer=frame.xy(150, 150), angular_step=1.0)
    calls = []

    def progress(fraction):
        calls.append(fraction)
        return len(calls) < 3

    with pytest.raises(Cancelled):
        panorama.panorama(z, frame, params, 90.0, (0.0, 0.0), progress=progress)


# -------------------------------------------------------------------------- the record, placement

def record_of(res, raw, valid):
    return res.view.record(dem_source="dem.tif", band=1, z_factor=1.0, dem_crs="",
                           dem_crs_authid="", digest=view_record.dem_digest(raw, valid),
                           layout_crs="", layout_crs_authid="")


def test_the_record_rebuilds_the_same_view():
    z, frame = geographic_dem(hills((400, 400), [(200, 200, 600, 30), (100, 300, 900, 20)]))
    res = run(z, frame, observer=frame.xy(210, 190), azimuth=30.0, field_of_view=200.0,
              angular_step=0.5, snap_radius=500.0)
    rec = record_of(res, z, np.isfinite(z))
    text = view_record.to_json(rec)
    again = panorama.view_from_record(view_record.from_json(text), z, np.isfinite(z))
    assert np.array_equal(again.alpha, res.view.alpha, equal_nan=True)
    assert rec["observer"]["snapped"] and rec["rays"] == 400
    assert rec["rings"]["count"] == res.view.r.size
    assert rec["focal_length"] == res.view.focal_length


def test_placed_ring_samples_are_visible_as_the_drawing_shows_them():
    z, frame = geographic_dem(hills((400, 400), [(200, 200, 600, 30), (100, 300, 900, 20),
                                                (300, 120, 800, 25)]))
    res = run(z, frame, observer=frame.xy(200, 200), angular_step=1.0)
    v = res.view
    place = panorama.placement_frame(record_of(res, z, np.isfinite(z)), z, np.isfinite(z))
    ii, jj = np.meshgrid(np.arange(0, v.r.size, 3), np.arange(1, v.theta.size - 1),
                         indexing="ij")
    ii, jj = ii.ravel(), jj.ravel()
    col, row = v.positions.of_samples(ii, jj)
    out = place.place_points(*frame.xy(col, row))
    assert out.placed[v.valid[ii, jj]].all()
    a = np.where(v.valid, v.alpha, -np.inf)
    before = np.vstack((np.full((1, a.shape[1]), -np.inf),
                        np.maximum.accumulate(a, axis=0)[:-1]))[ii, jj]
    margin = np.abs(a[ii, jj] - before) * v.focal_length * v.vertical_exaggeration
    clear = out.placed & (margin > 1e-6 * place.height)  # no near-ties
    assert np.array_equal(out.visible[clear], (a[ii, jj] >= before)[clear])
    assert np.allclose(out.y[clear], v.layout_y(v.alpha[ii, jj][clear]))


def outline_here(drawn_y, valid, ring_count, X, x_of_ray):
    """The upper outline at X of the first ``ring_count`` rings, each drawn as the polyline
    through its valid samples (X of ray j: x_of_ray[j]); -inf where none is drawn."""
    j = np.searchsorted(x_of_ray, X, side="right") - 1
    if j < 0 or j >= x_of_ray.size - 1:
        return -np.inf
    t = (X - x_of_ray[j]) / (x_of_ray[j + 1] - x_of_ray[j])
    best = -np.inf
    for i in range(ring_count):
        if valid[i, j] and valid[i, j + 1]:
            best = max(best, (1 - t) * drawn_y[i, j] + t * drawn_y[i, j + 1])
    return best


def test_placed_line_segments_are_cut_exactly_at_the_outline():
    """Each placed segment's visible part [s0, s1] against a brute-force outline of the nearer
    rings at 20 points along it; the pieces then carry exactly those parts."""
    z, frame = geographic_dem(hills((400, 400), [(200, 200, 600, 30), (100, 300, 900, 20),
                                                (300, 120, 800, 25)]))
    res = run(z, frame, observer=frame.xy(200, 200), angular_step=1.0)
    place = panorama.placement_frame(record_of(res, z, np.isfinite(z)), z, np.isfinite(z))
    v = place.view
    lon0, lat0 = v.observer.lon, v.observer.lat
    # a line on the ground passing behind the hills and across the seam behind the observer
    ends = GEOD.fwd([lon0, lon0], [lat0, lat0], [-70.0, 150.0], [12000.0, 9000.0])
    x, y = np.linspace(ends[0][0], ends[0][1], 7), np.linspace(ends[1][0], ends[1][1], 7)
    seg = place.placed_segments(x, y, [0, 7])
    assert seg["p"].size > 100
    x_of_ray = v.layout_x(np.arange(v.theta.size) + 0.5)
    tol = panorama.TOLERANCE * place.height
    checked = 0
    for n in range(seg["p"].size):
        for s in np.linspace(0.025, 0.975, 20):
            X = seg["xa"][n] + s * (seg["xb"][n] - seg["xa"][n])
            Y = seg["ya"][n] + s * (seg["yb"][n] - seg["ya"][n])
            E = outline_here(place.drawn_y, v.valid, seg["ring_count"][n], X, x_of_ray)
            if abs(Y - E) < 1e-6 * place.height:
                continue  # too close to call
            inside = seg["s0"][n] <= s <= seg["s1"][n]
            assert inside == (Y >= E - tol), (n, s)
            checked += 1
    assert checked > 1000
    lines = place.place_lines(x, y, [0, 7], keep_hidden=True)
    assert lines.visible.any() and (~lines.visible).any()
    # the pieces' lengths add up to the segments', by visibility
    def length(xy):
        return float(np.hypot(*np.diff(xy, axis=0).T).sum())
    seg_len = np.hypot(seg["xb"] - seg["xa"], seg["yb"] - seg["ya"])
    vis = np.where(np.isfinite(seg["s0"]), seg["s1"] - seg["s0"], 0.0)
    pieces = [(lines.visible[i], length(lines.xy[lines.offsets[i]:lines.offsets[i + 1]]))
              for i in range(lines.visible.size)]
    assert sum(l for f, l in pieces if f) == pytest.approx(float((vis * seg_len).sum()))
    assert sum(l for _, l in pieces) == pytest.approx(float(seg_len.sum()))
    # pieces are maximal: one ends where the next begins only where visibility changes (or at
    # the seam, where the drawing jumps from one edge to the other)
    for i in range(lines.visible.size - 1):
        end = lines.xy[lines.offsets[i + 1] - 1]
        start = lines.xy[lines.offsets[i + 1]]
        if np.allclose(end, start, atol=1e-9 * place.height, rtol=0):
            assert lines.visible[i] != lines.visible[i + 1]
    assert lines.visible.size < 40
    # split at every ray and ring crossed: each segment within one ray interval and ring gap
    r, az = place.polar(x, y)
    assert len(np.unique(seg["interval"])) > 50


def test_a_placed_line_is_split_at_the_seam():
    z, frame = geographic_dem(hills((400, 400), [(200, 200, 600, 30)]))
    res = run(z, frame, observer=frame.xy(200, 200), azimuth=0.0, angular_step=1.0)
    place = panorama.placement_frame(record_of(res, z, np.isfinite(z)), z, np.isfinite(z))
    o = place.view.observer
    ends = GEOD.fwd([o.lon, o.lon], [o.lat, o.lat], [170.0, 190.0], [5000.0, 5000.0])
    lines = place.place_lines(np.array(ends[0]), np.array(ends[1]), [0, 2], keep_hidden=True)
    xs = [lines.xy[lines.offsets[i]:lines.offsets[i + 1], 0] for i in range(lines.visible.size)]
    half = place.view.focal_length * math.pi
    left = [p for p in xs if p.min() < place.view.layout_origin[0]]
    right = [p for p in xs if p.max() > place.view.layout_origin[0]]
    assert left and right
    assert min(p.min() for p in left) == pytest.approx(place.view.layout_origin[0] - half)
    assert max(p.max() for p in right) == pytest.approx(place.view.layout_origin[0] + half)


def test_the_outline_of_one_pass_is_the_skyline_of_two():
    """The compiled scan's final envelope (owners kept) against the parts visible from the
    front and from the back, on random grids and a panorama."""
    pytest.importorskip("numba")
    from terrain_sketch.core import layout_numba
    rng = np.random.default_rng(5)
    z, frame = geographic_dem(hills((300, 300), [(150, 150, 600, 30), (90, 200, 900, 20)]))
    res = run(z, frame, angular_step=2.0)
    grids = [(res.view.alpha, res.view.valid)]
    for _ in range(30):
        D, K = int(rng.integers(1, 60)), int(rng.integers(2, 30))
        Y = rng.normal(size=(D, K)).cumsum(axis=1) - np.linspace(0, 2, D)[:, None]
        grids.append((Y, rng.random((D, K)) > 0.1))
    for Y, ok in grids:
        ok = ok & np.isfinite(Y)
        t0, t1 = layout.visible_intervals(Y, ok)
        b0, b1 = layout.visible_intervals(Y[::-1], ok[::-1])
        want = panorama.skyline_segments(t0, t1, b0[::-1], b1[::-1])
        a0, a1, (k, ring, lo, hi) = layout_numba.visible_intervals_and_outline(
            np.ascontiguousarray(Y.T), np.ascontiguousarray(ok.T))
        assert np.array_equal(a0, t0, equal_nan=True) and np.array_equal(a1, t1, equal_nan=True)
        assert np.array_equal(ring, want[0]) and np.array_equal(k, want[1])
        assert np.allclose(lo, want[2], atol=1e-12) and np.allclose(hi, want[3], atol=1e-12)
    # an envelope too rich for the kept capacity is done again from the back: the tangents
    # of a convex curve, each on top near its own point
    D = 3 * layout_numba.OUTLINE_CAPACITY
    td = (np.arange(D) + 0.5) / D
    f, slope = (td - 0.5) ** 2, 2 * (td - 0.5)
    Y = np.column_stack((f - slope * td, f + slope * (1 - td)))
    ok = np.ones_like(Y, bool)
    t0, t1 = layout.visible_intervals(Y, ok)
    b0, b1 = layout.visible_intervals(Y[::-1], ok[::-1])
    want = panorama.skyline_segments(t0, t1, b0[::-1], b1[::-1])
    _, _, (k, ring, lo, hi) = layout_numba.visible_intervals_and_outline(
        np.ascontiguousarray(Y.T), np.ascontiguousarray(ok.T))
    assert want[0].size > layout_numba.OUTLINE_CAPACITY
    assert np.array_equal(ring, want[0]) and np.allclose(lo, want[2], atol=1e-12)


@pytest.mark.parametrize("kernel", ["numpy", "numba"])
@pytest.mark.parametrize("metric", [rating.AREA, rating.DISTANCE, rating.DOUGLAS_PEUCKER])
def test_ray_ratings_as_columns_are_the_rows_ratings(kernel, metric):
    """rate_columns_at (the panorama's rays, columns of its grid, rated in place) gives
    rate_profiles_at's ratings of the transposed grid bit for bit, nodata and late zeros
    included, in chunks of columns as on a big grid."""
    if kernel == "numba":
        pytest.importorskip("numba")
    rng = np.random.default_rng(40 + metric)
    # numba: 2,000,000 // 2100 = 952 columns a chunk, so two chunks
    n, p = (2100, 1000) if kernel == "numba" else (60, 300)
    z = np.round(rng.normal(size=(n, p)).cumsum(axis=0) * 2)
    x = np.cumsum(rng.uniform(0.5, 3.0, n))
    valid = rng.random((n, p)) > 0.05
    z[~valid & (rng.random((n, p)) > 0.5)] = np.nan
    want = panorama_rating.rate_profiles_at(z.T, x, valid.T, metric, kernel=kernel).T
    got = panorama_rating.rate_columns_at(z, x, valid, metric, kernel=kernel)
    assert got.shape == z.shape
    np.testing.assert_array_equal(got.view(np.int64), np.ascontiguousarray(want).view(np.int64))
