"""The view record (SPEC section 9): what a layout needs so that anything else can be placed
into it, as a JSON object.  Pure Python and NumPy: building, validating, reading and writing the
text; algorithms/view_record_store.py stores it with the layout (GeoPackage layer metadata, a
``NAME.tsview.json`` sidecar, a memory layer's custom property).

The schema was agreed with the panorama branch (VIEW_RECORD.md); keys are never renamed, only
added.  Added here, beyond VIEW_RECORD.md: ``cell_width`` and ``cell_height`` of oblique records
(layout units between the DEM's cell centres along a row and along a column, as
``core.sketch.Grid`` has them): an azimuth view's rotated grid is recomputed from them exactly.

The frame of an oblique view: u along the profiles from the viewer's left, v across them from
the front edge, both in cell units of the view grid, cell k of profile d centred at
(k + 0.5, d + 0.5).  ``frame.to_dem`` is the affine map from (u, v) to the DEM's fractional
(col, row) (GDAL's: cell (r, c) spans [c, c + 1] x [r, r + 1]).
"""
import hashlib
import json
import math

import numpy as np

from . import views

FORMAT = "terrain-sketch-view"
VERSION = 1
KEY = "TERRAIN_SKETCH_VIEW"  # the GeoPackage metadata item and the custom property
SIDECAR_SUFFIX = ".tsview.json"
OBLIQUE, PANORAMA = "oblique", "panorama"
KINDS = (OBLIQUE, PANORAMA)
ANY_DIRECTION = 4  # view of a record seen from an azimuth that is not one of the four sides
SIDE_AZIMUTHS = {views.SOUTH: 180.0, views.WEST: 270.0, views.NORTH: 0.0, views.EAST: 90.0}


class ViewRecordError(ValueError):
    """A record that is not one: the message names the key that is wrong."""


def dem_digest(dem, valid):
    """blake2b (20 bytes, hex) of the valid elevations (raw band values, 0 at nodata) and the
    valid mask: the same digest as ``algorithms.any_direction.cache_key``."""
    dem = np.asarray(dem, dtype=np.float64)
    valid = np.asarray(valid, dtype=bool)
    digest = hashlib.blake2b(digest_size=20)
    digest.update(np.ascontiguousarray(np.where(valid, dem, 0.0)).tobytes())
    digest.update(np.packbits(valid).tobytes())
    return digest.hexdigest()


# ------------------------------------------------------------------------------ frames

def side_to_dem(view, dem_shape):
    """``to_dem`` of the four sides (views.SOUTH ...): views.grid_position as a matrix."""
    n_rows, n_cols = (int(v) for v in dem_shape)
    if view == views.SOUTH:
        return ((0.0, 1.0, 0.0), (float(n_rows), 0.0, -1.0))
    if view == views.NORTH:
        return ((float(n_cols), -1.0, 0.0), (0.0, 0.0, 1.0))
    if view == views.WEST:
        return ((0.0, 0.0, 1.0), (0.0, 1.0, 0.0))
    if view == views.EAST:
        return ((float(n_cols), 0.0, -1.0), (float(n_rows), -1.0, 0.0))
    raise ViewRecordError(f"view: {view!r} is not one of the four sides (0 to 3)")


def side_shape(view, dem_shape):
    """(D, K) of a side's view grid."""
    n_rows, n_cols = (int(v) for v in dem_shape)
    return (n_rows, n_cols) if views.profiles_are_rows(view) else (n_cols, n_rows)


def rotated_to_dem(rotation):
    """``to_dem`` of an azimuth view from its ``core.azimuth.Rotation``: the view grid is the
    rotated grid seen from its south, so profile d is rotated row n_d - 1 - d and the frame's
    v is the rotated grid's row coordinate n_d - v."""
    return rotated_frame_to_dem(rotation.to_dem, rotation.shape)


