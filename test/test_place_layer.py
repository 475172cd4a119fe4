"""terrainsketch:placelayer and terrainsketch:summits end to end (processing.run, and once
through qgis_process): every view, an azimuth, a geographic DEM (layout in UTM), nodata, layers
in other CRSs, points, lines, polygons, multi-geometries, z; bad input refused by name; labels
of hidden summits absent from the rendered picture.

Positions and visibility are checked against test_placement_core's Truth: the view rule or
the rotated grid, a plain bilinear interpolation and a brute-force outline of the nearer
profiles, all written in the test.
"""
import json
import math

import numpy as np
import pytest
from osgeo import gdal, ogr

import toolkit_helpers as th
from test_placement_core import ANY, EAST, NORTH, SOUTH, WEST, Truth, with_cells

GT = (500000.0, 30.0, 0.0, 4200000.0, 0.0, -30.0)


def terrain(rows, cols, seed=1):
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:rows, 0:cols]
    z = (300 + 80 * np.sin(x / 5.0) * np.cos(y / 6.0) + 40 * np.sin((x + y) / 7.0)
         + rng.normal(0, 4, (rows, cols)))
    return np.round(z).astype(np.int16)


@pytest.fixture()
def run(terrain_sketch_provider):
    import processing

    def go(name, params, feedback=None):
        return processing.run("terrainsketch:" + name, params, feedback=feedback)

    return go


class Log:
    def __init__(self):
        from qgis.core import QgsProcessingFeedback

        log = self
        self.info, self.warnings = [], []

        class Feedback(QgsProcessingFeedback):
            def pushInfo(self, text):  # noqa: N802
                log.info.append(text)

            def pushWarning(self, text):  # noqa: N802
                log.warnings.append(text)

        self.feedback = Feedback()

    def text(self):
        return "\n".join(self.info + self.warnings)


def place_params(sketch, layer, out, **extra):
    params = {"SKETCH": sketch if hasattr(sketch, "source") else str(sketch), "INPUT": layer,
              "DEM": None, "ELEVATION": 0,
              "HEIGHT_OFFSET": 0.0, "HIDDEN": 1, "LABEL_FIELD": None, "OUTPUT": str(out)}
    params.update(extra)
    return params


def memory_layer(kind, crs, features, fields=(("name", "string"), ("n", "integer"))):
    """A memory layer of WKT geometries with attributes: features = [(wkt, name, n)]."""
    from qgis.core import QgsFeature, QgsGeometry, QgsVectorLayer

    uri = "{0}?crs={1}&{2}".format(kind, crs, "&".join(
        "field={0}:{1}".format(name, kind_) for name, kind_ in fields))
    layer = QgsVectorLayer(uri, "input", "memory")
    assert layer.isValid(), uri
    out = []
    for wkt, *attributes in features:
        f = QgsFeature(layer.fields())
        f.setGeometry(QgsGeometry.fromWkt(wkt))
        f.setAttributes(list(attributes))
        out.append(f)
    assert layer.dataProvider().addFeatures(out)
    return layer


def read(path):
    """[(attributes, geometry)] of the first layer, via OGR."""
    ds = ogr.Open(str(path))
    layer = ds.GetLayer(0)
    return [(f.items(), f.GetGeometryRef().Clone()) for f in layer]


def line_parts(geometry):
    if geometry.GetGeometryCount() == 0:
        return [np.array(geometry.GetPoints())[:, :2]]
    return [np.array(geometry.GetGeometryRef(i).GetPoints())[:, :2]
            for i in range(geometry.GetGeometryCount())]


def sketch_of(run, dem, out, view, az=None, **extra):
    params = th.sketch_params(dem, "TEMPORARY_OUTPUT", out, VIEW=view if az is None else 4,
                              **extra)
    if az is not None:
        params["AZIMUTH"] = az
    run("sketch", params)
    return out


VIEWS = [(SOUTH, None), (WEST, None), (NORTH, None), (EAST, None), (ANY, 225.0)]
IDS = ["south", "west", "north", "east", "az225"]


@pytest.fixture()
def dem(write_dem, tmp_path):
    z = terrain(36, 44, seed=4)
    z = z.astype(np.float32)
    z[6:9, 12:16] = -9999  # a nodata hole
    return write_dem(tmp_path / "dem.tif", z, GT, 32610, nodata=-9999), z


def truth_for(z, view, az, record):
    valid = z != -9999
    truth = Truth(z.astype(float), valid, GT, 30.0, 30.0, view, az,
                  origin=tuple(record["origin"]))
    return with_cells(truth, 30.0, 30.0)


