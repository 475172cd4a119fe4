"""terrainsketch:ratecells -- rate every cell of a DEM along its row and its column.

The slow, view-independent step of the method (SPEC section 1).  The result is a two-band
Float64 raster on the DEM's grid: band 1 the row rating (profiles west to east), band 2 the
column rating (profiles north to south); NaN (the bands' nodata value) where the DEM has nodata.
"""
import contextlib
import math
import os
import queue
import threading
import time
import traceback

import numpy as np
from osgeo import gdal
from qgis.core import (
    QgsCoordinateReferenceSystem,
    QgsProcessingException,
    QgsProcessingFeedback,
    QgsProcessingParameterBand,
    QgsProcessingParameterEnum,
    QgsProcessingParameterNumber,
    QgsProcessingParameterRasterDestination,
    QgsProcessingParameterRasterLayer,
    QgsRasterFileWriter,
)

from ..core import rating
from ..core.errors import Cancelled
from . import common_parameters as common
from . import dem_reading, gdal_access, input_guard, outputs, rating_input, units_and_spacing
from .base import TerrainSketchAlgorithm
from .rating_input import METRIC_KEYS


# Units of the ratings, by METRIC code.
METRIC_UNITS = ("m2", "m", "m")

BAND_DESCRIPTIONS = ("Row rating (profiles west to east)",
                     "Column rating (profiles north to south)")

# Cells of the DEM read and rated at a time (a strip of whole rows or whole columns): the
# memory ratecells needs beyond QGIS's own is a few strips', whatever the DEM's size.  With
# numba on more than one thread, up to about 70 bytes a strip cell: the strip rated and the
# next queued behind it, 18 bytes a cell each (elevations, masks, ratings), up to two read
# ahead (9) and up to two of ratings at the writer (8).  The NumPy kernel's working arrays
# take about 90 bytes a cell of the strip it rates, and it queues no strip ahead.  A DEM of
# at most one strip is read once and rated both ways at once.
STRIP_CELLS = 1_000_000
# ... but at least this many profiles a strip while that stays within MAX_STRIP_CELLS (a
# 100,000 x 100,000 mosaic: 128 x 100,000 cells, about 0.6 GB), so that the output's tiles stay
# 128 cells a side on very long profiles (not 16: tiny compressed tiles, a huge tile index) and
# the column pass reads each tile of the DEM no more than twice.
MIN_STRIP_PROFILES = 128
MAX_STRIP_CELLS = 16_000_000


