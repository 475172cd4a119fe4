"""Reading DEMs and rating rasters for the algorithms, with the checks a user needs.

Shared by every algorithm that takes a DEM: the band as float64 with its valid mask, where the
grid lies, and the horizontal spacing in metres (SPEC section 1).
"""
import math
import os
import re
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np
from osgeo import gdal, osr
from qgis.core import (
    Qgis,
    QgsCoordinateReferenceSystem,
    QgsProcessingException,
    QgsRectangle,
    QgsUnitTypes,
)
from qgis.PyQt.QtCore import QCoreApplication

from ..core.rating import LARGEST_RATABLE
from ..core.spacing import geographic_spacing

# Names of the METRIC codes, in SPEC order (the core uses the same numbers).
METRIC_KEYS = ("effective_area", "perpendicular_distance", "douglas_peucker")

# Raster block data types that hold plain numbers, and their NumPy dtypes.
_NUMPY_TYPES = {
    Qgis.DataType.Byte: np.uint8,
    Qgis.DataType.UInt16: np.uint16,
    Qgis.DataType.Int16: np.int16,
    Qgis.DataType.UInt32: np.uint32,
    Qgis.DataType.Int32: np.int32,
    Qgis.DataType.Float32: np.float32,
    Qgis.DataType.Float64: np.float64,
}
if hasattr(Qgis.DataType, "Int8"):  # QGIS >= 3.30
    _NUMPY_TYPES[Qgis.DataType.Int8] = np.int8

if hasattr(Qgis, "DistanceUnit"):  # QGIS >= 3.30 (and 4.x, where QgsUnitTypes' enums are gone)
    _METERS = Qgis.DistanceUnit.Meters
    _UNKNOWN_UNIT = Qgis.DistanceUnit.Unknown
else:
    _METERS = QgsUnitTypes.DistanceUnit.DistanceMeters
    _UNKNOWN_UNIT = QgsUnitTypes.DistanceUnit.DistanceUnknownUnit


def tr(string):
    return QCoreApplication.translate("TerrainSketch", string)


# ---------------------------------------------------------------------------------- GDAL, safely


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


def _has_pam_sidecar(path):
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
    disable = bool(path) and os.path.exists(path) and not _has_pam_sidecar(path)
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


# A VRT is its own metadata store: GDAL writes the statistics QGIS computes into the .vrt
# itself when it closes, even when it was opened read-only.  Such inputs (small XML files) are
# kept as they were and put back if closing rewrote them.
_SELF_WRITING_SUFFIXES = (".vrt",)
_MAX_KEPT_BYTES = 16 << 20


@dataclass
class InputGuard:
    """What an algorithm's file inputs were like before QGIS opened them."""
    no_sidecar: list  # real paths that had no NAME.aux.xml
    contents: dict  # real path -> bytes, for inputs that GDAL may rewrite on closing


def guard_inputs(algorithm, parameters):
    """An :class:`InputGuard` for the algorithm's raster inputs given as file names."""
    from qgis.core import QgsProcessingParameterRasterLayer

    guard = InputGuard([], {})
    for definition in algorithm.parameterDefinitions():
        value = parameters.get(definition.name())
        if isinstance(definition, QgsProcessingParameterRasterLayer) and isinstance(value, str):
            path = source_path(value)
            if not os.path.isfile(path):
                continue
            real = os.path.realpath(path)
            # The dataset's own files too: a VRT's sources get statistics of their own.
            dataset = open_gdal(path)
            files = (gdal_quietly(dataset.GetFileList) or []) if dataset is not None else []
            dataset = None
            for name in {real, *(os.path.realpath(f) for f in files if os.path.isfile(f))}:
                if not _has_pam_sidecar(name) and not name.endswith(".aux.xml"):
                    guard.no_sidecar.append(name)
            if real.lower().endswith(_SELF_WRITING_SUFFIXES) and \
                    os.path.getsize(real) <= _MAX_KEPT_BYTES:
                with open(real, "rb") as f:
                    guard.contents[real] = f.read()
    return guard


