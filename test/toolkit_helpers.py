"""Parameter sets and readers for the toolkit's algorithm tests (every parameter given, as
qgis_process in QGIS 3.22 needs), written out here independently of the plugin."""
import subprocess

from osgeo import ogr

KEYS = ("POS_PARALLEL", "POS_ORTHOGONAL", "NEG_ORTHOGONAL", "NEG_PARALLEL")
TYPES = ("+parallel", "+orthogonal", "-orthogonal", "-parallel")
# SPEC section 8 defaults (thesis tables 4.2 and 4.3)
THESIS_SHARES = (2.5, 0.9, 1.0, 1.3)
THESIS_LEFT = (2, 0, 1, 2)
THESIS_RIGHT = (2, 1, 0, 2)


def dem_params(dem, metric=True, rating=True, **overrides):
    params = {"INPUT": str(dem), "BAND": 1, "Z_FACTOR": 1.0}
    if metric:
        params["METRIC"] = 0
    if rating:
        params["RATING"] = None
    params.update(overrides)
    return params


def core_cell_params(extensions=True, **overrides):
    params = {"VIEW": 0, "TOLERANCE_MODE": 0}
    for i, key in enumerate(KEYS):
        params["DRAW_" + key] = True
        params["TOL_" + key] = THESIS_SHARES[i]
        if extensions:
            params["EXTEND_LEFT_" + key] = THESIS_LEFT[i]
            params["EXTEND_RIGHT_" + key] = THESIS_RIGHT[i]
    params.update(overrides)
    return params


def sketch_params(dem, strokes, layout, **overrides):
    params = dem_params(dem)
    params.update(core_cell_params())
    params.update({"SIMPLIFY_METHOD": 0, "SIMPLIFY_TOLERANCE": 0.0,
                   "VERTICAL_EXAGGERATION": 3.0, "PROFILE_SEPARATION": 0.0, "HORIZON": True,
                   "OUTPUT_STROKES": str(strokes), "OUTPUT_LAYOUT": str(layout)})
    params.update(overrides)
    return params


def corecells_params(dem, out, **overrides):
    params = dem_params(dem)
    params.update(core_cell_params(extensions=False))
    params["OUTPUT"] = str(out)
    params.update(overrides)
    return params


def profiles_params(dem, out, **overrides):
    params = dem_params(dem, metric=False, rating=False)
    params.update({"VIEW": 0, "EVERY_NTH": 1, "VERTICAL_EXAGGERATION": 3.0,
                   "PROFILE_SEPARATION": 0.0, "OUTPUT": str(out)})
    params.update(overrides)
    return params


def guide_params(dem, html, table, **overrides):
    params = dem_params(dem)
    params.update({"VIEW": 0, "SHARES": "0.5, 0.9, 1, 1.3, 2.5, 5", "OUTPUT_HTML": str(html),
                   "OUTPUT_TABLE": str(table)})
    params.update(overrides)
    return params


def compare_params(dem, html, table, layouts=None, **overrides):
    params = dem_params(dem, metric=False, rating=False)
    params.update(core_cell_params())
    params.update({"VERTICAL_EXAGGERATION": 3.0, "PROFILE_SEPARATION": 0.0,
                   "OUTPUT_HTML": str(html), "OUTPUT_TABLE": str(table)})
    if layouts is not None:
        params["OUTPUT_LAYOUTS"] = str(layouts)
    params.update(overrides)
    return params


def export_params(layout, png=None, svg=None, pdf=None, layers=None, **overrides):
    params = {"LAYOUT": str(layout), "LAYERS": layers or [], "WIDTH": 180.0, "HEIGHT": 120.0,
              "MARGIN": 8.0, "DPI": 150}
    for key, value in (("OUTPUT_PNG", png), ("OUTPUT_SVG", svg), ("OUTPUT_PDF", pdf)):
        if value is not None:
            params[key] = str(value)
    params.update(overrides)
    return params


def qgis_process_args(params):
    """processing.run values as qgis_process --NAME=value strings."""
    args = {}
    for name, value in params.items():
        if value is None:
            value = ""
        elif isinstance(value, bool):
            value = int(value)
        elif isinstance(value, (list, tuple)):
            # qgis_process takes several values by repeating --NAME; one is all we pass here
            assert len(value) <= 1, "pass at most one layer through qgis_process_args"
            if not value:
                continue
            value = value[0]
        args[name] = value
    return args


def crop(source, out, x, y, width, height):
    subprocess.run(["gdal_translate", "-q", "-srcwin", str(x), str(y), str(width), str(height),
                    str(source), str(out)], check=True)
    return out


def read_features(path):
    """[(attributes dict, geometry WKT-free tuple of points or None)] and the layer's SRS."""
    ds = ogr.Open(str(path))
    assert ds is not None, f"cannot open {path}"
    layer = ds.GetLayer(0)
    out = []
    for feature in layer:
        attributes = feature.items()
        geometry = feature.GetGeometryRef()
        points = None if geometry is None else geometry.GetPoints()
        out.append((attributes, points))
    srs = layer.GetSpatialRef()
    return out, (srs.ExportToWkt() if srs is not None else "")