class RateCells(TerrainSketchAlgorithm):
    INPUT = "INPUT"
    BAND = "BAND"
    METRIC = "METRIC"
    Z_FACTOR = "Z_FACTOR"
    OUTPUT = "OUTPUT"

    def name(self):
        return "ratecells"

    def displayName(self):  # noqa: N802
        return self.tr("Rate cells (row and column ratings)")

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
        common.add(self, QgsProcessingParameterRasterLayer(
            self.INPUT, self.tr("Elevation model (DEM)")), self.tr(
            "The DEM: a raster layer in a projected CRS (metres or feet) or in geographic "
            "coordinates (degrees)."))
        common.add(self, QgsProcessingParameterBand(
            self.BAND, self.tr("Band"), defaultValue=1, parentLayerParameterName=self.INPUT),
            self.tr("The band of the DEM that holds the elevations."))
        common.add(self, QgsProcessingParameterEnum(
            self.METRIC, self.tr("Rating metric"),
            options=[self.tr("Effective area (Visvalingam)"),
                     self.tr("Perpendicular distance (Visvalingam)"),
                     self.tr("Douglas-Peucker offset")],
            defaultValue=0), self.tr(
            "How the importance of a cell on its profile is measured. Effective area "
            "(Visvalingam, the thesis's choice, square metres) favours broad features; "
            "perpendicular distance and Douglas-Peucker offset (metres) favour high, narrow "
            "ones."))
        common.add(self, QgsProcessingParameterNumber(
            self.Z_FACTOR, self.tr("Z factor (0.3048 for elevations in feet)"),
            type=QgsProcessingParameterNumber.Type.Double, defaultValue=1.0, minValue=0.0),
            self.tr("Multiplies the elevations to bring them to metres: 1 for metres, 0.3048 "
                    "for feet."), decimals=4)
        common.add(self, QgsProcessingParameterRasterDestination(
            self.OUTPUT, self.tr("Ratings")), self.tr(
            "A two-band GeoTIFF of 64-bit floats on the DEM's grid: band 1 the row rating, "
            "band 2 the column rating, nodata where the DEM has nodata. Give it to the sketch "
            "as 'Cell ratings' to rate once for many sketches."))

    # ------------------------------------------------------------------ processing

    def processAlgorithm(self, parameters, context, feedback):  # noqa: N802
        if feedback is None:
            feedback = QgsProcessingFeedback()
        layer = input_guard.load_raster_layer(self, parameters, self.INPUT, context)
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
                self.tr("Z_FACTOR must be a number greater than 0, not {0} (1 for elevations in "
                        "metres, 0.3048 for feet).").format(z_factor))

        info = dem_reading.check_dem(layer, band, z_factor, feedback)
        feedback.pushInfo(self.tr("DEM: {0} columns x {1} rows, cell {2:g} x {3:g} map units, "
                                  "band {4}.").format(info.width, info.height, info.x_res,
                                                      info.y_res, band))
        row_spacing, col_spacing = units_and_spacing.spacing_in_metres(layer, info, feedback)
        feedback.pushInfo(self.tr("Metric: {0}; z factor {1:g}.")
                          .format(METRIC_KEYS[metric], z_factor))
        kernel = rating_input.rating_kernel(feedback)
        threads = rating_input.rating_threads(feedback, kernel)

        cells = info.width * info.height
        problem = outputs.free_space_problem(self.OUTPUT, destination,
                                             cells * LEAST_BYTES_PER_CELL,
                                             cells * TYPICAL_BYTES_PER_CELL)
        if problem:
            raise QgsProcessingException(problem)
        driver, temporary = self._create_target(destination)
        writer = None
        self._timing = {"read": 0.0, "rate": 0.0}
        started = time.perf_counter()
        # A DEM that fits in one strip is read once and rated both ways at once; a larger one
        # in strips of rows, then strips of columns (see _strips).
        whole = _profiles_per_strip(info.width) >= info.height \
            and _profiles_per_strip(info.height) >= info.width
        try:
            dataset = self._create(driver, temporary, layer, info, metric, z_factor, band)
            # With more than one thread, GDAL encodes and writes one strip while the next is
            # read and rated; on one thread, each strip is written before the next is read.
            writer = _StripWriter(self._write_strip, dataset, in_thread=threads > 1)
            if whole:
                clock = time.perf_counter()
                dem, valid = dem_reading.read_band(layer, band)
                self._timing["read"] += time.perf_counter() - clock
                summary = dem_reading.ValueSummary(layer, band, z_factor)
                summary.add(dem, valid)
                self._summarise(layer, band, summary, info, z_factor, row_spacing, col_spacing,
                                feedback)
                clock = time.perf_counter()
                written = writer.busy_seconds

                def rated(axis, first, ratings):  # each part goes to the writer when final
                    band = dataset.GetRasterBand(1 + axis)
                    writer.write(band, ratings, *((first, 0) if axis else (0, first)))

                # Parts of whole blocks (a GeoTIFF's tiles, another format's scanlines): the
                # writer encodes each while the next is rated, and every block is written once.
                rating.rate_dem(
                    dem, valid, metric, row_spacing=row_spacing, col_spacing=col_spacing,
                    z_factor=z_factor, progress=_progress(feedback, 0.0, 0, 2, 1),
                    kernel=kernel, threads=threads, rated=rated,
                    part_profiles=_part_profiles(dataset.GetRasterBand(1).GetBlockSize()))
                # (less what the writer took, when it writes on this thread)
                self._timing["rate"] += time.perf_counter() - clock - (
                    0.0 if threads > 1 else writer.busy_seconds - written)
                del dem, valid
            else:
                windows = [(r0, 0, n, info.width) for r0, n in _strips(
                    info.height, info.width, dataset.GetRasterBand(1).GetBlockSize()[1])]
                windows += [(0, c0, info.height, n) for c0, n in _strips(
                    info.width, info.height, dataset.GetRasterBand(2).GetBlockSize()[0])]
                # With more than one thread, the next strip is read while this one is rated,
                # and the rating threads serve every strip.
                reader = _StripReader(layer, band, windows, in_thread=threads > 1)
                try:
                    clock = time.perf_counter()
                    written = writer.busy_seconds
                    rating.rate_strips(
                        self._strips_to_rate(layer, band, dataset, info, row_spacing,
                                             col_spacing, z_factor, writer, reader, feedback),
                        2 * cells, metric, z_factor, _progress(feedback, 0.0, 0, 2, 1),
                        kernel=kernel, threads=threads)
                    # On more than one thread the span of the rating, the reading and writing
                    # beside it; on one, less the reading and writing.
                    self._timing["rate"] += time.perf_counter() - clock - (
                        0.0 if threads > 1
                        else reader.busy_seconds + writer.busy_seconds - written)
                finally:
                    reader.close()
                    self._timing["read"] += reader.busy_seconds
            writer.finish()
            self._flush(dataset, destination, temporary)
            dataset = None
            if feedback.isCanceled():
                raise Cancelled()
            # One atomic rename: an existing output is either the old file or the new one.
            outputs.replace_with(self.OUTPUT, temporary, destination)
        except BaseException as error:
            # Close the raster before deleting it: the finished frames in the traceback still
            # hold it (and its bands).  A close that fails (a full disk) must not raise from
            # the destructor under gdal.UseExceptions() (QGIS >= 3.34).
            if writer is not None:
                writer.abandon()  # before the dataset closes: the writer may be using it
            with _gdal_exceptions_off():
                dataset = None
                traceback.clear_frames(error.__traceback__)
            _delete_dataset(driver, temporary)
            if isinstance(error, Cancelled):
                raise QgsProcessingException(self.tr("Cancelled")) from None
            raise
        feedback.pushInfo(self.tr(
            "Read the DEM in {0:.2f} s, rated it in {1:.2f} s on {2} thread(s), wrote the "
            "ratings in {3:.2f} s ({4}): {5:.2f} s in all.").format(
                self._timing["read"], self._timing["rate"], threads, writer.busy_seconds,
                self.tr("in a thread of its own, beside the rating") if threads > 1
                else self.tr("between the strips, on the same thread"),
                time.perf_counter() - started))
        feedback.pushInfo(self.tr("Wrote {0}").format(destination))
        feedback.setProgress(100)
        return {self.OUTPUT: destination}

    # ------------------------------------------------------------------ rating in strips
    #
    # Rows are rated from strips of whole rows, then columns from strips of whole columns, so
    # that only a few strips of the DEM and of its ratings are in memory at a time (see
    # STRIP_CELLS).  Ratings along one profile do not depend on any other profile, so the
    # result is the same as rating the whole DEM at once.

    def _summarise(self, layer, band, summary, info, z_factor, row_spacing, col_spacing,
                   feedback):
        """The DEM's values (a dem_reading.ValueSummary of all of it) checked and warned
        about; refuses a DEM without elevations."""
        if summary.n_valid == 0:
            raise dem_reading.no_valid_elevations(band, layer)
        feedback.pushInfo(self.tr("{0} of {1} cells hold elevations.")
                          .format(summary.n_valid, info.width * info.height))
        summary.warn(feedback)
        units_and_spacing.warn_about_relief(info, summary.relief(), z_factor, row_spacing,
                                            col_spacing, feedback)

    def _strips_to_rate(self, layer, band, dataset, info, row_spacing, col_spacing, z_factor,
                        writer, reader, feedback):
        """The strips for rating.rate_strips: the rows in strips of whole rows into band 1,
        then the columns in strips of whole columns into band 2, each strip given to the
        writer once rated (on more than one thread, after the next strip is taken).  Between
        the two, the DEM's values (gathered from the row strips) are checked and warned
        about."""
        height, width = dataset.RasterYSize, dataset.RasterXSize
        row_spacing = np.broadcast_to(np.asarray(row_spacing, dtype=np.float64), (height,))
        summary = dem_reading.ValueSummary(layer, band, z_factor)

        def writing(out_band, xoff, yoff):
            return lambda ratings: writer.write(out_band, ratings, xoff, yoff)

        def read_strip(window):
            if feedback.isCanceled():
                raise Cancelled()
            return reader.next(window)

        rows, columns = dataset.GetRasterBand(1), dataset.GetRasterBand(2)
        for r0, n in _strips(height, width, rows.GetBlockSize()[1]):
            dem, valid = read_strip((r0, 0, n, width))
            summary.add(dem, valid)
            # (the rating is NaN where the DEM has no elevation)
            yield 0, dem, valid, row_spacing[r0:r0 + n], writing(rows, 0, r0)
        self._summarise(layer, band, summary, info, z_factor, row_spacing, col_spacing,
                        feedback)
        for c0, n in _strips(width, height, columns.GetBlockSize()[0]):
            dem, valid = read_strip((0, c0, height, n))
            yield 1, dem, valid, col_spacing, writing(columns, c0, 0)

    def _write_strip(self, out_band, values, xoff, yoff, dataset):
        # With gdal.UseExceptions() (QGIS >= 3.34) GDAL raises; the reason is kept as text.
        reason = None
        try:
            written = out_band.WriteArray(values, xoff=xoff, yoff=yoff)
        except (RuntimeError, ValueError) as error:
            written, reason = -1, str(error)
        if written != 0:
            raise outputs.write_failure(self.OUTPUT, self._destination,
                                        reason or gdal_access.gdal_error_message(),
                                        dataset.GetDescription())
        # Write the strip out now rather than let GDAL's block cache (a share of the machine's
        # RAM) fill with ratings; strips end on block boundaries where they can (in a GeoTIFF
        # up to 62,500 cells a side, see _tile_size), so that each block is written once.
        self._flush(dataset, self._destination, dataset.GetDescription())

    def _flush(self, dataset, destination, temporary):
        """FlushCache, with a failure (a full disk) reported on the user's path."""
        gdal.ErrorReset()  # so that only an error of this flush counts
        reason = None
        try:
            dataset.FlushCache()
        except RuntimeError as error:
            reason = str(error)
        if reason or (gdal.GetLastErrorType() >= gdal.CE_Failure
                      and gdal_access.gdal_error_message()):
            raise outputs.write_failure(self.OUTPUT, destination,
                                        reason or gdal_access.gdal_error_message(), temporary)

    # ------------------------------------------------------------------ writing

    def _create_target(self, destination):
        """(driver, temporary path beside ``destination``) for the output's format."""
        extension = os.path.splitext(destination)[1].lstrip(".").lower()
        driver_name = QgsRasterFileWriter.driverForExtension(extension) or "GTiff"
        driver = gdal.GetDriverByName(driver_name)
        if driver is None or driver.GetMetadataItem(gdal.DCAP_CREATE) != "YES":
            raise QgsProcessingException(
                self.tr("OUTPUT: cannot write ratings in the format of '{0}'; use a GeoTIFF "
                        "(.tif).").format(destination))
        outputs.make_folder(self.OUTPUT, destination)
        self._destination = destination
        return driver, outputs.temporary_beside(destination)

    def _create(self, driver, temporary, layer, info, metric, z_factor, band):
        """The empty two-band Float64 ratings raster, georeferenced and described."""
        options = []
        if driver.ShortName == "GTiff":
            tile = _tile_size(info.width, info.height)
            # One band per tile (not GDAL's default pixel interleaving), so that a tile of row
            # ratings is final when the row pass writes it.
            options = _compression(driver) + [
                "TILED=YES", "INTERLEAVE=BAND", "BLOCKXSIZE={0}".format(tile),
                "BLOCKYSIZE={0}".format(tile), "BIGTIFF=IF_SAFER"]
        reason = None
        try:
            dataset = driver.Create(temporary, info.width, info.height, 2, gdal.GDT_Float64,
                                    options)
        except RuntimeError as error:  # gdal.UseExceptions() (QGIS >= 3.34)
            dataset, reason = None, str(error)
        if dataset is None:
            raise outputs.write_failure(self.OUTPUT, self._destination,
                                        reason or gdal_access.gdal_error_message(), temporary)
        dataset.SetGeoTransform(info.geotransform)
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
        for index, description in enumerate(BAND_DESCRIPTIONS, start=1):
            out_band = dataset.GetRasterBand(index)
            out_band.SetDescription(description)
            out_band.SetNoDataValue(float("nan"))
            out_band.SetUnitType(METRIC_UNITS[metric])
        return dataset


