"""terrainsketch:sketch end to end: processing.run, qgis_process, a modeller model, real DEMs.

Every check reads the written files back (OGR for geometry and fields, a freshly opened
QgsVectorLayer for styles) and compares them with what SPEC sections 2 to 6 and 8 say they must
be, recomputed here from the DEM with NumPy: the views, the stroke spans (an independent
loop-based implementation of section 4), the drawn heights of section 5 and the hidden-line
envelope.  Ratings come from ``ratecells`` (tested against the reference in its own tests).
"""
import math
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest
from osgeo import gdal, ogr, osr

ALG = "terrainsketch:sketch"
TYPES = ("+parallel", "+orthogonal", "-orthogonal", "-parallel")
KEYS = ("POS_PARALLEL", "POS_ORTHOGONAL", "NEG_ORTHOGONAL", "NEG_PARALLEL")
SIGNS = (1, 1, -1, -1)
USES_PARALLEL = (True, False, False, True)
SOUTH, WEST, NORTH, EAST = 0, 1, 2, 3
NONE, MINIMAL, FULL = 0, 1, 2
FIELDS = ["stroke_type", "profile", "first_cell", "last_cell", "n_cells", "n_core", "max_rating"]
STATS = ("TOLERANCE", "N_CORE", "CORE_SHARE", "N_STROKES", "N_STROKE_CELLS")

# SPEC section 8 / thesis tables 4.2 and 4.3, written out here independently of the plugin.
THESIS_SHARES = (2.5, 0.9, 1.0, 1.3)
THESIS_LEFT = (FULL, NONE, MINIMAL, FULL)
THESIS_RIGHT = (FULL, MINIMAL, NONE, FULL)

# Layout coordinates are map coordinates (millions of metres): allow rounding of ~1e-9 relative.
ON_PROFILE = 1e-6  # metres: a layout vertex lies on its drawn profile
HIDDEN = 1e-6  # metres: a layout vertex may lie this much below a nearer profile
VISIBLE_MARGIN = 1e-3  # metres: a stroke point this far above all nearer profiles must be drawn


def defaults(dem, strokes, layout, **overrides):
    """Every parameter of the algorithm, at SPEC's defaults unless overridden."""
    params = {"INPUT": str(dem), "BAND": 1, "METRIC": 0, "Z_FACTOR": 1.0, "RATING": None,
              "VIEW": SOUTH, "TOLERANCE_MODE": 0}
    for i, key in enumerate(KEYS):
        params.update({"DRAW_" + key: True, "TOL_" + key: THESIS_SHARES[i],
                       "EXTEND_LEFT_" + key: THESIS_LEFT[i],
                       "EXTEND_RIGHT_" + key: THESIS_RIGHT[i]})
    params.update({"SIMPLIFY_METHOD": 0, "SIMPLIFY_TOLERANCE": 0.0, "VERTICAL_EXAGGERATION": 3.0,
                   "PROFILE_SEPARATION": 0.0, "HORIZON": True, "OUTPUT_STROKES": str(strokes),
                   "OUTPUT_LAYOUT": str(layout)})
    params.update(overrides)
    return params


def crop(source, tmp_path, name, x, y, width, height):
    out = tmp_path / name
    subprocess.run(["gdal_translate", "-q", "-srcwin", str(x), str(y), str(width), str(height),
                    str(source), str(out)], check=True)
    return out


# ------------------------------------------------------------------------------ fixtures


@pytest.fixture()
def run_sketch(terrain_sketch_provider):
    """processing.run(ALG, params) with a feedback that keeps the log: (results, log text)."""
    import processing

    def run(params, feedback=None):
        feedback = feedback or LogFeedback()
        results = processing.run(ALG, params, feedback=feedback)
        return results, "\n".join(feedback.lines)

    return run


@pytest.fixture()
def rate(terrain_sketch_provider):
    """rate(dem, out, metric, z_factor) -> (row rating, column rating) written by ratecells."""
    import processing

    def run(dem, out, metric=0, z_factor=1.0):
        processing.run("terrainsketch:ratecells", {"INPUT": str(dem), "BAND": 1, "METRIC": metric,
                                                   "Z_FACTOR": z_factor, "OUTPUT": str(out)})
        ds = gdal.Open(str(out))
        return ds.GetRasterBand(1).ReadAsArray(), ds.GetRasterBand(2).ReadAsArray()

    return run


def _log_feedback_class():
    from qgis.core import QgsProcessingFeedback

    class Log(QgsProcessingFeedback):
        def __init__(self):
            super().__init__()
            self.lines = []

        def pushInfo(self, info):  # noqa: N802 (QGIS's name)
            self.lines.append(info)
            super().pushInfo(info)

        def pushWarning(self, warning):  # noqa: N802
            self.lines.append(warning)
            super().pushWarning(warning)

    return Log


def LogFeedback():  # noqa: N802 (a class made on first use: qgis.core needs the app first)
    return _log_feedback_class()()


# ------------------------------------------------------------------------------ reading back


class Dem:
    """The DEM as GDAL reads it, with elevations times the z factor (NaN at nodata)."""

    def __init__(self, path, z_factor=1.0):
        ds = gdal.Open(str(path))
        band = ds.GetRasterBand(1)
        raw = band.ReadAsArray().astype(np.float64)
        valid = np.isfinite(raw)
        nodata = band.GetNoDataValue()
        if nodata is not None and not math.isnan(nodata):
            valid &= raw != nodata
        self.z = np.where(valid, raw * z_factor, np.nan)
        self.valid = valid
        self.gt = ds.GetGeoTransform()
        self.wkt = ds.GetProjection()
        self.n_rows, self.n_cols = raw.shape
        x0, dx, _, y0, _, dy = self.gt
        self.extent = (x0, y0 + self.n_rows * dy, x0 + self.n_cols * dx, y0)  # xmin ymin xmax ymax


def view_grid(a, view):
    """[row, col] -> [d, k]: d from the front, k from the viewer's left (SPEC section 2)."""
    return {SOUTH: a[::-1, :], NORTH: a[:, ::-1], WEST: a.T, EAST: a.T[::-1, ::-1]}[view]


def rows_are_profiles(view):
    return view in (SOUTH, NORTH)


def map_xy(dem, view, d, u):
    """Map coordinates of position u (cell k's centre at k + 0.5) on profile d."""
    d = np.asarray(d, dtype=float)
    u = np.asarray(u, dtype=float)
    col, row = {SOUTH: (u, dem.n_rows - d - 0.5), NORTH: (dem.n_cols - u, d + 0.5),
                WEST: (d + 0.5, u), EAST: (dem.n_cols - d - 0.5, dem.n_rows - u)}[view]
    x0, dx, _, y0, _, dy = dem.gt
    return x0 + col * dx, y0 + row * dy


def u_on_map(dem, view, x, y):
    """The inverse of map_xy along the profile: position u from map coordinates."""
    x0, dx, _, y0, _, dy = dem.gt
    col, row = (np.asarray(x) - x0) / dx, (np.asarray(y) - y0) / dy
    return {SOUTH: col, NORTH: dem.n_cols - col, WEST: row, EAST: dem.n_rows - row}[view]


