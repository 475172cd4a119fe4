"""terrainsketch:ratecells end to end: through processing.run and through qgis_process.

The written raster is checked against ``core.rating.rate_dem`` called directly on the DEM as
GDAL reads it, with the horizontal spacing computed here independently of the plugin.
"""
import hashlib
import math
import os
import subprocess
import threading

import numpy as np
import pytest
from osgeo import gdal, osr

import terrain_sketch.algorithms.rate_cells as rate_cells
import terrain_sketch.core.forking as forking
import terrain_sketch.core.rating as rating
from terrain_sketch.core.errors import Cancelled

ALG = "terrainsketch:ratecells"
US_SURVEY_FOOT = 1200.0 / 3937.0

# WGS 84, written out here again so that the test does not trust the plugin's constants.
A = 6378137.0
F = 1 / 298.257223563
E2 = F * (2 - F)


def expected_geographic_spacing(geotransform, height):
    """East-west spacing per row (N(phi) cos(phi) dlambda at the row centre) and north-south
    spacing (M at the DEM's central latitude times dphi), metres."""
    x0, dx, _, y0, _, dy = geotransform
    rows = []
    for i in range(height):
        phi = math.radians(y0 + (i + 0.5) * dy)
        n = A / math.sqrt(1 - E2 * math.sin(phi) ** 2)
        rows.append(n * math.cos(phi) * math.radians(dx))
    phi_c = math.radians(y0 + height / 2 * dy)
    m = A * (1 - E2) / (1 - E2 * math.sin(phi_c) ** 2) ** 1.5
    return np.array(rows), m * math.radians(-dy)


def read_dem(path, band=1):
    """(float64 elevations, valid mask, geotransform, WKT) as GDAL reads them."""
    ds = gdal.Open(str(path))
    b = ds.GetRasterBand(band)
    z = b.ReadAsArray().astype(np.float64)
    valid = np.isfinite(z)
    nodata = b.GetNoDataValue()
    if nodata is not None and not math.isnan(nodata):
        valid &= z != nodata
    return z, valid, ds.GetGeoTransform(), ds.GetProjection()


def read_ratings(path):
    ds = gdal.Open(str(path))
    assert ds is not None, f"no raster at {path}"
    assert ds.RasterCount == 2
    bands = [ds.GetRasterBand(i) for i in (1, 2)]
    for b in bands:
        assert b.DataType == gdal.GDT_Float64
        assert b.GetNoDataValue() is not None and math.isnan(b.GetNoDataValue())
    assert "row" in bands[0].GetDescription().lower()
    assert "column" in bands[1].GetDescription().lower()
    return (bands[0].ReadAsArray(), bands[1].ReadAsArray(), ds.GetGeoTransform(),
            ds.GetProjection(), ds.GetMetadata())


def same_crs(wkt_a, wkt_b):
    a, b = osr.SpatialReference(), osr.SpatialReference()
    a.ImportFromWkt(wkt_a)
    b.ImportFromWkt(wkt_b)
    return bool(a.IsSame(b))


def check_output(out, dem_path, metric, z_factor, row_spacing, col_spacing):
    """The written ratings equal rate_dem on the DEM with the expected spacing."""
    z, valid, gt, wkt = read_dem(dem_path)
    row, col, out_gt, out_wkt, meta = read_ratings(out)
    assert row.shape == z.shape
    np.testing.assert_allclose(out_gt, gt, rtol=0, atol=1e-9 * max(1.0, abs(gt[1])))
    if wkt:
        assert same_crs(out_wkt, wkt)
    # nodata exactly where the DEM has nodata
    np.testing.assert_array_equal(np.isnan(row), ~valid)
    np.testing.assert_array_equal(np.isnan(col), ~valid)
    want_row, want_col = rating.rate_dem(z, valid, metric, row_spacing, col_spacing, z_factor)
    np.testing.assert_allclose(row, want_row, rtol=1e-12, atol=0)
    np.testing.assert_allclose(col, want_col, rtol=1e-12, atol=0)
    # something was rated (guards against an all-zero result passing trivially)
    assert np.nanmax(np.abs(row)) > 0 and np.nanmax(np.abs(col)) > 0
    assert meta.get("TERRAIN_SKETCH_METRIC")
    return row, col


def md5(path):
    return hashlib.md5(open(path, "rb").read()).hexdigest()


@pytest.fixture()
def run_alg(terrain_sketch_provider):
    """processing.run on the algorithm with every parameter given."""
    import processing

    def run(dem, out, metric=0, z_factor=1.0, band=1, feedback=None):
        params = {"INPUT": str(dem), "BAND": band, "METRIC": metric, "Z_FACTOR": z_factor,
                  "OUTPUT": str(out)}
        return processing.run(ALG, params, feedback=feedback)

    return run


def terrain(rows, cols, seed=1, integer=True):
    """A rough synthetic terrain: hills plus noise (integers like USGS/SRTM DEMs)."""
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:rows, 0:cols]
    z = (300 + 80 * np.sin(x / 3.0) * np.cos(y / 4.0) + 40 * np.sin((x + y) / 5.0)
         + rng.normal(0, 6, (rows, cols)))
    return np.round(z).astype(np.int16) if integer else z


# ------------------------------------------------------------------------------ synthetic DEMs


@pytest.mark.parametrize("metric", [0, 1, 2])
def test_projected_metres_with_nodata(run_alg, write_dem, tmp_path, metric):
    """Non-square 30 x 20 m cells, nodata holes: values, grid, CRS and nodata of the output."""
    z = terrain(23, 31)
    z[5, 7] = z[12, 0] = z[0, 30] = -9999
    z[17, 10:14] = -9999
    dem = write_dem(tmp_path / "dem.tif", z, (400000, 30, 0, 3800000, 0, -20), 32611, -9999)
    before = md5(dem)
    out = tmp_path / "out" / "ratings.tif"
    result = run_alg(dem, out, metric=metric)
    assert result["OUTPUT"] == str(out)
    check_output(out, dem, metric, 1.0, 30.0, 20.0)
    assert md5(dem) == before
    # QGIS itself leaves dem.tif.aux.xml (GDAL statistics) beside any raster it opened
    assert sorted(f for f in os.listdir(tmp_path) if not f.endswith(".aux.xml")) == \
        ["dem.tif", "out"]
    assert os.listdir(tmp_path / "out") == ["ratings.tif"]  # no temporary file left


