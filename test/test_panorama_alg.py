"""terrainsketch:panorama end to end: processing.run (in this process) and qgis_process, on
small synthetic DEMs written here (projected and geographic) and on the Alps mosaic of
../shared/data.  Outputs are read back from the written files and checked against PROJ's
geodesics (pyproj.Geod), the DEM itself, the view record and SPEC section 8's field list.
"""
import math
from pathlib import Path

import numpy as np
import pytest

ALG = "terrainsketch:panorama"
TYPE_KEYS = ("POS_PARALLEL", "POS_ORTHOGONAL", "NEG_ORTHOGONAL", "NEG_PARALLEL")
FIELDS = ["stroke_type", "profile", "first_cell", "last_cell", "n_cells", "n_core",
          "max_rating", "distance"]
pyproj = pytest.importorskip("pyproj")
GEOD = pyproj.Geod(ellps="WGS84")
UTM32 = 32632
UTM_GT = (340000.0, 30.0, 0.0, 4860000.0, 0.0, -30.0)  # 30 m cells, near Nice


def parameters(dem, out_dir, tag, observer, **extra):
    """Every parameter (qgis_process 3.22 wants them all), at the algorithm's defaults."""
    p = {"INPUT": str(dem), "BAND": 1, "METRIC": 0, "Z_FACTOR": 1.0, "OBSERVER": observer,
         "OBSERVER_HEIGHT": 1.7, "SNAP_RADIUS": 0.0, "AZIMUTH": 0.0, "FIELD_OF_VIEW": 360.0,
         "ANGULAR_STEP": 1.0, "MIN_DISTANCE": 0.0, "MAX_DISTANCE": 0.0, "REFRACTION": 0.13,
         "VERTICAL_EXAGGERATION": 1.5, "FOCAL_LENGTH": 0.0, "TOLERANCE_MODE": 0,
         "SIMPLIFY_METHOD": 0, "SIMPLIFY_TOLERANCE": 0.0, "SKYLINE": True, "DEPTH_CUEING": 1,
         "OUTPUT_STROKES": str(Path(out_dir) / f"{tag}_strokes.gpkg"),
         "OUTPUT_LAYOUT": str(Path(out_dir) / f"{tag}_layout.gpkg")}
    for key, share in zip(TYPE_KEYS, (2.5, 0.5, 0.5, 1.3)):
        p.update({"DRAW_" + key: True, "TOL_" + key: share, "EXTEND_LEFT_" + key: 2,
                  "EXTEND_RIGHT_" + key: 2})
    p.update(extra)
    return p


def hills(shape, peaks, base=100.0):
    rr, cc = np.mgrid[0:shape[0], 0:shape[1]] + 0.5
    z = np.full(shape, base)
    for r, c, h, w in peaks:
        z += h * np.exp(-((rr - r) ** 2 + (cc - c) ** 2) / (2.0 * w * w))
    return z


PEAKS = [(100, 100, 500, 12), (40, 150, 900, 15), (150, 40, 700, 20), (60, 60, 600, 10)]


@pytest.fixture()
def utm_dem(write_dem, tmp_path):
    z = hills((200, 200), PEAKS)
    return write_dem(tmp_path / "utm.tif", z.astype(np.float32), UTM_GT, UTM32), z


@pytest.fixture()
def geo_dem(write_dem, tmp_path):
    z = hills((200, 240), PEAKS)
    gt = (7.0, 1 / 1200, 0.0, 44.0, 0.0, -1 / 1200)
    return write_dem(tmp_path / "geo.tif", z.astype(np.float32), gt, 4326), z, gt


def centre_of(gt, shape):
    return gt[0] + gt[1] * shape[1] / 2, gt[3] + gt[5] * shape[0] / 2


@pytest.fixture()
def run(terrain_sketch_provider):
    import processing

    def go(dem, out_dir, tag, observer, feedback=None, **extra):
        return processing.run(ALG, parameters(dem, out_dir, tag, observer, **extra),
                              feedback=feedback)

    return go


def read_layer(path):
    from qgis.core import QgsVectorLayer

    layer = QgsVectorLayer(str(path), "out", "ogr")
    assert layer.isValid(), path
    names = layer.fields().names()
    rows = []
    for f in layer.getFeatures():
        pts = [(v.x(), v.y(), v.z()) for v in f.geometry().vertices()]
        rows.append((dict(zip(names, f.attributes())), pts))
    return layer, names, rows


