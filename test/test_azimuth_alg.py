"""terrainsketch:sketch beyond the thesis (issue 6), end to end: any azimuth, depth cueing,
depth-dependent detail, tick symbolism and the plan-oblique recipe (docs/placement.md).

Through processing.run (in this process) and through qgis_process on a real DEM.  Outputs are
read back from the written GeoPackages and checked against the DEM itself, the cardinal views,
the recipe as docs/placement.md writes it, and pictures rendered by QGIS.
"""
import math
import re
from pathlib import Path

import numpy as np
import pytest

ALG = "terrainsketch:sketch"
TYPE_KEYS = ("POS_PARALLEL", "POS_ORTHOGONAL", "NEG_ORTHOGONAL", "NEG_PARALLEL")
SPEC_FIELDS = ["stroke_type", "profile", "first_cell", "last_cell", "n_cells", "n_core",
               "max_rating"]
RECIPES = Path(__file__).resolve().parent.parent / "docs" / "placement.md"


def parameters(dem, out_dir, tag, **extra):
    """Every parameter of SPEC section 8 (table 4.3 with the table 4.2 shares), plus extra."""
    p = {"INPUT": str(dem), "BAND": 1, "METRIC": 0, "Z_FACTOR": 1.0, "VIEW": 0,
         "TOLERANCE_MODE": 0, "SIMPLIFY_METHOD": 0, "SIMPLIFY_TOLERANCE": 0.0,
         "VERTICAL_EXAGGERATION": 3.0, "PROFILE_SEPARATION": 0.0, "HORIZON": True,
         "OUTPUT_STROKES": str(Path(out_dir) / f"{tag}_strokes.gpkg"),
         "OUTPUT_LAYOUT": str(Path(out_dir) / f"{tag}_layout.gpkg")}
    for key, share, left, right in zip(TYPE_KEYS, (2.5, 0.9, 1.0, 1.3), (2, 0, 1, 2),
                                       (2, 1, 0, 2)):
        p.update({"DRAW_" + key: True, "TOL_" + key: share, "EXTEND_LEFT_" + key: left,
                  "EXTEND_RIGHT_" + key: right})
    p.update(extra)
    return p


class Log:
    """A feedback that keeps what the algorithm reports."""

    def __init__(self):
        from qgis.core import QgsProcessingFeedback

        log = self

        class Feedback(QgsProcessingFeedback):
            def pushInfo(self, text):  # noqa: N802
                log.info.append(text)

            def pushWarning(self, text):  # noqa: N802
                log.warnings.append(text)

        self.info, self.warnings = [], []
        self.feedback = Feedback()


@pytest.fixture()
def run(terrain_sketch_provider):
    import processing

    def go(dem, out_dir, tag, log=None, **extra):
        params = parameters(dem, out_dir, tag, **extra)
        result = processing.run(ALG, params, feedback=None if log is None else log.feedback)
        return result

    return go


def features(path):
    """[(attributes dict, [(x, y, z), ...])] of a written line layer, in file order."""
    from qgis.core import QgsVectorLayer

    layer = QgsVectorLayer(str(path), "out", "ogr")
    assert layer.isValid(), path
    names = layer.fields().names()
    out = []
    for f in layer.getFeatures():
        pts = [(v.x(), v.y(), None if math.isnan(v.z()) else v.z())
               for v in f.geometry().vertices()]
        out.append((dict(zip(names, f.attributes())), pts))
    return names, out


def terrain(rows, cols, seed=1):
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:rows, 0:cols]
    z = (300 + 80 * np.sin(x / 5.0) * np.cos(y / 6.0) + 40 * np.sin((x + y) / 7.0)
         + rng.normal(0, 4, (rows, cols)))
    return np.round(z).astype(np.int16)


GT = (500000.0, 30.0, 0.0, 4200000.0, 0.0, -30.0)


@pytest.fixture()
def dem(write_dem, tmp_path):
    z = terrain(40, 50)
    return write_dem(tmp_path / "dem.tif", z, GT, 32610), z