def read_layer(path):
    """(fields [(name, OGR type name)], geometry type, SRS, features) of a written output."""
    ds = ogr.Open(str(path))
    assert ds is not None, f"no vector file at {path}"
    layers = [ds.GetLayer(i) for i in range(ds.GetLayerCount())]
    layers = [lyr for lyr in layers if lyr.GetName() != "layer_styles"]
    assert len(layers) == 1, [lyr.GetName() for lyr in layers]
    layer = layers[0]
    defn = layer.GetLayerDefn()
    fields = [(defn.GetFieldDefn(i).GetName(), defn.GetFieldDefn(i).GetTypeName())
              for i in range(defn.GetFieldCount())]
    features = []
    for f in layer:
        row = {name: f.GetField(name) for name, _ in fields}
        geom = f.GetGeometryRef()
        assert geom.GetGeometryType() in (ogr.wkbLineString, ogr.wkbLineString25D), \
            geom.GetGeometryName()
        row["points"] = np.array(geom.GetPoints(), dtype=float)
        features.append(row)
    srs = layer.GetSpatialRef()
    return fields, layer.GetGeomType(), srs, features


def same_crs(srs, wkt):
    other = osr.SpatialReference()
    other.ImportFromWkt(wkt)
    return bool(srs.IsSame(other, ["IGNORE_DATA_AXIS_TO_SRS_AXIS_MAPPING=YES",
                                   "CRITERION=EQUIVALENT_EXCEPT_AXIS_ORDER_GEOGCRS"]))


def epsg_of(srs):
    srs = srs.Clone()
    srs.AutoIdentifyEPSG()
    return srs.GetAuthorityCode(None)


# ------------------------------------------------------------------------------ independent truth


def expected_spans(rating, sign, tolerance, left, right):
    """SPEC section 4 with plain loops: {(profile, first, last): n_core} of one type."""
    valid = np.isfinite(rating)
    core = np.zeros(rating.shape, dtype=bool)
    core[valid] = sign * rating[valid] > tolerance
    n_prof, n = rating.shape

    def extend(line_valid, line, i, step, rule):
        if rule == NONE:
            return i
        nxt = i + step
        if rule == MINIMAL:
            return nxt if 0 <= nxt < n and line_valid[nxt] else i
        j = i
        while 0 <= j + step < n and line_valid[j + step]:
            j += step
            if sign * line[j] <= 0:
                break
        return j

    spans = {}
    for d in range(n_prof):
        cells = np.flatnonzero(core[d])
        if cells.size == 0:
            continue
        strings = np.split(cells, np.flatnonzero(np.diff(cells) > 1) + 1)
        intervals = sorted((extend(valid[d], rating[d], s[0], -1, left),
                            extend(valid[d], rating[d], s[-1], 1, right)) for s in strings)
        merged = [list(intervals[0])]
        for a, b in intervals[1:]:
            if a <= merged[-1][1] + 1:
                merged[-1][1] = max(merged[-1][1], b)
            else:
                merged.append([a, b])
        for a, b in merged:
            spans[(d, a, b)] = int(core[d, a:b + 1].sum())
    return spans


def drawn_heights(dem, view, separation, exaggeration, y0):
    """SPEC section 5: Y[d, k] = Y0 + (d + 0.5) sep + VE (z - z_min), NaN at nodata."""
    z = view_grid(dem.z, view)
    d = np.arange(z.shape[0])[:, None]
    return y0 + (d + 0.5) * separation + exaggeration * (z - np.nanmin(dem.z))


def profile_height(Y, d, u):
    """Height of drawn profile d at positions u (NaN where its line is absent)."""
    row = Y[d]
    k = np.clip(np.floor(u - 0.5).astype(int), 0, row.size - 2)
    t = u - 0.5 - k
    with np.errstate(invalid="ignore"):
        between = (1 - t) * row[k] + t * row[k + 1]
    centre = np.round(u - 0.5).astype(int)
    at_centre = np.abs(u - 0.5 - centre) < 1e-9
    # a cell centre is on the line even where the next cell is nodata
    return np.where(at_centre, row[np.clip(centre, 0, row.size - 1)], between)


def nearer_envelope(Y, d, u, sides=(-1, 0)):
    """max over profiles d' < d of their drawn height at u (-inf where none is drawn).

    At a cell centre k the segments on both sides count (sides -1: segment k-1 ending there,
    0: segment k starting there), so a nearer profile that ends at k (nodata beyond) still
    hides what is behind its end point.  sides=(-1,) or (0,) gives the limit from the left or
    the right, for the end points of pieces (the closure of the visible set, SPEC section 5)."""
    u = np.asarray(u, dtype=float)
    if d == 0:
        return np.full(u.shape, -np.inf)
    n = Y.shape[1]
    near = Y[:d]
    best = np.full(u.shape, -np.inf)
    centre = np.round(u - 0.5)
    at_centre = np.abs(u - 0.5 - centre) < 1e-9
    for shift in (-1, 0):
        k = np.floor(u - 0.5).astype(int)
        k = np.where(at_centre, centre.astype(int) + shift, k)
        counted = np.where(at_centre, shift in sides, shift == 0)
        ok = (k >= 0) & (k <= n - 2) & counted
        kk = np.clip(k, 0, n - 2)
        t = np.where(at_centre, -shift, u - 0.5 - kk)
        with np.errstate(invalid="ignore"):
            seg = (1 - t) * near[:, kk] + t * near[:, kk + 1]
        seg = np.where(ok[None, :] & np.isfinite(seg), seg, -np.inf)
        best = np.maximum(best, seg.max(axis=0))
    return best


def stroke_u(valid_line, first, last):
    """Positions of a p-stroke's vertices: midpoints outside its cells unless the profile ends."""
    u = list(np.arange(first, last + 1) + 0.5)
    if first > 0 and valid_line[first - 1]:
        u.insert(0, float(first))
    if last < valid_line.size - 1 and valid_line[last + 1]:
        u.append(last + 1.0)
    return np.array(u)


# ------------------------------------------------------------------------------ the checks


