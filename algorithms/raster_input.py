"""Reading DEMs and rating rasters for the algorithms, with the checks a user needs.

Shared by every algorithm that takes a DEM: the band as float64 with its valid mask, where the
grid lies, and the horizontal spacing in metres (SPEC section 1).
"""
import math
import os
from dataclasses import dataclass

import numpy as np
from osgeo import gdal, osr
from qgis.core import (
    Qgis,
    QgsCoordinateReferenceSystem,
    QgsProcessingException,
    QgsUnitTypes,
)
from qgis.PyQt.QtCore import QCoreApplication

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


@dataclass
class DemInfo:
    width: int
    height: int
    x_res: float  # map units per cell, east-west
    y_res: float  # map units per cell, north-south
    geotransform: tuple  # GDAL order, north-up
    metres_per_unit: float  # of the map units (projected); 1.0 when unknown
    unit_description: str


def read_band(layer, band, what="DEM"):
    """Band ``band`` of a raster layer as float64 and its valid mask (not nodata, finite).

    The provider's block applies the layer's nodata settings: the source nodata value (unless
    the user switched it off) and any user-defined nodata ranges.
    """
    if not 1 <= band <= layer.bandCount():
        raise QgsProcessingException(
            tr("Band {0} does not exist: the {1} has {2} band(s). Set BAND to a band from 1 to "
               "{2}.").format(band, what, layer.bandCount()))
    provider = layer.dataProvider()
    width, height = layer.width(), layer.height()
    block = provider.block(band, layer.extent(), width, height)
    if block is None or not block.isValid() or block.width() != width \
            or block.height() != height:
        raise QgsProcessingException(tr("Could not read band {0} of the {1}.").format(band, what))
    dtype = _NUMPY_TYPES.get(block.dataType())
    if dtype is None:
        raise QgsProcessingException(
            tr("Band {0} of the {1} does not hold plain numbers ({2}); elevations must be "
               "integers or floating point.").format(band, what, block.dataType()))
    raw = np.frombuffer(bytes(block.data()), dtype=dtype)
    if raw.size != width * height:
        raise QgsProcessingException(tr("Could not read band {0} of the {1}.").format(band, what))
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


def read_dem(layer, band, feedback):
    """The DEM band, its valid mask and a :class:`DemInfo`; clear errors for unusable DEMs."""
    width, height = layer.width(), layer.height()
    if max(width, height) < 3:
        raise QgsProcessingException(
            tr("The DEM has only {0} x {1} cells: rating needs rows or columns of at least 3 "
               "cells.").format(width, height))
    dem, valid = read_band(layer, band)
    n_valid = int(valid.sum())
    if n_valid == 0:
        raise QgsProcessingException(
            tr("Band {0} of the DEM holds no valid elevations (all nodata).").format(band))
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
    feedback.pushInfo(tr("DEM: {0} columns x {1} rows, cell {2:g} x {3:g} map units, band {4}; "
                         "{5} of {6} cells hold elevations.").format(
                             width, height, x_res, y_res, band, n_valid, dem.size))
    return dem, valid, DemInfo(width, height, x_res, y_res, geotransform, metres, how)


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
        return row_spacing, col_spacing
    row_spacing = info.x_res * info.metres_per_unit
    col_spacing = info.y_res * info.metres_per_unit
    feedback.pushInfo(tr(
        "Projected DEM ({0}, {1}): spacing east-west {2:.6f} m, north-south {3:.6f} m.")
        .format(crs.authid() or crs.description() or tr("no CRS"), info.unit_description,
                row_spacing, col_spacing))
    if not (row_spacing > 0 and col_spacing > 0):
        raise QgsProcessingException(tr("The DEM's cell size is not positive."))
    return row_spacing, col_spacing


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


def read_rating(rating_layer, dem_layer, valid, metric, feedback):
    """Row and column ratings from a ``ratecells`` output for the same grid as the DEM."""
    if rating_layer.bandCount() != 2:
        raise QgsProcessingException(tr(
            "RATING must be the two-band output of 'Rate cells' (row and column rating); this "
            "raster has {0} band(s).").format(rating_layer.bandCount()))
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
    dataset = gdal.OpenEx(rating_layer.source().split("|")[0], gdal.OF_RASTER)
    made_with = dataset.GetMetadataItem("TERRAIN_SKETCH_METRIC") if dataset else None
    if made_with and made_with != METRIC_KEYS[metric]:
        feedback.pushWarning(tr(
            "RATING was made with the metric {0} but METRIC asks for {1}: the ratings are used "
            "as they are (tolerances are in their units).").format(made_with, METRIC_KEYS[metric]))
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
