"""The toolkit's algorithms end to end on crops of real DEMs: profiles, corecells,
toleranceguide, comparemethods, exportlayout, and the help of every algorithm.

Outputs are read back with OGR, GDAL, Qt's image reader and an XML parser and compared with
values recomputed here: the DEM's cells and geotransform, SPEC section 2's view rule, section
5's drawn heights, the ratings written by ratecells, and the sketch's own statistics.
"""
import csv
import math
import re
import subprocess
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from osgeo import gdal, osr

import toolkit_helpers as th

SOUTH, WEST, NORTH, EAST = 0, 1, 2, 3
SIGNS = (1, 1, -1, -1)
USES_PARALLEL = (True, False, False, True)
ALGORITHMS = ("ratecells", "sketch", "profiles", "corecells", "toleranceguide",
              "comparemethods", "exportlayout")


# ------------------------------------------------------------------------------ fixtures


@pytest.fixture(scope="module")
def bt(shared_data, tmp_path_factory):
    """A 120 x 100 crop of the Big Tujunga SRTM DEM (30 m cells, UTM 11N, integer metres)."""
    folder = tmp_path_factory.mktemp("bt")
    return th.crop(shared_data / "real" / "bigtujunga_crop600.tif", folder / "bt.tif",
                   200, 200, 120, 100)


@pytest.fixture(scope="module")
def geo(shared_data, tmp_path_factory):
    """A 60 x 50 crop of an SRTM3 tile in geographic WGS 84 (White Mountains, NH)."""
    folder = tmp_path_factory.mktemp("geo")
    return th.crop(shared_data / "real" / "N44W072.hgt", folder / "geo.tif", 500, 400, 60, 50)


@pytest.fixture()
def run(terrain_sketch_provider):
    import processing

    def run(name, params, feedback=None):
        return processing.run("terrainsketch:" + name, params, feedback=feedback)

    return run


@pytest.fixture()
def ratings(run, tmp_path):
    """ratings(dem, metric) -> (row rating, column rating) as ratecells writes them."""
    def rate(dem, metric=0):
        out = tmp_path / f"ratings_{metric}.tif"
        run("ratecells", {"INPUT": str(dem), "BAND": 1, "METRIC": metric, "Z_FACTOR": 1.0,
                          "OUTPUT": str(out)})
        ds = gdal.Open(str(out))
        return ds.GetRasterBand(1).ReadAsArray(), ds.GetRasterBand(2).ReadAsArray()
    return rate


class Dem:
    def __init__(self, path):
        ds = gdal.Open(str(path))
        self.z = ds.GetRasterBand(1).ReadAsArray().astype(np.float64)
        self.gt = ds.GetGeoTransform()
        self.wkt = ds.GetProjection()
        self.n_rows, self.n_cols = self.z.shape


def view_grid(a, view):
    """[row, col] -> [d, k] (SPEC section 2), written out again here."""
    return {SOUTH: a[::-1, :], NORTH: a[:, ::-1], WEST: a.T, EAST: a.T[::-1, ::-1]}[view]


def same_crs(wkt_a, wkt_b):
    a, b = osr.SpatialReference(), osr.SpatialReference()
    a.ImportFromWkt(wkt_a)
    b.ImportFromWkt(wkt_b)
    return bool(a.IsSame(b))


def epsg_of(wkt):
    srs = osr.SpatialReference()
    srs.ImportFromWkt(wkt)
    srs.AutoIdentifyEPSG()
    return srs.GetAuthorityCode(None)