def test_z_factor_scales_area_ratings(run_alg, write_dem, tmp_path):
    z = terrain(15, 17, seed=4)
    dem = write_dem(tmp_path / "dem.tif", z, (1000, 10, 0, 5000, 0, -10), 32633)
    run_alg(dem, tmp_path / "a.tif", z_factor=1.0)
    run_alg(dem, tmp_path / "b.tif", z_factor=0.3048)
    check_output(tmp_path / "b.tif", dem, 0, 0.3048, 10.0, 10.0)
    a, b = read_ratings(tmp_path / "a.tif")[0], read_ratings(tmp_path / "b.tif")[0]
    np.testing.assert_allclose(b, a * 0.3048, rtol=1e-12)


def test_float_dem_with_nan_nodata(run_alg, write_dem, tmp_path):
    z = terrain(12, 14, integer=False).astype(np.float32)
    z[3, 3] = np.nan
    z[6, :5] = np.nan
    dem = write_dem(tmp_path / "dem.tif", z, (0, 25, 0, 0, 0, -25), 32618, float("nan"))
    out = tmp_path / "r.tif"
    run_alg(dem, out, metric=1)
    row, _ = check_output(out, dem, 1, 1.0, 25.0, 25.0)
    assert np.isnan(row[3, 3]) and np.isnan(row[6, :5]).all() and not np.isnan(row[6, 5])


def test_existing_output_is_replaced(run_alg, write_dem, tmp_path):
    z = terrain(9, 9, seed=3)
    dem = write_dem(tmp_path / "dem.tif", z, (0, 30, 0, 0, 0, -30), 32611)
    out = tmp_path / "r.tif"
    out.write_bytes(b"stale")
    run_alg(dem, out)
    check_output(out, dem, 0, 1.0, 30.0, 30.0)


# ------------------------------------------------------------------ spacing passed to the core


@pytest.fixture()
def spy(monkeypatch):
    """Replace rate_profiles (and rate_columns, rate_dem and rate_strips, through it) by a
    recorder that rates nothing: it returns the elevations times each profile's spacing, so
    the written bands show which spacing every row and column got and where each strip
    landed.  Column calls are recorded as rows of the transposed strip."""
    calls = []

    def fake_rate_profiles(z, valid=None, metric=0, spacing=1.0, z_factor=1.0, progress=None,
                           chunk_cells=None, kernel=None, threads=None, pool=None):
        z = np.array(z, dtype=float)
        spacing = np.array(spacing, dtype=float)
        calls.append(dict(z=z, valid=np.array(valid), metric=metric, spacing=spacing,
                          z_factor=z_factor, kernel=kernel, threads=threads))
        if progress is not None and progress(0.5) is False:
            raise Cancelled()
        per_row = np.broadcast_to(spacing.reshape(-1), (z.shape[0],))
        return np.where(valid, z * per_row[:, None], np.nan)

    def fake_rate_columns(z, valid=None, metric=0, spacing=1.0, z_factor=1.0, progress=None,
                          chunk_cells=None, kernel=None, threads=None, pool=None):
        assert np.ndim(spacing) == 0
        return fake_rate_profiles(np.asarray(z).T, np.asarray(valid).T, metric, spacing,
                                  z_factor, progress, chunk_cells, kernel, threads).T

    def fake_rate_dem(dem, valid=None, metric=0, row_spacing=1.0, col_spacing=1.0,
                      z_factor=1.0, progress=None, chunk_cells=None, kernel=None, threads=None,
                      rated=None, part_profiles=None):
        assert np.ndim(col_spacing) == 0
        rows = fake_rate_profiles(dem, valid, metric, row_spacing, z_factor, progress,
                                  chunk_cells, kernel, threads)
        columns = fake_rate_columns(dem, valid, metric, col_spacing, z_factor, progress,
                                    chunk_cells, kernel, threads)
        if rated is not None:
            rated(0, 0, rows)
            rated(1, 0, columns)
        return rows, columns

    def fake_rate_strips(strips, cells, metric=0, z_factor=1.0, progress=None, kernel=None,
                         threads=None, pool=None):
        for axis, z, valid, spacing, rated in strips:
            rate = fake_rate_columns if axis else fake_rate_profiles
            rated(rate(z, valid, metric, spacing, z_factor, progress, None, kernel, threads))

    monkeypatch.setattr(rating, "rate_profiles", fake_rate_profiles)
    monkeypatch.setattr(rating, "rate_columns", fake_rate_columns)
    monkeypatch.setattr(rating, "rate_dem", fake_rate_dem)
    monkeypatch.setattr(rating, "rate_strips", fake_rate_strips)
    return calls


def split_calls(calls, width):
    """(row calls, column calls): the row pass comes first; its profiles are ``width`` long."""
    n_rows = next((i for i, c in enumerate(calls) if c["z"].shape[1] != width), len(calls))
    return calls[:n_rows], calls[n_rows:]


@pytest.mark.parametrize("epsg, metres_per_unit", [
    (32611, 1.0),  # WGS 84 / UTM 11N, metres
    (2222, 0.3048),  # NAD83 / Arizona East (ft): international feet
    (2227, US_SURVEY_FOOT),  # NAD83 / California zone 3 (ftUS)
])
def test_projected_spacing(run_alg, write_dem, tmp_path, spy, epsg, metres_per_unit):
    z = terrain(6, 8)
    dem = write_dem(tmp_path / "dem.tif", z, (2000, 100, 0, 9000, 0, -50), epsg)
    out = tmp_path / "r.tif"
    run_alg(dem, out, metric=2, z_factor=0.5)
    (row_call,), (col_call,) = split_calls(spy, 8)  # a small DEM: one strip each way
    np.testing.assert_allclose(row_call["spacing"], 100 * metres_per_unit, rtol=1e-12)
    np.testing.assert_allclose(col_call["spacing"], 50 * metres_per_unit, rtol=1e-12)
    for call in (row_call, col_call):
        assert call["metric"] == 2 and call["z_factor"] == 0.5
        assert call["valid"].all()
    np.testing.assert_array_equal(row_call["z"], z.astype(np.float64))
    np.testing.assert_array_equal(col_call["z"], z.T.astype(np.float64))
    row, col, gt, wkt, _ = read_ratings(out)
    # band 1 the rows (east-west spacing), band 2 the columns (north-south spacing)
    z = z.astype(np.float64)
    np.testing.assert_allclose(row, z * 100 * metres_per_unit, rtol=1e-12)
    np.testing.assert_allclose(col, z * 50 * metres_per_unit, rtol=1e-12)
    assert gt == (2000, 100, 0, 9000, 0, -50)


def test_no_crs_takes_map_units_as_metres(run_alg, write_dem, tmp_path, spy):
    dem = write_dem(tmp_path / "dem.tif", terrain(5, 5), (0, 10, 0, 100, 0, -10), None)
    run_alg(dem, tmp_path / "r.tif")
    assert len(spy) == 2
    assert np.all(spy[0]["spacing"] == 10) and np.all(spy[1]["spacing"] == 10)