def same_outputs(dir_a, tag_a, dir_b, tag_b):
    for kind in ("strokes", "layout"):
        names_a, a = features(Path(dir_a) / f"{tag_a}_{kind}.gpkg")
        names_b, b = features(Path(dir_b) / f"{tag_b}_{kind}.gpkg")
        assert names_a == names_b
        assert len(a) == len(b) > 0
        assert a == b, kind


# ---------------------------------------------------------------- any azimuth

def test_new_parameters_are_optional_with_defaults_that_keep_the_thesis(terrain_sketch_provider):
    from qgis.core import QgsProcessingParameterDefinition

    alg = terrain_sketch_provider.algorithm("sketch")
    assert len(alg.parameterDefinition("VIEW").options()) == 5
    expected = {"AZIMUTH": 180.0, "DEPTH_CUEING": 0, "DEPTH_DETAIL": 0.0,
                "NEG_PARALLEL_SYMBOL": 0}
    names = [p.name() for p in alg.parameterDefinitions()]
    for name, default in expected.items():
        definition = alg.parameterDefinition(name)
        assert definition.defaultValue() == default, name
        assert definition.flags() & QgsProcessingParameterDefinition.Flag.FlagOptional, name
    # Added after everything else, so the dialog and positional users see the thesis's first.
    assert names[-4:] == list(expected)


def test_azimuth_180_is_the_south_view_exactly(run, dem, tmp_path):
    path, _ = dem
    run(path, tmp_path, "south", VIEW=0)
    run(path, tmp_path, "az180", VIEW=4, AZIMUTH=180.0)
    same_outputs(tmp_path, "south", tmp_path, "az180")


@pytest.mark.parametrize("az, view", [(0.0, 2), (360.0, 2), (90.0, 3), (270.0, 1)])
def test_cardinal_azimuths_are_the_cardinal_views(run, dem, tmp_path, az, view):
    path, _ = dem
    run(path, tmp_path, "side", VIEW=view)
    run(path, tmp_path, "az", VIEW=4, AZIMUTH=az)
    same_outputs(tmp_path, "side", tmp_path, "az")


def test_azimuth_is_ignored_by_the_four_sides(run, dem, tmp_path):
    path, _ = dem
    run(path, tmp_path, "west", VIEW=1)
    run(path, tmp_path, "west225", VIEW=1, AZIMUTH=225.0)
    same_outputs(tmp_path, "west", tmp_path, "west225")


def test_rating_input_is_ignored_with_a_warning_for_a_rotated_view(run, dem, tmp_path):
    import processing

    path, _ = dem
    ratings = str(tmp_path / "ratings.tif")
    processing.run("terrainsketch:ratecells", {"INPUT": path, "BAND": 1, "METRIC": 0,
                                               "Z_FACTOR": 1.0, "OUTPUT": ratings})
    log = Log()
    run(path, tmp_path, "with", log, VIEW=4, AZIMUTH=225.0, RATING=ratings)
    assert any("RATING" in w and "ignored" in w for w in log.warnings), log.warnings
    run(path, tmp_path, "without", VIEW=4, AZIMUTH=225.0)
    same_outputs(tmp_path, "with", tmp_path, "without")