class Run:
    """One sketch run read back, with the checks of SPEC sections 2 to 5 and 8."""

    def __init__(self, dem, params, results, row_rating, col_rating, origin=None,
                 spacing=None):
        """origin: the layout's (X0, Y0), default the DEM's lower-left corner; spacing: the
        layout units between cells (along rows, along columns), default the cell size."""
        self.dem = dem
        self.params = params
        self.results = results
        self.view = int(params["VIEW"])
        self.rows = rows_are_profiles(self.view)
        orthogonal, parallel = (row_rating, col_rating) if self.rows else (col_rating, row_rating)
        self.orthogonal = view_grid(np.where(dem.valid, orthogonal, np.nan), self.view)
        self.parallel = view_grid(np.where(dem.valid, parallel, np.nan), self.view)
        self.z = view_grid(dem.z, self.view)
        self.valid = view_grid(dem.valid, self.view)
        width, height = spacing or (abs(dem.gt[1]), abs(dem.gt[5]))
        self.along, self.across = (width, height) if self.rows else (height, width)
        self.x0, y0 = origin or dem.extent[:2]
        sep = float(params["PROFILE_SEPARATION"]) or self.across / 5
        self.Y = drawn_heights(dem, self.view, sep, float(params["VERTICAL_EXAGGERATION"]), y0)
        self.s_fields, self.s_geom, self.s_srs, self.strokes = read_layer(params["OUTPUT_STROKES"])
        self.l_fields, self.l_geom, self.l_srs, self.layout = read_layer(params["OUTPUT_LAYOUT"])

    def rating_of(self, i):
        return self.parallel if USES_PARALLEL[i] else self.orthogonal

    def check_fields(self):
        for fields in (self.s_fields, self.l_fields):
            assert [name for name, _ in fields] == FIELDS
            types = dict(fields)
            assert types["stroke_type"] == "String"
            for name in FIELDS[1:6]:
                assert types[name] in ("Integer", "Integer64"), (name, types[name])
            assert types["max_rating"] == "Real"
        assert self.s_geom == ogr.wkbLineString25D  # LineStringZ
        assert self.l_geom in (ogr.wkbLineString, ogr.wkbLineString25D)
        assert same_crs(self.s_srs, self.dem.wkt)

    def check_strokes_on_the_map(self):
        """Each stroke lies along its row or column, inside the DEM, through cell centres and
        the midpoints before and after, with the DEM's elevations as z."""
        dem, n = self.dem, self.z.shape[1]
        xmin, ymin, xmax, ymax = dem.extent
        assert self.strokes, "no strokes at all"
        for s in self.strokes:
            assert s["stroke_type"] in TYPES + ("horizon",)
            d, first, last = s["profile"], s["first_cell"], s["last_cell"]
            assert 0 <= d < self.z.shape[0] and 0 <= first <= last < n
            assert s["n_cells"] == last - first + 1
            assert self.valid[d, first:last + 1].all(), "a stroke over nodata"
            if s["stroke_type"] == "horizon":
                # the most distant profile with elevations, one feature per run of valid cells
                assert d == np.flatnonzero(self.valid.any(axis=1))[-1]
                assert s["max_rating"] is None
                assert first == 0 or not self.valid[d, first - 1]
                assert last == n - 1 or not self.valid[d, last + 1]
            pts = s["points"]
            assert pts.shape[1] == 3
            assert np.all((pts[:, 0] >= xmin - 1e-9) & (pts[:, 0] <= xmax + 1e-9))
            assert np.all((pts[:, 1] >= ymin - 1e-9) & (pts[:, 1] <= ymax + 1e-9))
            # constant y along a row, constant x along a column: the profile's centre line
            cx, cy = map_xy(dem, self.view, d, 1.0)
            if self.rows:
                np.testing.assert_allclose(pts[:, 1], cy, rtol=0, atol=1e-9)
            else:
                np.testing.assert_allclose(pts[:, 0], cx, rtol=0, atol=1e-9)
            u = u_on_map(dem, self.view, pts[:, 0], pts[:, 1])
            want_u = stroke_u(self.valid[d], first, last)
            np.testing.assert_allclose(u, want_u, rtol=0, atol=1e-9)
            line = self.z[d]
            k = np.floor(want_u).astype(int)
            centre = want_u % 1 == 0.5
            want_z = np.where(centre, line[np.minimum(k, n - 1)],
                              0.5 * (line[np.maximum(k - 1, 0)] + line[np.minimum(k, n - 1)]))
            np.testing.assert_allclose(pts[:, 2], want_z, rtol=1e-12, atol=1e-9)

    def check_spans_and_attributes(self):
        """Spans, n_core and max_rating equal SPEC section 4 recomputed with loops; the
        statistics outputs equal the counts of the written features."""
        res = self.results
        n_valid = int(self.valid.sum())
        for i, (kind, key) in enumerate(zip(TYPES, KEYS)):
            got = [s for s in self.strokes if s["stroke_type"] == kind]
            if not self.params["DRAW_" + key]:
                assert got == []
                continue
            rating, sign = self.rating_of(i), SIGNS[i]
            tol = float(res["TOLERANCE_" + key])
            want = expected_spans(rating, sign, tol, int(self.params["EXTEND_LEFT_" + key]),
                                  int(self.params["EXTEND_RIGHT_" + key]))
            spans = {(s["profile"], s["first_cell"], s["last_cell"]): s for s in got}
            assert len(spans) == len(got), "duplicate strokes"
            assert set(spans) == set(want), kind
            for span, s in spans.items():
                assert s["n_core"] == want[span]
                cells = rating[span[0], span[1]:span[2] + 1]
                core = sign * cells > tol
                strongest = cells[core][np.argmax(np.abs(cells[core]))]
                assert s["max_rating"] == pytest.approx(strongest, rel=1e-12)
            n_core = int(np.count_nonzero(sign * rating[np.isfinite(rating)] > tol))
            assert int(res["N_CORE_" + key]) == n_core
            assert float(res["CORE_SHARE_" + key]) == pytest.approx(100.0 * n_core / n_valid)
            assert int(res["N_STROKES_" + key]) == len(got)
            assert int(res["N_STROKE_CELLS_" + key]) == sum(s["n_cells"] for s in got)
            assert sum(s["n_core"] for s in got) == n_core  # every core cell is in one stroke

    def check_share_mode(self):
        """Share mode: each type's core count is the achievable count nearest to the share."""
        assert int(self.params["TOLERANCE_MODE"]) == 0
        n_valid = int(self.valid.sum())
        for i, key in enumerate(KEYS):
            m = SIGNS[i] * self.rating_of(i)[self.valid]
            target = round(float(self.params["TOL_" + key]) / 100.0 * n_valid)
            positive = np.unique(m[m > 0])
            # tolerance t selects the cells with m > t: every distinct value, and 0
            counts = m.size - np.searchsorted(np.sort(m), np.append(positive, 0.0), side="right")
            best = np.min(np.abs(counts - target))
            n_core = int(self.results["N_CORE_" + key])
            assert abs(n_core - target) == best, (key, n_core, target)

    def check_layout(self, simplified=False):
        """SPEC section 5 from the DEM itself: every layout vertex lies on its drawn profile
        (exactly the formula at cell centres), on or above all nearer profiles, within its
        stroke's range; every point of a stroke clearly above the nearer profiles is drawn.
        (Envelopes are computed once per profile for all its points.)"""
        Y = self.Y
        by_stroke = {}
        for s in self.strokes:
            by_stroke[(s["stroke_type"], s["profile"], s["first_cell"], s["last_cell"])] = s
        pieces = {}
        per_profile = {}  # d -> [(u, Y, which end: 0 inside, 1 first, 2 last, key)]
        n_centres = 0
        for piece in self.layout:
            key = (piece["stroke_type"], piece["profile"], piece["first_cell"],
                   piece["last_cell"])
            assert key in by_stroke, f"a layout feature without its stroke: {key}"
            d = piece["profile"]
            pts = piece["points"]
            assert pts.shape[0] >= 2
            u = (pts[:, 0] - self.x0) / self.along
            assert np.all(np.diff(u) > 0), "layout pieces run left to right"
            su = stroke_u(self.valid[d], piece["first_cell"], piece["last_cell"])
            assert u[0] >= su[0] - 1e-9 and u[-1] <= su[-1] + 1e-9
            if not simplified:
                np.testing.assert_allclose(pts[:, 1], profile_height(Y, d, u), rtol=0,
                                           atol=ON_PROFILE)
            centre = np.abs((u - 0.5) - np.round(u - 0.5)) < 1e-9
            if centre.any():
                k = np.round(u[centre] - 0.5).astype(int)
                np.testing.assert_allclose(pts[centre, 0], self.x0 + (k + 0.5) * self.along,
                                           rtol=0, atol=1e-6)
                np.testing.assert_allclose(pts[centre, 1], Y[d, k], rtol=0, atol=1e-6)
                n_centres += int(centre.sum())
            end = np.zeros(u.size, dtype=int)
            end[0], end[-1] = 1, 2
            per_profile.setdefault(d, []).append((u, pts[:, 1], end, key))
            pieces.setdefault(key, []).append((u[0], u[-1]))
        assert n_centres > 0
        for d, items in per_profile.items():
            u = np.concatenate([i[0] for i in items])
            y = np.concatenate([i[1] for i in items])
            end = np.concatenate([i[2] for i in items])
            # a piece's ends are limits of its visible points, seen from inside the piece
            envelope = np.select([end == 1, end == 2],
                                 [nearer_envelope(Y, d, u, sides=(0,)),
                                  nearer_envelope(Y, d, u, sides=(-1,))],
                                 nearer_envelope(Y, d, u))
            below = y < envelope - HIDDEN
            assert not below.any(), (d, u[below], y[below] - envelope[below])
        # completeness: sample every stroke at its vertices and between them
        samples = {}
        for key, s in by_stroke.items():
            su = stroke_u(self.valid[key[1]], s["first_cell"], s["last_cell"])
            samples.setdefault(key[1], []).append(
                (key, np.unique(np.concatenate([su] + [su[:-1] + f * np.diff(su)
                                                      for f in (0.25, 0.5, 0.75)]))))
        n_visible = 0
        for d, items in samples.items():
            u = np.concatenate([i[1] for i in items])
            visible = profile_height(Y, d, u) > nearer_envelope(Y, d, u) + VISIBLE_MARGIN
            start = 0
            for key, x in items:
                shown = x[visible[start:start + x.size]]
                start += x.size
                if shown.size == 0:
                    continue
                spans = np.array(pieces.get(key, [(np.nan, np.nan)]))
                covered = ((shown[:, None] >= spans[None, :, 0] - 1e-9)
                           & (shown[:, None] <= spans[None, :, 1] + 1e-9)).any(axis=1)
                assert covered.all(), \
                    f"visible points u={shown[~covered]} of {key} missing from the layout"
                n_visible += shown.size
        assert n_visible > 0
        # the horizon is on the map whole; in the layout as far as it is visible (checked above)
        horizon = [s for s in self.strokes if s["stroke_type"] == "horizon"]
        if self.params["HORIZON"]:
            # (where the last profiles are all nodata, as in a USGS collar, the horizon is
            # the farthest profile that has elevations)
            back = np.flatnonzero(self.valid.any(axis=1))[-1]
            assert horizon and all(s["profile"] == back for s in horizon)
            assert sum(s["n_cells"] for s in horizon) == int(self.valid[back].sum())
        else:
            assert horizon == []
            assert not [p for p in self.layout if p["stroke_type"] == "horizon"]

    def check_all(self, simplified=False):
        self.check_fields()
        self.check_strokes_on_the_map()
        self.check_spans_and_attributes()
        if int(self.params["TOLERANCE_MODE"]) == 0:
            self.check_share_mode()
        self.check_layout(simplified)