def test_geographic_spacing_per_row(run_alg, write_dem, tmp_path, spy, monkeypatch):
    """Per-row spacing, also when the rows come in several strips (each strip gets its rows'
    spacings) and the columns in several strips."""
    monkeypatch.setattr(rate_cells, "STRIP_CELLS", 250)  # 8 rows or 6 columns a strip
    monkeypatch.setattr(rate_cells, "MIN_STRIP_PROFILES", 1)
    z = terrain(40, 30)
    gt = (-72.0, 3 / 3600, 0, 45.0, 0, -3 / 3600)
    dem = write_dem(tmp_path / "dem.tif", z, gt, 4326)
    run_alg(dem, tmp_path / "r.tif")
    row_calls, col_calls = split_calls(spy, 30)
    assert len(row_calls) == 5 and len(col_calls) == 5
    want_rows, want_col = expected_geographic_spacing(gt, 40)
    # the strips, in order, are the DEM's rows and their spacings
    np.testing.assert_array_equal(np.concatenate([c["z"] for c in row_calls]), z)
    for c in row_calls:
        assert c["spacing"].shape == (c["z"].shape[0],)
    spacing = np.concatenate([c["spacing"] for c in row_calls])
    np.testing.assert_allclose(spacing, want_rows, rtol=1e-12)
    np.testing.assert_array_equal(np.concatenate([c["z"] for c in col_calls]), z.T)
    for c in col_calls:
        np.testing.assert_allclose(c["spacing"], want_col, rtol=1e-12)
    # northern rows are narrower; at 45 deg 3" of longitude is about 65.6 m, of latitude 92.6 m
    assert np.all(np.diff(spacing) > 0)
    assert 65.4 < spacing[0] < 65.8 and 92.4 < float(col_calls[0]["spacing"]) < 92.8
    row, col = read_ratings(tmp_path / "r.tif")[:2]
    z = z.astype(np.float64)
    np.testing.assert_allclose(row, z * want_rows[:, None], rtol=1e-12)
    np.testing.assert_allclose(col, z * want_col, rtol=1e-12)


def test_geographic_spacing_matches_geodesics():
    """The WGS 84 formulas above agree with geodesic distances (pyproj) over one cell."""
    pyproj = pytest.importorskip("pyproj")
    geod = pyproj.Geod(ellps="WGS84")
    gt = (10.0, 3 / 3600, 0, -20.0, 0, -3 / 3600)
    rows, col = expected_geographic_spacing(gt, 5)
    lat0 = -20.0 - 0.5 / 1200
    _, _, east_west = geod.inv(10.0, lat0, 10.0 + 1 / 1200, lat0)
    assert rows[0] == pytest.approx(east_west, rel=1e-8)
    lat_c = -20.0 - 2.5 / 1200
    _, _, north_south = geod.inv(10.0, lat_c + 0.5 / 1200, 10.0, lat_c - 0.5 / 1200)
    assert col == pytest.approx(north_south, rel=1e-8)


# ------------------------------------------------------------------------------ cancel and failure


def test_cancel_in_the_core_leaves_no_file(run_alg, write_dem, tmp_path, spy):
    from qgis.core import QgsProcessingException, QgsProcessingFeedback

    dem = write_dem(tmp_path / "dem.tif", terrain(10, 10), (0, 30, 0, 0, 0, -30), 32611)
    feedback = QgsProcessingFeedback()
    feedback.progressChanged.connect(lambda p: feedback.cancel() if p > 10 else None)
    out = tmp_path / "out" / "r.tif"
    with pytest.raises(QgsProcessingException, match="Cancelled"):
        run_alg(dem, out, feedback=feedback)
    assert len(spy) == 1
    assert not out.exists()
    assert not (tmp_path / "out").exists() or os.listdir(tmp_path / "out") == []


def test_cancel_with_the_real_core_leaves_no_file(run_alg, write_dem, tmp_path):
    """A feedback that turns cancelled once rating has started: no output, no temporary."""
    from qgis.core import QgsProcessingException, QgsProcessingFeedback

    dem = write_dem(tmp_path / "dem.tif", terrain(120, 120), (0, 30, 0, 0, 0, -30), 32611)
    feedback = QgsProcessingFeedback()
    feedback.progressChanged.connect(lambda p: feedback.cancel() if p >= 5 else None)
    (tmp_path / "out").mkdir()
    with pytest.raises(QgsProcessingException, match="Cancelled"):
        run_alg(dem, tmp_path / "out" / "r.tif", feedback=feedback)
    assert os.listdir(tmp_path / "out") == []


def test_failure_in_the_core_leaves_no_file(run_alg, write_dem, tmp_path, monkeypatch):
    def broken(*args, **kwargs):
        raise RuntimeError("kernel exploded")

    for name in ("rate_profiles", "rate_columns", "rate_dem", "rate_strips"):
        monkeypatch.setattr(rating, name, broken)
    dem = write_dem(tmp_path / "dem.tif", terrain(6, 6), (0, 30, 0, 0, 0, -30), 32611)
    (tmp_path / "out").mkdir()
    with pytest.raises(Exception, match="kernel exploded"):
        run_alg(dem, tmp_path / "out" / "r.tif")
    assert os.listdir(tmp_path / "out") == []


def test_failure_while_writing_leaves_no_file(run_alg, write_dem, tmp_path, monkeypatch):
    """GDAL's write fails half-way, after the first strip went into the temporary file."""
    monkeypatch.setattr(rate_cells, "STRIP_CELLS", 64)
    monkeypatch.setattr(rate_cells, "MIN_STRIP_PROFILES", 1)
    real_write = gdal.Band.WriteArray
    writes, seen = [], []

    def failing_write(band, *args, **kwargs):
        writes.append(1)
        if len(writes) == 3:
            seen.extend(os.listdir(tmp_path / "out"))
            return gdal.CE_Failure
        return real_write(band, *args, **kwargs)

    monkeypatch.setattr(gdal.Band, "WriteArray", failing_write)
    dem = write_dem(tmp_path / "dem.tif", terrain(40, 30), (0, 30, 0, 0, 0, -30), 32611)
    (tmp_path / "out").mkdir()
    with pytest.raises(Exception, match="OUTPUT: could not write '.*r.tif'"):
        run_alg(dem, tmp_path / "out" / "r.tif")
    assert len(seen) == 1 and "r~" in seen[0]  # the temporary file (r~1a2b3c4d.tif) was there
    assert os.listdir(tmp_path / "out") == []  # ... and is gone