@pytest.mark.parametrize("az", [135.0, 30.0])
def test_rotated_strokes_lie_on_the_dem_in_its_crs(run, dem, tmp_path, az):
    from qgis.core import QgsVectorLayer

    path, z = dem
    result = run(path, tmp_path, "rot", VIEW=4, AZIMUTH=az)
    layer = QgsVectorLayer(result["OUTPUT_STROKES"], "s", "ogr")
    assert layer.crs().authid() == "EPSG:32610"
    _, strokes = features(result["OUTPUT_STROKES"])
    x0, y0 = GT[0], GT[3] + z.shape[0] * GT[5]
    x1, y1 = GT[0] + z.shape[1] * GT[1], GT[3]
    types = set()
    for attrs, pts in strokes:
        types.add(attrs["stroke_type"])
        for x, y, h in pts:
            assert x0 - 1e-6 <= x <= x1 + 1e-6 and y0 - 1e-6 <= y <= y1 + 1e-6
            assert z.min() - 1e-9 <= h <= z.max() + 1e-9
    assert types == {"+parallel", "+orthogonal", "-orthogonal", "-parallel", "horizon"}
    # The strokes spread over the DEM, not one corner of it.
    xs = np.array([p[0] for _, pts in strokes for p in pts])
    ys = np.array([p[1] for _, pts in strokes for p in pts])
    assert np.ptp(xs) > 0.8 * (x1 - x0) and np.ptp(ys) > 0.8 * (y1 - y0)


def test_rotated_view_of_a_geographic_dem(run, write_dem, tmp_path):
    """A geographic DEM is rotated in metres (its cells are not square there) and its strokes
    come back in degrees, on the DEM; the layout is drawn in its UTM zone."""
    from qgis.core import QgsVectorLayer

    z = terrain(40, 48, seed=4)
    gt = (-84.2, 1 / 1200, 0.0, 36.7, 0.0, -1 / 1200)
    path = write_dem(tmp_path / "geo.tif", z, gt, 4326)
    result = run(path, tmp_path, "geo", VIEW=4, AZIMUTH=300.0)
    _, strokes = features(result["OUTPUT_STROKES"])
    assert len(strokes) > 50
    west, east = gt[0], gt[0] + 48 * gt[1]
    south, north = gt[3] + 40 * gt[5], gt[3]
    for _, pts in strokes:
        for x, y, _ in pts:
            assert west - 1e-9 <= x <= east + 1e-9 and south - 1e-9 <= y <= north + 1e-9
    layout = QgsVectorLayer(result["OUTPUT_LAYOUT"], "l", "ogr")
    assert layout.crs().authid() == "EPSG:32616"


def test_rotated_rating_is_cached_within_the_session(run, dem, tmp_path):
    path, _ = dem
    first, again = Log(), Log()
    run(path, tmp_path, "a", first, VIEW=4, AZIMUTH=211.0)
    run(path, tmp_path, "b", again, VIEW=4, AZIMUTH=211.0, DEPTH_DETAIL=1.0)
    assert any("rated now" in m for m in first.info), first.info
    assert any("cached earlier" in m for m in again.info), again.info


@pytest.mark.parametrize("name, value, needle", [
    ("AZIMUTH", 400.0, "AZIMUTH"), ("DEPTH_DETAIL", -1.0, "DEPTH_DETAIL")])
def test_bad_new_parameters_are_refused_by_name(run, dem, tmp_path, name, value, needle):
    from qgis.core import QgsProcessingException

    path, _ = dem
    with pytest.raises(QgsProcessingException, match=needle):
        run(path, tmp_path, "bad", VIEW=4, **{name: value})
    assert not (tmp_path / "bad_strokes.gpkg").exists()


# ---------------------------------------------------------------- depth

def test_fields_stay_spec_8_without_depth_cueing(run, dem, tmp_path):
    path, _ = dem
    run(path, tmp_path, "plain", VIEW=4, AZIMUTH=225.0)
    for kind in ("strokes", "layout"):
        names, _ = features(tmp_path / f"plain_{kind}.gpkg")
        assert [n for n in names if n != "fid"] == SPEC_FIELDS


@pytest.mark.parametrize("view, az", [(0, None), (4, 225.0)])
def test_depth_field_on_both_outputs_monotone_with_profile(run, dem, tmp_path, view, az):
    path, _ = dem
    extra = {"VIEW": view, "DEPTH_CUEING": 1}
    if az is not None:
        extra["AZIMUTH"] = az
    run(path, tmp_path, "cue", **extra)
    by_profile = {}
    for kind in ("strokes", "layout"):
        names, feats = features(tmp_path / f"cue_{kind}.gpkg")
        assert [n for n in names if n != "fid"] == SPEC_FIELDS + ["depth"]
        for attrs, _ in feats:
            d = attrs["depth"]
            assert 0.0 <= d <= 1.0
            if attrs["stroke_type"] == "horizon":
                assert d == 1.0
            else:
                assert by_profile.setdefault(attrs["profile"], d) == d
    pairs = sorted(by_profile.items())
    depths = [d for _, d in pairs]
    assert depths == sorted(depths) and depths[0] < 0.2 and depths[-1] > 0.8