def is_null(value):
    return value is None or (type(value).__name__ == "QVariant" and value.isNull())


# -------------------------------------------------------------------------- outputs

def test_fields_geometry_and_style_of_both_outputs(run, geo_dem, tmp_path):
    path, z, gt = geo_dem
    x, y = centre_of(gt, z.shape)
    run(path, tmp_path, "g", f"{x},{y} [EPSG:4326]")
    from qgis.core import QgsWkbTypes

    for name, wkb in (("g_strokes.gpkg", QgsWkbTypes.Type.LineStringZ),
                      ("g_layout.gpkg", QgsWkbTypes.Type.LineString)):
        layer, names, rows = read_layer(tmp_path / name)
        assert [n for n in names if n != "fid"] == FIELDS + ["depth"]
        assert layer.wkbType() == wkb
        types = {r[0]["stroke_type"] for r in rows}
        assert types == {"+parallel", "+orthogonal", "-orthogonal", "-parallel", "skyline"}
        for attrs, pts in rows:
            assert attrs["n_cells"] == attrs["last_cell"] - attrs["first_cell"] + 1
            assert 0 <= attrs["depth"] <= 1 and attrs["distance"] > 0
            if attrs["stroke_type"] == "skyline":
                assert is_null(attrs["max_rating"]) and attrs["n_core"] == 0
            else:
                assert attrs["n_core"] >= 1 and not is_null(attrs["max_rating"])
        renderer = layer.renderer()
        assert renderer.type() == "categorizedSymbol"
        categories = renderer.categories()  # kept: their symbols live in them
        values = [c.value() for c in categories]
        assert "skyline" in values and "horizon" not in values
        widths = [c.symbol().width() for c in categories]
        assert widths[values.index("skyline")] > widths[values.index("+parallel")]


def test_ground_strokes_lie_on_their_rings_from_the_observer(run, utm_dem, tmp_path):
    """A projected DEM: every vertex of the strokes on the ground, taken to WGS 84 by PROJ, is
    at its ring's distance from the observer (the snapped one) and inside the view."""
    path, z = utm_dem
    x, y = centre_of(UTM_GT, z.shape)
    res = run(path, tmp_path, "u", f"{x + 400},{y - 300} [EPSG:{UTM32}]", SNAP_RADIUS=500.0,
              AZIMUTH=300.0, FIELD_OF_VIEW=200.0)
    from terrain_sketch.algorithms import view_record_store
    from qgis.core import QgsVectorLayer

    layout = QgsVectorLayer(res["OUTPUT_LAYOUT"], "layout", "ogr")
    record = view_record_store.read(layout)
    assert record["kind"] == "panorama" and record["observer"]["snapped"]
    to_geo = pyproj.Transformer.from_crs(UTM32, 4326, always_xy=True)
    o_lon, o_lat = to_geo.transform(record["observer"]["x"], record["observer"]["y"])
    _, _, rows = read_layer(tmp_path / "u_strokes.gpkg")
    worst = 0.0
    for attrs, pts in rows[::7]:
        pts = np.array(pts)
        lon, lat = to_geo.transform(pts[:, 0], pts[:, 1])
        az, _, dist = GEOD.inv(np.full(lon.size, o_lon), np.full(lon.size, o_lat), lon, lat)
        worst = max(worst, float(np.abs(dist - attrs["distance"]).max()))
        offset = (az - 300.0 + 180.0) % 360.0 - 180.0
        assert np.all(np.abs(offset) <= 100.0 + 1e-6)
        # ring cells at true elevations: within the DEM's range
        assert np.all((pts[:, 2] >= z.min() - 1e-6) & (pts[:, 2] <= z.max() + 1e-6))
    assert worst < 0.01