def read_csv(path):
    with open(path, newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


# ------------------------------------------------------------------------------ the interface


def test_every_algorithm_is_in_the_toolbox_with_group_and_icon(terrain_sketch_provider,
                                                               qgis_app):
    from qgis.core import QgsProcessingAlgorithm
    from qgis.PyQt.QtSvg import QSvgRenderer

    for name in ALGORITHMS:
        alg = terrain_sketch_provider.algorithm(name)
        assert alg is not None, name
        assert alg.group() == "Terrain sketch" and alg.groupId() == "terrainsketch"
        assert not (alg.flags() & QgsProcessingAlgorithm.Flag.FlagHideFromToolbox)
        assert not (alg.flags() & QgsProcessingAlgorithm.Flag.FlagHideFromModeler)
        assert not alg.icon().isNull(), name
        path = alg.svgIconPath() if name not in ("ratecells", "sketch") else None
        if path:
            assert QSvgRenderer(path).isValid(), path
        assert isinstance(alg.createInstance(), type(alg))


# The words each parameter's help starts with, in bold, as the dialog labels it.
HELP_WORDS = {
    "INPUT": "Elevation model", "BAND": "Band", "METRIC": "Rating metric",
    "Z_FACTOR": "Z factor", "RATING": "Cell ratings", "VIEW": "View from",
    "TOLERANCE_MODE": "Tolerances as", "DRAW": "Draw", "TOL": "Tolerance", "EXTEND": "Extend",
    "SIMPLIFY_METHOD": "Simplify strokes with",
    "SIMPLIFY_TOLERANCE": "Stroke simplification tolerance",
    "VERTICAL_EXAGGERATION": "Vertical exaggeration", "PROFILE_SEPARATION": "Profile separation",
    "HORIZON": "Draw the horizon", "OUTPUT_STROKES": "Strokes on the map",
    "OUTPUT_LAYOUT": "Sketch layout", "OUTPUT": None, "EVERY_NTH": "Draw every n-th profile",
    "SHARES": "Shares of the cells", "OUTPUT_HTML": None, "OUTPUT_TABLE": None,
    "OUTPUT_LAYOUTS": "Sketches side by side", "LAYOUT": "Sketch layout",
    "LAYERS": "Other layers", "LAYERS_ABOVE": "Layers drawn above", "WIDTH": "Page width",
    "HEIGHT": "Page height",
    "MARGIN": "Margin", "DPI": "Resolution", "OUTPUT_PNG": "PNG file",
    "OUTPUT_SVG": "SVG file", "OUTPUT_PDF": "PDF file",
    "AZIMUTH": "Azimuth", "DEPTH_DETAIL": "Depth-dependent detail",
    "NEG_PARALLEL_SYMBOL": "Symbol of -parallel strokes", "DEPTH_CUEING": "Depth cueing",
}


@pytest.mark.parametrize("name", ALGORITHMS)
def test_help_explains_every_parameter(terrain_sketch_provider, name):
    alg = terrain_sketch_provider.algorithm(name)
    text = alg.shortHelpString()
    assert len(text) > 600 and "<h3>" in text
    for parameter in alg.parameterDefinitions():
        key = parameter.name()
        prefix = key.split("_")[0]
        words = HELP_WORDS.get(key, HELP_WORDS.get(prefix))
        if words is None:  # outputs named after what they are: their label is the words
            words = parameter.description().split(" (")[0]
        assert parameter.description().startswith(words), (key, parameter.description())
        assert "<b>" + words in text, (name, key, words)
    if any(p.name().startswith("EXTEND_") for p in alg.parameterDefinitions()):
        for rule in ("none", "minimal", "full"):
            assert "<i>{0}</i>".format(rule) in text
    if any(p.name().startswith("TOL_") for p in alg.parameterDefinitions()):
        assert "raising a tolerance" in text.lower()
        for stroke_type in th.TYPES:
            assert stroke_type in text


def test_shared_parameters_agree_with_the_sketch(terrain_sketch_provider):
    """corecells, toleranceguide, profiles and comparemethods define the parameters they
    share with sketch identically: name, type, label, default, options, bounds."""
    sketch = terrain_sketch_provider.algorithm("sketch")

    def describe(p):
        return (p.type(), p.description(), p.defaultValue(), int(p.flags()),
                getattr(p, "options", lambda: None)(), getattr(p, "minimum", lambda: None)(),
                getattr(p, "dataType", lambda: None)())

    reference = {p.name(): describe(p) for p in sketch.parameterDefinitions()}
    # the sketch's VIEW adds "any direction" (a resampled grid) after the four sides; the
    # toolkit offers the four sides, with the same labels and default
    sketch_view = sketch.parameterDefinition("VIEW")
    assert len(sketch_view.options()) >= 4
    shared = {"corecells": 23 - 8 + 1, "toleranceguide": 6, "profiles": 6,
              "comparemethods": 23}
    for name, expected in shared.items():
        alg = terrain_sketch_provider.algorithm(name)
        common = [p for p in alg.parameterDefinitions() if p.name() in reference]
        assert len(common) == expected, (name, [p.name() for p in common])
        for p in common:
            if p.name() == "VIEW":
                assert p.options() == sketch_view.options()[:4]
                assert describe(p)[:4] == reference["VIEW"][:4]
                continue
            assert describe(p) == reference[p.name()], (name, p.name())
    corecells = terrain_sketch_provider.algorithm("corecells")
    names = [p.name() for p in corecells.parameterDefinitions()]
    assert names[:7] == ["INPUT", "BAND", "METRIC", "Z_FACTOR", "RATING", "VIEW",
                         "TOLERANCE_MODE"]
    assert not any(n.startswith("EXTEND_") for n in names)


# ------------------------------------------------------------------------------ corecells


@pytest.mark.parametrize("view, mode, tolerances, depth_detail", [
    (SOUTH, 0, th.THESIS_SHARES, None), (WEST, 0, (4.0, 0.5, 2.0, 1.0), 0.0),
    (EAST, 1, (20000.0, 90000.0, 70000.0, 50000.0), None),
    (NORTH, 0, th.THESIS_SHARES, 2.0)])
def test_corecells_counts_equal_the_sketch_statistics(run, bt, tmp_path, view, mode,
                                                      tolerances, depth_detail):
    overrides = {"VIEW": view, "TOLERANCE_MODE": mode}
    if depth_detail is not None:  # optional in both: left out means 0
        overrides["DEPTH_DETAIL"] = depth_detail
    overrides.update({"TOL_" + k: t for k, t in zip(th.KEYS, tolerances)})
    sketch = run("sketch", th.sketch_params(bt, tmp_path / "s.gpkg", tmp_path / "l.gpkg",
                                            **overrides))
    cells = run("corecells", th.corecells_params(bt, tmp_path / "cc.gpkg", **overrides))
    features, _ = th.read_features(tmp_path / "cc.gpkg")
    counted = {t: 0 for t in th.TYPES}
    for attributes, _ in features:
        counted[attributes["stroke_type"]] += 1
    for key, stroke_type in zip(th.KEYS, th.TYPES):
        assert counted[stroke_type] == sketch["N_CORE_" + key] > 0, stroke_type
        assert cells["N_CORE_" + key] == sketch["N_CORE_" + key]
        assert cells["TOLERANCE_" + key] == sketch["TOLERANCE_" + key]
    if depth_detail:  # the raised tolerance keeps fewer cells than the share asked for
        assert sketch["N_CORE_POS_PARALLEL"] < round(0.025 * 120 * 100)


def test_corecells_points_are_cell_centres_with_their_ratings(run, bt, tmp_path, ratings):
    """Every point: at its cell's centre in the DEM's CRS, the ratings ratecells wrote for that
    cell, orthogonal = column rating and parallel = row rating from the west (SPEC 2), the
    type's rating beyond the tolerance on its side; and no core cell is missing."""
    dem = Dem(bt)
    row_rating, col_rating = ratings(bt)
    result = run("corecells", th.corecells_params(bt, tmp_path / "cc.gpkg", VIEW=WEST))
    features, wkt = th.read_features(tmp_path / "cc.gpkg")
    assert same_crs(wkt, dem.wkt)
    x0, dx, _, y0, _, dy = dem.gt
    seen = set()
    for attributes, points in features:
        r, c = attributes["row"], attributes["col"]
        i = th.TYPES.index(attributes["stroke_type"])
        (x, y), = [p[:2] for p in points]
        assert x == pytest.approx(x0 + (c + 0.5) * dx, abs=1e-6)
        assert y == pytest.approx(y0 + (r + 0.5) * dy, abs=1e-6)
        assert attributes["elevation"] == dem.z[r, c]
        assert attributes["orthogonal"] == col_rating[r, c]
        assert attributes["parallel"] == row_rating[r, c]
        used = row_rating[r, c] if USES_PARALLEL[i] else col_rating[r, c]
        assert attributes["rating"] == used
        assert SIGNS[i] * used > result["TOLERANCE_" + th.KEYS[i]]
        # view indices: from the west profile d is column d, cell k is row k (SPEC 2)
        assert (attributes["profile"], attributes["cell"]) == (c, r)
        seen.add((i, r, c))
    for i, key in enumerate(th.KEYS):
        used = row_rating if USES_PARALLEL[i] else col_rating
        want = set(zip(*np.nonzero(SIGNS[i] * used > result["TOLERANCE_" + key])))
        assert {(r, c) for j, r, c in seen if j == i} == want


def test_corecells_on_a_geographic_dem_stay_in_degrees(run, geo, tmp_path):
    dem = Dem(geo)
    run("corecells", th.corecells_params(geo, tmp_path / "cc.gpkg"))
    features, wkt = th.read_features(tmp_path / "cc.gpkg")
    assert epsg_of(wkt) == "4326" and features
    x0, dx, _, y0, _, dy = dem.gt
    for attributes, points in features[::25]:
        x, y = points[0][:2]
        assert x == pytest.approx(x0 + (attributes["col"] + 0.5) * dx, abs=1e-9)
        assert y == pytest.approx(y0 + (attributes["row"] + 0.5) * dy, abs=1e-9)


def test_corecells_style_and_switched_off_types(run, bt, tmp_path):
    from qgis.core import QgsVectorLayer

    result = run("corecells", th.corecells_params(bt, tmp_path / "cc.gpkg",
                                                  DRAW_POS_ORTHOGONAL=False))
    layer = QgsVectorLayer(str(tmp_path / "cc.gpkg"), "cc", "ogr")
    renderer = layer.renderer()
    assert renderer.type() == "categorizedSymbol" and renderer.classAttribute() == "stroke_type"
    categories = {c.value(): c.symbol().clone() for c in renderer.categories()}
    assert set(categories) == set(th.TYPES)
    # convex filled black, concave hollow (figure 4.3)
    assert categories["+parallel"].color().alpha() == 255
    assert categories["-parallel"].color().alpha() == 0
    assert result["N_CORE_POS_ORTHOGONAL"] == 0
    assert {f["stroke_type"] for f in layer.getFeatures()} == {"+parallel", "-orthogonal",
                                                               "-parallel"}


def test_corecells_refuses_all_types_off(run, bt, tmp_path):
    from qgis.core import QgsProcessingException

    off = {"DRAW_" + k: False for k in th.KEYS}
    with pytest.raises(QgsProcessingException, match="DRAW_"):
        run("corecells", th.corecells_params(bt, tmp_path / "cc.gpkg", **off))
    assert not (tmp_path / "cc.gpkg").exists()


# ------------------------------------------------------------------------------ profiles


def drawn_heights(dem, view, ve, separation):
    """SPEC section 5 written out: Y = Y0 + (d + 0.5) * sep + VE * (z - z_min), and X of the
    cell centres, for a projected DEM in metres."""
    x0, dx, _, y0, _, dy = dem.gt
    z = view_grid(dem.z, view)
    along = dx if view in (SOUTH, NORTH) else -dy
    lower_left = (x0, y0 + dem.n_rows * dy)
    Y = lower_left[1] + (np.arange(z.shape[0])[:, None] + 0.5) * separation + ve * (
        z - dem.z.min())
    X = lower_left[0] + (np.arange(z.shape[1]) + 0.5) * along
    return X, Y


@pytest.mark.parametrize("view, step", [(SOUTH, 1), (WEST, 3), (NORTH, 2)])
def test_profiles_lie_on_the_drawn_profiles(run, bt, tmp_path, view, step):
    dem = Dem(bt)
    out = tmp_path / "p.gpkg"
    result = run("profiles", th.profiles_params(bt, out, VIEW=view, EVERY_NTH=step,
                                                VERTICAL_EXAGGERATION=2.0,
                                                PROFILE_SEPARATION=9.0))
    features, wkt = th.read_features(out)
    assert same_crs(wkt, dem.wkt)
    X, Y = drawn_heights(dem, view, 2.0, 9.0)
    n_profiles = Y.shape[0]
    assert result["N_PROFILES"] == len(range(0, n_profiles, step))
    assert result["SEPARATION"] == 9.0
    profiles_seen = set()
    for attributes, points in features:
        d = attributes["profile"]
        assert d % step == 0
        assert (attributes["first_cell"], attributes["last_cell"]) == (0, Y.shape[1] - 1)
        xy = np.array(points)[:, :2]
        assert np.all(np.diff(xy[:, 0]) > 0)  # left to right
        np.testing.assert_allclose(xy[:, 1], np.interp(xy[:, 0], X, Y[d]), atol=1e-6)
        profiles_seen.add(d)
    assert 0 in profiles_seen and len(profiles_seen) > n_profiles // step // 2
    # the front profile is never hidden: one feature over the whole width
    front = [np.array(p) for a, p in features if a["profile"] == 0]
    assert len(front) == 1
    assert front[0][0, 0] == pytest.approx(X[0]) and front[0][-1, 0] == pytest.approx(X[-1])


def test_profiles_horizon_is_the_sketchs(run, bt, tmp_path):
    """Every profile drawn: the most distant one's visible parts are the sketch's horizon."""
    common = {"VIEW": EAST, "VERTICAL_EXAGGERATION": 3.0, "PROFILE_SEPARATION": 0.0}
    run("sketch", th.sketch_params(bt, tmp_path / "s.gpkg", tmp_path / "l.gpkg", **common))
    run("profiles", th.profiles_params(bt, tmp_path / "p.gpkg", **common))
    sketch_features, _ = th.read_features(tmp_path / "l.gpkg")
    horizon = sorted(tuple(p) for a, p in sketch_features if a["stroke_type"] == "horizon")
    features, _ = th.read_features(tmp_path / "p.gpkg")
    last = max(a["profile"] for a, _ in sketch_features)
    mine = sorted(tuple(p) for a, p in features if a["profile"] == last)
    assert horizon and mine == horizon


def test_profiles_of_a_geographic_dem_are_drawn_in_utm(run, geo, tmp_path):
    run("profiles", th.profiles_params(geo, tmp_path / "p.gpkg", EVERY_NTH=5))
    features, wkt = th.read_features(tmp_path / "p.gpkg")
    centre_lon = Dem(geo).gt[0] + 30 * Dem(geo).gt[1]
    assert centre_lon == pytest.approx(-71.557, abs=0.01)
    assert epsg_of(wkt) == "32619"  # zone 19 runs from 72 to 66 deg W
    xs = [x for _, points in features for x, *_ in points]
    # 60 cells of 3" at 44 deg N are about 60 * 66.7 m = 4 km wide
    assert 3800 < max(xs) - min(xs) < 4200


def test_profiles_style_is_black_and_thin(run, bt, tmp_path):
    from qgis.core import QgsVectorLayer

    run("profiles", th.profiles_params(bt, tmp_path / "p.gpkg"))
    layer = QgsVectorLayer(str(tmp_path / "p.gpkg"), "p", "ogr")
    assert layer.renderer().type() == "singleSymbol"
    symbol = layer.renderer().symbol()
    assert symbol.color().name() == "#000000" and 0 < symbol.width() <= 0.5


# ------------------------------------------------------------------------------ toleranceguide


def test_guide_table_agrees_with_the_share_mode(run, bt, tmp_path, ratings):
    """The table's tolerance for share s is core.corecells.tolerance_for_share, the sketch
    takes that same tolerance for s (its TOLERANCE_ output), and n_core counts the cells."""
    from terrain_sketch.core.corecells import tolerance_for_share

    row_rating, col_rating = ratings(bt)
    shares = "0.5, 0.9, 1, 1.3, 2.5, 5"
    run("toleranceguide", th.guide_params(bt, tmp_path / "g.html", tmp_path / "g.csv",
                                          VIEW=WEST, SHARES=shares))
    rows = read_csv(tmp_path / "g.csv")
    assert len(rows) == 4 * 6
    sketch = run("sketch", th.sketch_params(bt, tmp_path / "s.gpkg", tmp_path / "l.gpkg",
                                            VIEW=WEST))
    n_valid = row_rating.size
    for row in rows:
        i = th.TYPES.index(row["stroke_type"])
        share = float(row["share"])
        # from the west the parallel rating is the row rating (SPEC 2)
        used = row_rating if USES_PARALLEL[i] else col_rating
        tolerance = float(row["tolerance"])
        assert tolerance == tolerance_for_share(used, SIGNS[i], share)
        assert int(row["n_core"]) == int(np.sum(SIGNS[i] * used > tolerance))
        assert float(row["core_share"]) == pytest.approx(100.0 * int(row["n_core"]) / n_valid)
        if share == th.THESIS_SHARES[i]:
            assert tolerance == sketch["TOLERANCE_" + th.KEYS[i]]
            assert int(row["n_core"]) == sketch["N_CORE_" + th.KEYS[i]]
    # raising the share lowers the tolerance (more cells kept)
    for stroke_type in th.TYPES:
        tolerances = [float(r["tolerance"]) for r in rows if r["stroke_type"] == stroke_type]
        assert all(a > b for a, b in zip(tolerances, tolerances[1:]))


def test_guide_chart_page(run, bt, tmp_path):
    run("toleranceguide", th.guide_params(bt, tmp_path / "g.html", tmp_path / "g.gpkg",
                                          SHARES="1, 2.5"))
    text = (tmp_path / "g.html").read_text(encoding="utf-8")
    assert text.startswith("<!DOCTYPE html>") and "Plotly.newPlot" in text
    for stroke_type in th.TYPES:
        assert '"name":"{0}"'.format(stroke_type) in text.replace(" ", "")
    features, _ = th.read_features(tmp_path / "g.gpkg")
    assert len(features) == 8 and all(points is None for _, points in features)
    # the page's table prints every row's tolerance and count
    for attributes, _ in features:
        tolerance = attributes["tolerance"]
        assert "{0:.6g} ({1})".format(tolerance, attributes["n_core"]) in text


def test_guide_with_ratings_from_ratecells_gives_the_same_table(run, bt, tmp_path):
    run("ratecells", {"INPUT": str(bt), "BAND": 1, "METRIC": 0, "Z_FACTOR": 1.0,
                      "OUTPUT": str(tmp_path / "r.tif")})
    run("toleranceguide", th.guide_params(bt, tmp_path / "a.html", tmp_path / "a.csv"))
    run("toleranceguide", th.guide_params(bt, tmp_path / "b.html", tmp_path / "b.csv",
                                          RATING=str(tmp_path / "r.tif")))
    assert read_csv(tmp_path / "a.csv") == read_csv(tmp_path / "b.csv")


def test_guide_refuses_bad_shares_and_writes_nothing(run, bt, tmp_path):
    from qgis.core import QgsProcessingException

    with pytest.raises(QgsProcessingException, match="SHARES"):
        run("toleranceguide", th.guide_params(bt, tmp_path / "g.html", tmp_path / "g.csv",
                                              SHARES="1, lots"))
    assert not (tmp_path / "g.html").exists() and not (tmp_path / "g.csv").exists()


# ------------------------------------------------------------------------------ comparemethods


def test_compare_methods_equals_three_sketches(run, bt, tmp_path):
    """Same core-cell count per type for all three metrics, and each method's numbers are
    those of terrainsketch:sketch run with that metric and the same parameters."""
    run("comparemethods", th.compare_params(bt, tmp_path / "c.html", tmp_path / "c.csv",
                                            tmp_path / "c.gpkg", VIEW=NORTH))
    rows = read_csv(tmp_path / "c.csv")
    assert [r["stroke_type"] for r in rows] == (list(th.TYPES) + ["total"]) * 3
    metrics = ["effective area", "perpendicular distance", "Douglas-Peucker"]
    assert [r["metric"] for r in rows[::5]] == metrics
    n_valid = Dem(bt).z.size
    for i, stroke_type in enumerate(th.TYPES):
        counts = {int(r["n_core"]) for r in rows if r["stroke_type"] == stroke_type}
        assert counts == {round(th.THESIS_SHARES[i] / 100 * n_valid)}
    text = (tmp_path / "c.html").read_text(encoding="utf-8")
    for m, metric in enumerate(metrics):
        stats = run("sketch", th.sketch_params(bt, tmp_path / f"s{m}.gpkg",
                                               tmp_path / f"l{m}.gpkg", METRIC=m, VIEW=NORTH))
        mine = rows[5 * m:5 * m + 5]
        for key, row in zip(th.KEYS, mine):
            assert float(row["tolerance"]) == pytest.approx(stats["TOLERANCE_" + key],
                                                            rel=1e-12)
            assert int(row["n_strokes"]) == stats["N_STROKES_" + key]
            assert int(row["n_cells"]) == stats["N_STROKE_CELLS_" + key]
            assert "{0} ({1})".format(row["n_strokes"], row["n_cells"]) in text
        total = mine[4]
        assert int(total["n_cells"]) == sum(stats["N_STROKE_CELLS_" + k] for k in th.KEYS)
        assert float(total["cell_share"]) == pytest.approx(100 * int(total["n_cells"]) / n_valid)
        # the side-by-side layer: this metric's sketch, shifted right by m widths and a gap
        sketch_layout, _ = th.read_features(tmp_path / f"l{m}.gpkg")
        side, _ = th.read_features(tmp_path / "c.gpkg")
        width = 120 * 30.0
        shifted = sorted(tuple((x + m * width * 1.1, y) for x, y, *_ in p)
                         for _, p in sketch_layout)
        here = sorted(tuple((x, y) for x, y, *_ in p) for a, p in side if a["metric"] == metric)
        assert len(here) == len(shifted)
        np.testing.assert_allclose(np.concatenate([np.array(p) for p in here]),
                                   np.concatenate([np.array(p) for p in shifted]), atol=1e-6)
    # the methods differ in what they draw (else there would be nothing to compare)
    assert len({r["n_cells"] for r in rows if r["stroke_type"] == "total"}) > 1


def test_compare_methods_value_mode_takes_effective_areas(run, bt, tmp_path):
    tolerances = (20000.0, 90000.0, 70000.0, 50000.0)
    params = th.compare_params(bt, tmp_path / "c.html", tmp_path / "c.csv", TOLERANCE_MODE=1)
    params.update({"TOL_" + k: t for k, t in zip(th.KEYS, tolerances)})
    run("comparemethods", params)
    rows = read_csv(tmp_path / "c.csv")
    area = rows[:4]
    assert [float(r["tolerance"]) for r in area] == list(tolerances)
    for i, stroke_type in enumerate(th.TYPES):
        counts = {r["n_core"] for r in rows if r["stroke_type"] == stroke_type}
        assert len(counts) == 1, (stroke_type, counts)
    assert not (tmp_path / "c.gpkg").exists()  # the layouts are optional


# ------------------------------------------------------------------------------ exportlayout


SVG = "{http://www.w3.org/2000/svg}"


@pytest.fixture()
def layout(run, bt, tmp_path):
    """A sketch layout of the crop (GeoPackage with its style) and its profiles."""
    run("sketch", th.sketch_params(bt, tmp_path / "s.gpkg", tmp_path / "l.gpkg"))
    run("profiles", th.profiles_params(bt, tmp_path / "p.gpkg", EVERY_NTH=4))
    return tmp_path / "l.gpkg", tmp_path / "p.gpkg"


def svg_strokes(path):
    root = ET.parse(path).getroot()
    paths = list(root.iter(SVG + "path"))
    images = list(root.iter(SVG + "image"))

    def stroke_of(element):
        while element is not None:
            if element.get("stroke") not in (None, "none"):
                return element.get("stroke")
            element = parents.get(element)
        return None

    parents = {child: parent for parent in root.iter() for child in parent}
    return paths, images, [stroke_of(p) for p in paths]


def gpkg_content(path):
    """Every table's rows, read-only: QGIS may switch a GeoPackage's journal mode when it
    opens and closes it (a header byte), which is not a change of its content."""
    import sqlite3

    connection = sqlite3.connect("file:{0}?mode=ro".format(path), uri=True)
    try:
        return [line for line in connection.iterdump() if not line.startswith("PRAGMA")]
    finally:
        connection.close()


def test_export_svg_keeps_strokes_as_vector_paths(run, layout, tmp_path):
    sketch_layout, _ = layout
    before = gpkg_content(sketch_layout)
    result = run("exportlayout", th.export_params(sketch_layout, svg=tmp_path / "x.svg"))
    assert result == {"OUTPUT_SVG": str(tmp_path / "x.svg")}
    assert gpkg_content(sketch_layout) == before  # the input is not modified
    paths, images, strokes = svg_strokes(tmp_path / "x.svg")
    features, _ = th.read_features(sketch_layout)
    assert images == []  # nothing rasterised
    assert len(paths) >= len(features) > 100
    root = ET.parse(tmp_path / "x.svg").getroot()
    # the page's size, to the pixel at the resolution (150 dpi here)
    assert root.get("width").endswith("mm") and root.get("height").endswith("mm")
    assert float(root.get("width")[:-2]) == pytest.approx(180, abs=25.4 / 150)
    assert float(root.get("height")[:-2]) == pytest.approx(120, abs=25.4 / 150)
    # the thesis's symbolism: black strokes and grey (dotted) valleys
    assert "#000000" in strokes and "#808080" in strokes


def test_export_png_and_pdf_at_size_and_resolution(run, layout, tmp_path):
    from qgis.PyQt.QtGui import QImage

    sketch_layout, profiles = layout
    run("exportlayout", th.export_params(sketch_layout, png=tmp_path / "x.png",
                                         pdf=tmp_path / "x.pdf", layers=[str(profiles)],
                                         WIDTH=160.0, HEIGHT=100.0, DPI=200))
    image = QImage(str(tmp_path / "x.png"))
    # page size times resolution (QGIS rounds down: 1259.8 -> 1259 pixels)
    assert image.width() == pytest.approx(160 / 25.4 * 200, abs=1)
    assert image.height() == pytest.approx(100 / 25.4 * 200, abs=1)
    pixels = np.array([[image.pixelColor(x, y).lightness() for x in range(0, image.width(), 3)]
                       for y in range(0, image.height(), 3)])
    assert pixels[:5, :].min() == 255 and pixels[:, :5].min() == 255  # white margin
    dark = np.mean(pixels < 100)
    assert 0.005 < dark < 0.5
    pdf = (tmp_path / "x.pdf").read_bytes()
    assert pdf.startswith(b"%PDF")
    box = re.search(rb"/MediaBox\s*\[\s*0\s+0\s+([\d.]+)\s+([\d.]+)\s*\]", pdf)
    assert box, "no MediaBox"
    assert float(box.group(1)) == pytest.approx(160 / 25.4 * 72, abs=1.0)
    assert float(box.group(2)) == pytest.approx(100 / 25.4 * 72, abs=1.0)
    assert b"/Subtype /Image" not in pdf and b"/Subtype/Image" not in pdf


def test_export_extra_layers_add_paths(run, layout, tmp_path):
    sketch_layout, profiles = layout
    run("exportlayout", th.export_params(sketch_layout, svg=tmp_path / "a.svg"))
    run("exportlayout", th.export_params(sketch_layout, svg=tmp_path / "b.svg",
                                         layers=[str(profiles)]))
    profile_features, _ = th.read_features(profiles)
    alone, _, _ = svg_strokes(tmp_path / "a.svg")
    both, _, _ = svg_strokes(tmp_path / "b.svg")
    assert len(both) >= len(alone) + len(profile_features)


def test_export_styles_a_sketch_layer_that_has_no_style(run, layout, tmp_path):
    sketch_layout, _ = layout
    bare = tmp_path / "bare.geojson"
    subprocess.run(["ogr2ogr", "-q", "-f", "GeoJSON", str(bare), str(sketch_layout), "l"],
                   check=True)
    assert not bare.with_suffix(".qml").exists()
    run("exportlayout", th.export_params(bare, svg=tmp_path / "x.svg"))
    _, _, strokes = svg_strokes(tmp_path / "x.svg")
    assert "#808080" in strokes and "#000000" in strokes


def test_export_needs_an_output_and_room(run, layout, tmp_path):
    from qgis.core import QgsProcessingException

    sketch_layout, _ = layout
    with pytest.raises(QgsProcessingException, match="OUTPUT_PNG"):
        run("exportlayout", th.export_params(sketch_layout))
    with pytest.raises(QgsProcessingException, match="MARGIN"):
        run("exportlayout", th.export_params(sketch_layout, png=tmp_path / "x.png",
                                             MARGIN=60.0))
    assert not (tmp_path / "x.png").exists()


# ------------------------------------------------------------------------------ qgis_process


def test_toolkit_through_qgis_process(qgis_process, bt, tmp_path):
    """Headless, every parameter given: corecells counts, the guide's table, a comparison, a
    profile drawing and its SVG export."""
    done, answer = qgis_process.run_json("terrainsketch:corecells", **th.qgis_process_args(
        th.corecells_params(bt, tmp_path / "cc.gpkg")))
    assert done.returncode == 0, done.stdout + done.stderr
    features, _ = th.read_features(tmp_path / "cc.gpkg")
    assert len(features) == sum(answer["results"]["N_CORE_" + k] for k in th.KEYS) > 0

    done, _ = qgis_process.run_json("terrainsketch:toleranceguide", **th.qgis_process_args(
        th.guide_params(bt, tmp_path / "g.html", tmp_path / "g.csv")))
    assert done.returncode == 0, done.stdout + done.stderr
    assert len(read_csv(tmp_path / "g.csv")) == 24

    done, _ = qgis_process.run_json("terrainsketch:comparemethods", **th.qgis_process_args(
        th.compare_params(bt, tmp_path / "c.html", tmp_path / "c.csv")))
    assert done.returncode == 0, done.stdout + done.stderr
    assert len(read_csv(tmp_path / "c.csv")) == 15

    done, answer = qgis_process.run_json("terrainsketch:profiles", **th.qgis_process_args(
        th.profiles_params(bt, tmp_path / "p.gpkg", EVERY_NTH=2)))
    assert done.returncode == 0, done.stdout + done.stderr
    assert answer["results"]["N_PROFILES"] == 50

    done, _ = qgis_process.run_json("terrainsketch:exportlayout", **th.qgis_process_args(
        th.export_params(tmp_path / "p.gpkg", svg=tmp_path / "p.svg", png=tmp_path / "p.png")))
    assert done.returncode == 0, done.stdout + done.stderr
    paths, images, _ = svg_strokes(tmp_path / "p.svg")
    assert len(paths) > 50 and not images
    assert (tmp_path / "p.png").stat().st_size > 10000


def test_no_nan_tolerance_rows_in_the_guide(run, bt, tmp_path):
    run("toleranceguide", th.guide_params(bt, tmp_path / "g.html", tmp_path / "g.csv",
                                          SHARES="0, 100"))
    rows = read_csv(tmp_path / "g.csv")
    for row in rows:
        assert math.isfinite(float(row["tolerance"]))
        if float(row["share"]) == 0:
            assert int(row["n_core"]) == 0


# ------------------------------------------------------------------------------ modeller


def test_a_model_draws_profiles_and_prints_them(terrain_sketch_provider, bt, tmp_path):
    """The modeller can chain the toolkit: DEM -> profiles -> exportlayout (an SVG)."""
    from qgis.core import (
        QgsProcessingContext,
        QgsProcessingFeedback,
        QgsProcessingModelAlgorithm,
        QgsProcessingModelChildAlgorithm,
        QgsProcessingModelChildParameterSource as Source,
        QgsProcessingModelOutput,
        QgsProcessingModelParameter,
        QgsProcessingParameterRasterLayer,
    )

    model = QgsProcessingModelAlgorithm("profiles to print", "tests")
    model.addModelParameter(QgsProcessingParameterRasterLayer("DEM", "DEM"),
                            QgsProcessingModelParameter("DEM"))
    profiles = QgsProcessingModelChildAlgorithm("terrainsketch:profiles")
    profiles.setChildId("profiles")
    profiles.addParameterSources("INPUT", [Source.fromModelParameter("DEM")])
    for name, value in (("BAND", 1), ("Z_FACTOR", 1.0), ("VIEW", WEST), ("EVERY_NTH", 3),
                        ("VERTICAL_EXAGGERATION", 3.0), ("PROFILE_SEPARATION", 0.0)):
        profiles.addParameterSources(name, [Source.fromStaticValue(value)])
    model.addChildAlgorithm(profiles)
    export = QgsProcessingModelChildAlgorithm("terrainsketch:exportlayout")
    export.setChildId("export")
    export.addParameterSources("LAYOUT", [Source.fromChildOutput("profiles", "OUTPUT")])
    for name, value in (("WIDTH", 150.0), ("HEIGHT", 100.0), ("MARGIN", 5.0), ("DPI", 100)):
        export.addParameterSources(name, [Source.fromStaticValue(value)])
    output = QgsProcessingModelOutput("SVG", "SVG")
    output.setChildId("export")
    output.setChildOutputName("OUTPUT_SVG")
    export.setModelOutputs({"SVG": output})
    model.addChildAlgorithm(export)
    model.updateDestinationParameters()
    assert profiles.algorithm() is not None and export.algorithm() is not None

    svg = tmp_path / "model.svg"
    context, feedback = QgsProcessingContext(), QgsProcessingFeedback()
    results, ok = model.run({"DEM": str(bt), "export:SVG": str(svg)}, context, feedback)
    assert ok
    paths, images, _ = svg_strokes(svg)
    assert len(paths) > 40 and images == []  # 120 columns from the west: 40 profiles drawn