def test_depth_dependent_detail_keeps_fewer_core_cells(run, dem, tmp_path):
    path, _ = dem
    flat = run(path, tmp_path, "flat", VIEW=0)
    deep = run(path, tmp_path, "deep", VIEW=0, DEPTH_DETAIL=2.0)
    for key in TYPE_KEYS:
        assert deep["TOLERANCE_" + key] == flat["TOLERANCE_" + key]
        assert deep["N_CORE_" + key] < flat["N_CORE_" + key]


_KEEP = []  # layers whose renderers a test holds: sip deletes a renderer with its layer


@pytest.fixture(autouse=True)
def _release_layers():
    """Layers opened by a test go while QGIS is still up: one left for the interpreter's
    exit is destroyed after QgsApplication and crashes the process (exit code 139)."""
    yield
    _KEEP.clear()


def saved_renderer(path):
    from qgis.core import QgsVectorLayer

    layer = QgsVectorLayer(str(path), "out", "ogr")  # loads the style stored in the GeoPackage
    assert layer.isValid()
    _KEEP.append(layer)
    return layer.renderer()


def property_key(name):
    from qgis.core import QgsSymbolLayer

    scoped = getattr(QgsSymbolLayer, "Property", QgsSymbolLayer)
    return getattr(scoped, name, None) or getattr(scoped, "Property" + name)


def test_depth_cued_style_is_data_defined_on_depth(run, dem, tmp_path):
    path, _ = dem
    run(path, tmp_path, "cue", VIEW=0, DEPTH_CUEING=1)
    for kind in ("strokes", "layout"):
        renderer = saved_renderer(tmp_path / f"cue_{kind}.gpkg")
        assert renderer.classAttribute() == "stroke_type"
        for category in renderer.categories():
            layer = category.symbol().symbolLayer(0)
            for name in ("StrokeColor", "StrokeWidth"):
                prop = layer.dataDefinedProperties().property(property_key(name))
                assert prop.isActive() and prop.field() == "depth", (category.value(), name)
                assert prop.transformer() is not None  # the ramp a user edits
            colour = layer.dataDefinedProperties().property(property_key("StrokeColor"))
            near = colour.transformer().color(0.0)
            far = colour.transformer().color(1.0)
            assert far.lightness() > near.lightness() + 50
            width = layer.dataDefinedProperties().property(property_key("StrokeWidth"))
            assert width.transformer().size(1.0) < width.transformer().size(0.0)


@pytest.mark.parametrize("cueing, lighter, thinner", [(2, True, False), (3, False, True)])
def test_depth_cueing_variants(run, dem, tmp_path, cueing, lighter, thinner):
    path, _ = dem
    run(path, tmp_path, "v", VIEW=0, DEPTH_CUEING=cueing)
    categories = saved_renderer(tmp_path / "v_layout.gpkg").categories()  # kept: owns symbols
    layer = categories[0].symbol().symbolLayer(0)
    props = layer.dataDefinedProperties()
    assert props.property(property_key("StrokeColor")).isActive() == lighter
    assert props.property(property_key("StrokeWidth")).isActive() == thinner


