"""Units and spacing: the elevations' vertical unit as GDAL reports it, metres per map unit of
a projected CRS (exact US survey feet included), the horizontal spacing in metres (SPEC
section 1: cell size, or distances on the WGS 84 ellipsoid for a geographic DEM), and warnings
when units and relief cannot both be right.
"""
import numpy as np
from osgeo import osr
from qgis.core import Qgis, QgsCoordinateReferenceSystem, QgsProcessingException, QgsUnitTypes
from qgis.PyQt.QtCore import QCoreApplication

from ..core.rating import LARGEST_RATABLE
from ..core.spacing import geographic_spacing
from .gdal_access import gdal_quietly, open_gdal, source_path

if hasattr(Qgis, "DistanceUnit"):  # QGIS >= 3.30 (and 4.x, where QgsUnitTypes' enums are gone)
    _METERS = Qgis.DistanceUnit.Meters
    _UNKNOWN_UNIT = Qgis.DistanceUnit.Unknown
else:
    _METERS = QgsUnitTypes.DistanceUnit.DistanceMeters
    _UNKNOWN_UNIT = QgsUnitTypes.DistanceUnit.DistanceUnknownUnit


def tr(string):
    return QCoreApplication.translate("TerrainSketch", string)


# Beyond this many metres of relief the values cannot be elevations in metres (Earth's largest
# relief, the Himalaya from their foothills, is under 9 km).
MAX_PLAUSIBLE_RELIEF_M = 9000.0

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


