"""terrainsketch:sketch from any azimuth (VIEW 4): the rotated grid of ``core.azimuth``, rated
once per DEM and azimuth within a session.

The rating of a rotated grid is the slow step (one extra rating per view), so it is cached in
``core.azimuth.CACHE``.  The key holds a hash of the DEM's values and valid mask, the grid's
geometry, the metric and the z factor (core adds the azimuth): a model that sketches one DEM
from one azimuth several times rates it once, and an edited DEM, another band or other nodata
settings can never hit a stale entry, whatever the layer's source is (file, memory, WCS).
"""
import hashlib

import numpy as np
from qgis.core import QgsProcessingException
from qgis.PyQt.QtCore import QCoreApplication

from ..core import azimuth, rating
from ..core.errors import Cancelled


def tr(string):
    return QCoreApplication.translate("TerrainSketch", string)


def help_text():
    """The sketch's help for the parameters beyond the thesis."""
    return tr(
        "<h3>Beyond the thesis</h3>"
        "<p><b>View from</b> <i>Any direction</i> takes the <b>Azimuth</b> (degrees clockwise "
        "from north, the direction the viewer looks from: 180 from the south, 225 from the "
        "south-west). The DEM is resampled (bilinear, the same cell size, nodata outside the "
        "DEM) onto a grid whose rows run across the line of sight, rated anew and sketched; "
        "the strokes on the map are carried back to the DEM's coordinates, and "
        "<i>profile</i>, <i>first_cell</i> and <i>last_cell</i> count the rotated grid's "
        "profiles and cells. That costs one extra rating per view, kept for the session: "
        "repeating a DEM and azimuth in a model rates it once. <i>Cell ratings</i> do not "
        "apply and are ignored. Azimuths 0, 90, 180 and 270 are the four sides exactly.</p>"
        "<p><b>Depth cueing</b>: strokes lighter and/or thinner with distance. Both outputs "
        "get a field <i>depth</i>, 0 at the front profile and 1 at the back, and a style "
        "whose stroke colour and width are data-defined from it: change the ramp in the "
        "symbol's data-defined assistant.</p>"
        "<p><b>Depth-dependent detail</b> s (0 = off): each type's tolerance rises with depth, "
        "tol(d) = tol &times; (1 + s &times; depth(d)): near profiles keep their core cells, "
        "distant ones only the main features (thesis section 3.3.1.5). The statistics report "
        "the front's tolerance and the core cells actually kept.</p>"
        "<p><b>Symbol of -parallel strokes</b>: a solid line (the thesis's sketches) or rows "
        "of short vertical ticks (its appendix C.3).</p>")


def cache_key(grid, dem, valid, metric, z_factor):
    digest = hashlib.blake2b(digest_size=20)
    digest.update(np.ascontiguousarray(np.where(valid, dem, 0.0)).tobytes())
    digest.update(np.packbits(valid).tobytes())
    return (digest.hexdigest(), dem.shape, tuple(grid.geotransform), grid.cell_width,
            grid.cell_height, grid.height_scale, int(metric), float(z_factor))


def sketch(grid, dem, valid, metric, z_factor, params, azimuth_deg, feedback):
    """The core.sketch.SketchResult of the view from ``azimuth_deg``; logs what it did."""
    key = cache_key(grid, dem, valid, metric, z_factor)
    plan = azimuth.plan(grid.z.shape, grid.geotransform, grid.cell_width, grid.cell_height,
                        azimuth_deg)
    cached = azimuth.CACHE.get((key, plan.azimuth)) is not None
    feedback.pushInfo(tr(
        "View from azimuth {0:g} degrees: the DEM is resampled (bilinear) onto a grid of {1} "
        "profiles x {2} cells of {3:g} layout units across the line of sight, {4}.").format(
            azimuth_deg, plan.shape[0], plan.shape[1], plan.cell_size,
            tr("whose rating was cached earlier in this session") if cached
            else tr("which is rated now ({0} kernel): one extra rating for this view").format(
                rating.choose_kernel())))

    def progress(fraction):
        feedback.setProgress(100.0 * fraction)
        return not feedback.isCanceled()

    try:
        done = azimuth.sketch_rotated(grid, dem, valid, params, azimuth_deg, metric, z_factor,
                                      progress, azimuth.CACHE, key, rotation=plan)
    except Cancelled:
        raise QgsProcessingException(tr("Cancelled: nothing was written.")) from None
    n_valid = int(np.count_nonzero(np.isfinite(done.grid.z)))
    feedback.pushInfo(tr(
        "Rotated grid: {0} of its {1} cells lie on the DEM. Fields profile, first_cell and "
        "last_cell count its profiles (from the front) and cells (from the viewer's left); "
        "the strokes on the map are carried back to the DEM's coordinates.").format(
            n_valid, done.grid.z.size))
    return done.result