def features(path):
    """The features of an output as sorted, comparable tuples (attributes, exact geometry)."""
    _, _, _, feats = read_layer(path)
    return sorted((tuple(f[name] for name in FIELDS), tuple(map(tuple, f["points"])))
                  for f in feats)


# ------------------------------------------------------------------------------ parameters


def test_parameters_and_defaults_are_specs(terrain_sketch_provider):
    """SPEC section 8: the parameter names, and defaults from tables 4.2 and 4.3."""
    alg = terrain_sketch_provider.algorithm("sketch")
    names = {p.name() for p in alg.parameterDefinitions()}
    # Issue 6's optional parameters beyond SPEC 8 (the issue wins): test_azimuth_alg.py.
    names -= {"AZIMUTH", "DEPTH_CUEING", "DEPTH_DETAIL", "NEG_PARALLEL_SYMBOL"}
    assert names == set(defaults("d", "s", "l"))
    for name, value in defaults("d", "s", "l").items():
        if name in ("INPUT", "RATING", "OUTPUT_STROKES", "OUTPUT_LAYOUT"):
            continue
        default = alg.parameterDefinition(name).defaultValue()
        assert default == value or float(default) == float(value), (name, default, value)
    from qgis.core import QgsProcessingParameterDefinition
    assert alg.parameterDefinition("RATING").flags() & \
        QgsProcessingParameterDefinition.Flag.FlagOptional
    outputs = {o.name() for o in alg.outputDefinitions()}
    assert {f"{s}_{k}" for s in STATS for k in KEYS} <= outputs


# ------------------------------------------------------------------------------ real DEMs


@pytest.fixture()
def bigtujunga150(shared_data, tmp_path):
    return crop(shared_data / "real" / "bigtujunga_crop600.tif", tmp_path, "bt150.tif",
                220, 180, 150, 150)


@pytest.mark.parametrize("view", [SOUTH, WEST, NORTH, EAST])
def test_projected_dem_every_view(run_sketch, rate, bigtujunga150, tmp_path, view):
    """Big Tujunga (30 m, UTM 11N), defaults, each view: all of SPEC 2-5 and 8."""
    row, col = rate(bigtujunga150, tmp_path / "r.tif")
    params = defaults(bigtujunga150, tmp_path / "strokes.gpkg", tmp_path / "layout.gpkg",
                      VIEW=view)
    results, log = run_sketch(params)
    assert results["OUTPUT_STROKES"] == params["OUTPUT_STROKES"]
    run = Run(Dem(bigtujunga150), params, results, row, col)
    run.check_all()
    assert same_crs(run.l_srs, run.dem.wkt)
    assert "view from the " + ("south", "west", "north", "east")[view] in log.lower()


def test_projected_dem_plan_oblique_with_options(run_sketch, rate, bigtujunga150, tmp_path):
    """Rating values instead of shares, separation = cell size, other extensions, a type
    switched off, no horizon, VE 1: a plan-oblique map from the south (SPEC section 5)."""
    row, col = rate(bigtujunga150, tmp_path / "r.tif")
    params = defaults(bigtujunga150, tmp_path / "s.gpkg", tmp_path / "l.gpkg",
                      TOLERANCE_MODE=1, TOL_POS_PARALLEL=50000, TOL_POS_ORTHOGONAL=150000,
                      TOL_NEG_ORTHOGONAL=120000, TOL_NEG_PARALLEL=80000,
                      EXTEND_LEFT_POS_PARALLEL=MINIMAL, EXTEND_RIGHT_POS_PARALLEL=NONE,
                      EXTEND_LEFT_NEG_ORTHOGONAL=FULL, EXTEND_RIGHT_NEG_ORTHOGONAL=FULL,
                      DRAW_NEG_PARALLEL=False, HORIZON=False, VERTICAL_EXAGGERATION=1.0,
                      PROFILE_SEPARATION=30.0)
    results, _ = run_sketch(params)
    run = Run(Dem(bigtujunga150), params, results, row, col)
    run.check_all()
    assert results["TOLERANCE_POS_PARALLEL"] == 50000
    assert results["N_STROKES_NEG_PARALLEL"] == 0