def release_inputs(guard, context):
    """Close the input layers the context opened for the guarded paths, remove the
    NAME.aux.xml GDAL wrote on closing them and put back a VRT that closing rewrote.

    qgis_process opens the input layers itself, before any code of ours runs, so GDAL keeps
    the statistics QGIS computes and writes them beside the input (or into a VRT) when the
    layer closes.  A sidecar found now that was absent at the start is that one.
    """
    paths = set(guard.no_sidecar) | set(guard.contents)
    if not paths:
        return
    store = context.temporaryLayerStore()
    for layer in list(store.mapLayers().values()):
        if os.path.realpath(source_path(layer)) in paths:
            store.removeMapLayer(layer)  # deletes the layer: GDAL closes the dataset now
    for path in guard.no_sidecar:
        sidecar = path + ".aux.xml"
        if os.path.isfile(sidecar):
            try:
                os.remove(sidecar)
            except OSError:
                pass
    for path, original in guard.contents.items():
        try:
            with open(path, "rb") as f:
                if f.read() == original:
                    continue
            restored = path + ".terrain-sketch-restore"
            with open(restored, "wb") as f:
                f.write(original)
            os.chmod(restored, os.stat(path).st_mode & 0o7777)
            os.replace(restored, path)  # in one step, as the user had it
        except OSError:
            pass


def load_raster_layer(algorithm, parameters, name, context):
    """``algorithm.parameterAsRasterLayer`` without leaving a PAM sidecar beside the file."""
    value = parameters.get(name)
    path = source_path(value) if isinstance(value, str) else ""
    with no_new_sidecars(path):
        return algorithm.parameterAsRasterLayer(parameters, name, context)


@dataclass
class DemInfo:
    width: int
    height: int
    x_res: float  # map units per cell, east-west
    y_res: float  # map units per cell, north-south
    geotransform: tuple  # GDAL order, north-up
    metres_per_unit: float  # of the map units (projected); 1.0 when unknown
    unit_description: str


_PARAMETER_OF = {"DEM": "INPUT", "rating raster": "RATING"}


def check_band(layer, band, what="DEM"):
    if not 1 <= band <= layer.bandCount():
        raise QgsProcessingException(
            tr("Band {0} does not exist: the {1} has {2} band(s). Set BAND to a band from 1 to "
               "{2}.").format(band, what, layer.bandCount()))


def read_band(layer, band, what="DEM", window=None):
    """Band ``band`` of a raster layer as float64 and its valid mask (not nodata, finite).

    window: (row0, col0, n_rows, n_cols), in cells from the north-west corner, to read only
    that part of the grid (None: the whole band).
    The provider's block applies the layer's nodata settings: the source nodata value (unless
    the user switched it off) and any user-defined nodata ranges.
    """
    check_band(layer, band, what)
    provider = layer.dataProvider()
    if window is None:
        width, height = layer.width(), layer.height()
        request = layer.extent()
    else:
        request, height, width = _window_extent(layer, window)
    block = provider.block(band, request, width, height)
    if block is None or not block.isValid() or block.width() != width \
            or block.height() != height:
        raise QgsProcessingException(_unreadable(layer, band, what))
    dtype = _NUMPY_TYPES.get(block.dataType())
    if dtype is None:
        raise QgsProcessingException(
            tr("BAND: band {0} of the {1} does not hold plain numbers ({2}); elevations must be "
               "integers or floating point.").format(band, what, block.dataType()))
    raw = np.frombuffer(bytes(block.data()), dtype=dtype)
    if raw.size != width * height:
        raise QgsProcessingException(_unreadable(layer, band, what))
    raw = raw.reshape(height, width)
    values = raw.astype(np.float64)
    valid = np.isfinite(values)
    if block.hasNoDataValue():
        nodata = block.noDataValue()
        if dtype is np.float32:
            valid &= raw != np.float32(nodata)
        elif not math.isnan(nodata):
            valid &= values != nodata
    elif block.hasNoData():
        # No nodata value but a nodata bitmap: ask cell by cell (rare).
        for r in range(height):
            for c in range(width):
                if block.isNoData(r, c):
                    valid[r, c] = False
    return values, valid