class _StripReader:
    """Reads the DEM's strips, the windows given, in order: in a thread of its own, one strip
    ahead of the caller (in_thread, with a clone of the layer's provider, so that no provider
    reads data for two threads; the layer itself is only asked for its size and extent), or
    when asked (next(window)).  A failed read is raised in the caller's thread at next();
    close() stops the thread."""

    def __init__(self, layer, band, windows, in_thread=True):
        self._layer, self._band = layer, band
        self._windows = list(windows)
        self.busy_seconds = 0.0  # reading (in the reader's thread)
        self._thread = None
        provider = layer.dataProvider().clone() if in_thread else None
        if provider is None:
            return
        self._provider = provider
        self._queue = queue.Queue(maxsize=1)
        self._stopping = threading.Event()
        self._thread = threading.Thread(target=self._run, name="terrain-sketch-reader",
                                        daemon=True)
        self._thread.start()

    def _read(self, window, provider=None):
        clock = time.perf_counter()
        try:
            return dem_reading.read_band(self._layer, self._band, window=window,
                                         provider=provider)
        finally:
            self.busy_seconds += time.perf_counter() - clock

    def _run(self):
        for window in self._windows:
            try:
                item = (window, self._read(window, self._provider), None)
            except BaseException as error:  # noqa: BLE001 -- raised in the caller's thread
                item = (window, None, error)
            while not self._stopping.is_set():
                try:
                    self._queue.put(item, timeout=0.05)
                    break
                except queue.Full:
                    continue
            if self._stopping.is_set() or item[2] is not None:
                return

    def next(self, window):
        """The strip of ``window``, the next of the windows given."""
        if self._thread is None:
            return self._read(window)
        read, strip, error = self._queue.get()
        if error is not None:
            raise error
        if read != window:
            raise RuntimeError("strips read out of order: {0} for {1}".format(read, window))
        return strip

    def close(self):
        if self._thread is None:
            return
        self._stopping.set()
        while self._thread.is_alive():
            try:
                self._queue.get(timeout=0.05)  # let a waiting put() go
            except queue.Empty:
                pass
        self._thread.join()
        self._thread = self._provider = None