@pytest.mark.parametrize("case", ["1x1", "2x2", "all nodata", "band 2"])
def test_bad_input_is_refused_clearly(run_alg, write_dem, tmp_path, case):
    from qgis.core import QgsProcessingException

    band = 1
    if case == "1x1":
        z, nodata, match = np.array([[5]], np.int16), None, "1 x 1"
    elif case == "2x2":
        z, nodata, match = np.array([[5, 6], [7, 8]], np.int16), None, "2 x 2"
    elif case == "all nodata":
        z, nodata, match = np.full((4, 5), -9999, np.int16), -9999, "no valid"
    else:
        z, nodata, match, band = terrain(4, 4), None, "[Bb]and", 2
    dem = write_dem(tmp_path / "dem.tif", z, (0, 30, 0, 0, 0, -30), 32611, nodata)
    before = md5(dem)
    (tmp_path / "out").mkdir()
    with pytest.raises(QgsProcessingException, match=match):
        run_alg(dem, tmp_path / "out" / "r.tif", band=band)
    assert os.listdir(tmp_path / "out") == []
    assert md5(dem) == before


def test_missing_input_is_refused(run_alg, tmp_path):
    from qgis.core import QgsProcessingException

    with pytest.raises(QgsProcessingException):
        run_alg(tmp_path / "nothing-here.tif", tmp_path / "r.tif")
    assert not (tmp_path / "r.tif").exists()


# ------------------------------------------------------------------ strips (bounded memory)


@pytest.fixture()
def core_calls(monkeypatch):
    """Record the strips the real rate_strips takes (the shape of each one's profiles; a
    strip of columns as (columns, rows)), rating as usual; .rated: those it handed on rated."""
    class Calls(list):
        """The shape of each strip's profiles; .spacings: each strip's spacing per profile."""

    calls = Calls()
    spacings = calls.spacings = []
    calls.rated = []
    real_strips = rating.rate_strips

    def counted_strips(strips, *args, **kwargs):
        def recorded():
            for axis, z, valid, spacing, rated in strips:
                shape = np.shape(z)[::-1] if axis else np.shape(z)
                calls.append(shape)
                spacings.append(np.broadcast_to(np.array(spacing, dtype=float), shape[:1]))
                yield axis, z, valid, spacing, (
                    lambda ratings, rated=rated, shape=shape: (calls.rated.append(shape),
                                                               rated(ratings)))
        return real_strips(recorded(), *args, **kwargs)

    monkeypatch.setattr(rating, "rate_strips", counted_strips)
    return calls