def _window_extent(layer, window):
    """(map extent, n_rows, n_cols) of a window of whole cells of the layer's grid."""
    row0, col0, n_rows, n_cols = (int(v) for v in window)
    width, height = layer.width(), layer.height()
    if not (0 <= row0 and 0 <= col0 and n_rows > 0 and n_cols > 0
            and row0 + n_rows <= height and col0 + n_cols <= width):
        raise ValueError("window {0} lies outside the {1} x {2} grid".format(
            window, height, width))
    extent = layer.extent()
    x_res, y_res = extent.width() / width, extent.height() / height

    def x_at(col):  # the grid's own edges exactly, so that edge strips are whole cells
        return extent.xMaximum() if col == width else extent.xMinimum() + col * x_res

    def y_at(row):
        return extent.yMinimum() if row == height else extent.yMaximum() - row * y_res

    rectangle = QgsRectangle(x_at(col0), y_at(row0 + n_rows), x_at(col0 + n_cols), y_at(row0))
    return rectangle, n_rows, n_cols


def _unreadable(layer, band, what):
    """The message for a band QGIS cannot read (a damaged or truncated file)."""
    dataset = open_gdal(source_path(layer))
    detail = ""
    if dataset is not None and 1 <= band <= dataset.RasterCount:
        gdal.ErrorReset()
        if gdal_quietly(dataset.GetRasterBand(band).Checksum) is None or \
                gdal.GetLastErrorType() >= gdal.CE_Failure:
            detail = gdal_error_message()
    return tr("{0}: could not read band {1} of the {2} '{3}'{4}. The file may be damaged or "
              "truncated: check it with gdalinfo -checksum, or export it again.").format(
                  _PARAMETER_OF.get(what, "INPUT"), band, what, source_path(layer),
                  " (GDAL: {0})".format(detail) if detail else "")


# Working memory of rating and sketching, per cell (float64 copies of the DEM, both ratings and
# their view grids): a DEM needing more than the machine has is refused before it is read.
BYTES_PER_CELL = 80


def _physical_memory():
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return None


def check_size(layer):
    cells = layer.width() * layer.height()
    memory = _physical_memory()
    if memory and cells * BYTES_PER_CELL > memory:
        raise QgsProcessingException(tr(
            "INPUT has {0} x {1} cells, which need about {2:.1f} GB of memory; this machine has "
            "{3:.1f} GB. Clip the DEM (Raster > Extraction > Clip) or resample it to larger "
            "cells (gdalwarp -tr) first.").format(
                layer.width(), layer.height(), cells * BYTES_PER_CELL / 1e9, memory / 1e9))


def check_dem(layer, band, z_factor, feedback):
    """The :class:`DemInfo` of a DEM that the method can use (no cell is read): clear errors
    for rotated grids, colour images, too few cells, a missing band, latitudes beyond the
    poles; a warning for elevations in feet without Z_FACTOR."""
    check_grid(layer, band)
    check_dem_size(layer)
    check_band(layer, band)
    info = dem_grid(layer, feedback)
    if layer.crs().isValid() and layer.crs().isGeographic():
        check_geographic_extent(info)
    warn_about_units(layer, band, z_factor, feedback)
    return info


def read_dem(layer, band, feedback, z_factor=1.0):
    """The DEM band, its valid mask and a :class:`DemInfo`; clear errors for unusable DEMs and
    warnings for suspicious ones (parameter names as the algorithms call them)."""
    info = check_dem(layer, band, z_factor, feedback)
    check_size(layer)
    dem, valid = read_band(layer, band)
    summary = ValueSummary(layer, band, z_factor)
    summary.add(dem, valid)
    if summary.n_valid == 0:
        raise no_valid_elevations(band, layer)
    feedback.pushInfo(tr("DEM: {0} columns x {1} rows, cell {2:g} x {3:g} map units, band {4}; "
                         "{5} of {6} cells hold elevations.").format(
                             info.width, info.height, info.x_res, info.y_res, band,
                             summary.n_valid, dem.size))
    summary.warn(feedback)
    return dem, valid, info


