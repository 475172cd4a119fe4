"""terrainsketch:ratecells -- rate every cell of a DEM along its row and its column.

The slow, view-independent step of the method (SPEC section 1).  The result is a two-band
Float64 raster on the DEM's grid: band 1 the row rating (profiles west to east), band 2 the
column rating (profiles north to south); NaN (the bands' nodata value) where the DEM has nodata.
"""
import math
import os
import uuid

import numpy as np
from osgeo import gdal
from qgis.core import (
    QgsCoordinateReferenceSystem,
    QgsProcessingAlgorithm,
    QgsProcessingException,
    QgsProcessingFeedback,
    QgsProcessingParameterBand,
    QgsProcessingParameterEnum,
    QgsProcessingParameterNumber,
    QgsProcessingParameterRasterDestination,
    QgsProcessingParameterRasterLayer,
    QgsRasterFileWriter,
)
from qgis.PyQt.QtCore import QCoreApplication
from qgis.PyQt.QtGui import QIcon

from ..core import rating
from ..core.errors import Cancelled
from .raster_input import METRIC_KEYS, rating_kernel, read_dem, spacing_in_metres

ICON_PATH = os.path.join(os.path.dirname(os.path.dirname(__file__)), "icons", "terrain_sketch.svg")

# Units of the ratings, by METRIC code.
METRIC_UNITS = ("m2", "m", "m")

BAND_DESCRIPTIONS = ("Row rating (profiles west to east)",
                     "Column rating (profiles north to south)")