@pytest.mark.parametrize("metric", [0, 1, 2])
@pytest.mark.parametrize("strip_cells", [300, 2240])
def test_strips_rate_exactly_as_the_whole_dem(run_alg, write_dem, tmp_path, monkeypatch,
                                              core_calls, metric, strip_cells):
    """Rows in strips of whole rows, columns in strips of whole columns, written block by
    block: bit for bit what rate_dem gives on the whole DEM.  300 cells: strips of 6 rows and
    4 columns, across the output's 16-cell tiles; 2240 cells: 32 rows and 32 columns, on its
    32-cell tiles."""
    monkeypatch.setattr(rate_cells, "STRIP_CELLS", strip_cells)
    monkeypatch.setattr(rate_cells, "MIN_STRIP_PROFILES", 1)
    z = terrain(70, 50, seed=11)
    z[3, 10:20] = z[40:45, 7] = z[69, 49] = -9999
    gt = (-3.0, 3 / 3600, 0, 52.0, 0, -3 / 3600)  # geographic: a spacing per row
    dem = write_dem(tmp_path / "dem.tif", z, gt, 4326, -9999)
    out = tmp_path / "r.tif"
    run_alg(dem, out, metric=metric)
    per_row, per_col = (6, 4) if strip_cells == 300 else (32, 32)
    assert core_calls == ([(per_row, 50)] * (70 // per_row) + [(70 % per_row, 50)]
                          + [(per_col, 70)] * (50 // per_col) + [(50 % per_col, 70)])
    assert core_calls.rated == core_calls
    # the spacing the strips got is the DEM's (to 1e-12: the plugin computes it its own way);
    # rating the whole DEM with exactly that spacing gives the same bits
    n_row_strips = -(-70 // per_row)
    rows = np.concatenate(core_calls.spacings[:n_row_strips])
    cols = np.concatenate(core_calls.spacings[n_row_strips:])
    want_rows, want_col = expected_geographic_spacing(gt, 70)
    np.testing.assert_allclose(rows, want_rows, rtol=1e-12)
    np.testing.assert_allclose(cols, want_col, rtol=1e-12)
    assert np.all(cols == cols[0])
    zf, valid, _, _ = read_dem(dem)
    want_row, want_col = rating.rate_dem(zf, valid, metric, rows, cols[0])
    row, col = read_ratings(out)[:2]
    np.testing.assert_array_equal(row, want_row)
    np.testing.assert_array_equal(col, want_col)
    assert np.isnan(row[3, 12]) and not np.isnan(row[3, 9])
    if strip_cells == 2240:
        # strips on the tiles: each tile written once, so the file is no bigger than a copy
        # written in one go (a tile written twice would leave its first copy as dead space)
        ds = gdal.Open(str(out))
        block = ds.GetRasterBand(1).GetBlockSize()
        ds = None
        copy = gdal.Translate(str(tmp_path / "copy.tif"), str(out), creationOptions=[
            "COMPRESS=DEFLATE", "PREDICTOR=3", "TILED=YES", "INTERLEAVE=BAND",
            "BLOCKXSIZE={0}".format(block[0]), "BLOCKYSIZE={0}".format(block[1])])
        del copy  # closed: written out
        assert os.path.getsize(out) <= os.path.getsize(tmp_path / "copy.tif") + 1024


def test_a_strip_is_read_exactly(terrain_sketch_provider, write_dem, tmp_path):
    """read_band's window reads the same cells GDAL reads there, edges included."""
    from qgis.core import QgsProcessingException, QgsRasterLayer

    from terrain_sketch.algorithms import dem_reading

    z = terrain(37, 23, seed=5)
    z[0, 0] = z[36, 22] = -1
    path = write_dem(tmp_path / "dem.tif", z, (-72.0, 1 / 1200, 0, 45.0, 0, -1 / 1200), 4326, -1)
    layer = QgsRasterLayer(path, "dem", "gdal")
    assert layer.isValid()
    for window in [(0, 0, 37, 23), (0, 0, 5, 23), (32, 0, 5, 23), (0, 20, 37, 3),
                   (7, 3, 11, 9), (36, 22, 1, 1)]:
        r0, c0, n, m = window
        values, valid = dem_reading.read_band(layer, 1, window=window)
        np.testing.assert_array_equal(values, z[r0:r0 + n, c0:c0 + m])
        np.testing.assert_array_equal(valid, z[r0:r0 + n, c0:c0 + m] != -1)
    whole, _ = dem_reading.read_band(layer, 1)
    np.testing.assert_array_equal(whole, z)
    for outside in [(30, 0, 8, 23), (0, -1, 5, 5), (0, 0, 0, 5)]:
        with pytest.raises(ValueError):
            dem_reading.read_band(layer, 1, window=outside)
    with pytest.raises(QgsProcessingException, match="Band 2"):
        dem_reading.read_band(layer, 2, window=(0, 0, 5, 5))


def strips_ahead(threads):
    """Strips rate_strips takes beyond the one being rated: one with the compiled kernel on
    more than one thread (taken before this one ends), else none."""
    return int(rating.choose_kernel() == "numba" and rating.threads_that_run(threads) > 1)


def cancel_at(feedback, percent):
    feedback.progressChanged.connect(lambda p: feedback.cancel() if p >= percent else None)


@pytest.mark.parametrize("threads", ["1", "2"])
def test_cancel_after_the_first_strip_stops_there(run_alg, write_dem, tmp_path, core_calls,
                                                  monkeypatch, threads):
    """A big-ish DEM (2400 x 2000 cells, several strips of rows at the real strip size),
    cancelled once the first strip is rated: nothing more is rated (on two threads, the strip
    queued behind it is dropped), nothing is left behind."""
    from qgis.core import QgsProcessingException, QgsProcessingFeedback

    monkeypatch.setenv(rating.THREADS_VARIABLE, threads)
    height, width = 2400, 2000
    strips = list(rate_cells._strips(height, width, rate_cells._tile_size(width, height)))
    rows_per_strip = strips[0][1]
    assert len(strips) >= 3 and rows_per_strip * width <= rate_cells.STRIP_CELLS
    z = terrain(height, width, seed=2)
    dem = write_dem(tmp_path / "dem.tif", z, (500000, 10, 0, 4000000, 0, -10), 32632)
    feedback = QgsProcessingFeedback()
    cancel_at(feedback, 50 * rows_per_strip / height)  # the first strip is done
    (tmp_path / "out").mkdir()
    with pytest.raises(QgsProcessingException, match="Cancelled"):
        run_alg(dem, tmp_path / "out" / "r.tif", feedback=feedback)
    # (and the next, taken before this one's end: dropped, never handed on)
    assert core_calls == [(rows_per_strip, width)] * (1 + strips_ahead(int(threads)))
    assert core_calls.rated == []
    assert os.listdir(tmp_path / "out") == []


def test_cancel_in_the_column_pass_leaves_no_file(run_alg, write_dem, tmp_path, monkeypatch,
                                                  core_calls):
    """Cancelled after the first strip of columns, with every row already in the temporary
    file: no output, no temporary file, no more rating."""
    from qgis.core import QgsProcessingException, QgsProcessingFeedback

    monkeypatch.setattr(rate_cells, "STRIP_CELLS", 16 * 100)  # 16 rows or columns a strip
    monkeypatch.setenv(rating.THREADS_VARIABLE, "2")

    monkeypatch.setattr(rate_cells, "MIN_STRIP_PROFILES", 1)
    z = terrain(100, 80, seed=8)
    dem = write_dem(tmp_path / "dem.tif", z, (0, 30, 0, 0, 0, -30), 32611)
    feedback = QgsProcessingFeedback()
    cancel_at(feedback, 50 + 50 * 16 / 80)
    (tmp_path / "out").mkdir()
    with pytest.raises(QgsProcessingException, match="Cancelled"):
        run_alg(dem, tmp_path / "out" / "r.tif", feedback=feedback)
    # (and the next strip, taken before this one's end)
    assert core_calls == [(16, 80)] * 6 + [(4, 80)] + [(16, 100)] * (1 + strips_ahead(2))
    assert core_calls.rated == [(16, 80)] * 6 + [(4, 80)]
    assert os.listdir(tmp_path / "out") == []


def test_cancel_while_a_strip_is_written_stops_soon_after(run_alg, write_dem, tmp_path,
                                                         monkeypatch, core_calls):
    """Cancel is checked between strips too, not only by the rating core.  A strip is written
    (in the writer thread) while the next is rated, and the strip after that is taken before
    the next one's end, so a cancel during the first strip's write stops the run within the
    next three strips (of eight), with nothing left behind."""
    from qgis.core import QgsProcessingException, QgsProcessingFeedback

    monkeypatch.setattr(rate_cells, "STRIP_CELLS", 16 * 40)

    monkeypatch.setattr(rate_cells, "MIN_STRIP_PROFILES", 1)
    feedback = QgsProcessingFeedback()
    real_write = gdal.Band.WriteArray
    # The DEM first: writing it must not already cancel (QGIS 3.40 keeps that cancel).
    dem = write_dem(tmp_path / "dem.tif", terrain(64, 40, seed=3), (0, 30, 0, 0, 0, -30), 32611)

    def write_then_cancel(band, *args, **kwargs):
        feedback.cancel()
        return real_write(band, *args, **kwargs)

    monkeypatch.setattr(gdal.Band, "WriteArray", write_then_cancel)
    (tmp_path / "out").mkdir()
    with pytest.raises(QgsProcessingException, match="Cancelled"):
        run_alg(dem, tmp_path / "out" / "r.tif", feedback=feedback)
    assert 1 <= len(core_calls) <= 4 and set(core_calls) == {(16, 40)}
    assert os.listdir(tmp_path / "out") == []


def test_progress_moves_smoothly(run_alg, write_dem, tmp_path, monkeypatch):
    """Rows fill 0-50 %, columns 50-100 %, never backwards, in steps of at most one strip."""
    from qgis.core import QgsProcessingFeedback

    monkeypatch.setattr(rate_cells, "STRIP_CELLS", 16 * 60)

    monkeypatch.setattr(rate_cells, "MIN_STRIP_PROFILES", 1)
    dem = write_dem(tmp_path / "dem.tif", terrain(60, 64, seed=9), (0, 30, 0, 0, 0, -30), 32611)
    feedback = QgsProcessingFeedback()
    seen = []
    feedback.progressChanged.connect(seen.append)
    run_alg(dem, tmp_path / "r.tif", feedback=feedback)
    assert seen[-1] == 100
    assert all(b >= a for a, b in zip(seen, seen[1:]))
    assert max(b - a for a, b in zip([0] + seen, seen)) <= 50 * 16 / 60 + 1e-9
    assert any(49 < p <= 50 for p in seen) and len(set(seen)) >= 8


# ------------------------------------------------------------------------------ qgis_process


def run_qgis_process(qgis_process, dem, out, metric, z_factor, band=1):
    done, answer = qgis_process.run_json(ALG, INPUT=dem, BAND=band, METRIC=metric,
                                         Z_FACTOR=z_factor, OUTPUT=out)
    assert done.returncode == 0, f"qgis_process failed:\n{done.stdout}\n{done.stderr}"
    assert answer is not None, f"no JSON from qgis_process:\n{done.stdout}"
    assert answer["results"]["OUTPUT"] == str(out)
    return answer


def test_qgis_process_on_a_synthetic_dem(qgis_process, write_dem, tmp_path):
    z = terrain(21, 25, seed=7)
    z[4:6, 4:9] = -32768
    dem = write_dem(tmp_path / "dem.tif", z, (300000, 30, 0, 4000000, 0, -30), 32610, -32768)
    out = tmp_path / "out.tif"
    run_qgis_process(qgis_process, dem, out, 2, 1)
    check_output(out, dem, 2, 1.0, 30.0, 30.0)


def test_qgis_process_bad_input_fails_without_file(qgis_process, write_dem, tmp_path):
    dem = write_dem(tmp_path / "dem.tif", np.full((4, 4), -1, np.int16), (0, 30, 0, 0, 0, -30),
                    32611, -1)
    done, _ = qgis_process.run_json(ALG, INPUT=dem, BAND=1, METRIC=0, Z_FACTOR=1,
                                    OUTPUT=tmp_path / "out.tif")
    assert done.returncode != 0
    assert "no valid elevations" in done.stdout + done.stderr
    assert not (tmp_path / "out.tif").exists()


# ------------------------------------------------------------------------------ real DEMs


def test_real_projected_dem(shared_data, run_alg, tmp_path):
    """Big Tujunga, SRTM 1" resampled to 30 m UTM 11N."""
    dem = shared_data / "real" / "bigtujunga_crop600.tif"
    _, _, gt, _ = read_dem(dem)
    out = tmp_path / "bigtujunga_ratings.tif"
    run_alg(dem, out, metric=0)
    check_output(out, dem, 0, 1.0, abs(gt[1]), abs(gt[5]))


def test_real_geographic_dem(shared_data, run_alg, tmp_path):
    """A 240 x 160 window of the SRTM3 tile N44W072 (3", WGS 84), spacing per row."""
    crop = tmp_path / "n44w072_crop.tif"
    subprocess.run(["gdal_translate", "-q", "-srcwin", "500", "300", "240", "160",
                    str(shared_data / "real" / "N44W072.hgt"), str(crop)], check=True)
    _, _, gt, _ = read_dem(crop)
    rows, col = expected_geographic_spacing(gt, 160)
    out = tmp_path / "ratings.tif"
    run_alg(crop, out, metric=0)
    check_output(out, crop, 0, 1.0, rows, col)


def test_real_dem_in_feet_through_qgis_process(shared_data, qgis_process, tmp_path):
    """USGS 7.5' DEM (NAD27 UTM 10N, 30 m cells), elevations in feet, nodata collar."""
    dem = shared_data / "real" / "sanfranciscos.dem"
    z, valid, gt, _ = read_dem(dem)
    assert (~valid).any() and valid.any()  # the collar is there
    out = tmp_path / "sf_ratings.tif"
    answer = run_qgis_process(qgis_process, dem, out, 0, 0.3048)
    row, col = check_output(out, dem, 0, 0.3048, abs(gt[1]), abs(gt[5]))
    assert np.isnan(row[0, 0]) and not valid[0, 0]
    assert answer["algorithm_details"]["id"] == ALG


def test_real_geographic_dem_through_qgis_process(shared_data, qgis_process, tmp_path):
    crop = tmp_path / "crop.tif"
    subprocess.run(["gdal_translate", "-q", "-srcwin", "0", "0", "150", "120",
                    str(shared_data / "real" / "N44W072.hgt"), str(crop)], check=True)
    _, _, gt, _ = read_dem(crop)
    rows, col = expected_geographic_spacing(gt, 120)
    out = tmp_path / "r.tif"
    # Douglas-Peucker here: its ordering is exact on cell indices.  The perpendicular-distance
    # ordering depends on the spacing in floating point (near-ties on integer DEMs flip when the
    # spacing moves by one ulp), so it is compared only where the spacing is exact (above).
    run_qgis_process(qgis_process, crop, out, 2, 1)
    check_output(out, crop, 2, 1.0, rows, col)


def test_temporary_output(run_alg, write_dem, tmp_path):
    """OUTPUT=TEMPORARY_OUTPUT, as the toolbox's default, gives a GeoTIFF in Processing's
    temporary folder."""
    dem = write_dem(tmp_path / "dem.tif", terrain(7, 8), (0, 30, 0, 0, 0, -30), 32611)
    result = run_alg(dem, "TEMPORARY_OUTPUT")
    assert result["OUTPUT"].endswith(".tif") and os.path.isfile(result["OUTPUT"])
    check_output(result["OUTPUT"], dem, 0, 1.0, 30.0, 30.0)


# ------------------------------------------------------------------------------ threads, encoding


class _Log:
    """A QgsProcessingFeedback keeping the log lines (made on first use: QGIS must be up)."""

    def __new__(cls):
        from qgis.core import QgsProcessingFeedback

        class Feedback(QgsProcessingFeedback):
            def __init__(self):
                super().__init__()
                self.lines = []

            def pushInfo(self, info):  # noqa: N802 (QGIS's name)
                self.lines.append(info)
                super().pushInfo(info)

        return Feedback()


@pytest.fixture()
def started_threads(monkeypatch):
    """The names of the threads started during the test, in order."""
    started = []
    real_start = threading.Thread.start

    def recording_start(thread):
        started.append(thread.name)
        return real_start(thread)

    monkeypatch.setattr(threading.Thread, "start", recording_start)
    return started


def thread_line(feedback):
    return [line for line in feedback.lines if line.startswith("Rating on")]


@pytest.mark.parametrize("kernel", ["numpy", "numba"])
def test_threads_setting_and_identical_ratings(run_alg, write_dem, tmp_path, monkeypatch,
                                               started_threads, kernel):
    """TERRAIN_SKETCH_THREADS caps the threads (the log says how many ran): on one thread
    the ratings are also written on that thread, no writer thread is started; one thread and
    every core write the same ratings bit for bit."""
    if kernel == "numba":
        pytest.importorskip("numba")
    monkeypatch.setenv(rating.KERNEL_VARIABLE, kernel)
    monkeypatch.setenv(forking.VARIABLE, "0")  # the NumPy kernel's threads (forks: below)
    monkeypatch.setattr(rating, "MIN_PROFILES_PER_THREAD", 8)  # split even this small DEM
    z = terrain(90, 70, seed=21)
    z[10:14, 20] = -9999
    dem = write_dem(tmp_path / "dem.tif", z, (0, 30, 0, 0, 0, -30), 32611, -9999)
    written = {}
    for threads in ("1", "2"):
        monkeypatch.setenv(rating.THREADS_VARIABLE, threads)
        feedback = _Log()
        started_threads.clear()
        run_alg(dem, tmp_path / f"r{threads}.tif", feedback=feedback)
        running = min(int(threads), rating.available_cores())
        assert thread_line(feedback) == [
            f"Rating on {running} thread(s) of {rating.available_cores()} core(s) "
            f"({rating.THREADS_VARIABLE}={threads} asks for {threads})."]
        (timing,) = [line for line in feedback.lines if line.startswith("Read the DEM")]
        if running == 1:
            assert started_threads == [] and "on the same thread" in timing
        else:
            assert "terrain-sketch-writer" in started_threads and "a thread of its own" in timing
        written[threads] = read_ratings(tmp_path / f"r{threads}.tif")[:2]
    for a, b in zip(written["1"], written["2"]):
        np.testing.assert_array_equal(a.view(np.int64), b.view(np.int64))
    check_output(tmp_path / "r2.tif", dem, 0, 1.0, 30.0, 30.0)


@pytest.mark.parametrize("kernel", ["numpy", "numba"])
def test_strips_share_their_rating_threads(run_alg, write_dem, tmp_path, monkeypatch,
                                           started_threads, kernel):
    """A DEM rated in strips starts its rating threads once for all the strips, not once a
    strip, and writes the ratings of one thread bit for bit."""
    if kernel == "numba":
        pytest.importorskip("numba")
    if rating.available_cores() < 2:
        pytest.skip("one core: the rating runs on the algorithm's own thread")
    monkeypatch.setenv(rating.KERNEL_VARIABLE, kernel)
    monkeypatch.setattr(rate_cells, "STRIP_CELLS", 24 * 60)  # 24 rows or columns a strip
    monkeypatch.setattr(rate_cells, "MIN_STRIP_PROFILES", 1)
    monkeypatch.setenv(forking.VARIABLE, "0")  # the NumPy kernel's threads (forks: below)
    monkeypatch.setattr(rating, "MIN_PROFILES_PER_THREAD", 8)  # split even these strips
    monkeypatch.setattr(rating, "PIECE_CELLS", 8 * 60)
    z = terrain(96, 60, seed=8)
    dem = write_dem(tmp_path / "dem.tif", z, (0, 30, 0, 0, 0, -30), 32611)
    written = {}
    for threads in ("1", "2"):
        monkeypatch.setenv(rating.THREADS_VARIABLE, threads)
        started_threads.clear()
        run_alg(dem, tmp_path / f"r{threads}.tif")
        rating_threads = [name for name in started_threads
                          if name.startswith(rating.THREAD_NAME)]
        # One pool's threads, each started once (a second starts only when the first is busy;
        # a pool a strip would start a "_0" for each strip).
        if threads == "1":
            assert rating_threads == []
        else:
            assert rating_threads and len(set(rating_threads)) == len(rating_threads)
            assert set(rating_threads) <= {f"{rating.THREAD_NAME}_0", f"{rating.THREAD_NAME}_1"}
        written[threads] = read_ratings(tmp_path / f"r{threads}.tif")[:2]
    for a, b in zip(written["1"], written["2"]):
        np.testing.assert_array_equal(a.view(np.int64), b.view(np.int64))


def test_numpy_shares_run_in_forked_processes(run_alg, write_dem, tmp_path, monkeypatch,
                                              forked_children):
    """With the NumPy kernel on two threads, each share but the first is rated in a forked
    process (the log says so, and how to keep threads), the ratings those of one thread bit for
    bit; TERRAIN_SKETCH_FORK=0 forks nothing and says nothing of it."""
    if not forking.available() or rating.available_cores() < 2:
        pytest.skip("forked shares need Linux and two cores")
    monkeypatch.setenv(rating.KERNEL_VARIABLE, "numpy")
    monkeypatch.setattr(rating, "MIN_CELLS_PER_PROCESS", 1000)  # split even this small DEM
    monkeypatch.setattr(rating, "MIN_PROFILES_PER_PROCESS", 8)
    z = terrain(90, 70, seed=22)
    z[30:33, 40] = -9999
    dem = write_dem(tmp_path / "dem.tif", z, (0, 30, 0, 0, 0, -30), 32611, -9999)
    written, said = {}, {}
    for threads, fork in (("1", "1"), ("2", "1"), ("2", "0")):
        monkeypatch.setenv(rating.THREADS_VARIABLE, threads)
        monkeypatch.setenv(forking.VARIABLE, fork)
        feedback = _Log()
        forked_children.clear()
        run_alg(dem, tmp_path / f"r{threads}{fork}.tif", feedback=feedback)
        said[threads + fork] = [line for line in feedback.lines if "forked" in line]
        assert len(forked_children) == (threads == "2" and fork == "1")
        written[threads + fork] = read_ratings(tmp_path / f"r{threads}{fork}.tif")[:2]
    assert said["11"] == said["20"] == [] and forked_children.failed == 0  # none rated twice
    assert said["21"] == [
        "The NumPy kernel rates each chunk of profiles of 2000 cells or more in up to 2 "
        "processes at once, this one and forked copies of it: threads would share Python's "
        "lock (TERRAIN_SKETCH_FORK=0 keeps them)."]
    for key in ("21", "20"):
        for a, b in zip(written["11"], written[key]):
            np.testing.assert_array_equal(a.view(np.int64), b.view(np.int64))


def test_threads_from_qgis_settings(run_alg, write_dem, tmp_path, monkeypatch):
    """Without TERRAIN_SKETCH_THREADS: QGIS Processing's Max Threads, else QGIS's own thread
    limit, else every core; a bad TERRAIN_SKETCH_THREADS is refused by name."""
    from qgis.core import QgsApplication, QgsProcessingException, QgsSettings

    from terrain_sketch.algorithms import rating_input

    monkeypatch.delenv(rating.THREADS_VARIABLE, raising=False)
    dem = write_dem(tmp_path / "dem.tif", terrain(8, 9), (0, 30, 0, 0, 0, -30), 32611)
    settings = QgsSettings()
    saved = settings.value(rating_input.PROCESSING_MAX_THREADS, None)
    try:
        settings.setValue(rating_input.PROCESSING_MAX_THREADS, 1)
        feedback = _Log()
        run_alg(dem, tmp_path / "a.tif", feedback=feedback)
        assert "(QGIS Processing setting Max Threads asks for 1)" in thread_line(feedback)[0]
        settings.remove(rating_input.PROCESSING_MAX_THREADS)
        monkeypatch.setattr(QgsApplication, "maxThreads", staticmethod(lambda: -1))
        feedback = _Log()
        run_alg(dem, tmp_path / "b.tif", feedback=feedback)
        cores = rating.available_cores()
        assert thread_line(feedback)[0].endswith(f"(every core asks for {cores}).")
    finally:
        if saved is None:
            settings.remove(rating_input.PROCESSING_MAX_THREADS)
        else:
            settings.setValue(rating_input.PROCESSING_MAX_THREADS, saved)
    monkeypatch.setenv(rating.THREADS_VARIABLE, "lots")
    with pytest.raises(QgsProcessingException, match="TERRAIN_SKETCH_THREADS must be a whole"):
        run_alg(dem, tmp_path / "c.tif")
    assert not (tmp_path / "c.tif").exists()


def test_ratings_are_written_with_zstd(run_alg, write_dem, tmp_path):
    """The encoding chosen by measurement (docs/encoding.md): ZSTD, no predictor, tiled, one
    band per tile; lossless (the values are checked against the core elsewhere)."""
    dem = write_dem(tmp_path / "dem.tif", terrain(20, 30), (0, 30, 0, 0, 0, -30), 32611)
    out = tmp_path / "r.tif"
    run_alg(dem, out)
    ds = gdal.Open(str(out))
    structure = ds.GetMetadata("IMAGE_STRUCTURE")
    assert structure.get("COMPRESSION") == "ZSTD"
    assert structure.get("INTERLEAVE") == "BAND"
    assert "PREDICTOR" not in structure or structure["PREDICTOR"] == "1"
    ds = None
    check_output(out, dem, 0, 1.0, 30.0, 30.0)


def test_strips_and_tiles_of_very_long_profiles():
    """A strip holds STRIP_CELLS' worth of profiles, but at least MIN_STRIP_PROFILES while
    that fits in MAX_STRIP_CELLS: tiles of 128 cells, not 16, on a national mosaic."""
    assert rate_cells._tile_size(1000, 1000) == 256
    assert rate_cells._tile_size(8000, 5000) == 128
    assert rate_cells._tile_size(16000, 16000) == 128
    assert rate_cells._tile_size(100_000, 100_000) == 128
    strips = list(rate_cells._strips(100_000, 100_000, 128))
    assert strips[0] == (0, 128) and strips[-1] == (99_968, 32) and len(strips) == 782
    assert 128 * 100_000 <= rate_cells.MAX_STRIP_CELLS
    # beyond MAX_STRIP_CELLS / 128 cells a profile, the strips hold what fits
    assert rate_cells._profiles_per_strip(1_000_000) == 16
    assert list(rate_cells._strips(3, 10, 256)) == [(0, 3)]  # the whole grid in one strip


@pytest.mark.parametrize("threads", ["1", "2"])
def test_strips_read_ahead_keep_the_layers_nodata_settings(write_dem, tmp_path, monkeypatch,
                                                           terrain_sketch_provider,
                                                           started_threads, threads):
    """With more than one thread the strips are read ahead, in a thread of its own with a
    clone of the layer's provider: the layer's own nodata settings (a user nodata range, the
    source nodata value switched off) still apply, as on one thread."""
    import processing
    from qgis.core import QgsRasterLayer, QgsRasterRange

    monkeypatch.setattr(rate_cells, "STRIP_CELLS", 12 * 30)  # 12 rows or columns a strip
    monkeypatch.setattr(rate_cells, "MIN_STRIP_PROFILES", 1)
    monkeypatch.setenv(rating.THREADS_VARIABLE, threads)
    z = terrain(40, 30, seed=5)
    z[0, 0] = -9999
    dem = write_dem(tmp_path / "dem.tif", z, (0, 30, 0, 0, 0, -30), 32611, -9999)
    layer = QgsRasterLayer(dem, "dem")
    layer.dataProvider().setUseSourceNoDataValue(1, False)  # -9999 is an elevation here
    low = int(np.percentile(z[z > 0], 10))
    layer.dataProvider().setUserNoDataValue(1, [QgsRasterRange(0, low)])
    out = tmp_path / f"r{threads}.tif"
    processing.run(ALG, {"INPUT": layer, "BAND": 1, "METRIC": 0, "Z_FACTOR": 1.0,
                         "OUTPUT": str(out)})
    assert ("terrain-sketch-reader" in started_threads) == (rating.threads_that_run(2) > 1
                                                    and threads == "2")
    row, col = read_ratings(out)[:2]
    nodata = (z >= 0) & (z <= low)
    assert np.isnan(row[nodata]).all() and np.isnan(col[nodata]).all()
    assert not np.isnan(row[~nodata]).any() and not np.isnan(col[~nodata]).any()
    valid = ~nodata
    want = rating.rate_dem(z.astype(float), valid, row_spacing=30.0, col_spacing=30.0)
    np.testing.assert_array_equal(row.view(np.int64), want[0].view(np.int64))
    np.testing.assert_array_equal(col.view(np.int64), want[1].view(np.int64))


@pytest.mark.parametrize("threads", ["1", "2"])
def test_other_formats_get_parts_of_their_own_blocks(run_alg, write_dem, tmp_path, monkeypatch,
                                                     threads):
    """A DEM of one strip is rated and written in parts of whole blocks of the output: an
    Erdas Imagine file's 64 x 64 blocks, as a GeoTIFF's tiles; the ratings are the core's."""
    monkeypatch.setenv(rating.THREADS_VARIABLE, threads)
    assert rate_cells._part_profiles((64, 64)) == (256, 256)
    assert rate_cells._part_profiles((300, 1)) == (256, 300)  # scanlines: all columns at once
    z = terrain(300, 200, seed=13)
    dem = write_dem(tmp_path / "dem.tif", z, (0, 30, 0, 0, 0, -30), 32611)
    out = tmp_path / "r.img"
    run_alg(dem, out)
    ds = gdal.Open(str(out))
    assert ds.GetDriver().ShortName == "HFA" and ds.GetRasterBand(1).GetBlockSize() == [64, 64]
    row, col = (ds.GetRasterBand(i).ReadAsArray() for i in (1, 2))
    ds = None
    want = rating.rate_dem(z.astype(float), row_spacing=30.0, col_spacing=30.0)
    np.testing.assert_array_equal(row.view(np.int64), want[0].view(np.int64))
    np.testing.assert_array_equal(col.view(np.int64), want[1].view(np.int64))