def check_dem_size(layer):
    width, height = layer.width(), layer.height()
    if max(width, height) < 3:
        raise QgsProcessingException(
            tr("INPUT has only {0} x {1} cells: rating needs a row or a column of at least 3 "
               "cells. Give a larger DEM.").format(width, height))


def no_valid_elevations(band, layer=None):
    return QgsProcessingException(tr(
        "INPUT band {0} holds no valid elevations: every cell is nodata{1}. Check the DEM's "
        "nodata value (Layer Properties > Transparency) or choose another BAND.").format(
            band, _nodata_note(layer, band) if layer is not None else ""))


def dem_grid(layer, feedback):
    """The :class:`DemInfo` of a DEM layer, from its extent and CRS (no cell is read)."""
    width, height = layer.width(), layer.height()
    extent = layer.extent()
    x_res = extent.width() / width
    y_res = extent.height() / height
    geotransform = (extent.xMinimum(), x_res, 0.0, extent.yMaximum(), 0.0, -y_res)
    metres, how = metres_per_map_unit(layer.crs())
    if metres is None:
        metres, how = 1.0, tr("assumed metres")
        if not layer.crs().isGeographic():
            feedback.pushWarning(tr(
                "The DEM has no CRS or its units are unknown: taking map units as metres."))
    return DemInfo(width, height, x_res, y_res, geotransform, metres, how)


_COLOUR_BANDS = {
    gdal.GCI_RedBand: "red", gdal.GCI_GreenBand: "green", gdal.GCI_BlueBand: "blue",
    gdal.GCI_AlphaBand: "alpha (transparency)", gdal.GCI_PaletteIndex: "palette index",
    gdal.GCI_HueBand: "hue", gdal.GCI_SaturationBand: "saturation",
    gdal.GCI_LightnessBand: "lightness", gdal.GCI_CyanBand: "cyan",
    gdal.GCI_MagentaBand: "magenta", gdal.GCI_YellowBand: "yellow",
    gdal.GCI_BlackBand: "black (CMYK)", gdal.GCI_YCbCr_YBand: "luma",
    gdal.GCI_YCbCr_CbBand: "chroma", gdal.GCI_YCbCr_CrBand: "chroma",
}


def check_grid(layer, band):
    """Refuse rasters the method cannot use as they are: rotated grids, colour images."""
    if layer.providerType() != "gdal":
        return
    dataset = open_gdal(source_path(layer))
    if dataset is None:
        return
    geotransform = dataset.GetGeoTransform()
    if geotransform[2] != 0 or geotransform[4] != 0:
        raise QgsProcessingException(tr(
            "INPUT has a rotated or sheared grid (geotransform terms {0:g} and {1:g}); the "
            "profiles must run along rows and columns of a north-up grid. Warp the DEM to a "
            "north-up grid first (Raster > Projections > Warp, or gdalwarp).").format(
                geotransform[2], geotransform[4]))
    if (dataset.RasterXSize, dataset.RasterYSize) != (layer.width(), layer.height()):
        raise QgsProcessingException(tr(
            "INPUT's grid ({0} x {1} cells) is not north-up and QGIS reads it resampled ({2} x "
            "{3}). Warp the DEM to a north-up grid first (gdalwarp).").format(
                dataset.RasterXSize, dataset.RasterYSize, layer.width(), layer.height()))
    if 1 <= band <= dataset.RasterCount:
        colour = _COLOUR_BANDS.get(dataset.GetRasterBand(band).GetColorInterpretation())
        if colour is not None:
            raise QgsProcessingException(tr(
                "INPUT band {0} is the {1} channel of a colour image, not elevations. Give a "
                "DEM: a raster whose band holds heights (e.g. a GeoTIFF from SRTM or a "
                "national survey).").format(band, colour))


def _nodata_note(layer, band):
    provider = layer.dataProvider()
    if 1 <= band <= layer.bandCount() and provider.sourceHasNoDataValue(band) \
            and provider.useSourceNoDataValue(band):
        return tr(" (its nodata value is {0:g})").format(provider.sourceNoDataValue(band))
    return ""


# Values that mark voids in common DEM products (SRTM, USGS, ESRI, float32 minimum).
USUAL_VOIDS = (-32768.0, -32767.0, -9999.0, -99999.0, float(np.finfo(np.float32).min))