class _StripWriter:
    """Writes strips in a thread of its own: GDAL encodes and writes a strip (releasing the
    GIL) while the main thread reads and rates the next.  in_thread=False: each write() writes
    at once, in the caller's thread (a run capped at one thread).

    write(band, values, xoff, yoff) queues a strip (waiting while one is still queued, so
    the writer holds at most two strips of ratings); finish() waits for the last and raises the
    writer's error, if any; abandon() stops it without raising.  A failed write stops the
    writing; the error is raised in the main thread at the next write() or at finish()."""

    def __init__(self, write_strip, dataset, in_thread=True):
        self._write_strip = write_strip
        self._dataset = dataset
        self._queue = queue.Queue(maxsize=1)
        self._error = None
        self.busy_seconds = 0.0  # writing (in the writer's thread)
        self._thread = None
        if in_thread:
            self._thread = threading.Thread(target=self._run, name="terrain-sketch-writer",
                                            daemon=True)
            self._thread.start()

    def _run(self):
        while True:
            item = self._queue.get()
            if item is None:
                return
            if self._error is None:
                clock = time.perf_counter()
                try:
                    self._write_strip(*item, self._dataset)
                except BaseException as error:  # noqa: BLE001 -- raised in the main thread
                    self._error = error
                self.busy_seconds += time.perf_counter() - clock

    def write(self, band, values, xoff, yoff):
        self._raise()
        if self._thread is None:  # one thread: write here and now
            clock = time.perf_counter()
            self._write_strip(band, values, xoff, yoff, self._dataset)
            self.busy_seconds += time.perf_counter() - clock
            return
        self._queue.put((band, values, xoff, yoff))

    def finish(self):
        self._stop()
        self._raise()

    def abandon(self):
        self._error = self._error or Cancelled()  # skip what is still queued
        self._stop()
        # Hold no GDAL object any more, so that the dataset closes when the caller lets go.
        self._write_strip = self._dataset = self._error = None

    def _stop(self):
        if self._thread is not None and self._thread.is_alive():
            self._queue.put(None)
            self._thread.join()

    def _raise(self):
        if self._error is not None:
            error, self._error = self._error, Cancelled()
            raise error