def render(path, width=900, dpi=150):
    """The layer as QGIS draws it with its saved style: a grey-level array (0 black)."""
    from qgis.core import QgsMapRendererSequentialJob, QgsMapSettings, QgsVectorLayer
    from qgis.PyQt.QtCore import QSize
    from qgis.PyQt.QtGui import QColor

    layer = QgsVectorLayer(str(path), "out", "ogr")
    settings = QgsMapSettings()
    settings.setLayers([layer])
    settings.setDestinationCrs(layer.crs())
    extent = layer.extent()
    settings.setExtent(extent)
    height = int(round(width * extent.height() / extent.width()))
    settings.setOutputSize(QSize(width, height))
    settings.setOutputDpi(dpi)
    settings.setBackgroundColor(QColor(255, 255, 255))
    job = QgsMapRendererSequentialJob(settings)
    job.start()
    job.waitForFinished()
    image = job.renderedImage()
    grey = np.array([[QColor(image.pixel(x, y)).lightness() for x in range(image.width())]
                     for y in range(image.height())], dtype=float)
    return grey


def test_depth_cueing_renders_the_back_lighter_than_the_front(run, write_dem, tmp_path):
    """Rendered with its saved style, the far half of a south view's drawing (the top) has
    lighter ink than the near half; without cueing both halves are drawn in the same black."""
    z = terrain(80, 60, seed=3)
    path = write_dem(tmp_path / "dem.tif", z, GT, 32610)
    inks = {}
    for cueing in (0, 2):
        run(path, tmp_path, f"c{cueing}", VIEW=0, DEPTH_CUEING=cueing,
            DRAW_NEG_ORTHOGONAL=False, PROFILE_SEPARATION=30.0, VERTICAL_EXAGGERATION=1.0)
        grey = render(tmp_path / f"c{cueing}_layout.gpkg")
        half = grey.shape[0] // 2
        # Mean lightness of the inked pixels (darker than the paper) in each half.
        inks[cueing] = [float(part[part < 250].mean()) for part in (grey[:half], grey[half:])]
    top, bottom = inks[2]
    assert top > bottom + 30, inks
    assert abs(inks[0][0] - inks[0][1]) < 15, inks


# ---------------------------------------------------------------- ticks

def test_tick_symbol_for_neg_parallel(run, dem, tmp_path):
    from qgis.core import QgsMarkerLineSymbolLayer, QgsSimpleLineSymbolLayer

    path, _ = dem
    run(path, tmp_path, "ticks", VIEW=0, NEG_PARALLEL_SYMBOL=1)
    renderer = saved_renderer(tmp_path / "ticks_layout.gpkg")
    categories = renderer.categories()  # kept: owns the symbols
    symbols = {c.value(): c.symbol() for c in categories}
    ticks = symbols["-parallel"].symbolLayer(0)
    assert isinstance(ticks, QgsMarkerLineSymbolLayer)
    assert not ticks.rotateSymbols()  # upright, whatever the line's direction
    assert ticks.interval() > 0
    marker = ticks.subSymbol().symbolLayer(0)
    assert marker.shape() == marker.Shape.Line and marker.angle() == 0
    for value in ("+parallel", "+orthogonal", "-orthogonal", "horizon"):
        assert isinstance(symbols[value].symbolLayer(0), QgsSimpleLineSymbolLayer)
    # The default stays a solid line.
    run(path, tmp_path, "solid", VIEW=0)
    categories = saved_renderer(tmp_path / "solid_layout.gpkg").categories()
    solid = {c.value(): c.symbol() for c in categories}["-parallel"].symbolLayer(0)
    assert isinstance(solid, QgsSimpleLineSymbolLayer)


def vertical_run_share(ink, min_run):
    """Share of the ink pixels that lie in vertical runs of at least min_run pixels."""
    long_run = np.zeros_like(ink)
    for x in range(ink.shape[1]):
        column = np.concatenate(([False], ink[:, x], [False])).astype(np.int8)
        edges = np.flatnonzero(np.diff(column))
        for start, stop in zip(edges[0::2], edges[1::2]):
            if stop - start >= min_run:
                long_run[start:stop, x] = True
    return long_run.sum() / max(ink.sum(), 1)