@pytest.mark.parametrize("view, az", VIEWS, ids=IDS)
def test_points_each_view_against_the_truth(run, dem, tmp_path, view, az):
    from terrain_sketch.algorithms import view_record_store
    from qgis.core import QgsVectorLayer

    path, z = dem
    layout = sketch_of(run, path, tmp_path / "layout.gpkg", view, az)
    record = view_record_store.read(QgsVectorLayer(str(layout), "l", "ogr"))
    truth = truth_for(z, view, az, record)
    rng = np.random.default_rng(view)
    col = rng.uniform(-2, 46, 300)
    row = rng.uniform(-2, 38, 300)
    x, y = GT[0] + col * 30, GT[3] - row * 30
    layer = memory_layer("Point", "EPSG:32610", [
        ("POINT ({0:.17g} {1:.17g})".format(a, b), "p{0}".format(i), i)
        for i, (a, b) in enumerate(zip(x, y))])
    log = Log()
    run("placelayer", place_params(layout, layer, tmp_path / "placed.gpkg"), log.feedback)
    placed = {attrs["n"]: (attrs, geometry) for attrs, geometry in read(tmp_path / "placed.gpkg")}
    dropped = 0
    for i in range(x.size):
        u, v = truth.frame_of_map(x[i], y[i])
        height = truth.elevation(*truth.dem_pos(u, v))
        if height is None:
            assert i not in placed
            dropped += 1
            continue
        attrs, geometry = placed[i]
        assert attrs["name"] == "p{0}".format(i)
        X, Y = truth.drawn(u, v, height)
        assert geometry.GetX() == pytest.approx(X, abs=1e-6)
        assert geometry.GetY() == pytest.approx(Y, abs=1e-6)
        margin = truth.outline(u, v) - Y
        if abs(margin - 1e-9 * truth.height) > 1e-6:
            assert bool(attrs["visible"]) == (margin <= 1e-9 * truth.height), (i, margin)
    assert dropped > 10
    assert "Features dropped: {0},".format(dropped) in log.text()


@pytest.mark.parametrize("view, az", [(SOUTH, None), (EAST, None), (ANY, 225.0)],
                         ids=["south", "east", "az225"])
def test_lines_and_polygons_with_hidden_parts(run, dem, tmp_path, view, az):
    """Every sample of the truth's draped line lies on a visible feature where the truth's
    outline does not hide it, on a hidden one where it does; polygons as their boundaries."""
    from terrain_sketch.algorithms import view_record_store
    from qgis.core import QgsVectorLayer

    from test_placement_core import distance_to_pieces, pieces

    path, z = dem
    layout = sketch_of(run, path, tmp_path / "layout.gpkg", view, az)
    record = view_record_store.read(QgsVectorLayer(str(layout), "l", "ogr"))
    truth = truth_for(z, view, az, record)
    rng = np.random.default_rng(7)
    pts = [(GT[0] + c * 30, GT[3] - r * 30)
           for c, r in zip(rng.uniform(-3, 47, 12), rng.uniform(-3, 39, 12))]
    line_a = "LINESTRING ({0})".format(", ".join("{0:.17g} {1:.17g}".format(*p) for p in pts[:6]))
    multi = "MULTILINESTRING (({0}), ({1}))".format(
        ", ".join("{0:.17g} {1:.17g}".format(*p) for p in pts[6:9]),
        ", ".join("{0:.17g} {1:.17g}".format(*p) for p in pts[9:]))
    square = [(GT[0] + 5 * 30, GT[3] - 5 * 30), (GT[0] + 40 * 30, GT[3] - 5 * 30),
              (GT[0] + 40 * 30, GT[3] - 30 * 30), (GT[0] + 5 * 30, GT[3] - 30 * 30)]
    ring = ", ".join("{0:.17g} {1:.17g}".format(*p) for p in square + square[:1])
    lines = memory_layer("MultiLineString", "EPSG:32610",
                         [(line_a, "a", 1), (multi, "b", 2)])
    polygons = memory_layer("Polygon", "EPSG:32610", [("POLYGON (({0}))".format(ring), "c", 3)])
    inputs = {1: [[np.array(p) for p in pts[:6]]], 2: [pts[6:9], pts[9:]], 3: [square + square[:1]]}
    for name, layer in (("lines", lines), ("polygons", polygons)):
        run("placelayer", place_params(layout, layer, tmp_path / f"{name}.gpkg"))
        features = read(tmp_path / f"{name}.gpkg")
        assert {attrs["name"] for attrs, _ in features} == (
            {"a", "b"} if name == "lines" else {"c"})
        for n in {attrs["n"] for attrs, _ in features}:
            visible = [p for attrs, g in features if attrs["n"] == n and attrs["visible"]
                       for p in line_parts(g)]
            hidden = [p for attrs, g in features if attrs["n"] == n and not attrs["visible"]
                      for p in line_parts(g)]
            samples, flags = [], []
            for part in inputs[n]:
                part = np.asarray(part)
                for (ua, va, Xa, Ya), (ub, vb, Xb, Yb) in truth.drape(part[:, 0], part[:, 1]):
                    for f in np.linspace(0.05, 0.95, 9):
                        u, v = ua + f * (ub - ua), va + f * (vb - va)
                        Y = Ya + f * (Yb - Ya)
                        margin = truth.outline(u, v) - Y
                        if abs(margin) < 1e-6 * truth.height:
                            continue
                        samples.append((Xa + f * (Xb - Xa), Y))
                        flags.append(margin <= 0)
            samples, flags = np.array(samples), np.array(flags)
            assert flags.any() and (~flags).any()
            assert np.all(distance_to_pieces(pieces(visible), samples[flags], True) < 1e-6)
            assert np.all(distance_to_pieces(pieces(hidden), samples[~flags], True) < 1e-6)


