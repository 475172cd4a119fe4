"""The view record (SPEC section 9, VIEW_RECORD.md): the schema, its frames, and the record
every layout of ``sketch`` carries in each storage (GeoPackage metadata, a sidecar beside a
shapefile or GeoJSON, a memory layer's custom property).

The record is checked against the layout itself: every layout vertex at a cell centre must be
where the record's origin, cell sizes, separation, vertical exaggeration, z_min and frame put
that cell of the DEM (SPEC section 5's formula, evaluated here from the DEM read with GDAL).
"""
import json
import math

import numpy as np
import pytest
from osgeo import gdal, ogr

import toolkit_helpers as th

SOUTH, WEST, NORTH, EAST = 0, 1, 2, 3
GT = (500000.0, 30.0, 0.0, 4200000.0, 0.0, -30.0)


def terrain(rows, cols, seed=1):
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:rows, 0:cols]
    z = (300 + 80 * np.sin(x / 5.0) * np.cos(y / 6.0) + 40 * np.sin((x + y) / 7.0)
         + rng.normal(0, 4, (rows, cols)))
    return np.round(z).astype(np.int16)


# ------------------------------------------------------------------------------ core

def grid_position(view, shape, d, u):
    """SPEC section 2's view rule written out again: (col, row) of position u on profile d."""
    n_rows, n_cols = shape
    return {SOUTH: (u, n_rows - d - 0.5), NORTH: (n_cols - u, d + 0.5),
            WEST: (d + 0.5, u), EAST: (n_cols - d - 0.5, n_rows - u)}[view]


@pytest.mark.parametrize("view", [SOUTH, WEST, NORTH, EAST])
def test_side_frames_follow_the_view_rule(view):
    from terrain_sketch.core import view_record as vr

    shape = (7, 11)
    matrix = vr.side_to_dem(view, shape)
    D, K = vr.side_shape(view, shape)
    assert (D, K) == ((7, 11) if view in (SOUTH, NORTH) else (11, 7))
    rng = np.random.default_rng(view)
    d = rng.integers(0, D, 50)
    u = rng.uniform(0, K, 50)
    col, row = vr.apply(matrix, u, d + 0.5)
    want_col, want_row = grid_position(view, shape, d, u)
    np.testing.assert_array_equal(col, want_col)
    np.testing.assert_array_equal(row, want_row)
    back_u, back_v = vr.apply(vr.inverse(matrix), col, row)
    np.testing.assert_allclose(back_u, u, rtol=0, atol=1e-12)
    np.testing.assert_allclose(back_v, d + 0.5, rtol=0, atol=1e-12)
    # and exact at the cell centres (entries 0 and +-1, half-integer positions)
    centres = vr.apply(vr.inverse(matrix), *vr.apply(matrix, np.floor(u) + 0.5, d + 0.5))
    np.testing.assert_array_equal(centres[0], np.floor(u) + 0.5)
    np.testing.assert_array_equal(centres[1], d + 0.5)


@pytest.mark.parametrize("az", [225.0, 30.0, 301.5])
def test_rotated_frame_puts_view_cells_on_the_rotated_grid(az):
    """Profile d of an azimuth view is rotated row n_d - 1 - d (the rotated grid seen from its
    south): the frame must send cell centre (k + .5, d + .5) where core.azimuth samples that
    rotated cell."""
    from terrain_sketch.core import azimuth
    from terrain_sketch.core import view_record as vr

    rot = azimuth.plan((40, 55), GT, 30.0, 30.0, az)
    matrix = vr.rotated_to_dem(rot)
    n_d, n_k = rot.shape
    k, d = np.meshgrid(np.arange(n_k), np.arange(n_d))
    col, row = vr.apply(matrix, k + 0.5, d + 0.5)
    want_col, want_row = rot.dem_position(k + 0.5, (n_d - 1 - d) + 0.5)
    np.testing.assert_allclose(col, want_col, atol=1e-9)
    np.testing.assert_allclose(row, want_row, atol=1e-9)


def oblique(**changes):
    from terrain_sketch.core import view_record as vr

    args = dict(dem_source="/x/dem.tif", band=1, z_factor=1.0, dem_shape=(4, 5),
                geotransform=GT, dem_crs="WKT", dem_crs_authid="EPSG:32610",
                digest="ab12", layout_crs="WKT", layout_crs_authid="EPSG:32610",
                vertical_exaggeration=3.0, z_min=10.0, height_scale=1.0, view=SOUTH,
                azimuth=180.0, origin=(500000.0, 4199880.0), separation=6.0, cell_along=30.0,
                cell_across=30.0, cell_width=30.0, cell_height=30.0, frame_shape=(4, 5),
                to_dem=vr.side_to_dem(SOUTH, (4, 5)))
    args.update(changes)
    return vr.oblique_record(**args)