# Two Float64 bands are 16 bytes a cell before compression; written, the ratings of real DEMs
# take about 4 (docs/encoding.md), and even a DEM mostly of nodata more than half a byte.
TYPICAL_BYTES_PER_CELL = 4.0
LEAST_BYTES_PER_CELL = 0.5


def _compression(driver):
    """GeoTIFF creation options of the ratings' encoding, chosen by measurement
    (docs/encoding.md): ZSTD at level 1 without a predictor wrote 2 x 1000 x 1000 Float64
    ratings 4 times as fast as DEFLATE with the floating-point predictor, and smaller; a GDAL
    built without ZSTD gets DEFLATE at level 1 with that predictor (the faster DEFLATE)."""
    if "ZSTD" in (driver.GetMetadataItem(gdal.DMD_CREATIONOPTIONLIST) or ""):
        return ["COMPRESS=ZSTD", "ZSTD_LEVEL=1"]
    return ["COMPRESS=DEFLATE", "PREDICTOR=3", "ZLEVEL=1"]


def _tile_size(width, height):
    """The largest GeoTIFF tile side (256 down to 16) that the strips of whole rows and of
    whole columns both hold whole (see _strips), so that every tile is written once."""
    per_strip = min(_profiles_per_strip(width), _profiles_per_strip(height))
    for tile in (256, 128, 64, 32):
        if tile <= per_strip:
            return tile
    return 16