def test_sanfrancisco_feet_with_nodata_collar(run_sketch, rate, shared_data, tmp_path):
    """USGS DEM in feet with a nodata collar, Z_FACTOR 0.3048, seen from the west, with
    Douglas-Peucker stroke simplification (vertices a subset, still above nearer profiles)."""
    dem_path = shared_data / "real" / "sanfranciscos.dem"
    dem = Dem(dem_path, 0.3048)
    assert (~dem.valid).any()
    row, col = rate(dem_path, tmp_path / "r.tif", z_factor=0.3048)
    params = defaults(dem_path, tmp_path / "s.gpkg", tmp_path / "l.gpkg", Z_FACTOR=0.3048,
                      VIEW=WEST, SIMPLIFY_METHOD=1, SIMPLIFY_TOLERANCE=2.0)
    results, _ = run_sketch(params)
    run = Run(dem, params, results, row, col)
    run.check_all(simplified=True)
    # simplification thinned some stroke but kept each stroke's end points
    n_layout = sum(len(p["points"]) for p in run.layout)
    unsimplified = defaults(dem_path, tmp_path / "s2.gpkg", tmp_path / "l2.gpkg",
                            Z_FACTOR=0.3048, VIEW=WEST, RATING=str(tmp_path / "r.tif"))
    run_sketch(unsimplified)
    assert n_layout < sum(len(p["points"]) for p in read_layer(tmp_path / "l2.gpkg")[3])