def test_json_round_trip_is_exact():
    from terrain_sketch.core import view_record as vr

    record = oblique(z_min=0.1 + 0.2, origin=(1 / 3, 2 / 7))
    again = vr.from_json(vr.to_json(record))
    assert again == record
    assert again["z_min"] == 0.1 + 0.2 and again["origin"] == [1 / 3, 2 / 7]


@pytest.mark.parametrize("path, value, named", [
    (("format",), "something", "format"),
    (("version",), 99, "version"),
    (("kind",), "fisheye", "kind"),
    (("dem", "shape"), [4], "dem.shape"),
    (("dem", "geotransform"), [1, 2, 3], "dem.geotransform"),
    (("dem", "digest"), "not hex!", "dem.digest"),
    (("separation",), 0.0, "separation"),
    (("view",), 7, "view"),
    (("azimuth",), 90.0, "azimuth"),  # view 0 is azimuth 180
    (("frame", "to_dem"), [[0, 0, 0], [0, 0, 0]], "frame.to_dem"),
    (("frame", "shape"), [3, 0], "frame.shape"),
    (("z_min",), float("nan"), "z_min"),
    (("origin",), None, "origin"),
])
def test_a_bad_record_is_refused_naming_the_key(path, value, named):
    from terrain_sketch.core import view_record as vr

    record = json.loads(json.dumps(oblique()))
    target = record
    for key in path[:-1]:
        target = target[key]
    target[path[-1]] = value
    with pytest.raises(vr.ViewRecordError, match=named.replace(".", r"\.").replace("[", r"\[")):
        vr.validate(record)


def test_a_missing_key_is_named():
    from terrain_sketch.core import view_record as vr

    record = json.loads(json.dumps(oblique()))
    del record["dem"]["z_factor"]
    with pytest.raises(vr.ViewRecordError, match=r"dem\.z_factor: missing"):
        vr.validate(record)
    with pytest.raises(vr.ViewRecordError, match="not JSON"):
        vr.from_json("{no")


def test_keys_are_added_not_renamed():
    """The keys VIEW_RECORD.md agrees on, all present (extra keys allowed)."""
    record = oblique()
    for key in ("format", "version", "kind", "algorithm", "dem", "layout_crs",
                "layout_crs_authid", "vertical_exaggeration", "z_min", "height_scale", "view",
                "azimuth", "origin", "separation", "cell_along", "cell_across", "frame"):
        assert key in record
    for key in ("source", "band", "z_factor", "shape", "geotransform", "crs", "crs_authid",
                "digest"):
        assert key in record["dem"]
    assert set(record["frame"]) == {"shape", "to_dem"}


# ------------------------------------------------------------------------------ in QGIS

@pytest.fixture()
def run(terrain_sketch_provider):
    import processing

    def go(dem, layout, **extra):
        return processing.run("terrainsketch:sketch",
                              th.sketch_params(dem, "TEMPORARY_OUTPUT", layout, **extra))

    return go


@pytest.fixture()
def dem(write_dem, tmp_path):
    z = terrain(40, 50)
    return write_dem(tmp_path / "dem.tif", z, GT, 32610), z


def layout_layer(result):
    from qgis.core import QgsVectorLayer

    layer = result["OUTPUT_LAYOUT"]
    if isinstance(layer, str):
        layer = QgsVectorLayer(layer, "layout", "ogr")
    assert layer.isValid()
    return layer


def bilinear(z, col, row):
    """The DEM at fractional (col, row) between cell centres (clamped at the border)."""
    x = np.clip(col - 0.5, 0, z.shape[1] - 1)
    y = np.clip(row - 0.5, 0, z.shape[0] - 1)
    c0 = min(int(math.floor(x)), z.shape[1] - 2)
    r0 = min(int(math.floor(y)), z.shape[0] - 2)
    tx, ty = x - c0, y - r0
    return ((1 - ty) * ((1 - tx) * z[r0, c0] + tx * z[r0, c0 + 1])
            + ty * ((1 - tx) * z[r0 + 1, c0] + tx * z[r0 + 1, c0 + 1]))


def check_layout_against_record(layer, record, z, rotated=False):
    """Every layout vertex at a cell centre is where the record puts that cell."""
    x0, y0 = record["origin"]
    along, sep = record["cell_along"], record["separation"]
    ve, z_min = record["vertical_exaggeration"], record["z_min"]
    checked = 0
    for feature in layer.getFeatures():
        kind = [v for n, v in zip(feature.fields().names(), feature.attributes())
                if n.startswith("stroke_typ")][0]
        if kind == "horizon" and rotated:
            continue  # along the farthest valid cell of each column, not one profile
        d = feature["profile"]
        for vertex in feature.geometry().vertices():
            u = (vertex.x() - x0) / along
            if abs(u - 0.5 - round(u - 0.5)) > 1e-7:
                continue
            u = round(u - 0.5) + 0.5
            from terrain_sketch.core import view_record as vr

            col, row = vr.apply(record["frame"]["to_dem"], u, d + 0.5)
            height = bilinear(z, float(col), float(row))
            want = y0 + (d + 0.5) * sep + ve * record["height_scale"] * (height - z_min)
            assert vertex.y() == pytest.approx(want, abs=1e-6), (d, u)
            checked += 1
    assert checked > 100
    D, K = record["frame"]["shape"]
    assert record["frame"]["shape"] == ([D, K])