# Beyond this many metres of relief the values cannot be elevations in metres (Earth's largest
# relief, the Himalaya from their foothills, is under 9 km).
MAX_PLAUSIBLE_RELIEF_M = 9000.0


class ValueSummary:
    """What the warnings about a DEM's values need, gathered strip by strip (ratecells reads
    the DEM in strips, the other algorithms at once)."""

    def __init__(self, layer, band, z_factor=1.0):
        self.layer = layer
        self.z_factor = z_factor
        provider = layer.dataProvider()
        self.nodata = None
        if provider.sourceHasNoDataValue(band) and provider.useSourceNoDataValue(band):
            self.nodata = provider.sourceNoDataValue(band)
        self.n_valid = self.nan = self.infinite = self.finite_nodata = 0
        self.low, self.high = math.inf, -math.inf
        self.voids = dict.fromkeys(USUAL_VOIDS, 0)

    def add(self, dem, valid):
        self.n_valid += int(np.count_nonzero(valid))
        self.nan += int(np.count_nonzero(np.isnan(dem)))
        self.infinite += int(np.count_nonzero(np.isinf(dem)))
        self.finite_nodata += int(np.count_nonzero(np.isfinite(dem) & ~valid))
        values = dem[valid]
        if values.size:
            self.low = min(self.low, float(values.min()))
            self.high = max(self.high, float(values.max()))
            self.check_range()
            if self.nodata is None:
                for void in USUAL_VOIDS:
                    self.voids[void] += int(np.count_nonzero(values == void))

    def check_range(self):
        """Refuse elevations whose areas would overflow (the kernels' limit)."""
        extreme = max(abs(self.low), abs(self.high)) * max(self.z_factor, 1.0)
        if extreme > LARGEST_RATABLE:
            raise QgsProcessingException(tr(
                "INPUT holds elevations of {0:g} (after Z_FACTOR), beyond the {1:g} that can "
                "be rated: is it an undeclared nodata value? Set the DEM's nodata value "
                "(Layer Properties > Transparency, or gdal_edit -a_nodata).").format(
                    self.low if abs(self.low) > abs(self.high) else self.high, LARGEST_RATABLE))

    def relief(self):
        return self.high - self.low if self.n_valid else 0.0

    def warn(self, feedback):
        """Warnings for values that are read in a way the user may not expect."""
        nodata, low, high = self.nodata, self.low, self.high
        nan_is_nodata = nodata is not None and math.isnan(nodata)
        if self.infinite or (self.nan and not nan_is_nodata):
            feedback.pushWarning(tr(
                "INPUT holds {0} NaN and {1} infinite values: they are treated as nodata.")
                .format(self.nan, self.infinite))
        for void, n in self.voids.items():
            if n:
                feedback.pushWarning(tr(
                    "INPUT has no nodata value, but {0} cells hold {1:g}, a usual nodata value: "
                    "they are taken as elevations. If they are voids, set the nodata value "
                    "(Layer Properties > Transparency, or gdal_edit -a_nodata {1:g}).").format(
                        n, void))
        if nodata is not None and math.isfinite(nodata) and low < nodata < high:
            feedback.pushWarning(tr(
                "INPUT's nodata value {0:g} lies within its elevations ({1:g} to {2:g}): every "
                "cell equal to {0:g} ({3} cells) is treated as nodata, also where it is a real "
                "elevation. If {0:g} is a real elevation in this DEM, clear or change the nodata "
                "value (Layer Properties > Transparency, or gdal_edit -unsetnodata).").format(
                    nodata, low, high, self.finite_nodata))
        if self.n_valid and low == high:
            feedback.pushWarning(tr(
                "INPUT is flat (every elevation is {0:g}): every rating is 0 and a sketch has "
                "no strokes.").format(low))
        if self.layer.width() < 3 or self.layer.height() < 3:
            feedback.pushWarning(tr(
                "INPUT has {0} x {1} cells: profiles of fewer than 3 cells have no interior "
                "cell, so their ratings are all 0.").format(self.layer.width(),
                                                           self.layer.height()))


