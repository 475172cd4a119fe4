"""Ratings as the algorithms take them: the two bands of a ``ratecells`` output checked against
the DEM's grid, metric and z factor, and the rating kernel chosen ($TERRAIN_SKETCH_KERNEL),
logged.
"""
import os

import numpy as np
from qgis.core import QgsApplication, QgsProcessingException, QgsSettings
from qgis.PyQt.QtCore import QCoreApplication

from .dem_reading import read_band
from .gdal_access import open_gdal, source_path

# Names of the METRIC codes, in SPEC order (the core uses the same numbers).
METRIC_KEYS = ("effective_area", "perpendicular_distance", "douglas_peucker")

# Where QGIS's Processing keeps its "Max Threads" setting (Settings > Options > Processing >
# General), as processing/core/ProcessingConfig.py reads it.
PROCESSING_MAX_THREADS = "Processing/Configuration/MAX_THREADS"


def tr(string):
    return QCoreApplication.translate("TerrainSketch", string)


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


def _positive_int(value):
    try:
        number = int(str(value).strip())
    except (TypeError, ValueError):
        return None
    return number if number > 0 else None


def rating_threads(feedback, kernel):
    """How many threads rate profiles at once, logged with where the number came from (and,
    for the NumPy kernel, that large chunks are rated in forked processes where they can).

    $TERRAIN_SKETCH_THREADS if set; else QGIS's Processing setting "Max Threads"; else the
    default QGIS gives that setting, its global thread limit (QgsApplication.maxThreads(),
    Settings > Options > Rendering), unless that is "all"; else every core.  Never more than
    the cores this process may use."""
    from ..core import forking, rating

    asked = os.environ.get(rating.THREADS_VARIABLE)
    if asked:
        threads = _positive_int(asked)
        if threads is None:
            raise QgsProcessingException(tr(
                "{0} must be a whole number of threads, at least 1, not '{1}'.").format(
                    rating.THREADS_VARIABLE, asked))
        source = "{0}={1}".format(rating.THREADS_VARIABLE, asked)
    else:
        threads = _positive_int(QgsSettings().value(PROCESSING_MAX_THREADS, None))
        source = tr("QGIS Processing setting Max Threads")
        if threads is None:
            threads = _positive_int(QgsApplication.maxThreads())
            source = tr("QGIS's thread limit")
        if threads is None:
            threads, source = rating.available_cores(), tr("every core")
    running = rating.threads_that_run(threads)
    feedback.pushInfo(tr("Rating on {0} thread(s) of {1} core(s) ({2} asks for {3}).").format(
        running, rating.available_cores(), source, threads))
    if kernel == "numpy" and running > 1 and forking.available():
        feedback.pushInfo(tr(
            "The NumPy kernel rates each chunk of profiles of {0} cells or more in up to {1} "
            "processes at once, this one and forked copies of it: threads would share "
            "Python's lock ({2}=0 keeps them).").format(
                2 * rating.MIN_CELLS_PER_PROCESS, running, forking.VARIABLE))
    return running