@pytest.mark.parametrize("view", [SOUTH, WEST, NORTH, EAST])
def test_each_side_records_its_view_in_a_geopackage(run, dem, tmp_path, view):
    from terrain_sketch.algorithms import any_direction, view_record_store
    from terrain_sketch.core import sketch as core_sketch

    path, z = dem
    layer = layout_layer(run(path, tmp_path / "layout.gpkg", VIEW=view))
    # through GDAL, as the record is stored: the layer's metadata item
    dataset = gdal.OpenEx(str(tmp_path / "layout.gpkg"), gdal.OF_VECTOR)
    text = dataset.GetLayerByName("layout").GetMetadataItem("TERRAIN_SKETCH_VIEW")
    record = json.loads(text)
    assert record == view_record_store.read(layer)
    assert record["kind"] == "oblique" and record["algorithm"] == "terrainsketch:sketch"
    assert record["view"] == view
    assert record["azimuth"] == {SOUTH: 180.0, WEST: 270.0, NORTH: 0.0, EAST: 90.0}[view]
    assert record["dem"]["source"] == path and record["dem"]["band"] == 1
    assert record["dem"]["shape"] == [40, 50]
    assert record["dem"]["geotransform"] == list(GT)
    assert record["dem"]["crs_authid"] == "EPSG:32610"
    assert record["layout_crs_authid"] == "EPSG:32610"
    assert record["z_min"] == z.min()
    assert record["separation"] == 6.0  # a fifth of 30 m
    assert record["origin"] == [GT[0], GT[3] - 40 * 30.0]
    valid = np.ones(z.shape, bool)
    grid = core_sketch.Grid(z.astype(float), GT, 30.0, 30.0)
    assert record["dem"]["digest"] == any_direction.cache_key(
        grid, z.astype(float), valid, 0, 1.0)[0]
    check_layout_against_record(layer, record, z.astype(float))


def test_an_azimuth_view_records_its_rotated_frame(run, dem, tmp_path):
    from terrain_sketch.algorithms import view_record_store
    from terrain_sketch.core import azimuth, view_record

    path, z = dem
    layer = layout_layer(run(path, tmp_path / "layout.gpkg", VIEW=4, AZIMUTH=225.0))
    record = view_record_store.read(layer)
    assert record["view"] == 4 and record["azimuth"] == 225.0
    rot = azimuth.plan(z.shape, GT, 30.0, 30.0, 225.0)
    assert record["frame"]["shape"] == list(rot.shape)
    assert record["cell_along"] == record["cell_across"] == rot.cell_size == 30.0
    zr, _ = azimuth.resample(rot, z.astype(float))
    assert record["z_min"] == np.nanmin(zr)
    np.testing.assert_allclose(record["frame"]["to_dem"], view_record.rotated_to_dem(rot))
    check_layout_against_record(layer, record, z.astype(float), rotated=True)


def test_a_cardinal_azimuth_records_that_side(run, dem, tmp_path):
    from terrain_sketch.algorithms import view_record_store

    path, _ = dem
    layer = layout_layer(run(path, tmp_path / "layout.gpkg", VIEW=4, AZIMUTH=270.0))
    record = view_record_store.read(layer)
    assert record["view"] == WEST and record["azimuth"] == 270.0


@pytest.mark.parametrize("suffix", ["shp", "geojson"])
def test_other_formats_get_a_sidecar(run, dem, tmp_path, suffix):
    from terrain_sketch.algorithms import view_record_store

    path, z = dem
    layer = layout_layer(run(path, tmp_path / f"layout.{suffix}", VIEW=NORTH))
    sidecar = tmp_path / "layout.tsview.json"
    assert sidecar.is_file()
    record = json.loads(sidecar.read_text())
    assert record == view_record_store.read(layer)
    assert record["view"] == NORTH
    assert not [p for p in tmp_path.iterdir() if "~" in p.name], "a temporary file was left"
    check_layout_against_record(layer, record, z.astype(float))