_FEET = ("ft", "foot", "feet", "us-ft", "ftus", "us survey foot", "us_survey_foot",
         "international foot", "foot_us")
_METRES = ("m", "metre", "meter", "metres", "meters")


def vertical_unit(layer, band):
    """(unit name, metres per unit or None) of the elevations as GDAL reports them: the band's
    unit type, else the vertical part of a compound CRS; ('', None) when nothing says."""
    if layer.providerType() != "gdal":
        return "", None
    dataset = open_gdal(source_path(layer))
    if dataset is None or not 1 <= band <= dataset.RasterCount:
        return "", None
    unit = (dataset.GetRasterBand(band).GetUnitType() or "").strip()
    if unit.lower() in _FEET:
        return unit, 0.3048
    if unit.lower() in _METRES:
        return unit, 1.0
    srs = gdal_quietly(dataset.GetSpatialRef)
    if srs is not None and srs.IsCompound():
        factor = gdal_quietly(srs.GetTargetLinearUnits, "VERT_CS")
        if factor:
            return srs.GetAttrValue("VERT_CS|UNIT") or "{0:g} m".format(factor), float(factor)
    return unit, None


def warn_about_units(layer, band, z_factor, feedback):
    unit, metres = vertical_unit(layer, band)
    if metres is not None and abs(metres - 0.3048) < 1e-4 and abs(z_factor - 1.0) < 1e-12:
        feedback.pushWarning(tr(
            "INPUT's elevations are in feet (GDAL reports the unit '{0}') but Z_FACTOR is 1: "
            "the ratings and the drawing take them as metres, 3.28 times too high. Set Z_FACTOR "
            "to 0.3048 (feet) or 0.3048006 (US survey feet).").format(unit))
    elif metres == 1.0 and abs(z_factor - 1.0) > 1e-12:
        feedback.pushWarning(tr(
            "INPUT's elevations are in metres (GDAL reports '{0}') but Z_FACTOR is {1:g}: "
            "leave Z_FACTOR at 1 unless you mean to exaggerate.").format(unit, z_factor))


def warn_about_relief(info, relief, z_factor, row_spacing, col_spacing, feedback):
    """Warn when the relief, in metres after Z_FACTOR, cannot be real for the DEM's extent."""
    relief = float(relief) * z_factor  # relief: of the raw elevations
    east_west = float(np.max(np.atleast_1d(row_spacing))) * info.width
    north_south = float(col_spacing) * info.height
    extent = max(east_west, north_south)
    if relief > MAX_PLAUSIBLE_RELIEF_M:
        feedback.pushWarning(tr(
            "INPUT's relief is {0:.0f} m after Z_FACTOR {1:g}, more than any relief on Earth: "
            "the elevations are probably not in metres. Set Z_FACTOR to convert them (0.3048 "
            "for feet, 0.1 for decimetres, 0.01 for centimetres).").format(relief, z_factor))
    elif relief > extent:
        feedback.pushWarning(tr(
            "INPUT's relief ({0:.4g} m after Z_FACTOR {1:g}) exceeds its horizontal extent "
            "({2:.4g} m): slopes steeper than 45 degrees everywhere are implausible. Check the "
            "DEM's CRS (degrees taken as metres?) and Z_FACTOR (elevations in feet or "
            "centimetres?).").format(relief, z_factor, extent))


def check_geographic_extent(info):
    """A geographic grid must lie within the poles and span at most 360 degrees."""
    north = info.geotransform[3]
    south = north - info.height * info.y_res
    slack = 1e-9 * max(1.0, info.y_res)
    if north > 90.0 + slack or south < -90.0 - slack:
        raise QgsProcessingException(tr(
            "INPUT is in geographic coordinates but reaches latitude {0:g}, beyond the poles: "
            "its CRS or georeferencing is wrong. Assign the right CRS (Layer Properties > "
            "Source) or fix the geotransform.").format(north if north > 90 else south))
    if info.width * info.x_res > 360.0 + slack:
        raise QgsProcessingException(tr(
            "INPUT is in geographic coordinates but spans {0:g} degrees of longitude, more "
            "than the whole Earth: its CRS or georeferencing is wrong.").format(
                info.width * info.x_res))