def test_ticks_render_as_vertical_marks(run, write_dem, tmp_path):
    """Only -parallel strokes: drawn as ticks, most ink lies in upright runs about a tick long
    (1.2 mm, 14 pixels at 300 dpi); drawn as the default solid line, little of it does."""
    z = terrain(60, 60, seed=5)
    path = write_dem(tmp_path / "dem.tif", z, GT, 32610)
    shares = {}
    for symbol in (0, 1):
        run(path, tmp_path, f"t{symbol}", VIEW=0, NEG_PARALLEL_SYMBOL=symbol, HORIZON=False,
            DRAW_POS_PARALLEL=False, DRAW_POS_ORTHOGONAL=False, DRAW_NEG_ORTHOGONAL=False)
        ink = render(tmp_path / f"t{symbol}_layout.gpkg", width=1200, dpi=300) < 200
        shares[symbol] = vertical_run_share(ink, 10)
    assert shares[1] > 0.5 > 0.2 > shares[0], shares


# ---------------------------------------------------------------- plan-oblique recipe

def recipe_call(marker="plan-oblique-placelayer"):
    """The processing.run parameters of the recipe in docs/placement.md."""
    import ast

    text = RECIPES.read_text()
    found = re.search(r"<!-- " + re.escape(marker) + r' -->\s*```[a-z]*\n'
                      r'processing\.run\("(terrainsketch:placelayer)", (\{.*?\})\)\s*```',
                      text, re.S)
    assert found, f"docs/placement.md has no placelayer call marked {marker}"
    return found.group(1), ast.literal_eval(found.group(2))