def test_layout_is_centred_on_the_observer_in_the_utm_zone(run, geo_dem, tmp_path):
    path, z, gt = geo_dem
    x, y = centre_of(gt, z.shape)
    res = run(path, tmp_path, "c", f"{x},{y} [EPSG:4326]", AZIMUTH=45.0, FIELD_OF_VIEW=90.0)
    from qgis.core import QgsVectorLayer

    from terrain_sketch.algorithms import view_record_store

    layout = QgsVectorLayer(res["OUTPUT_LAYOUT"], "layout", "ogr")
    assert layout.crs().authid() == "EPSG:32632"
    record = view_record_store.read(layout)
    xp = pyproj.Transformer.from_crs(4326, 32632, always_xy=True).transform(x, y)
    assert record["observer"]["layout_x"] == pytest.approx(xp[0], abs=1e-3)
    assert record["observer"]["layout_y"] == pytest.approx(xp[1], abs=1e-3)
    ext = layout.extent()
    half = record["focal_length"] * math.radians(45.0)
    assert ext.xMinimum() >= xp[0] - half - 1e-6 and ext.xMaximum() <= xp[0] + half + 1e-6
    assert record["rays"] == 90 and record["dem"]["crs_authid"] == "EPSG:4326"


def test_max_distance_beyond_the_dem_is_fine(run, geo_dem, tmp_path):
    path, z, gt = geo_dem
    x, y = centre_of(gt, z.shape)
    res = run(path, tmp_path, "far", f"{x},{y} [EPSG:4326]", MAX_DISTANCE=200000.0)
    _, _, rows = read_layer(tmp_path / "far_layout.gpkg")
    assert rows and res["N_CORE_POS_PARALLEL"] > 0


def test_statistics_and_the_log(run, geo_dem, tmp_path):
    from qgis.core import QgsProcessingFeedback

    infos = []

    class Feedback(QgsProcessingFeedback):
        def pushInfo(self, text):  # noqa: N802
            infos.append(text)

    path, z, gt = geo_dem
    x, y = centre_of(gt, z.shape)
    res = run(path, tmp_path, "s", f"{x},{y} [EPSG:4326]", feedback=Feedback())
    for key in TYPE_KEYS:
        assert res["N_STROKES_" + key] > 0 and res["CORE_SHARE_" + key] > 0
    times = [t for t in infos if t.startswith("Stage times")]
    assert times and all(s in times[0] for s in ("sampling", "rating", "hidden lines",
                                                 "strokes", "writing"))


# -------------------------------------------------------------------------- bad input

@pytest.mark.parametrize("change, named", [
    ({"FIELD_OF_VIEW": 0.0}, "FIELD_OF_VIEW"), ({"FIELD_OF_VIEW": 400.0}, "FIELD_OF_VIEW"),
    ({"ANGULAR_STEP": 0.0}, "ANGULAR_STEP"),
    ({"MIN_DISTANCE": 9000.0, "MAX_DISTANCE": 5000.0}, "MIN_DISTANCE"),
    ({"VERTICAL_EXAGGERATION": 0.0}, "VERTICAL_EXAGGERATION"),
    ({"OBSERVER": "7.5,43.0 [EPSG:4326]"}, "OBSERVER"),
    ({"OBSERVER": "8000000,8000000 [EPSG:3857]"}, "OBSERVER")])
def test_bad_input_is_refused_by_name_and_nothing_written(run, geo_dem, tmp_path, change,
                                                          named):
    from qgis.core import QgsProcessingException

    path, z, gt = geo_dem
    x, y = centre_of(gt, z.shape)
    with pytest.raises(QgsProcessingException) as error:
        run(path, tmp_path, "bad", f"{x},{y} [EPSG:4326]", **change)
    assert named in str(error.value)
    assert not list(tmp_path.glob("bad_*"))


def test_an_observer_on_nodata_is_refused(run, write_dem, tmp_path):
    from qgis.core import QgsProcessingException

    z = hills((200, 240), PEAKS)
    z[80:120, 100:140] = -9999
    gt = (7.0, 1 / 1200, 0.0, 44.0, 0.0, -1 / 1200)
    path = write_dem(tmp_path / "holes.tif", z.astype(np.float32), gt, 4326, nodata=-9999)
    x, y = centre_of(gt, z.shape)
    with pytest.raises(QgsProcessingException) as error:
        run(path, tmp_path, "nd", f"{x},{y} [EPSG:4326]")
    assert "OBSERVER" in str(error.value) and "nodata" in str(error.value)
    assert not list(tmp_path.glob("nd_*"))
    run(path, tmp_path, "snap", f"{x},{y} [EPSG:4326]", SNAP_RADIUS=3000.0)
    assert (tmp_path / "snap_layout.gpkg").exists()