def spacing_in_metres(layer, info, feedback):
    """(row_spacing, col_spacing) in metres, as ``core.rating.rate_dem`` takes them."""
    crs = layer.crs()
    if crs.isValid() and crs.isGeographic():
        y_max = info.geotransform[3]
        row_spacing, col_spacing = geographic_spacing(y_max, info.x_res, info.y_res, info.height)
        feedback.pushInfo(tr(
            "Geographic DEM ({0}): spacing on the WGS 84 ellipsoid; east-west {1:.4f} m "
            "(northern row) to {2:.4f} m (southern row), north-south {3:.4f} m at the "
            "central latitude {4:.6f} deg.").format(
                crs.authid() or crs.description(), row_spacing[0], row_spacing[-1],
                col_spacing, y_max - 0.5 * info.height * info.y_res))
        narrowest = int(np.argmin(row_spacing))
        if row_spacing[narrowest] < col_spacing / 10.0:
            feedback.pushWarning(tr(
                "Near latitude {0:.4f} deg the cells are {1:.3g} m wide east-west but {2:.3g} m "
                "north-south: profiles along rows there are squeezed. Near the poles, reproject "
                "the DEM to a polar CRS (e.g. EPSG:3413 or EPSG:3031) for a faithful "
                "sketch.").format(y_max - (narrowest + 0.5) * info.y_res,
                                  row_spacing[narrowest], col_spacing))
        if info.geotransform[0] < -180.0 or info.geotransform[0] + info.width * info.x_res > 180.0:
            feedback.pushInfo(tr(
                "The DEM crosses the antimeridian: its longitudes beyond +/-180 deg are kept as "
                "they are, so the profiles stay continuous."))
        return row_spacing, col_spacing
    row_spacing = info.x_res * info.metres_per_unit
    col_spacing = info.y_res * info.metres_per_unit
    feedback.pushInfo(tr(
        "Projected DEM ({0}, {1}): spacing east-west {2:.6f} m, north-south {3:.6f} m.")
        .format(crs.authid() or crs.description() or tr("no CRS"), info.unit_description,
                row_spacing, col_spacing))
    if not (row_spacing > 0 and col_spacing > 0):
        raise QgsProcessingException(tr("The DEM's cell size is not positive."))
    if max(row_spacing, col_spacing) > LARGEST_RATABLE:
        raise QgsProcessingException(tr(
            "INPUT's cells are {0:g} m wide, beyond the {1:g} m that can be rated: its "
            "georeferencing is wrong. Fix the geotransform (gdal_edit -a_ullr) or assign the "
            "right CRS.").format(max(row_spacing, col_spacing), LARGEST_RATABLE))
    return row_spacing, col_spacing


def prepare_dem(layer, band, z_factor, feedback):
    """(dem, valid, info, row_spacing, col_spacing): :func:`read_dem`, the spacing in metres
    and the plausibility warnings that need both."""
    dem, valid, info = read_dem(layer, band, feedback, z_factor)
    row_spacing, col_spacing = spacing_in_metres(layer, info, feedback)
    relief = float(dem[valid].max() - dem[valid].min())
    warn_about_relief(info, relief, z_factor, row_spacing, col_spacing, feedback)
    return dem, valid, info, row_spacing, col_spacing


def metres_per_map_unit(crs):
    """(metres per map unit, description), or (None, None) when unknown or geographic."""
    if not crs.isValid() or crs.isGeographic():
        return None, None
    units = crs.mapUnits()
    if units == _UNKNOWN_UNIT:
        return None, None
    factor = QgsUnitTypes.fromUnitToUnitFactor(units, _METERS)
    name = QgsUnitTypes.toString(units)
    # QGIS 3.22 reports US survey feet as feet (0.3048 m); the CRS definition knows the
    # exact factor (1200/3937 m), so prefer it when it names a unit close to QGIS's.
    try:
        srs = osr.SpatialReference()
        if srs.ImportFromWkt(crs.toWkt(
                QgsCoordinateReferenceSystem.WktVariant.WKT_PREFERRED_GDAL)) == 0:
            exact = srs.GetLinearUnits()
            if exact > 0 and abs(exact / factor - 1.0) < 1e-4 and exact != factor:
                return exact, tr("{0}, {1} m per unit from the CRS").format(
                    srs.GetLinearUnitsName(), exact)
    except Exception:  # noqa: BLE001 -- the QGIS factor stands
        pass
    if factor == 1.0:
        return factor, name
    return factor, tr("{0}, {1} m per unit").format(name, factor)