def test_a_memory_layout_carries_a_custom_property(run, dem):
    from terrain_sketch.algorithms import view_record_store

    path, z = dem
    layer = layout_layer(run(path, "TEMPORARY_OUTPUT", VIEW=EAST))
    assert layer.providerType() == "memory"
    text = layer.customProperty("TERRAIN_SKETCH_VIEW")
    assert text and json.loads(text) == view_record_store.read(layer)
    assert json.loads(text)["view"] == EAST
    check_layout_against_record(layer, json.loads(text), z.astype(float))


def test_an_ogr_uri_into_an_existing_geopackage_gets_the_metadata(run, dem, tmp_path):
    from terrain_sketch.algorithms import view_record_store

    path, _ = dem
    database = tmp_path / "project.gpkg"
    source = ogr.GetDriverByName("GPKG").CreateDataSource(str(database))
    source.CreateLayer("keep_me", geom_type=ogr.wkbPoint)
    source = None
    run(path, f"ogr:dbname='{database}' table=\"sketch_layout\" (geom)", VIEW=WEST)
    dataset = gdal.OpenEx(str(database), gdal.OF_VECTOR)
    record = json.loads(dataset.GetLayerByName("sketch_layout").GetMetadataItem(
        "TERRAIN_SKETCH_VIEW"))
    assert record["view"] == WEST
    assert dataset.GetLayerByName("keep_me").GetMetadataItem("TERRAIN_SKETCH_VIEW") is None
    from qgis.core import QgsVectorLayer

    layer = QgsVectorLayer(f"{database}|layername=sketch_layout", "l", "ogr")
    assert view_record_store.read(layer) == record


def test_a_second_run_replaces_the_record(run, dem, tmp_path):
    from terrain_sketch.algorithms import view_record_store

    path, _ = dem
    for view in (SOUTH, EAST):
        for suffix in ("gpkg", "shp"):
            layer = layout_layer(run(path, tmp_path / f"layout.{suffix}", VIEW=view))
            assert view_record_store.read(layer)["view"] == view


def test_a_failed_record_write_commits_nothing(run, dem, tmp_path, monkeypatch):
    """If the record cannot be stored the layout is not committed either (and the old one
    stays as it was)."""
    from qgis.core import QgsProcessingException

    from terrain_sketch.algorithms import view_record_store

    path, _ = dem
    run(path, tmp_path / "layout.shp", VIEW=SOUTH)
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir() if p.name.startswith("layout")}

    def refuse(*args, **kwargs):
        raise OSError("the disk said no")

    monkeypatch.setattr(view_record_store, "write_sidecar", refuse)
    monkeypatch.setattr(view_record_store, "write_geopackage", refuse)
    with pytest.raises(QgsProcessingException, match="OUTPUT_LAYOUT.*view record.*disk said no"):
        run(path, tmp_path / "layout.shp", VIEW=WEST)
    with pytest.raises(QgsProcessingException, match="OUTPUT_LAYOUT"):
        run(path, tmp_path / "new.gpkg", VIEW=WEST)
    after = {p.name: p.read_bytes() for p in tmp_path.iterdir() if p.name.startswith("layout")}
    assert after == before
    assert not (tmp_path / "new.gpkg").exists()
    assert not [p for p in tmp_path.iterdir() if "~" in p.name]


def test_a_cancelled_sketch_leaves_no_record(terrain_sketch_provider, dem, tmp_path):
    import processing
    from qgis.core import QgsProcessingException, QgsProcessingFeedback

    path, _ = dem
    feedback = QgsProcessingFeedback()
    feedback.progressChanged.connect(
        lambda progress: feedback.cancel() if progress > 66.5 else None)
    out = tmp_path / "fresh"
    with pytest.raises(QgsProcessingException, match="Cancelled"):
        processing.run("terrainsketch:sketch", th.sketch_params(
            path, out / "strokes.shp", out / "layout.shp"), feedback=feedback)
    assert not out.exists() or list(out.iterdir()) == []


def test_a_layer_without_a_record_is_refused_by_name(dem, tmp_path, terrain_sketch_provider):
    from qgis.core import QgsProcessingException, QgsVectorLayer

    from terrain_sketch.algorithms import view_record_store

    for source, provider in (("LineString?crs=EPSG:32610", "memory"),):
        layer = QgsVectorLayer(source, "plain lines", provider)
        assert view_record_store.read(layer) is None
        with pytest.raises(QgsProcessingException,
                           match="SKETCH: 'plain lines' has no view record"):
            view_record_store.load(layer, "SKETCH")
    damaged = QgsVectorLayer("LineString?crs=EPSG:32610", "damaged", "memory")
    damaged.setCustomProperty("TERRAIN_SKETCH_VIEW", '{"format": "terrain-sketch-view"}')
    with pytest.raises(QgsProcessingException, match="SKETCH: the view record of 'damaged'.*"
                                                     "damaged: version: missing"):
        view_record_store.load(damaged, "SKETCH")