def test_plan_oblique_recipe_lines_up_other_layers(run, write_dem, tmp_path):
    """The recipe (docs/placement.md): the south view with separation = cell size, layers
    placed with the recipe's own placelayer call: a point anywhere on the DEM lands at
    (x, y + VE (z - z_min)), z bilinear between the cell centres; a road along a row lands on
    that row's profile as the sketch drew it, wherever the sketch shows it."""
    import processing
    from qgis.core import QgsFeature, QgsGeometry, QgsPointXY, QgsVectorLayer

    z = terrain(30, 36, seed=9)
    path = write_dem(tmp_path / "dem.tif", z, GT, 32610)
    ve, cell = 2.0, 30.0
    log = Log()
    run(path, tmp_path, "po", log, VIEW=0, PROFILE_SEPARATION=cell, VERTICAL_EXAGGERATION=ve,
        TOL_POS_PARALLEL=30.0, TOL_NEG_PARALLEL=20.0)
    (z_min,) = [float(m.split("z_min of the layout) ")[1].rstrip(".")) for m in log.info
                if "z_min of the layout" in m]
    assert z_min == z.min()

    def centre(r, c):
        return GT[0] + (c + 0.5) * cell, GT[3] - (r + 0.5) * cell

    def bilinear(x, y):
        col = min(max((x - GT[0]) / cell - 0.5, 0), z.shape[1] - 1)
        row = min(max((GT[3] - y) / cell - 0.5, 0), z.shape[0] - 1)
        c0, r0 = min(int(col), z.shape[1] - 2), min(int(row), z.shape[0] - 2)
        tc, tr = col - c0, row - r0
        return ((1 - tr) * ((1 - tc) * z[r0, c0] + tc * z[r0, c0 + 1])
                + tr * ((1 - tc) * z[r0 + 1, c0] + tc * z[r0 + 1, c0 + 1]))

    towns = QgsVectorLayer("Point?crs=EPSG:32610&field=name:string", "towns", "memory")
    roads = QgsVectorLayer("LineString?crs=EPSG:32610&field=name:string", "roads", "memory")
    rng = np.random.default_rng(4)
    spots = [(GT[0] + rng.uniform(0, 36) * cell, GT[3] - rng.uniform(0, 30) * cell)
             for _ in range(60)] + [centre(r, c) for r in range(0, 30, 3) for c in range(1, 36, 4)]
    for i, (x, y) in enumerate(spots):
        f = QgsFeature(towns.fields())
        f.setAttributes(["town {0}".format(i)])
        f.setGeometry(QgsGeometry.fromPointXY(QgsPointXY(x, y)))
        towns.dataProvider().addFeatures([f])
    road_rows = (5, 17, 26)
    for r in road_rows:
        f = QgsFeature(roads.fields())
        f.setAttributes(["row {0}".format(r)])
        f.setGeometry(QgsGeometry.fromPolylineXY([QgsPointXY(*centre(r, 0)),
                                                 QgsPointXY(*centre(r, 35))]))
        roads.dataProvider().addFeatures([f])

    algorithm, call = recipe_call()
    placed = {}
    for name, layer, hidden in (("towns", towns, 1), ("roads", roads, 0)):
        params = dict(call, SKETCH=str(tmp_path / "po_layout.gpkg"), INPUT=layer,
                      OUTPUT=str(tmp_path / f"{name}_placed.gpkg"), HIDDEN=hidden,
                      LABEL_FIELD="name")
        processing.run(algorithm, params)
        placed[name] = [(f["name"], f["visible"], [(v.x(), v.y()) for v in f.geometry().vertices()])
                        for f in QgsVectorLayer(params["OUTPUT"], name, "ogr").getFeatures()]
    by_name = {name: pts for name, _, pts in placed["towns"]}
    assert len(by_name) == len(spots)
    for i, (x, y) in enumerate(spots):
        (px, py), = by_name["town {0}".format(i)]
        assert px == pytest.approx(x, abs=1e-6)
        assert py == pytest.approx(y + ve * (bilinear(x, y) - z_min), abs=1e-6)

    # Every layout vertex at a cell centre, by (profile from the front, column).
    _, layout = features(tmp_path / "po_layout.gpkg")
    drawn = {}
    for attrs, pts in layout:
        for x, y, _ in pts:
            c = (x - GT[0]) / cell - 0.5
            if abs(c - round(c)) < 1e-9:
                drawn[(attrs["profile"], int(round(c)))] = y
    n_rows = z.shape[0]
    hits = 0
    for name, visible, pts in placed["roads"]:
        r = int(name.split()[1])
        assert visible
        for x, y in pts:
            c = (x - GT[0]) / cell - 0.5
            assert y == pytest.approx(GT[3] - (r + 0.5) * cell + ve * (
                bilinear(x, GT[3] - (r + 0.5) * cell) - z_min), abs=1e-6)
            if abs(c - round(c)) < 1e-9 and (n_rows - 1 - r, int(round(c))) in drawn:
                assert drawn[(n_rows - 1 - r, int(round(c)))] == pytest.approx(y, abs=1e-9)
                hits += 1
    assert hits >= 20, hits


# ---------------------------------------------------------------- headless, real DEM

def ogr_lines(path):
    from osgeo import ogr

    ds = ogr.Open(str(path))
    layer = ds.GetLayer(0)
    out = []
    for f in layer:
        g = f.GetGeometryRef()
        out.append(({k: f.GetField(k) for k in SPEC_FIELDS}, np.array(g.GetPoints())))
    return out


def qgis_process_sketch(qgis_process, dem, out_dir, tag, **extra):
    params = parameters(dem, out_dir, tag, **extra)
    params = {k: ("true" if v is True else "false" if v is False else v)
              for k, v in params.items()}
    done, answer = qgis_process.run_json(ALG, **params)
    assert done.returncode == 0, done.stdout + done.stderr
    return answer


def inner_points(polyline, at=(0.01, 0.5, 0.99)):
    """Points inside each segment of a polyline, at the given fractions of its length."""
    a, b = polyline[:-1], polyline[1:]
    return np.concatenate([a + f * (b - a) for f in at])


def read_gdal(path):
    from osgeo import gdal

    ds = gdal.Open(str(path))
    band = ds.GetRasterBand(1)
    z = band.ReadAsArray().astype(float)
    if band.GetNoDataValue() is not None:
        z[z == band.GetNoDataValue()] = np.nan
    return z, ds.GetGeoTransform()


