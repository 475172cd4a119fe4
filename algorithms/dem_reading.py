"""Reading a DEM for the algorithms, with the checks a user needs: the band as float64 with its
valid mask, where the grid lies (:class:`DemInfo`), and clear errors for rasters the method
cannot use (rotated grids, colour images, too few cells, no valid cell, too big for memory) or
warnings for suspicious values (NaN, usual void values without a nodata value, flat DEMs).
"""
import math
import os
from dataclasses import dataclass

import numpy as np
from osgeo import gdal
from qgis.core import Qgis, QgsProcessingException, QgsRectangle
from qgis.PyQt.QtCore import QCoreApplication

from ..core.rating import LARGEST_RATABLE
from .gdal_access import gdal_error_message, gdal_quietly, open_gdal, source_path
from .units_and_spacing import (
    metres_per_map_unit,
    spacing_in_metres,
    warn_about_relief,
    warn_about_units,
)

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


def tr(string):
    return QCoreApplication.translate("TerrainSketch", string)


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


def read_band(layer, band, what="DEM", window=None, provider=None):
    """Band ``band`` of a raster layer as float64 and its valid mask (not nodata, finite).

    window: (row0, col0, n_rows, n_cols), in cells from the north-west corner, to read only
    that part of the grid (None: the whole band).
    provider: the layer's data provider (None) or a clone of it, for a thread of its own.
    The provider's block applies the layer's nodata settings: the source nodata value (unless
    the user switched it off) and any user-defined nodata ranges.
    """
    check_band(layer, band, what)
    provider = provider or layer.dataProvider()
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
        """Count the values of a strip read by read_band (its valid cells are finite, so the
        finite nodata cells are the finite cells less the valid ones), in few passes: ratecells
        runs this between reading and rating, on one core."""
        n_valid = int(np.count_nonzero(valid))
        n_finite = int(np.count_nonzero(np.isfinite(dem)))
        self.n_valid += n_valid
        if n_finite < dem.size:
            nan = int(np.count_nonzero(np.isnan(dem)))
            self.nan += nan
            self.infinite += dem.size - n_finite - nan
        self.finite_nodata += n_finite - n_valid
        if n_valid:
            every = n_valid == dem.size
            low = float(dem.min() if every else np.min(dem, where=valid, initial=np.inf))
            high = float(dem.max() if every else np.max(dem, where=valid, initial=-np.inf))
            self.low, self.high = min(self.low, low), max(self.high, high)
            self.check_range()
            if self.nodata is None:
                for void in USUAL_VOIDS:
                    if low <= void <= high:  # else no cell holds it
                        self.voids[void] += int(np.count_nonzero((dem == void) & valid))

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


def prepare_dem(layer, band, z_factor, feedback):
    """(dem, valid, info, row_spacing, col_spacing): :func:`read_dem`, the spacing in metres
    and the plausibility warnings that need both."""
    dem, valid, info = read_dem(layer, band, feedback, z_factor)
    row_spacing, col_spacing = spacing_in_metres(layer, info, feedback)
    relief = float(dem[valid].max() - dem[valid].min())
    warn_about_relief(info, relief, z_factor, row_spacing, col_spacing, feedback)
    return dem, valid, info, row_spacing, col_spacing