def test_a_cancelled_run_writes_nothing(run, geo_dem, tmp_path):
    from qgis.core import QgsProcessingException, QgsProcessingFeedback

    feedback = QgsProcessingFeedback()

    def cancel(progress):
        if progress > 20:
            feedback.cancel()

    feedback.progressChanged.connect(cancel)
    path, z, gt = geo_dem
    x, y = centre_of(gt, z.shape)
    with pytest.raises(QgsProcessingException) as error:
        run(path, tmp_path, "cancel", f"{x},{y} [EPSG:4326]", feedback=feedback,
            ANGULAR_STEP=0.2)
    assert "Cancel" in str(error.value)
    assert not list(tmp_path.glob("cancel_*"))


# -------------------------------------------------------------------------- qgis_process

def test_qgis_process_draws_a_panorama_of_a_real_summit(qgis_process, tmp_path):
    """The Cime du Cheiron, to the north, 40 km, through qgis_process with every parameter."""
    from test_panorama_core import CHEIRON, MOSAIC, shared_real

    dem = shared_real(MOSAIC)
    p = parameters(dem, tmp_path, "cheiron", f"{CHEIRON[0]},{CHEIRON[1]} [EPSG:4326]",
                   AZIMUTH=0.0, FIELD_OF_VIEW=90.0, ANGULAR_STEP=0.1, MAX_DISTANCE=40000.0)
    done, answer = qgis_process.run_json(ALG, **p)
    assert done.returncode == 0, done.stdout + done.stderr
    assert answer["results"]["N_STROKES_POS_PARALLEL"] > 100
    from qgis.core import QgsVectorLayer

    from terrain_sketch.algorithms import view_record_store

    layout = QgsVectorLayer(str(tmp_path / "cheiron_layout.gpkg"), "layout", "ogr")
    record = view_record_store.read(layout)
    assert record["rays"] == 900 and record["observer"]["ground"] == pytest.approx(1758.0)


def test_help_explains_every_parameter(terrain_sketch_provider):
    """As the other algorithms: each parameter's label starts with words the help shows in
    bold, and each has a tooltip help where QGIS has them."""
    alg = terrain_sketch_provider.algorithm("panorama")
    text = alg.shortHelpString()
    assert len(text) > 2000 and "<h3>" in text
    words_of = {
        "INPUT": "Elevation model", "BAND": "Band", "METRIC": "Rating metric",
        "Z_FACTOR": "Z factor", "OBSERVER": "Observer", "OBSERVER_HEIGHT": "Observer height",
        "SNAP_RADIUS": "Snap radius", "AZIMUTH": "Azimuth", "FIELD_OF_VIEW": "Field of view",
        "ANGULAR_STEP": "Angular step", "MIN_DISTANCE": "Minimum distance",
        "MAX_DISTANCE": "Maximum distance", "REFRACTION": "Refraction coefficient",
        "VERTICAL_EXAGGERATION": "Vertical exaggeration", "FOCAL_LENGTH": "Focal length",
        "TOLERANCE_MODE": "Tolerances as", "DRAW": "Draw", "TOL": "Tolerance",
        "EXTEND": "Extend", "SIMPLIFY_METHOD": "Simplify strokes with",
        "SIMPLIFY_TOLERANCE": "Stroke simplification tolerance", "SKYLINE": "Draw the skyline",
        "DEPTH_CUEING": "Depth cueing", "OUTPUT_STROKES": "Strokes on the ground",
        "OUTPUT_LAYOUT": "Panorama layout"}
    for parameter in alg.parameterDefinitions():
        key = parameter.name()
        words = words_of.get(key, words_of.get(key.split("_")[0]))
        assert parameter.description().startswith(words), (key, parameter.description())
        assert "<b>" + words in text, (key, words)
    assert alg.parameterDefinition("OBSERVER").type() == "point"
    flags = alg.parameterDefinition("REFRACTION").flags()
    assert int(flags) & 0x2  # advanced (FlagAdvanced / Qgis.ProcessingParameterFlag.Advanced)