def test_qgis_process_azimuth_180_is_the_south_view(qgis_process, shared_data, tmp_path):
    dem = shared_data / "real" / "msh_2_nad83.tif"
    qgis_process_sketch(qgis_process, dem, tmp_path, "south", VIEW=0)
    qgis_process_sketch(qgis_process, dem, tmp_path, "az180", VIEW=4, AZIMUTH=180)
    for kind in ("strokes", "layout"):
        a = ogr_lines(tmp_path / f"south_{kind}.gpkg")
        b = ogr_lines(tmp_path / f"az180_{kind}.gpkg")
        assert len(a) == len(b) > 100
        for (fa, pa), (fb, pb) in zip(a, b):
            assert fa == fb
            np.testing.assert_array_equal(pa, pb)


@pytest.mark.parametrize("name, az, z_factor", [
    ("msh_2_nad83.tif", 135.0, 1.0), ("bigtujunga_crop600.tif", 30.0, 1.0),
    ("sanfranciscos.dem", 250.0, 0.3048)])
def test_qgis_process_rotated_views_of_real_dems(qgis_process, shared_data, tmp_path, name, az,
                                                 z_factor):
    """Headless on real DEMs (the San Francisco one in feet, with a nodata collar): the strokes
    lie on the DEM, at its elevations, never on nodata cells; the layout obeys the hidden-line
    rule in the rotated frame (the rotated grid recomputed here from the DEM with core.azimuth,
    the envelope of the nearer profiles by brute force)."""
    from terrain_sketch.core import azimuth, sketch

    dem = shared_data / "real" / name
    qgis_process_sketch(qgis_process, dem, tmp_path, "rot", VIEW=4, AZIMUTH=az,
                        Z_FACTOR=z_factor)
    z, gt = read_gdal(dem)
    x0, y1 = gt[0], gt[3]
    x1, y0 = gt[0] + z.shape[1] * gt[1], gt[3] + z.shape[0] * gt[5]
    strokes = ogr_lines(tmp_path / "rot_strokes.gpkg")
    assert len(strokes) > 100
    zm = z * z_factor
    for _, pts in strokes:
        assert np.all((pts[:, 0] >= x0 - 1e-6) & (pts[:, 0] <= x1 + 1e-6))
        assert np.all((pts[:, 1] >= y0 - 1e-6) & (pts[:, 1] <= y1 + 1e-6))
        assert np.all((pts[:, 2] >= np.nanmin(zm) - 1e-6) & (pts[:, 2] <= np.nanmax(zm) + 1e-6))

    rot = azimuth.plan(z.shape, gt, gt[1], -gt[5], az)
    zr, _ = azimuth.resample(rot, z)
    zv = zr[::-1] * z_factor
    sep = rot.cell_size / 5.0
    Y = y0 + (np.arange(zv.shape[0])[:, None] + 0.5) * sep + 3.0 * (zv - np.nanmin(zv))
    layout = ogr_lines(tmp_path / "rot_layout.gpkg")
    checked = 0
    for attrs, pts in layout[::5]:
        if attrs["stroke_type"] == sketch.HORIZON:
            continue
        # Points inside each segment of the part: at its ends the part may touch the end of a
        # nearer profile that stops there (nodata beyond), the closure layout.py documents.
        xy = inner_points(pts[:, :2])
        d = attrs["profile"]
        k = (xy[:, 0] - x0) / rot.cell_size - 0.5
        k0 = np.clip(np.floor(k).astype(int), 0, zv.shape[1] - 2)
        t = k - k0
        nearer = (1 - t) * Y[:d, k0] + t * Y[:d, k0 + 1]  # NaN where a segment is absent
        envelope = np.nanmax(np.vstack([nearer, np.full((1, len(xy)), -np.inf)]), axis=0)
        assert np.all(xy[:, 1] >= envelope - 1e-6), attrs
        checked += len(xy)
    assert checked > 1000