def test_hidden_parts_dropped(run, dem, tmp_path):
    path, _ = dem
    layout = sketch_of(run, path, tmp_path / "layout.gpkg", SOUTH)
    line = "LINESTRING ({0} {1}, {2} {3})".format(GT[0] + 15, GT[3] - 500, GT[0] + 1300,
                                                 GT[3] - 520)
    layer = memory_layer("LineString", "EPSG:32610", [(line, "a", 1)])
    run("placelayer", place_params(layout, layer, tmp_path / "both.gpkg", HIDDEN=1))
    run("placelayer", place_params(layout, layer, tmp_path / "visible.gpkg", HIDDEN=0))
    both = read(tmp_path / "both.gpkg")
    visible = read(tmp_path / "visible.gpkg")
    assert sorted(bool(a["visible"]) for a, _ in both) == [False, True]
    assert [bool(a["visible"]) for a, _ in visible] == [True]
    kept = [g for a, g in both if a["visible"]][0]
    assert visible[0][1].Equals(kept)


def test_a_geographic_dem_and_layers_in_other_crss(run, shared_data, tmp_path):
    """An SRTM crop in degrees: the layout is in its UTM zone; the same summits given in
    EPSG:4326 and in EPSG:3857 land on the same layout positions, as the truth computes them
    from the DEM's own cells."""
    from qgis.core import QgsVectorLayer

    from terrain_sketch.algorithms import view_record_store
    from terrain_sketch.core import spacing

    dem = th.crop(shared_data / "real" / "N44W072.hgt", tmp_path / "geo.tif", 500, 400, 60, 50)
    layout = sketch_of(run, dem, tmp_path / "layout.gpkg", ANY, 225.0)
    layer = QgsVectorLayer(str(layout), "l", "ogr")
    record = view_record_store.read(layer)
    assert layer.crs().authid() == "EPSG:32619" == record["layout_crs_authid"]
    assert record["dem"]["crs_authid"] == "EPSG:4326"
    ds = gdal.Open(str(dem))
    z = ds.ReadAsArray().astype(float)
    gt = ds.GetGeoTransform()
    rs, cs = spacing.geographic_spacing(gt[3], gt[1], -gt[5], z.shape[0])
    assert record["cell_width"] == pytest.approx(float(rs[z.shape[0] // 2]), rel=1e-9)
    truth = with_cells(Truth(z, np.ones(z.shape, bool), gt, record["cell_width"],
                             record["cell_height"], ANY, 225.0,
                             origin=tuple(record["origin"])), record["cell_width"],
                       record["cell_height"])
    rng = np.random.default_rng(3)
    lon = gt[0] + rng.uniform(1, 59, 40) * gt[1]
    lat = gt[3] + rng.uniform(1, 49, 40) * gt[5]
    wgs = memory_layer("Point", "EPSG:4326", [
        ("POINT ({0:.17g} {1:.17g})".format(a, b), "s", i)
        for i, (a, b) in enumerate(zip(lon, lat))])
    run("placelayer", place_params(layout, wgs, tmp_path / "wgs.gpkg"))
    from qgis.core import (QgsCoordinateReferenceSystem, QgsCoordinateTransform, QgsPointXY,
                           QgsProject)

    to_merc = QgsCoordinateTransform(QgsCoordinateReferenceSystem("EPSG:4326"),
                                     QgsCoordinateReferenceSystem("EPSG:3857"),
                                     QgsProject.instance())
    merc = memory_layer("Point", "EPSG:3857", [
        ("POINT ({0:.17g} {1:.17g})".format(p.x(), p.y()), "s", i) for i, p in
        enumerate(to_merc.transform(QgsPointXY(a, b)) for a, b in zip(lon, lat))])
    run("placelayer", place_params(layout, merc, tmp_path / "merc.gpkg"))
    a = {attrs["n"]: (g.GetX(), g.GetY(), attrs["visible"]) for attrs, g in read(
        tmp_path / "wgs.gpkg")}
    b = {attrs["n"]: (g.GetX(), g.GetY(), attrs["visible"]) for attrs, g in read(
        tmp_path / "merc.gpkg")}
    assert sorted(a) == sorted(b) == list(range(40))
    for i in range(40):
        u, v = truth.frame_of_map(lon[i], lat[i])
        X, Y = truth.drawn(u, v, truth.elevation(*truth.dem_pos(u, v)))
        assert a[i][:2] == pytest.approx((X, Y), abs=1e-6)
        assert b[i][:2] == pytest.approx((X, Y), abs=1e-3)  # through Web Mercator and back
        assert a[i][2] == b[i][2]


def test_own_z_and_offset(run, dem, tmp_path):
    path, z = dem
    layout = sketch_of(run, path, tmp_path / "layout.gpkg", SOUTH)
    x, y = GT[0] + 20.5 * 30, GT[3] - 20.5 * 30  # the centre of cell (20, 20)
    layer = memory_layer("PointZ", "EPSG:32610", [
        ("POINT Z ({0:.17g} {1:.17g} {2:.17g})".format(x, y, float(z[20, 20]) + 50.0), "a", 1)])
    out = {}
    for mode, offset in ((0, 0.0), (1, 0.0), (2, 50.0)):
        run("placelayer", place_params(layout, layer, tmp_path / f"m{mode}.gpkg",
                                       ELEVATION=mode, HEIGHT_OFFSET=offset))
        (attrs, g), = read(tmp_path / f"m{mode}.gpkg")
        out[mode] = g.GetY()
    assert out[1] == pytest.approx(out[0] + 3.0 * 50.0)
    assert out[2] == pytest.approx(out[1])
    flat = memory_layer("Point", "EPSG:32610", [("POINT ({0:.17g} {1:.17g})".format(x, y), "a", 1)])
    from qgis.core import QgsProcessingException

    with pytest.raises(QgsProcessingException, match="ELEVATION 1.*needs a layer with z"):
        run("placelayer", place_params(layout, flat, tmp_path / "nz.gpkg", ELEVATION=1))


def test_a_shapefile_layout_and_fields_kept(run, dem, tmp_path):
    """The sidecar record of a shapefile layout is found; a GeoPackage's fid is kept as
    source_fid, other attributes as they are."""
    path, _ = dem
    layout = sketch_of(run, path, tmp_path / "layout.shp", WEST)
    source = tmp_path / "towns.gpkg"
    ds = ogr.GetDriverByName("GPKG").CreateDataSource(str(source))
    srs = ogr.osr.SpatialReference()
    srs.ImportFromEPSG(32610)
    lyr = ds.CreateLayer("towns", srs, ogr.wkbMultiPoint)
    lyr.CreateField(ogr.FieldDefn("name", ogr.OFTString))
    lyr.CreateField(ogr.FieldDefn("people", ogr.OFTInteger))
    for i, (c, r) in enumerate([(10.5, 20.5), (30.2, 5.3), (13.0, 7.0)]):
        f = ogr.Feature(lyr.GetLayerDefn())
        f.SetField("name", "town{0}".format(i))
        f.SetField("people", 100 * i)
        f.SetGeometry(ogr.CreateGeometryFromWkt("MULTIPOINT (({0} {1}), ({2} {3}))".format(
            GT[0] + c * 30, GT[3] - r * 30, GT[0] + (c + 1) * 30, GT[3] - (r + 1) * 30)))
        lyr.CreateFeature(f)
    ds = None
    log = Log()
    run("placelayer", place_params(layout, str(source), tmp_path / "placed.gpkg", HIDDEN=1),
        log.feedback)
    features = read(tmp_path / "placed.gpkg")
    placed_ds = ogr.Open(str(tmp_path / "placed.gpkg"))
    names = placed_ds.GetLayer(0).GetLayerDefn()
    fields = [names.GetFieldDefn(i).GetName() for i in range(names.GetFieldCount())]
    assert fields == ["source_fid", "name", "people", "visible"]
    assert {a["name"] for a, _ in features} <= {"town0", "town1", "town2"}
    assert all(g.GetGeometryName() == "MULTIPOINT" for _, g in features)
    # the third town's points lie in the nodata hole (cells 12..15 x 6..8): dropped
    assert "town2" not in {a["name"] for a, _ in features}
    assert "Features dropped: 1," in log.text()


# ------------------------------------------------------------------------------ bad input

def test_bad_input_is_refused_by_name(run, dem, write_dem, tmp_path):
    from qgis.core import QgsProcessingException, QgsVectorLayer

    path, z = dem
    layout = sketch_of(run, path, tmp_path / "layout.gpkg", SOUTH)
    good = memory_layer("Point", "EPSG:32610", [
        ("POINT ({0} {1})".format(GT[0] + 300, GT[3] - 300), "a", 1)])
    out = tmp_path / "out.gpkg"
    empty = memory_layer("Point", "EPSG:32610", [])
    with pytest.raises(QgsProcessingException, match="INPUT: the layer .* has no features"):
        run("placelayer", place_params(layout, empty, out))
    far = memory_layer("Point", "EPSG:32610", [("POINT (100000 1000000)", "a", 1)])
    with pytest.raises(QgsProcessingException, match="INPUT: .* lies entirely outside the DEM"):
        run("placelayer", place_params(layout, far, out))
    wrong_crs = memory_layer("Point", "EPSG:4326", [("POINT (2.35 48.85)", "paris", 1)])
    with pytest.raises(QgsProcessingException, match="INPUT: .* lies entirely outside the DEM"):
        run("placelayer", place_params(layout, wrong_crs, out))
    plain = tmp_path / "plain.gpkg"
    ds = ogr.GetDriverByName("GPKG").CreateDataSource(str(plain))
    lyr = ds.CreateLayer("plain", geom_type=ogr.wkbLineString)
    f = ogr.Feature(lyr.GetLayerDefn())
    f.SetGeometry(ogr.CreateGeometryFromWkt("LINESTRING (0 0, 1 1)"))
    lyr.CreateFeature(f)
    ds = None
    with pytest.raises(QgsProcessingException, match="SKETCH: 'plain' has no view record"):
        run("placelayer", place_params(plain, good, out))
    # a DEM of another grid, and one of the same grid with other elevations
    other = write_dem(tmp_path / "other.tif", z[:30], GT, 32610, nodata=-9999)
    with pytest.raises(QgsProcessingException,
                       match=r"DEM: .* does not match the view record .* 44 x 30 cells"):
        run("placelayer", place_params(layout, good, out, DEM=other))
    shifted = write_dem(tmp_path / "shifted.tif", z, (GT[0] + 30,) + GT[1:], 32610,
                        nodata=-9999)
    with pytest.raises(QgsProcessingException, match="DEM: .* lies elsewhere"):
        run("placelayer", place_params(layout, good, out, DEM=shifted))
    edited = z.copy()
    edited[20, 20] += 1
    edited = write_dem(tmp_path / "edited.tif", edited, GT, 32610, nodata=-9999)
    with pytest.raises(QgsProcessingException, match="DEM: the elevations of .* are not those"):
        run("placelayer", place_params(layout, good, out, DEM=edited))
    # the same DEM under another name is fine
    copy = write_dem(tmp_path / "copy.tif", z, GT, 32610, nodata=-9999)
    run("placelayer", place_params(layout, good, out, DEM=copy))
    assert len(read(out)) == 1
    # a panorama layout: refused until core.panorama can place
    panorama = QgsVectorLayer("LineString?crs=EPSG:32610", "panorama layout", "memory")
    record = json.loads(QgsVectorLayer(str(layout), "l", "ogr").customProperty(
        "TERRAIN_SKETCH_VIEW") or "null") or _record(layout)
    record = dict(record, kind="panorama", algorithm="terrainsketch:panorama",
                  observer={"x": GT[0] + 600, "y": GT[3] - 600, "layout_x": 0.0,
                            "layout_y": 0.0, "ground": 300.0, "eye": 301.7, "height": 1.7,
                            "snapped": False},
                  field_of_view=360.0, angular_step=0.05, rays=7200,
                  rings={"min_distance": 60.0, "max_distance": 1500.0, "cell": 30.0,
                         "count": 40}, refraction=0.13, earth_radius=6371000.0,
                  focal_length=34377.0)
    panorama.setCustomProperty("TERRAIN_SKETCH_VIEW", json.dumps(record))
    try:
        from terrain_sketch.core import panorama as core_panorama
        can_place = hasattr(core_panorama, "placement_frame")
    except ImportError:
        can_place = False
    if not can_place:
        with pytest.raises(QgsProcessingException, match="SKETCH: 'panorama layout' is a "
                                                         "panorama layout"):
            run("placelayer", place_params(panorama, good, out))
    else:  # this record was made up: its rays and rings do not come out of the DEM
        with pytest.raises(QgsProcessingException, match="SKETCH"):
            run("placelayer", place_params(panorama, good, out))
    # a moved DEM: named, with what to do
    layout_moved = tmp_path / "moved.gpkg"
    moved = write_dem(tmp_path / "moving.tif", z, GT, 32610, nodata=-9999)
    sketch_of(run, moved, layout_moved, SOUTH)
    (tmp_path / "moving.tif").rename(tmp_path / "moved_away.tif")
    with pytest.raises(QgsProcessingException, match="DEM: the DEM the layout records .* "
                                                     "cannot be opened.*Give it as DEM"):
        run("placelayer", place_params(layout_moved, good, out))
    run("placelayer", place_params(layout_moved, good, out, DEM=str(tmp_path / "moved_away.tif")))


def _record(path):
    from qgis.core import QgsVectorLayer

    from terrain_sketch.algorithms import view_record_store

    return view_record_store.read(QgsVectorLayer(str(path), "l", "ogr"))


def test_a_cancelled_placement_writes_nothing(run, dem, tmp_path):
    from qgis.core import QgsProcessingException, QgsProcessingFeedback

    path, _ = dem
    layout = sketch_of(run, path, tmp_path / "layout.gpkg", SOUTH)
    layer = memory_layer("Point", "EPSG:32610", [
        ("POINT ({0} {1})".format(GT[0] + 300, GT[3] - 300), "a", 1)])
    feedback = QgsProcessingFeedback()
    feedback.cancel()
    out = tmp_path / "fresh" / "placed.gpkg"
    with pytest.raises(QgsProcessingException, match="Cancelled"):
        run("placelayer", place_params(layout, layer, out), feedback)
    assert not out.parent.exists() or list(out.parent.iterdir()) == []


# ------------------------------------------------------------------------------ summits, labels

def test_summits_placed_and_labelled_hidden_ones_without_labels(run, dem, tmp_path):
    """Summits found on the DEM, placed from the south with HIDDEN kept: the style labels
    the visible ones only, and in the rendered picture the hidden ones have no label."""
    from qgis.core import (QgsMapRendererSequentialJob, QgsMapSettings, QgsVectorLayer)
    from qgis.PyQt.QtCore import QSize
    from qgis.PyQt.QtGui import QColor

    from terrain_sketch.core import summits as core_summits

    path, z = dem
    layout = sketch_of(run, path, tmp_path / "layout.gpkg", SOUTH)
    result = run("summits", {"INPUT": path, "BAND": 1, "Z_FACTOR": 1.0, "MIN_PROMINENCE": 0.0,
                             "OUTPUT": str(tmp_path / "summits.gpkg")})
    valid = z != -9999
    want = core_summits.summits(np.where(valid, z.astype(float), np.nan), valid)
    found = read(tmp_path / "summits.gpkg")
    assert result["N_SUMMITS"] == len(found) == want.rank.size > 5
    for (attrs, g), r, c, p in zip(sorted(found, key=lambda f: f[0]["rank"]), want.row,
                                   want.col, want.prominence):
        assert (g.GetX(), g.GetY()) == (GT[0] + (c + 0.5) * 30, GT[3] - (r + 0.5) * 30)
        assert attrs["prominence"] == p and attrs["elevation"] == z[r, c]
    run("placelayer", place_params(layout, str(tmp_path / "summits.gpkg"),
                                   tmp_path / "placed.gpkg", HIDDEN=1, LABEL_FIELD="rank"))
    layer = QgsVectorLayer(str(tmp_path / "placed.gpkg"), "placed", "ogr")
    assert layer.labelsEnabled()
    settings = layer.labeling().settings()
    assert settings.fieldName == "rank"
    placed = [(f["rank"], f["visible"], f.geometry().asPoint()) for f in layer.getFeatures()]
    assert {r for r, _, _ in placed} == set(want.rank.tolist())
    hidden = [p for _, v, p in placed if not v]
    shown = [p for _, v, p in placed if v]
    assert hidden and shown
    # Render the placed summits alone and look for label ink above each marker.
    extent = layer.extent()
    extent.grow(200.0)
    settings_map = QgsMapSettings()
    settings_map.setLayers([layer])
    settings_map.setDestinationCrs(layer.crs())
    settings_map.setBackgroundColor(QColor(255, 255, 255))
    settings_map.setOutputDpi(150)
    settings_map.setOutputSize(QSize(1600, round(1600 * extent.height() / extent.width())))
    settings_map.setExtent(extent)
    job = QgsMapRendererSequentialJob(settings_map)
    job.start()
    job.waitForFinished()
    image = job.renderedImage()
    m2p = settings_map.mapToPixel()

    def ink_above(point):
        pixel = m2p.transform(point)
        x0, y0 = int(pixel.x()), int(pixel.y())
        dark = 0
        for dy in range(-22, -7):  # the label's band, above the marker
            for dx in range(-6, 7):
                x, y = x0 + dx, y0 + dy
                if 0 <= x < image.width() and 0 <= y < image.height():
                    dark += QColor(image.pixel(x, y)).lightness() < 128
        return dark

    assert all(ink_above(p) > 0 for p in shown)
    lonely = [p for p in hidden if all(abs(p.x() - q.x()) + abs(p.y() - q.y()) > 400
                                       for q in shown)]
    assert lonely, "a hidden summit away from the visible ones"
    assert all(ink_above(p) == 0 for p in lonely)


def test_exportlayout_draws_placed_layers_above(run, dem, tmp_path):
    from qgis.PyQt.QtGui import QImage

    path, _ = dem
    layout = tmp_path / "layout.gpkg"
    run("sketch", th.sketch_params(path, tmp_path / "strokes.gpkg", layout, VIEW=SOUTH))
    # the sketch's longest stroke, placed back: it lies on the stroke as drawn, so the
    # order of the two layers decides which colour shows
    longest = max(read(tmp_path / "strokes.gpkg"), key=lambda f: f[1].Length())[1]
    layer = memory_layer("LineStringZ", "EPSG:32610", [(longest.ExportToIsoWkt(), "a", 1)])
    run("placelayer", place_params(layout, layer, tmp_path / "river.gpkg", HIDDEN=0))
    common = dict(WIDTH=120.0, HEIGHT=80.0, MARGIN=5.0, DPI=150)
    run("exportlayout", th.export_params(layout, png=tmp_path / "plain.png", **common))
    run("exportlayout", th.export_params(layout, png=tmp_path / "above.png",
                                         LAYERS_ABOVE=[str(tmp_path / "river.gpkg")], **common))

    def rgb(path):
        image = QImage(str(path)).convertToFormat(QImage.Format.Format_RGB32)
        data = np.frombuffer(image.constBits().asstring(image.sizeInBytes()), np.uint8)
        return data.reshape(image.height(), image.bytesPerLine() // 4, 4)[:, :image.width()]

    def blue(path):
        b, g, r = (rgb(path)[..., i].astype(int) for i in range(3))
        return int(np.sum((b > 120) & (r < 90)))

    run("exportlayout", th.export_params(layout, png=tmp_path / "beneath.png",
                                         layers=[str(tmp_path / "river.gpkg")], **common))
    assert blue(tmp_path / "plain.png") == 0
    assert blue(tmp_path / "above.png") > 20
    assert blue(tmp_path / "above.png") > blue(tmp_path / "beneath.png") > 0


def test_placelayer_headless(qgis_process, dem, tmp_path, terrain_sketch_provider):
    path, _ = dem
    import processing

    processing.run("terrainsketch:sketch", th.sketch_params(
        path, "TEMPORARY_OUTPUT", tmp_path / "layout.gpkg", VIEW=2))
    towns = tmp_path / "towns.geojson"
    towns.write_text(json.dumps({"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {"name": "A"},
         "geometry": {"type": "Point", "coordinates": [GT[0] + 600, GT[3] - 600]}}],
        "crs": {"type": "name", "properties": {"name": "EPSG:32610"}}}))
    done, answer = qgis_process.run_json(
        "terrainsketch:placelayer", SKETCH=tmp_path / "layout.gpkg", INPUT=towns, DEM="",
        ELEVATION=0, HEIGHT_OFFSET=0, HIDDEN=1, LABEL_FIELD="name",
        OUTPUT=tmp_path / "placed.gpkg")
    assert done.returncode == 0, done.stdout + done.stderr
    (attrs, g), = read(tmp_path / "placed.gpkg")
    assert attrs["name"] == "A" and attrs["visible"] in (0, 1)
    assert math.isfinite(g.GetX())


@pytest.mark.parametrize("name, words", [
    ("placelayer", {"SKETCH": "Sketch layout", "INPUT": "Layer to place", "DEM": "DEM",
                    "ELEVATION": "Elevation", "HEIGHT_OFFSET": "Height offset",
                    "HIDDEN": "Hidden parts", "LABEL_FIELD": "Label field",
                    "OUTPUT": "Placed layer"}),
    ("summits", {"INPUT": "Elevation model", "BAND": "Band", "Z_FACTOR": "Z factor",
                 "MIN_PROMINENCE": "Minimum prominence", "OUTPUT": "Summits"})])
def test_help_explains_every_parameter(terrain_sketch_provider, name, words):
    alg = terrain_sketch_provider.algorithm(name)
    text = alg.shortHelpString()
    assert len(text) > 600 and "<h3>" in text
    assert {p.name() for p in alg.parameterDefinitions()} == set(words)
    for parameter in alg.parameterDefinitions():
        assert parameter.description().startswith(words[parameter.name()])
        assert "<b>" + words[parameter.name()] in text, parameter.name()


@pytest.mark.parametrize("name, view, az, z_factor", [
    ("msh_2_nad83.tif", SOUTH, None, 1.0), ("sanfranciscos.dem", ANY, 250.0, 0.3048),
    ("bigtujunga_crop600.tif", WEST, None, 1.0)])
def test_real_dems_summits_and_contours(run, shared_data, tmp_path, name, view, az, z_factor):
    """Real DEMs (Mount St Helens; San Francisco in feet with a nodata collar, from azimuth
    250; Big Tujunga from the west): their summits and contours placed, positions and
    visibility as the truth computes them."""
    import subprocess

    from test_placement_core import distance_to_pieces, pieces

    dem = shared_data / "real" / name
    layout = tmp_path / "layout.gpkg"
    params = th.sketch_params(dem, "TEMPORARY_OUTPUT", layout, Z_FACTOR=z_factor,
                              VIEW=view if az is None else 4)
    if az is not None:
        params["AZIMUTH"] = az
    run("sketch", params)
    record = _record(layout)
    ds = gdal.Open(str(dem))
    band = ds.GetRasterBand(1)
    raw = band.ReadAsArray().astype(float)
    valid = np.ones(raw.shape, bool) if band.GetNoDataValue() is None else \
        raw != band.GetNoDataValue()
    gt = tuple(record["dem"]["geotransform"])
    truth = with_cells(Truth(raw * z_factor, valid, gt, record["cell_width"],
                             record["cell_height"], view, az, origin=tuple(record["origin"])),
                       record["cell_width"], record["cell_height"])
    run("summits", {"INPUT": str(dem), "BAND": 1, "Z_FACTOR": z_factor,
                    "MIN_PROMINENCE": 30.0, "OUTPUT": str(tmp_path / "summits.gpkg")})
    run("placelayer", place_params(layout, str(tmp_path / "summits.gpkg"),
                                   tmp_path / "placed.gpkg", HIDDEN=1, LABEL_FIELD="rank"))
    summits = {a["rank"]: g for a, g in read(tmp_path / "summits.gpkg")}
    placed = read(tmp_path / "placed.gpkg")
    assert len(placed) == len(summits) > 3
    hidden = 0
    for attrs, g in placed:
        source = summits[attrs["rank"]]
        u, v = truth.frame_of_map(source.GetX(), source.GetY())
        X, Y = truth.drawn(u, v, truth.elevation(*truth.dem_pos(u, v)))
        assert (g.GetX(), g.GetY()) == pytest.approx((X, Y), abs=1e-6)
        margin = truth.outline(u, v) - Y
        if abs(margin) > 1e-6 * truth.height:
            assert bool(attrs["visible"]) == (margin <= 0), attrs
        hidden += not attrs["visible"]
    assert hidden, "a hidden summit"
    # contours: every 7th, sampled in the middle of their draped pieces
    subprocess.run(["gdal_contour", "-q", "-i", "100", "-a", "elev", str(dem),
                    str(tmp_path / "contours.gpkg")], check=True)
    run("placelayer", place_params(layout, str(tmp_path / "contours.gpkg"),
                                   tmp_path / "placed_contours.gpkg", HIDDEN=1))
    out = read(tmp_path / "placed_contours.gpkg")
    by_fid = {}
    for attrs, g in out:
        by_fid.setdefault(attrs["source_fid"], []).append((bool(attrs["visible"]), g))
    ds_c = ogr.Open(str(tmp_path / "contours.gpkg"))
    layer_c = ds_c.GetLayer(0)
    checked = 0
    for f in layer_c:
        if f.GetFID() % 7:
            continue
        pts = np.array(f.GetGeometryRef().GetPoints())[:, :2]
        mine = by_fid.get(f.GetFID(), [])
        vis = pieces([p for flag, g in mine if flag for p in line_parts(g)])
        hid = pieces([p for flag, g in mine if not flag for p in line_parts(g)])
        subs = truth.drape(pts[:, 0], pts[:, 1])[::max(1, len(pts) // 25)]
        for (ua, va, Xa, Ya), (ub, vb, Xb, Yb) in subs:
            u, v, X, Y = 0.5 * (ua + ub), 0.5 * (va + vb), 0.5 * (Xa + Xb), 0.5 * (Ya + Yb)
            margin = truth.outline(u, v) - Y
            if abs(margin) < 1e-6 * truth.height:
                continue
            target = vis if margin <= 0 else hid
            assert distance_to_pieces(target, np.array([[X, Y]]), True)[0] < 1e-6
            checked += 1
        if checked > 400:
            break
    assert checked > 100


def test_a_dem_without_crs(run, write_dem, tmp_path):
    """No CRS on the DEM (nor on the layer): coordinates taken as the DEM's, with a warning."""
    z = terrain(20, 25)
    path = write_dem(tmp_path / "nocrs.tif", z, GT)
    layout = sketch_of(run, path, tmp_path / "layout.gpkg", SOUTH)
    layer = memory_layer("Point", "", [("POINT ({0} {1})".format(GT[0] + 10.5 * 30,
                                                                 GT[3] - 12.5 * 30), "a", 1)])
    log = Log()
    run("placelayer", place_params(layout, layer, tmp_path / "placed.gpkg"), log.feedback)
    (attrs, g), = read(tmp_path / "placed.gpkg")
    record = _record(layout)
    x0, y0 = record["origin"]
    assert g.GetX() == pytest.approx(x0 + 10.5 * 30)
    assert g.GetY() == pytest.approx(y0 + (20 - 12.5) * 6.0 + 3.0 * (z[12, 10] - z.min()))
    assert "no CRS" in log.text()