class RateCells(QgsProcessingAlgorithm):
    INPUT = "INPUT"
    BAND = "BAND"
    METRIC = "METRIC"
    Z_FACTOR = "Z_FACTOR"
    OUTPUT = "OUTPUT"

    def tr(self, string):
        return QCoreApplication.translate("RateCells", string)

    def createInstance(self):  # noqa: N802 (QGIS's name)
        return RateCells()

    def name(self):
        return "ratecells"

    def displayName(self):  # noqa: N802
        return self.tr("Rate cells (row and column ratings)")

    def group(self):
        return self.tr("Terrain sketch")

    def groupId(self):  # noqa: N802
        return "terrainsketch"

    def icon(self):
        return QIcon(ICON_PATH)

    def tags(self):
        return self.tr("dem,terrain,sketch,profile,rating,visvalingam,effective area,"
                       "douglas-peucker,ridge,valley,silhouette").split(",")

    def shortHelpString(self):  # noqa: N802
        return self.tr(
            "<p>Rates every cell of a digital elevation model by how much it shapes the terrain "
            "profiles through it (Dowson 1994, after Visvalingam). Each row of the DEM is a "
            "profile running west to east and each column a profile running north to south; "
            "along each profile the cells are eliminated one by one, least important first, and "
            "each cell's rating is how important it was when it went. A positive rating marks a "
            "convex cell (a crest, a ridge, a silhouette), a negative one a concave cell (a "
            "valley). The end cells of every profile are rated 0. This is the slow step of "
            "making a terrain sketch; rate a DEM once and reuse the result for sketches from "
            "any side.</p>"
            "<h3>Parameters</h3>"
            "<p><b>Elevation model</b>: the DEM, a raster layer in a projected CRS (in metres or "
            "feet) or in geographic coordinates (degrees). Nodata cells split a profile into "
            "separate profiles, and get no rating.</p>"
            "<p><b>Band</b>: the band holding the elevations (1 for most DEMs).</p>"
            "<p><b>Rating metric</b>: how importance is measured. <i>Effective area</i> "
            "(Visvalingam, the thesis's choice) is the area of the triangle a cell makes with "
            "its neighbours, in square metres: it favours broad features. <i>Perpendicular "
            "distance</i> is the same elimination driven by the cell's distance from the line "
            "through its neighbours, in metres. <i>Douglas-Peucker</i> rates cells by their "
            "offset when the profile is split recursively, in metres.</p>"
            "<p><b>Z factor</b>: multiplies the elevations before rating, to bring them to "
            "metres: 1 for elevations in metres, 0.3048 for elevations in feet.</p>"
            "<p><b>Ratings</b>: the output, a two-band 64-bit raster on the DEM's grid and CRS: "
            "band 1 the row rating, band 2 the column rating, nodata where the DEM has nodata.</p>"
            "<p>Horizontal distances are in metres: the cell size in a projected CRS (converted "
            "from feet or other units); for a geographic DEM, distances on the WGS 84 ellipsoid, "
            "east-west per row at the row's latitude and north-south at the DEM's central "
            "latitude. The log says which spacing was used.</p>")

    def initAlgorithm(self, config=None):  # noqa: N802
        self.addParameter(QgsProcessingParameterRasterLayer(
            self.INPUT, self.tr("Elevation model (DEM)")))
        self.addParameter(QgsProcessingParameterBand(
            self.BAND, self.tr("Band"), defaultValue=1, parentLayerParameterName=self.INPUT))
        self.addParameter(QgsProcessingParameterEnum(
            self.METRIC, self.tr("Rating metric"),
            options=[self.tr("Effective area (Visvalingam)"),
                     self.tr("Perpendicular distance (Visvalingam)"),
                     self.tr("Douglas-Peucker offset")],
            defaultValue=0))
        self.addParameter(QgsProcessingParameterNumber(
            self.Z_FACTOR, self.tr("Z factor (0.3048 for elevations in feet)"),
            type=QgsProcessingParameterNumber.Type.Double, defaultValue=1.0, minValue=0.0))
        self.addParameter(QgsProcessingParameterRasterDestination(
            self.OUTPUT, self.tr("Ratings")))

    # ------------------------------------------------------------------ processing

    def processAlgorithm(self, parameters, context, feedback):  # noqa: N802
        if feedback is None:
            feedback = QgsProcessingFeedback()
        layer = self.parameterAsRasterLayer(parameters, self.INPUT, context)
        if layer is None or not layer.isValid():
            raise QgsProcessingException(self.invalidRasterError(parameters, self.INPUT))
        band = self.parameterAsInt(parameters, self.BAND, context)
        metric = self.parameterAsEnum(parameters, self.METRIC, context)
        z_factor = self.parameterAsDouble(parameters, self.Z_FACTOR, context)
        destination = self.parameterAsOutputLayer(parameters, self.OUTPUT, context)

        if metric not in (0, 1, 2):
            raise QgsProcessingException(self.tr("Unknown rating metric {0}.").format(metric))
        if not (z_factor > 0 and math.isfinite(z_factor)):
            raise QgsProcessingException(
                self.tr("The Z factor must be a number greater than 0, not {0}.").format(z_factor))

        dem, valid, info = read_dem(layer, band, feedback)
        if feedback.isCanceled():
            raise QgsProcessingException(self.tr("Cancelled"))
        feedback.setProgress(5)

        row_spacing, col_spacing = spacing_in_metres(layer, info, feedback)
        feedback.pushInfo(self.tr("Metric: {0}; z factor {1:g}.")
                          .format(METRIC_KEYS[metric], z_factor))

        def progress(fraction):
            try:
                fraction = min(max(float(fraction), 0.0), 1.0)
            except (TypeError, ValueError):
                fraction = 0.0
            feedback.setProgress(5.0 + 90.0 * fraction)
            return not feedback.isCanceled()

        kernel = rating_kernel(feedback)
        try:
            row_rating, col_rating = rating.rate_dem(
                dem, valid, metric, row_spacing, col_spacing, z_factor, progress, kernel=kernel)
        except Cancelled:
            raise QgsProcessingException(self.tr("Cancelled")) from None
        if feedback.isCanceled():
            raise QgsProcessingException(self.tr("Cancelled"))
        feedback.setProgress(95)

        self._write(destination, layer, info, row_rating, col_rating, valid, metric, z_factor,
                    band, feedback)
        feedback.setProgress(100)
        return {self.OUTPUT: destination}

    # ------------------------------------------------------------------ writing

    def _write(self, destination, layer, info, row_rating, col_rating, valid, metric, z_factor,
               band, feedback):
        """Write both bands to a temporary file beside ``destination``, then rename it there."""
        extension = os.path.splitext(destination)[1].lstrip(".").lower()
        driver_name = QgsRasterFileWriter.driverForExtension(extension) or "GTiff"
        driver = gdal.GetDriverByName(driver_name)
        if driver is None or driver.GetMetadataItem(gdal.DCAP_CREATE) != "YES":
            raise QgsProcessingException(
                self.tr("Cannot write ratings in the format of '{0}'; use a GeoTIFF (.tif).")
                .format(destination))
        options = []
        if driver_name == "GTiff":
            options = ["COMPRESS=DEFLATE", "PREDICTOR=3", "TILED=YES", "BIGTIFF=IF_SAFER"]

        folder = os.path.dirname(os.path.abspath(destination))
        os.makedirs(folder, exist_ok=True)
        stem, ext = os.path.splitext(os.path.basename(destination))
        temporary = os.path.join(folder, ".{0}.{1}.part{2}".format(stem, uuid.uuid4().hex[:8], ext))

        height, width = valid.shape
        geotransform = info.geotransform
        try:
            dataset = driver.Create(temporary, width, height, 2, gdal.GDT_Float64, options)
            if dataset is None:
                raise QgsProcessingException(
                    self.tr("Could not create '{0}': {1}").format(temporary, gdal.GetLastErrorMsg()))
            dataset.SetGeoTransform(geotransform)
            crs = layer.crs()
            if crs.isValid():
                dataset.SetProjection(crs.toWkt(
                    QgsCoordinateReferenceSystem.WktVariant.WKT_PREFERRED_GDAL))
            dataset.SetMetadata({
                "TERRAIN_SKETCH_ALGORITHM": "terrainsketch:ratecells",
                "TERRAIN_SKETCH_METRIC": METRIC_KEYS[metric],
                "TERRAIN_SKETCH_Z_FACTOR": repr(float(z_factor)),
                "TERRAIN_SKETCH_SOURCE_BAND": str(band),
            })
            for index, values in enumerate((row_rating, col_rating), start=1):
                values = np.array(values, dtype=np.float64, copy=True)
                values[~valid] = np.nan
                out_band = dataset.GetRasterBand(index)
                out_band.SetDescription(BAND_DESCRIPTIONS[index - 1])
                out_band.SetNoDataValue(float("nan"))
                out_band.SetUnitType(METRIC_UNITS[metric])
                if out_band.WriteArray(values) != 0:
                    raise QgsProcessingException(
                        self.tr("Could not write '{0}': {1}")
                        .format(temporary, gdal.GetLastErrorMsg()))
                if feedback.isCanceled():
                    raise QgsProcessingException(self.tr("Cancelled"))
            dataset.FlushCache()
            dataset = None
            if feedback.isCanceled():
                raise QgsProcessingException(self.tr("Cancelled"))
            if os.path.exists(destination):
                _delete_dataset(driver, destination)
            if driver.Rename(destination, temporary) != 0:
                os.replace(temporary, destination)
        except BaseException:
            dataset = None
            _delete_dataset(driver, temporary)
            raise
        feedback.pushInfo(self.tr("Wrote {0}").format(destination))


def _delete_dataset(driver, path):
    """Remove ``path`` and the sidecar files the driver knows of; quietly."""
    gdal.PushErrorHandler("CPLQuietErrorHandler")
    try:
        if os.path.exists(path):
            driver.Delete(path)
    finally:
        gdal.PopErrorHandler()
    for leftover in (path, path + ".aux.xml"):
        if os.path.exists(leftover):
            try:
                os.remove(leftover)
            except OSError:
                pass
