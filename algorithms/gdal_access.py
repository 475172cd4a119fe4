"""GDAL, safely: silenced errors, one-line messages, dataset names, opening a raster without
GDAL writing NAME.aux.xml beside it, and why a raster parameter's file cannot be read.
"""
import os
import re
from contextlib import contextmanager

from osgeo import gdal
from qgis.PyQt.QtCore import QCoreApplication


def tr(string):
    return QCoreApplication.translate("TerrainSketch", string)


def gdal_quietly(function, *args, **kwargs):
    """``function(*args)`` with GDAL's messages silenced; None where GDAL failed.

    QGIS 3.40's Processing turns gdal.UseExceptions() on for the whole process, 3.22 does not:
    this gives the same answer either way.
    """
    gdal.PushErrorHandler("CPLQuietErrorHandler")
    try:
        return function(*args, **kwargs)
    except RuntimeError:
        return None
    finally:
        gdal.PopErrorHandler()


def gdal_error_message():
    """GDAL's last error, on one line (GDAL 3.10 appends "May be caused by: ..." lines)."""
    return " ".join((gdal.GetLastErrorMsg() or "").split())


def source_path(layer_or_source):
    """The GDAL dataset name of a raster layer (or source string), without QGIS's options."""
    source = layer_or_source if isinstance(layer_or_source, str) else layer_or_source.source()
    return source.split("|")[0]


def has_pam_sidecar(path):
    return os.path.exists(path + ".aux.xml") or os.path.exists(path + ".aux")


@contextmanager
def no_new_sidecars(path):
    """Open ``path`` (in this thread) without GDAL writing NAME.aux.xml beside it.

    QGIS computes band statistics when it opens a raster layer and GDAL keeps them in a PAM
    sidecar, NAME.aux.xml, written into the user's folder.  GDAL_PAM_ENABLED=NO, set for this
    thread only while the dataset is opened, stops that.  When a sidecar already exists it may
    hold the nodata value or georeferencing, so it is left enabled to be read (GDAL may then add
    statistics to it).
    """
    disable = bool(path) and os.path.exists(path) and not has_pam_sidecar(path)
    if not disable:
        yield
        return
    previous = gdal.GetThreadLocalConfigOption("GDAL_PAM_ENABLED", None)
    gdal.SetThreadLocalConfigOption("GDAL_PAM_ENABLED", "NO")
    try:
        yield
    finally:
        gdal.SetThreadLocalConfigOption("GDAL_PAM_ENABLED", previous)


def open_gdal(path):
    """The GDAL raster dataset at ``path`` (read-only, no sidecar written), or None."""
    with no_new_sidecars(path):
        return gdal_quietly(gdal.OpenEx, path, gdal.OF_RASTER)


_URI_PREFIX = re.compile(r"^[A-Za-z][A-Za-z0-9_]+:")  # GPKG:..., NETCDF:..., HDF5:... (not C:\)


def raster_source_problem(name, value, what="DEM"):
    """Why the string ``value`` of raster parameter ``name`` cannot be read, or None."""
    path = source_path(value)
    if open_gdal(path) is not None:
        return None
    virtual = path.startswith("/vsi") or _URI_PREFIX.match(path)
    if not virtual and not os.path.exists(path):
        return tr("{0}: the file '{1}' does not exist. Give the path of an existing {2} "
                  "raster (e.g. a GeoTIFF).").format(name, path, what)
    if os.path.isdir(path):
        return tr("{0}: '{1}' is a folder, not a raster file. Give the path of a {2} "
                  "raster.").format(name, path, what)
    if gdal_quietly(gdal.OpenEx, path, gdal.OF_VECTOR) is not None:
        return tr("{0}: '{1}' holds vector data (points, lines or polygons), not a raster. "
                  "Give a {2}: a raster of elevations.").format(name, path, what)
    return tr("{0}: GDAL cannot read '{1}' as a raster{2}. Give a {3} in a format GDAL reads "
              "(GeoTIFF, SRTM .hgt, USGS .dem, ASCII grid...).").format(
                  name, path, ": " + gdal_error_message() if gdal_error_message() else "", what)