def _profiles_per_strip(across):
    """Profiles of ``across`` cells in a strip: STRIP_CELLS' worth, at least
    MIN_STRIP_PROFILES while those fit in MAX_STRIP_CELLS, at least one."""
    across = max(across, 1)
    per_strip = STRIP_CELLS // across
    if per_strip < MIN_STRIP_PROFILES:
        per_strip = max(per_strip, min(MIN_STRIP_PROFILES, MAX_STRIP_CELLS // across))
    return max(1, per_strip)


def _strips(length, across, block):
    """(first, count) of strips of whole profiles of ``across`` cells each (see
    _profiles_per_strip), and a whole number of ``block`` profiles when that fits, so that
    every block of the output is written once."""
    per_strip = _profiles_per_strip(across)
    if per_strip >= length:
        per_strip = length  # one strip: the whole grid fits
    elif per_strip >= block:
        per_strip -= per_strip % block
    for first in range(0, length, per_strip):
        yield first, min(per_strip, length - first)


def _part_profiles(block_size):
    """(rows, columns) of the parts a DEM of one strip is rated and written in: whole blocks
    of the output (block_size: GDAL's (x, y)), at least PART_PROFILES profiles where the
    blocks are thinner (scanlines)."""
    block_x, block_y = (max(1, int(v)) for v in block_size)
    return (block_y * -(-PART_PROFILES // block_y), block_x * -(-PART_PROFILES // block_x))


PART_PROFILES = 256


def _progress(feedback, base, first, count, total):
    """A core progress callback mapping a strip's fraction into its half of the progress."""
    def progress(fraction):
        try:
            fraction = min(max(float(fraction), 0.0), 1.0)
        except (TypeError, ValueError):
            fraction = 0.0
        feedback.setProgress(100.0 * (base + 0.5 * (first + fraction * count) / total))
        return not feedback.isCanceled()
    return progress


@contextlib.contextmanager
def _gdal_exceptions_off():
    """gdal.UseExceptions() suspended (GDAL >= 3.7 has ExceptionMgr; before, it is off)."""
    manager = getattr(gdal, "ExceptionMgr", None)
    if manager is None:
        yield
        return
    with manager(useExceptions=False):
        yield


def _delete_dataset(driver, path):
    """Remove ``path`` and the sidecar files the driver knows of; quietly."""
    gdal.PushErrorHandler("CPLQuietErrorHandler")
    try:
        if os.path.exists(path):
            driver.Delete(path)
    except RuntimeError:  # gdal.UseExceptions() is on; the loop below still removes it
        pass
    finally:
        gdal.PopErrorHandler()
    for leftover in (path, path + ".aux.xml"):
        if os.path.exists(leftover):
            try:
                os.remove(leftover)
            except OSError:
                pass