def read_rating(rating_layer, dem_layer, valid, metric, feedback, z_factor=None):
    """Row and column ratings from a ``ratecells`` output for the same grid as the DEM."""
    if rating_layer.bandCount() != 2:
        raise QgsProcessingException(tr(
            "RATING must be the two-band output of 'Rate cells' (row and column rating); this "
            "raster has {0} band(s). Rate the DEM with 'Rate cells' or leave RATING "
            "empty.").format(rating_layer.bandCount()))
    if (rating_layer.width(), rating_layer.height()) != (dem_layer.width(), dem_layer.height()):
        raise QgsProcessingException(tr(
            "RATING has {0} x {1} cells but the DEM {2} x {3}: rate this DEM with 'Rate cells' "
            "or leave RATING empty.").format(rating_layer.width(), rating_layer.height(),
                                              dem_layer.width(), dem_layer.height()))
    a, b = rating_layer.extent(), dem_layer.extent()
    tolerance = 1e-6 * max(b.width() / dem_layer.width(), b.height() / dem_layer.height())
    if (abs(a.xMinimum() - b.xMinimum()) > tolerance or abs(a.yMaximum() - b.yMaximum()) > tolerance
            or abs(a.width() - b.width()) > tolerance * dem_layer.width()
            or abs(a.height() - b.height()) > tolerance * dem_layer.height()):
        raise QgsProcessingException(tr(
            "RATING lies on another grid than the DEM (its extent differs): rate this DEM with "
            "'Rate cells' or leave RATING empty."))
    row, row_valid = read_band(rating_layer, 1, "rating raster")
    col, col_valid = read_band(rating_layer, 2, "rating raster")
    row[~row_valid] = np.nan
    col[~col_valid] = np.nan
    if np.any(valid & ~(row_valid & col_valid)):
        feedback.pushWarning(tr(
            "RATING has nodata where the DEM has elevations: those cells are left out."))
    row[~valid] = np.nan
    col[~valid] = np.nan
    dataset = open_gdal(source_path(rating_layer))
    made_with = dataset.GetMetadataItem("TERRAIN_SKETCH_METRIC") if dataset else None
    if made_with and made_with != METRIC_KEYS[metric]:
        feedback.pushWarning(tr(
            "RATING was made with the metric {0} but METRIC asks for {1}: the ratings are used "
            "as they are (tolerances are in their units).").format(made_with, METRIC_KEYS[metric]))
    made_z = dataset.GetMetadataItem("TERRAIN_SKETCH_Z_FACTOR") if dataset else None
    try:
        made_z = float(made_z) if made_z else None
    except ValueError:
        made_z = None
    if made_z is not None and z_factor is not None and abs(made_z - z_factor) > 1e-12 * z_factor:
        feedback.pushWarning(tr(
            "RATING was made with Z_FACTOR {0:g} but Z_FACTOR is {1:g} now: the ratings are "
            "used as they are; rate the DEM again with Z_FACTOR {1:g} if that is what you "
            "mean.").format(made_z, z_factor))
    feedback.pushInfo(tr("Using the ratings of {0}.").format(rating_layer.source()))
    return row, col


def rating_kernel(feedback):
    """The rating kernel to run ($TERRAIN_SKETCH_KERNEL: numpy, numba or auto), logged."""
    from ..core import rating
    try:
        kernel = rating.choose_kernel()
    except ValueError as error:
        raise QgsProcessingException(tr("Cannot choose the rating kernel: {0}.").format(error))
    asked = os.environ.get(rating.KERNEL_VARIABLE) or "auto"
    feedback.pushInfo(tr("Rating kernel: {0} ({1}={2}).").format(
        kernel, rating.KERNEL_VARIABLE, asked))
    return kernel