def test_geographic_dem_layout_in_utm(run_sketch, rate, shared_data, tmp_path):
    """An SRTM3 crop in WGS 84 degrees: strokes in EPSG:4326 along its rows, the layout in
    UTM zone 19N (metres, 72 W to 66 W), named in the log."""
    crop_path = crop(shared_data / "real" / "N44W072.hgt", tmp_path, "n44w072.tif",
                     400, 300, 150, 120)
    dem = Dem(crop_path)
    row, col = rate(crop_path, tmp_path / "r.tif")
    params = defaults(crop_path, tmp_path / "s.gpkg", tmp_path / "l.gpkg", VIEW=NORTH)
    results, log = run_sketch(params)
    assert "EPSG:32619" in log
    fields, _, l_srs, layout = read_layer(params["OUTPUT_LAYOUT"])
    assert epsg_of(l_srs) == "32619"
    # X0, Y0: the DEM's lower-left corner in UTM; east-west cell spacing at the centre row
    wgs84, utm = osr.SpatialReference(), osr.SpatialReference()
    wgs84.ImportFromEPSG(4326)
    utm.ImportFromEPSG(32619)
    for srs in (wgs84, utm):
        srs.SetAxisMappingStrategy(osr.OAMS_TRADITIONAL_GIS_ORDER)
    x0, y0, _ = osr.CoordinateTransformation(wgs84, utm).TransformPoint(*dem.extent[:2])
    from test_ratecells_alg import expected_geographic_spacing
    rows_spacing, col_spacing = expected_geographic_spacing(dem.gt, dem.n_rows)
    along = rows_spacing[dem.n_rows // 2]
    layout_x = np.concatenate([p["points"][:, 0] for p in layout])
    assert layout_x.min() >= x0 + 0.5 * along - 1e-6
    assert layout_x.max() <= x0 + (dem.n_cols - 0.5) * along + 1e-6
    assert layout_x.max() - layout_x.min() > 0.9 * dem.n_cols * along  # metres, not degrees
    run = Run(dem, params, results, row, col, origin=(x0, y0), spacing=(along, col_spacing))
    run.check_all()


# ------------------------------------------------------------------------------ qgis_process


def qgis_process_args(params):
    args = {}
    for name, value in params.items():
        if value is None:
            value = ""  # an optional layer left empty
        elif isinstance(value, bool):
            value = int(value)
        args[name] = value
    return args


@pytest.mark.parametrize("case", ["sanfrancisco", "bigtujunga east"])
def test_qgis_process_every_parameter(qgis_process, rate, shared_data, tmp_path, case):
    """qgis_process --json with every parameter given: the JSON's statistics equal the counts
    recomputed from the written features, and the outputs pass all checks."""
    if case == "sanfrancisco":
        dem_path = shared_data / "real" / "sanfranciscos.dem"
        z_factor, overrides = 0.3048, {"VIEW": SOUTH}
    else:
        dem_path = crop(shared_data / "real" / "bigtujunga_crop600.tif", tmp_path, "bt.tif",
                        300, 300, 150, 150)
        z_factor = 1.0
        overrides = {"VIEW": EAST, "METRIC": 2, "TOLERANCE_MODE": 1, "TOL_POS_PARALLEL": 20,
                     "TOL_POS_ORTHOGONAL": 25, "TOL_NEG_ORTHOGONAL": 25,
                     "TOL_NEG_PARALLEL": 20, "DRAW_POS_ORTHOGONAL": False,
                     "EXTEND_LEFT_NEG_PARALLEL": MINIMAL, "EXTEND_RIGHT_NEG_PARALLEL": MINIMAL,
                     "SIMPLIFY_METHOD": 0, "SIMPLIFY_TOLERANCE": 0.0,
                     "VERTICAL_EXAGGERATION": 2.0, "PROFILE_SEPARATION": 4.0, "HORIZON": False}
    metric = overrides.get("METRIC", 0)
    ratings = tmp_path / "ratings.tif"
    row, col = rate(dem_path, ratings, metric=metric, z_factor=z_factor)
    params = defaults(dem_path, tmp_path / "strokes.gpkg", tmp_path / "layout.gpkg",
                      Z_FACTOR=z_factor, RATING=str(ratings), **overrides)
    done, answer = qgis_process.run_json(ALG, **qgis_process_args(params))
    assert done.returncode == 0, f"qgis_process failed:\n{done.stdout}\n{done.stderr}"
    assert answer is not None, done.stdout
    assert set(answer["inputs"]) == set(params)
    results = answer["results"]
    for stat in STATS:
        for key in KEYS:
            assert f"{stat}_{key}" in results, f"{stat}_{key} missing from the JSON"
    run = Run(Dem(dem_path, z_factor), params, results, row, col)
    run.check_all()
    assert any("Using the ratings of" in line for line in answer["log"]["info"])


def test_qgis_process_without_rating(qgis_process, rate, bigtujunga150, tmp_path):
    """RATING left empty (qgis_process needs it named: an empty value) rates the DEM itself."""
    row, col = rate(bigtujunga150, tmp_path / "r.tif")
    params = defaults(bigtujunga150, tmp_path / "s.gpkg", tmp_path / "l.gpkg", VIEW=WEST)
    args = qgis_process_args(params)
    done, answer = qgis_process.run_json(ALG, **args)
    assert done.returncode == 0, f"qgis_process failed:\n{done.stdout}\n{done.stderr}"
    Run(Dem(bigtujunga150), params, answer["results"], row, col).check_all()


# ------------------------------------------------------------------------------ RATING


def test_rating_reuse_gives_identical_features(run_sketch, rate, bigtujunga150, tmp_path):
    ratings = tmp_path / "ratings.tif"
    rate(bigtujunga150, ratings, metric=1)
    for view in (SOUTH, EAST):
        a = defaults(bigtujunga150, tmp_path / f"a{view}.gpkg", tmp_path / f"al{view}.gpkg",
                     VIEW=view, METRIC=1)
        b = defaults(bigtujunga150, tmp_path / f"b{view}.gpkg", tmp_path / f"bl{view}.gpkg",
                     VIEW=view, METRIC=1, RATING=str(ratings))
        results_a, _ = run_sketch(a)
        results_b, log_b = run_sketch(b)
        assert "Using the ratings of" in log_b
        for out in ("OUTPUT_STROKES", "OUTPUT_LAYOUT"):
            fa, fb = features(a[out]), features(b[out])
            assert fa and fa == fb
        stats = {k: v for k, v in results_a.items() if not k.startswith("OUTPUT")}
        assert stats == {k: v for k, v in results_b.items() if not k.startswith("OUTPUT")}


@pytest.mark.parametrize("case", ["other grid", "other size", "one band"])
def test_rating_of_another_grid_is_refused(run_sketch, rate, shared_data, bigtujunga150,
                                           tmp_path, case):
    from qgis.core import QgsProcessingException

    source = shared_data / "real" / "bigtujunga_crop600.tif"
    if case == "other grid":
        rating, match = tmp_path / "r.tif", "another grid"
        rate(crop(source, tmp_path, "shifted.tif", 221, 180, 150, 150), rating)
    elif case == "other size":
        rating, match = tmp_path / "r.tif", "150 x 150"
        rate(crop(source, tmp_path, "small.tif", 220, 180, 120, 150), rating)
    else:
        rating, match = bigtujunga150, "two-band"
    (tmp_path / "out").mkdir()
    params = defaults(bigtujunga150, tmp_path / "out" / "s.gpkg", tmp_path / "out" / "l.gpkg",
                      RATING=str(rating))
    with pytest.raises(QgsProcessingException, match=match) as error:
        run_sketch(params)
    assert "RATING" in str(error.value)
    assert os.listdir(tmp_path / "out") == []


# ------------------------------------------------------------------------------ cancel


@pytest.mark.parametrize("with_rating", [False, True])
def test_cancelled_run_writes_nothing(run_sketch, rate, bigtujunga150, tmp_path, monkeypatch,
                                      with_rating):
    """Cancelled while rating, or (with RATING given) while sketching: no output file."""
    from qgis.core import QgsProcessingException

    rating = None
    if with_rating:
        rating = str(tmp_path / "r.tif")
        rate(bigtujunga150, rating)
    else:
        # the NumPy kernel reports progress within a small DEM (numba only at its end)
        monkeypatch.setenv("TERRAIN_SKETCH_KERNEL", "numpy")
    feedback = LogFeedback()
    progress = []
    # rating is the first third of the progress, sketching the second
    threshold = 40 if with_rating else 1

    def cancel_midway(p):
        progress.append(p)
        if p >= threshold:
            feedback.cancel()

    feedback.progressChanged.connect(cancel_midway)
    (tmp_path / "out").mkdir()
    params = defaults(bigtujunga150, tmp_path / "out" / "s.gpkg", tmp_path / "out" / "l.gpkg",
                      RATING=rating)
    with pytest.raises(QgsProcessingException, match="Cancelled"):
        run_sketch(params, feedback)
    # stopped inside the step it was cancelled in (rating ends at a third)
    assert progress and max(progress) < (50 if with_rating else 100 / 3 - 1e-6), progress
    assert os.listdir(tmp_path / "out") == []


# ------------------------------------------------------------------------------ styles


def reopen(path):
    from qgis.core import QgsVectorLayer

    layer = QgsVectorLayer(str(path), Path(path).stem, "ogr")
    assert layer.isValid(), path
    return layer


def check_style(layer):
    """Categorised on the stroke type, with the thesis's symbols (SPEC section 6); every
    feature falls into a category, so nothing is left undrawn."""
    from qgis.PyQt.QtCore import Qt

    renderer = layer.renderer()
    assert renderer.type() == "categorizedSymbol"
    attribute = renderer.classAttribute()
    assert layer.fields().indexOf(attribute) >= 0, f"style classifies on missing {attribute}"
    assert attribute.startswith("stroke_typ")
    # clone: a category's symbol dies with the temporary category list
    symbols = {c.value(): c.symbol().clone() for c in renderer.categories()}
    assert set(symbols) == set(TYPES) | {"horizon"}
    widths = set()
    for value, symbol in symbols.items():
        line = symbol.symbolLayer(0)
        colour = line.color()
        widths.add(round(symbol.width(), 6))
        if value == "-orthogonal":
            assert line.penStyle() == Qt.PenStyle.DotLine
            assert colour.red() == colour.green() == colour.blue() and 64 < colour.red() < 200
        else:
            assert line.penStyle() == Qt.PenStyle.SolidLine
            assert (colour.red(), colour.green(), colour.blue()) == (0, 0, 0)
    assert len(widths) == 1 and 0 < widths.pop() <= 0.5  # one thin width, millimetres
    values = {f[attribute] for f in layer.getFeatures()}
    assert values and values <= set(symbols)


@pytest.mark.parametrize("extension", ["gpkg", "shp"])
def test_styles_on_reopened_outputs(run_sketch, bigtujunga150, tmp_path, extension):
    params = defaults(bigtujunga150, tmp_path / f"strokes.{extension}",
                      tmp_path / f"layout.{extension}")
    run_sketch(params)
    for out in ("OUTPUT_STROKES", "OUTPUT_LAYOUT"):
        if extension == "shp":
            assert Path(params[out]).with_suffix(".qml").is_file()
        check_style(reopen(params[out]))


def test_styles_from_qgis_process(qgis_process, bigtujunga150, tmp_path):
    params = defaults(bigtujunga150, tmp_path / "s.gpkg", tmp_path / "l.shp", VIEW=NORTH)
    args = qgis_process_args(params)
    done, _ = qgis_process.run_json(ALG, **args)
    assert done.returncode == 0, done.stdout + done.stderr
    check_style(reopen(params["OUTPUT_STROKES"]))
    check_style(reopen(params["OUTPUT_LAYOUT"]))


# ------------------------------------------------------------------------------ modeller


def chain_model():
    """ratecells -> sketch, RATING from ratecells' OUTPUT, as the graphical modeller builds it."""
    from qgis.core import (
        QgsProcessingModelAlgorithm,
        QgsProcessingModelChildAlgorithm,
        QgsProcessingModelChildParameterSource as Source,
        QgsProcessingModelOutput,
        QgsProcessingModelParameter,
        QgsProcessingParameterRasterLayer,
    )

    model = QgsProcessingModelAlgorithm("sketch a dem", "tests")
    model.addModelParameter(QgsProcessingParameterRasterLayer("DEM", "DEM"),
                            QgsProcessingModelParameter("DEM"))
    rate = QgsProcessingModelChildAlgorithm("terrainsketch:ratecells")
    rate.setChildId("rate")
    rate.addParameterSources("INPUT", [Source.fromModelParameter("DEM")])
    for name, value in (("BAND", 1), ("METRIC", 0), ("Z_FACTOR", 1.0)):
        rate.addParameterSources(name, [Source.fromStaticValue(value)])
    model.addChildAlgorithm(rate)

    sketch = QgsProcessingModelChildAlgorithm(ALG)
    sketch.setChildId("sketch")
    sketch.addParameterSources("INPUT", [Source.fromModelParameter("DEM")])
    sketch.addParameterSources("RATING", [Source.fromChildOutput("rate", "OUTPUT")])
    for name, value in defaults("", "", "", VIEW=WEST).items():
        if name not in ("INPUT", "RATING", "OUTPUT_STROKES", "OUTPUT_LAYOUT"):
            sketch.addParameterSources(name, [Source.fromStaticValue(value)])
    outputs = {}
    for name, child_output in (("STROKES", "OUTPUT_STROKES"), ("LAYOUT", "OUTPUT_LAYOUT")):
        output = QgsProcessingModelOutput(name, name.title())
        output.setChildId("sketch")
        output.setChildOutputName(child_output)
        outputs[name] = output
    sketch.setModelOutputs(outputs)
    model.addChildAlgorithm(sketch)
    model.updateDestinationParameters()
    assert rate.algorithm() is not None and sketch.algorithm() is not None
    assert model.dependsOnChildAlgorithms("sketch") == {"rate"}
    return model


def test_model_chaining_ratecells_and_sketch(run_sketch, bigtujunga150, tmp_path):
    from qgis.core import QgsProcessingContext, QgsProcessingFeedback

    model = chain_model()
    out = {"sketch:STROKES": str(tmp_path / "model_s.gpkg"),
           "sketch:LAYOUT": str(tmp_path / "model_l.gpkg")}
    context, feedback = QgsProcessingContext(), QgsProcessingFeedback()
    results, ok = model.run({"DEM": str(bigtujunga150), **out}, context, feedback)
    assert ok
    direct = defaults(bigtujunga150, tmp_path / "s.gpkg", tmp_path / "l.gpkg", VIEW=WEST)
    run_sketch(direct)
    assert features(out["sketch:STROKES"]) == features(direct["OUTPUT_STROKES"])
    assert features(out["sketch:LAYOUT"]) == features(direct["OUTPUT_LAYOUT"])
    check_style(reopen(out["sketch:LAYOUT"]))


def test_model_file_runs_in_qgis_process(qgis_process, run_sketch, bigtujunga150, tmp_path):
    """The same model saved as a .model3 file runs headless through qgis_process."""
    model_file = tmp_path / "sketch_a_dem.model3"
    assert chain_model().toFile(str(model_file))
    strokes, layout = tmp_path / "qp_s.gpkg", tmp_path / "qp_l.gpkg"
    # The outputs' parameter names depend on the QGIS version ("sketch:STROKES" in 3.22,
    # "strokes" in 3.40): ask the model read back from the file.
    from qgis.core import QgsProcessingModelAlgorithm

    loaded = QgsProcessingModelAlgorithm()
    assert loaded.fromFile(str(model_file))
    names = {d.description(): d.name() for d in loaded.destinationParameterDefinitions()}
    done = qgis_process("run", str(model_file), f"--DEM={bigtujunga150}",
                        f"--{names['Strokes']}={strokes}", f"--{names['Layout']}={layout}")
    assert done.returncode == 0, f"qgis_process failed:\n{done.stdout}\n{done.stderr}"
    direct = defaults(bigtujunga150, tmp_path / "s.gpkg", tmp_path / "l.gpkg", VIEW=WEST)
    run_sketch(direct)
    assert features(strokes) == features(direct["OUTPUT_STROKES"])
    assert features(layout) == features(direct["OUTPUT_LAYOUT"])


# ------------------------------------------------------------------------------ the bulk writer


def dump_geopackage(path):
    """Everything a reader sees of a written GeoPackage output: fields and their types,
    geometry type, CRS, extent, and every feature's fid, attributes and geometry (ISO WKB)."""
    import sqlite3

    ds = ogr.Open(str(path))
    layer = [ds.GetLayer(i) for i in range(ds.GetLayerCount())
             if ds.GetLayer(i).GetName() != "layer_styles"][0]
    defn = layer.GetLayerDefn()
    fields = [(defn.GetFieldDefn(i).GetName(), defn.GetFieldDefn(i).GetTypeName(),
               defn.GetFieldDefn(i).GetWidth()) for i in range(defn.GetFieldCount())]
    features = [(f.GetFID(), tuple(f.GetField(i) for i in range(len(fields))),
                 f.GetGeometryRef().ExportToIsoWkb()) for f in layer]
    summary = (fields, layer.GetGeomType(), layer.GetSpatialRef().ExportToWkt(),
               layer.GetExtent(), layer.GetFeatureCount(), features)
    name, column = layer.GetName(), layer.GetGeometryColumn()
    ds = None
    with sqlite3.connect(str(path)) as db:
        indexed = db.execute(f'SELECT COUNT(*) FROM "rtree_{name}_{column}"').fetchone()[0]
        extent = db.execute("SELECT min_x, min_y, max_x, max_y FROM gpkg_contents WHERE "
                            "table_name = ?", (name,)).fetchone()
        # the triggers that keep the index and the feature count up to date on later edits
        triggers = sorted(db.execute("SELECT name, sql FROM sqlite_master WHERE type = "
                                     "'trigger'").fetchall())
    assert any(trigger.startswith(f"rtree_{name}_{column}_") for trigger, _ in triggers)
    return summary, indexed, extent, triggers


def spatial_query(path, box):
    """fids OGR returns for a spatial filter (through the GeoPackage's R-tree)."""
    ds = ogr.Open(str(path))
    layer = [ds.GetLayer(i) for i in range(ds.GetLayerCount())
             if ds.GetLayer(i).GetName() != "layer_styles"][0]
    layer.SetSpatialFilterRect(*box)
    return sorted(f.GetFID() for f in layer)


@pytest.mark.parametrize("cueing", [0, 1])
def test_bulk_geopackage_writes_what_a_feature_sink_writes(run_sketch, rate, bigtujunga150,
                                                           tmp_path, monkeypatch, cueing):
    """Staged GeoPackage outputs are appended to in bulk (algorithms/geopackage_bulk.py); a
    reader must see exactly what QGIS's feature sinks write: the same fields, values (NULL
    max_rating of the horizon, the depth field of depth cueing), geometries, fids, extent,
    and a spatial index holding every feature.  Three runs: bulk; feature sinks in batches
    (the path of every other format); the bulk writer unavailable (the file reopened)."""
    from terrain_sketch.algorithms import geopackage_bulk
    from terrain_sketch.algorithms import line_outputs

    row, col = rate(bigtujunga150, tmp_path / "r.tif")
    dumps = {}
    for how in ("bulk", "feature sinks", "reopened"):
        with monkeypatch.context() as patch:
            if how == "feature sinks":
                patch.setattr(line_outputs, "_staged_geopackage", lambda target: None)
            elif how == "reopened":
                def unavailable(*args, **kwargs):
                    raise geopackage_bulk.BulkUnavailable("planted")
                patch.setattr(geopackage_bulk, "append_lines", unavailable)
            out = tmp_path / how.replace(" ", "_")
            params = defaults(bigtujunga150, out / "strokes.gpkg", out / "layout.gpkg",
                              RATING=str(tmp_path / "r.tif"), DEPTH_CUEING=cueing)
            run_sketch(params)
            dumps[how] = {name: dump_geopackage(out / f"{name}.gpkg")
                          for name in ("strokes", "layout")}
    for name in ("strokes", "layout"):
        (fields, geom_type, srs, extent, count, features), indexed, stored, _ = \
            dumps["bulk"][name]
        assert count == len(features) == indexed > 100
        assert [f[0] for f in features] == list(range(1, count + 1))
        assert ("depth" in [f[0] for f in fields]) == bool(cueing)
        assert any(f[1][0] == "horizon" and f[1][6] is None for f in features)
        np.testing.assert_allclose(stored, (extent[0], extent[2], extent[1], extent[3]),
                                   rtol=1e-14)
        for how in ("feature sinks", "reopened"):
            assert dumps[how][name] == dumps["bulk"][name], (name, how)
        # The index answers a spatial query as a scan of the geometries does.
        box = (extent[0], extent[2], (extent[0] + extent[1]) / 2, (extent[2] + extent[3]) / 2)
        path = tmp_path / "bulk" / f"{name}.gpkg"
        ring = ogr.Geometry(ogr.wkbLinearRing)
        for x, y in ((box[0], box[1]), (box[2], box[1]), (box[2], box[3]), (box[0], box[3]),
                     (box[0], box[1])):
            ring.AddPoint_2D(x, y)
        rectangle = ogr.Geometry(ogr.wkbPolygon)
        rectangle.AddGeometry(ring)
        expected = [fid for fid, _, wkb in features
                    if ogr.CreateGeometryFromWkb(bytes(wkb)).Intersects(rectangle)]
        assert spatial_query(path, box) == expected and 0 < len(expected) < count
        # Each feature's index entry is its envelope (as 32-bit floats, rounded outwards).
        import sqlite3
        with sqlite3.connect(str(path)) as db:
            index = {row[0]: row[1:] for row in db.execute(
                f'SELECT id, minx, maxx, miny, maxy FROM "rtree_{name}_geom"')}
            # The packed tree is one SQLite accepts as its own.
            assert db.execute(f"SELECT rtreecheck('rtree_{name}_geom')").fetchone()[0] == "ok"
            depth = int.from_bytes(db.execute(f'SELECT data FROM "rtree_{name}_geom_node" '
                                              'WHERE nodeno = 1').fetchone()[0][:2], "big")
            assert depth >= 1  # more than one node: the packing was exercised
        with sqlite3.connect(str(tmp_path / "feature_sinks" / f"{name}.gpkg")) as db:
            by_sqlite = {row[0]: row[1:] for row in db.execute(
                f'SELECT id, minx, maxx, miny, maxy FROM "rtree_{name}_geom"')}
        assert index == by_sqlite  # the entries SQLite itself stores for the same features
        assert sorted(index) == [fid for fid, _, _ in features]
        for fid, _, wkb in features:
            envelope = np.array(ogr.CreateGeometryFromWkb(bytes(wkb)).GetEnvelope())
            entry = np.array(index[fid])
            assert np.all(entry[[0, 2]] <= envelope[[0, 2]])
            assert np.all(entry[[1, 3]] >= envelope[[1, 3]])
            np.testing.assert_allclose(entry, envelope, rtol=1e-6, atol=1e-6)


def test_packed_rtree_answers_as_sqlites_own(tmp_path):
    """geopackage_bulk packs an empty spatial index by Sort-Tile-Recursive: for every size
    around the node capacity (one leaf, a full leaf, two levels, three), SQLite's rtreecheck()
    accepts it, its entries are those SQLite stores when given the same envelopes row by row,
    window queries return what a scan of the entries does, and a later insert and delete keep
    it valid."""
    import sqlite3

    from terrain_sketch.algorithms import geopackage_bulk

    rng = np.random.default_rng(5)
    for n in (1, 50, 51, 52, 51 * 51, 51 * 51 + 1, 5000):
        x = rng.normal(4e5, 3e4, n)
        y = rng.normal(4.9e6, 3e4, n)
        w, h = rng.exponential(300.0, n), rng.exponential(300.0, n)
        envelopes = np.column_stack((x, x + w, y, y + h))
        ids = rng.permutation(np.arange(1, 3 * n + 1))[:n]
        packed, rowwise = (sqlite3.connect(str(tmp_path / f"{how}{n}.sqlite"),
                                           isolation_level=None) for how in ("p", "r"))
        for db in (packed, rowwise):
            db.execute("CREATE VIRTUAL TABLE rt USING rtree(id, minx, maxx, miny, maxy)")
        packed.execute("BEGIN")
        assert geopackage_bulk._pack_rtree(packed, "rt", ids, envelopes)
        packed.execute("COMMIT")
        rowwise.executemany("INSERT INTO rt VALUES (?, ?, ?, ?, ?)",
                            [(int(i), *box) for i, box in zip(ids, envelopes.tolist())])
        assert packed.execute("SELECT rtreecheck('rt')").fetchone()[0] == "ok"
        entries = {r[0]: r[1:] for r in packed.execute("SELECT * FROM rt")}
        assert entries == {r[0]: r[1:] for r in rowwise.execute("SELECT * FROM rt")}
        for _ in range(20):
            x0, x1 = np.sort(rng.uniform(3.3e5, 4.7e5, 2))
            y0, y1 = np.sort(rng.uniform(4.83e6, 4.97e6, 2))
            found = {r[0] for r in packed.execute(
                "SELECT id FROM rt WHERE maxx >= ? AND minx <= ? AND maxy >= ? AND miny <= ?",
                (x0, x1, y0, y1))}
            assert found == {i for i, b in entries.items()
                             if b[1] >= x0 and b[0] <= x1 and b[3] >= y0 and b[2] <= y1}
        packed.execute("INSERT INTO rt VALUES (0, 1, 2, 3, 4)")
        packed.execute("DELETE FROM rt WHERE id = ?", (int(ids[0]),))
        assert packed.execute("SELECT rtreecheck('rt')").fetchone()[0] == "ok"
        assert packed.execute("SELECT COUNT(*) FROM rt").fetchone()[0] == n
        # A tree that is not empty is left to SQLite's own inserts.
        assert not geopackage_bulk._pack_rtree(packed, "rt", ids[:1], envelopes[:1])


@pytest.mark.parametrize("algorithm", ["sketch", "panorama"])
def test_cancelled_while_writing_says_cancelled_and_writes_nothing(
        terrain_sketch_provider, rate, bigtujunga150, tmp_path, monkeypatch, algorithm):
    """A cancel that comes while the features are written (bulk GeoPackage appends) ends the
    run as a cancel, not as a failure, with no output left."""
    import processing
    from qgis.core import QgsProcessingContext, QgsProcessingException

    from terrain_sketch.algorithms import geopackage_bulk

    feedback = LogFeedback()
    real = geopackage_bulk.line_blobs

    def cancel_then_build(*args, **kwargs):
        feedback.cancel()  # the user presses Cancel as the writing starts
        return real(*args, **kwargs)

    monkeypatch.setattr(geopackage_bulk, "line_blobs", cancel_then_build)
    out = tmp_path / "out"
    out.mkdir()
    if algorithm == "sketch":
        params = defaults(bigtujunga150, out / "s.gpkg", out / "l.gpkg")
    else:
        from osgeo import gdal
        ds = gdal.Open(str(bigtujunga150))
        gt, width, height = ds.GetGeoTransform(), ds.RasterXSize, ds.RasterYSize
        ds = None
        centre = (gt[0] + gt[1] * width / 2, gt[3] + gt[5] * height / 2)
        params = {"INPUT": str(bigtujunga150), "OBSERVER": "{0},{1}".format(*centre),
                  "ANGULAR_STEP": 2.0, "OUTPUT_STROKES": str(out / "s.gpkg"),
                  "OUTPUT_LAYOUT": str(out / "l.gpkg")}
    with pytest.raises(QgsProcessingException) as raised:
        processing.run(f"terrainsketch:{algorithm}", params, feedback=feedback,
                       context=QgsProcessingContext())
    assert str(raised.value).startswith("Cancelled"), str(raised.value)
    assert os.listdir(out) == []