def rotated_frame_to_dem(rotated_to_dem_matrix, rotated_shape):
    """``rotated_to_dem`` from the rotated grid's own to_dem and shape (``azimuth.frame``)."""
    (a, b, c), (d, e, f) = rotated_to_dem_matrix
    n_d = float(rotated_shape[0])
    return ((a + c * n_d, b, -c), (d + f * n_d, e, -f))


def apply(matrix, u, v):
    """(col, row) = matrix applied to (u, v) (arrays or numbers)."""
    (a, b, c), (d, e, f) = matrix
    u = np.asarray(u, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    return a + b * u + c * v, d + e * u + f * v


def inverse(matrix):
    """The affine matrix of the inverse map, (col, row) -> (u, v)."""
    (a, b, c), (d, e, f) = matrix
    det = b * f - c * e
    if det == 0 or not math.isfinite(det):
        raise ViewRecordError("frame.to_dem: the matrix is singular")
    # u = ( f (col - a) - c (row - d)) / det,  v = (-e (col - a) + b (row - d)) / det
    return ((-(f * a - c * d) / det, f / det, -c / det),
            (-(-e * a + b * d) / det, -e / det, b / det))


# ------------------------------------------------------------------------------ building

def _dem_part(source, band, z_factor, dem_shape, geotransform, crs, crs_authid, digest):
    return {"source": str(source), "band": int(band), "z_factor": float(z_factor),
            "shape": [int(dem_shape[0]), int(dem_shape[1])],
            "geotransform": [float(g) for g in geotransform],
            "crs": str(crs or ""), "crs_authid": str(crs_authid or ""), "digest": str(digest)}


def oblique_record(*, dem_source, band, z_factor, dem_shape, geotransform, dem_crs,
                   dem_crs_authid, digest, layout_crs, layout_crs_authid,
                   vertical_exaggeration, z_min, height_scale, view, azimuth, origin,
                   separation, cell_along, cell_across, cell_width, cell_height, frame_shape,
                   to_dem, algorithm="terrainsketch:sketch"):
    """A validated record of kind "oblique" (every argument as VIEW_RECORD.md names it)."""
    record = {
        "format": FORMAT, "version": VERSION, "kind": OBLIQUE, "algorithm": str(algorithm),
        "dem": _dem_part(dem_source, band, z_factor, dem_shape, geotransform, dem_crs,
                         dem_crs_authid, digest),
        "layout_crs": str(layout_crs or ""), "layout_crs_authid": str(layout_crs_authid or ""),
        "vertical_exaggeration": float(vertical_exaggeration), "z_min": float(z_min),
        "height_scale": float(height_scale),
        "view": int(view), "azimuth": float(azimuth),
        "origin": [float(origin[0]), float(origin[1])],
        "separation": float(separation), "cell_along": float(cell_along),
        "cell_across": float(cell_across),
        "cell_width": float(cell_width), "cell_height": float(cell_height),
        "frame": {"shape": [int(frame_shape[0]), int(frame_shape[1])],
                  "to_dem": [[float(x) for x in row] for row in to_dem]},
    }
    return validate(record)


def sketch_record(grid, dem, valid, *, view, azimuth_deg, separation, z_min,
                  vertical_exaggeration, dem_source, band, z_factor, dem_crs, dem_crs_authid,
                  layout_crs, layout_crs_authid, algorithm="terrainsketch:sketch"):
    """The record of a sketch of ``grid`` (core.sketch.Grid of the DEM), as core.sketch or
    core.azimuth drew it: view 0..3 a side (azimuth_deg ignored), or azimuth_deg not None for
    any other direction (where the rotated grid lies: ``azimuth.frame``, as ``plan`` has it).
    dem, valid: the raw band and its mask (for the digest)."""
    from . import azimuth  # here: azimuth imports sketch, which some callers import first

    if azimuth_deg is not None:
        az, shape, cell, _, rotated = azimuth.frame(
            grid.z.shape, grid.geotransform, grid.cell_width, grid.cell_height, azimuth_deg)
        view_code, to_dem = ANY_DIRECTION, rotated_frame_to_dem(rotated, shape)
        along = across = cell
    else:
        view_code, az = int(view), SIDE_AZIMUTHS[int(view)]
        to_dem, shape = side_to_dem(view_code, grid.z.shape), side_shape(view_code, grid.z.shape)
        rows = views.profiles_are_rows(view_code)
        along = grid.cell_width if rows else grid.cell_height
        across = grid.cell_height if rows else grid.cell_width
    x0, y0 = grid.lower_left()
    return oblique_record(
        dem_source=dem_source, band=band, z_factor=z_factor, dem_shape=grid.z.shape,
        geotransform=grid.geotransform, dem_crs=dem_crs, dem_crs_authid=dem_crs_authid,
        digest=dem_digest(dem, valid), layout_crs=layout_crs,
        layout_crs_authid=layout_crs_authid, vertical_exaggeration=vertical_exaggeration,
        z_min=z_min, height_scale=grid.height_scale, view=view_code, azimuth=az,
        origin=(x0, y0), separation=separation, cell_along=along, cell_across=across,
        cell_width=grid.cell_width, cell_height=grid.cell_height, frame_shape=shape,
        to_dem=to_dem, algorithm=algorithm)


# ------------------------------------------------------------------------------ validating

def _fail(key, why):
    raise ViewRecordError(f"{key}: {why}")


def _get(obj, key, path):
    if not isinstance(obj, dict) or key not in obj:
        _fail(path + key, "missing")
    return obj[key]


def _number(obj, key, path="", positive=False, non_negative=False):
    value = _get(obj, key, path)
    if isinstance(value, bool) or not isinstance(value, (int, float)) \
            or not math.isfinite(value):
        _fail(path + key, f"must be a finite number, not {value!r}")
    if positive and not value > 0:
        _fail(path + key, f"must be greater than 0, not {value!r}")
    if non_negative and value < 0:
        _fail(path + key, f"must not be negative, not {value!r}")
    return float(value)


def _integer(obj, key, path="", minimum=None):
    value = _get(obj, key, path)
    if isinstance(value, bool) or not isinstance(value, int):
        if not (isinstance(value, float) and value.is_integer()):
            _fail(path + key, f"must be a whole number, not {value!r}")
    value = int(value)
    if minimum is not None and value < minimum:
        _fail(path + key, f"must be {minimum} or more, not {value}")
    return value


def _whole_numbers(values, key):
    for i, item in enumerate(values):
        if isinstance(item, bool) or not isinstance(item, (int, float)) \
                or not float(item).is_integer() or item < 1:
            _fail(f"{key}[{i}]", f"must be a whole number of at least 1, not {item!r}")


def _string(obj, key, path=""):
    value = _get(obj, key, path)
    if not isinstance(value, str):
        _fail(path + key, f"must be a text, not {value!r}")
    return value


def _numbers(obj, key, count, path=""):
    value = _get(obj, key, path)
    if not isinstance(value, (list, tuple)) or len(value) != count:
        _fail(path + key, f"must be a list of {count} numbers, not {value!r}")
    for i, item in enumerate(value):
        if isinstance(item, bool) or not isinstance(item, (int, float)) \
                or not math.isfinite(item):
            _fail(f"{path}{key}[{i}]", f"must be a finite number, not {item!r}")
    return [float(x) for x in value]


def validate(record):
    """``record`` (a dict) if it is a valid view record; else ViewRecordError naming the key."""
    if not isinstance(record, dict):
        raise ViewRecordError(f"the record must be a JSON object, not {type(record).__name__}")
    if record.get("format") != FORMAT:
        _fail("format", f"must be {FORMAT!r}, not {record.get('format')!r}")
    version = _integer(record, "version", minimum=1)
    if version > VERSION:
        _fail("version", f"{version} was written by a newer Terrain Sketch (this one reads "
                         f"version {VERSION}); update the plugin")
    kind = _string(record, "kind")
    if kind not in KINDS:
        _fail("kind", f"must be one of {', '.join(KINDS)}, not {kind!r}")
    _string(record, "algorithm")
    dem = _get(record, "dem", "")
    if not isinstance(dem, dict):
        _fail("dem", "must be an object")
    _string(dem, "source", "dem.")
    _integer(dem, "band", "dem.", minimum=1)
    _number(dem, "z_factor", "dem.", positive=True)
    shape = _get(dem, "shape", "dem.")
    if not (isinstance(shape, (list, tuple)) and len(shape) == 2):
        _fail("dem.shape", f"must be [rows, cols], not {shape!r}")
    _whole_numbers(shape, "dem.shape")
    _numbers(dem, "geotransform", 6, "dem.")
    _string(dem, "crs", "dem.")
    _string(dem, "crs_authid", "dem.")
    digest = _string(dem, "digest", "dem.")
    if not digest or any(ch not in "0123456789abcdef" for ch in digest):
        _fail("dem.digest", f"must be a hexadecimal digest, not {digest!r}")
    _string(record, "layout_crs")
    _string(record, "layout_crs_authid")
    _number(record, "vertical_exaggeration", non_negative=True)
    _number(record, "z_min")
    _number(record, "height_scale", positive=True)
    _number(record, "azimuth")
    if kind == OBLIQUE:
        view = _integer(record, "view", minimum=0)
        if view > ANY_DIRECTION:
            _fail("view", f"must be 0 to 4, not {view}")
        if view < ANY_DIRECTION and _number(record, "azimuth") != SIDE_AZIMUTHS[view]:
            _fail("azimuth", f"of view {view} must be {SIDE_AZIMUTHS[view]:g}")
        _numbers(record, "origin", 2)
        for key in ("separation", "cell_along", "cell_across", "cell_width", "cell_height"):
            _number(record, key, positive=True)
        frame = _get(record, "frame", "")
        if not isinstance(frame, dict):
            _fail("frame", "must be an object")
        fshape = _get(frame, "shape", "frame.")
        if not (isinstance(fshape, (list, tuple)) and len(fshape) == 2):
            _fail("frame.shape", f"must be [D, K], not {fshape!r}")
        _whole_numbers(fshape, "frame.shape")
        to_dem = _get(frame, "to_dem", "frame.")
        if not (isinstance(to_dem, (list, tuple)) and len(to_dem) == 2):
            _fail("frame.to_dem", "must be [[a, b, c], [d, e, f]]")
        for i in range(2):
            _numbers({"to_dem[%d]" % i: to_dem[i]}, "to_dem[%d]" % i, 3, "frame.")
        inverse(to_dem)
    else:
        observer = _get(record, "observer", "")
        for key in ("x", "y", "layout_x", "layout_y", "ground", "eye", "height"):
            _number(observer, key, "observer.")
        _number(record, "field_of_view", positive=True)
        _number(record, "angular_step", positive=True)
        _integer(record, "rays", minimum=1)
        rings = _get(record, "rings", "")
        for key in ("min_distance", "max_distance", "cell"):
            _number(rings, key, "rings.", non_negative=True)
        _integer(rings, "count", "rings.", minimum=1)
        _number(record, "refraction")
        _number(record, "earth_radius", positive=True)
        _number(record, "focal_length", positive=True)
    return record


# ------------------------------------------------------------------------------ text

def to_json(record):
    """The record as JSON text (validated first; floats written exactly, as repr does)."""
    return json.dumps(validate(record), sort_keys=True, allow_nan=False)


def from_json(text):
    """The validated record in ``text``; ViewRecordError if it is not JSON or not a record."""
    try:
        record = json.loads(text)
    except (TypeError, ValueError) as error:
        raise ViewRecordError(f"not JSON ({error})") from None
    return validate(record)


def describe(record):
    """A short description for messages: 'the view from the south', 'from azimuth 225'..."""
    if record.get("kind") == PANORAMA:
        return "a panorama"
    view = record.get("view")
    if view in SIDE_AZIMUTHS:
        return "the view from the " + views.VIEW_NAMES[view]
    return "the view from azimuth {0:g}".format(record.get("azimuth", float("nan")))
