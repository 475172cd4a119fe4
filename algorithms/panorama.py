"""terrainsketch:panorama -- the thesis's strokes in the view from a point (SPEC section 10).

Reads the DEM and the observer (a point in any CRS), lets ``core.panorama`` sample rings and
rays, rate them, find the core cells and p-strokes and draw the equirectangular view with
hidden lines removed and the skyline, and writes two styled line layers: the strokes on the
ground (3-D, the DEM's CRS) and the drawing (the layout).  The layout records its view (SPEC
section 9) so that other layers can be placed into it.  Nothing is written until everything is
computed; a cancel or an error leaves no output.
"""
import math

import numpy as np
from osgeo import osr
from qgis.core import (
    QgsCoordinateReferenceSystem,
    QgsCoordinateTransform,
    QgsField,
    QgsPointXY,
    QgsProcessing,
    QgsProcessingException,
    QgsProcessingMultiStepFeedback,
    QgsProcessingOutputNumber,
    QgsProcessingParameterBoolean,
    QgsProcessingParameterEnum,
    QgsProcessingParameterFeatureSink,
    QgsProcessingParameterNumber,
    QgsProcessingParameterPoint,
    QgsWkbTypes,
)

from ..core import corecells, panorama, view_record
from ..core.errors import Cancelled
from ..gui import results
from . import common_parameters as common
from . import (dem_reading, line_outputs, rating_input, style_variants, styles,
               view_record_store)
from .base import TerrainSketchAlgorithm
from .compat import FIELD_DOUBLE
from .sketch import STAT_NAMES, stroke_fields

# Memory per sample of the view grid, measured (peak RSS over samples, 360 x 0.05 degrees to
# 100 km on the 3" Alps mosaic): the grids of elevations, angles, ratings and visibility.
BYTES_PER_SAMPLE = 160  # measured 110 (1.2 GB for 9.1 million samples), with room
# The panorama's own defaults of the sketch's parameters (see core.panorama).
PANORAMA_SHARES = panorama.PANORAMA_SHARES
PANORAMA_EXTEND = panorama.PANORAMA_EXTEND
DEPTH_FIELD = style_variants.DEPTH_FIELD
DISTANCE_FIELD = "distance"


def panorama_fields(cueing):
    fields = stroke_fields()
    fields.append(QgsField(DISTANCE_FIELD, FIELD_DOUBLE))
    if cueing != style_variants.DEPTH_OFF:
        style_variants.add_depth_field(fields)
    return fields


def ground_frame(layer, geotransform, shape):
    """The core's GroundFrame of a DEM layer: coordinates taken as WGS 84 ones for a
    geographic DEM; for a projected one, PROJ's transformations to WGS 84 and back."""
    crs = layer.crs()
    if crs.isValid() and crs.isGeographic():
        return panorama.GroundFrame(tuple(geotransform), tuple(shape))
    if not crs.isValid():
        raise QgsProcessingException(
            "INPUT has no CRS: the panorama needs to know where the DEM lies on the Earth. "
            "Assign its CRS (Layer Properties > Source) first.")
    wkt = crs.toWkt(QgsCoordinateReferenceSystem.WktVariant.WKT_PREFERRED_GDAL)
    source = osr.SpatialReference()
    if source.ImportFromWkt(wkt) != 0:
        raise QgsProcessingException(
            "INPUT's CRS ({0}) cannot be read by GDAL.".format(crs.authid() or crs.description()))
    return panorama.ground_frame_of_crs(wkt, geotransform, shape)


class Panorama(TerrainSketchAlgorithm):
    INPUT = common.INPUT
    BAND = common.BAND
    METRIC = common.METRIC
    Z_FACTOR = common.Z_FACTOR
    OBSERVER = "OBSERVER"
    OBSERVER_HEIGHT = "OBSERVER_HEIGHT"
    SNAP_RADIUS = "SNAP_RADIUS"
    AZIMUTH = "AZIMUTH"
    FIELD_OF_VIEW = "FIELD_OF_VIEW"
    ANGULAR_STEP = "ANGULAR_STEP"
    MIN_DISTANCE = "MIN_DISTANCE"
    MAX_DISTANCE = "MAX_DISTANCE"
    REFRACTION = "REFRACTION"
    VERTICAL_EXAGGERATION = common.VERTICAL_EXAGGERATION
    FOCAL_LENGTH = "FOCAL_LENGTH"
    SIMPLIFY_METHOD = "SIMPLIFY_METHOD"
    SIMPLIFY_TOLERANCE = "SIMPLIFY_TOLERANCE"
    SKYLINE = "SKYLINE"
    DEPTH_CUEING = "DEPTH_CUEING"
    OUTPUT_STROKES = "OUTPUT_STROKES"
    OUTPUT_LAYOUT = "OUTPUT_LAYOUT"

    def __init__(self):
        super().__init__()
        self._dest_ids = []
        self._desktop_names = ("", "")
        self._renderer_for = style_variants.panorama_renderer_for(style_variants.DEPTH_OFF)
        self.view_record = None  # of the last run, for callers in this process
        self.stage_times = {}

    def name(self):
        return "panorama"

    def displayName(self):  # noqa: N802
        return self.tr("Panorama from a viewpoint")

    def tags(self):
        return self.tr("dem,terrain,panorama,view,viewpoint,summit,perspective,skyline,"
                       "strokes,silhouette,ridge,valley,hidden lines,earth curvature,"
                       "refraction").split(",")

    def shortHelpString(self):  # noqa: N802
        return self.tr(
            "<p>Draws the view from a point as a terrain sketch: you stand at the "
            "<b>Observer</b> and look around; the profiles are rings of equal distance around "
            "you and the lines of sight are rays. The samples where rings and rays cross are "
            "rated along the rings and along the rays, core cells become p-strokes as in "
            "<i>Sketch terrain</i>, and the strokes are drawn as panorama generators draw: "
            "across the azimuth, up the elevation angle, with earth curvature and refraction, "
            "hidden lines removed and the skyline on top.</p>"
            "<h3>Parameters</h3>") + common.help_dem() + common.help_metric() + self.tr(
            "<p><b>Observer</b>: where you stand; click it on the map (any CRS: it is "
            "transformed to the DEM's; in qgis_process 'x,y [EPSG:code]', without a CRS the "
            "DEM's). It must lie on the DEM and not on nodata. <b>Observer height</b> above "
            "the ground (m, default 1.7: the eye). <b>Snap radius</b> (m, 0 = off): first move "
            "the observer to the highest cell within that distance (DEMs put summits low).</p>"
            "<p><b>Azimuth</b>: the direction at the middle of the drawing, degrees clockwise "
            "from north. <b>Field of view</b>: degrees across (360: all round, with the seam "
            "straight behind you). <b>Angular step</b>: degrees between rays; smaller is finer "
            "and slower.</p>"
            "<p><b>Minimum distance</b> (m, 0 = two cells) and <b>Maximum distance</b> (m, 0 = "
            "the DEM's farthest corner): the first and last ring; rings beyond the DEM are "
            "empty. Rings are one cell apart, farther away the ray spacing apart.</p>"
            "<p><b>Refraction coefficient</b> k (default 0.13): the earth's curvature lowers a "
            "point at distance d by d&sup2; (1 - k) / (2 &times; 6371 km), about 683 m at "
            "100 km.</p>"
            "<p><b>Vertical exaggeration</b> (default 1.5: panorama drawings are commonly 1.3 "
            "to 2 times higher than true) and <b>Focal length</b> (layout units per radian, 0 = "
            "neighbouring rays one cell apart).</p>") + common.help_tolerances() + \
            common.help_draw() + common.help_extensions() + self.tr(
            "<p>In a panorama the defaults differ from the sketch's: the orthogonal types at "
            "0.5 % and every type extended in full, since a one-cell tick is a dot at 0.05 "
            "degrees.</p>"
            "<p><b>Simplify strokes with</b> Visvalingam (an area) or Douglas-Peucker (a "
            "distance) and the <b>Stroke simplification tolerance</b> in layout units (0 = "
            "off).</p>"
            "<p><b>Draw the skyline</b>: the upper outline of all rings, stroke type "
            "'skyline'. <b>Depth cueing</b>: strokes lighter and/or thinner with distance "
            "(field <i>depth</i>, 0 at the nearest ring, 1 at the farthest).</p>"
            "<p><b>Strokes on the ground</b>: the p-strokes along their rings, 3-D lines with "
            "true elevations in the DEM's CRS. <b>Panorama layout</b>: the drawing, in the "
            "DEM's CRS (a UTM zone for a geographic DEM), centred on the observer, X across "
            "the azimuth and Y up the elevation angle; it records its view, so <i>Place a "
            "layer in a sketch</i> can draw summits and towns into it. Both carry "
            "<i>stroke_type</i>, <i>profile</i> (the ring, 0 nearest), <i>first_cell</i> and "
            "<i>last_cell</i> (rays from your left), <i>n_cells</i>, <i>n_core</i>, "
            "<i>max_rating</i> and <i>distance</i> (m).</p>")

    def initAlgorithm(self, config=None):  # noqa: N802
        common.add_dem_parameters(self, rating_input=False)
        tr = self.tr

        def number(name, label, default, help_text, minimum=None, maximum=None,
                   rarely=False, decimals=1):
            kwargs = {"type": QgsProcessingParameterNumber.Type.Double, "defaultValue": default}
            if minimum is not None:
                kwargs["minValue"] = minimum
            if maximum is not None:
                kwargs["maxValue"] = maximum
            common.add(self, QgsProcessingParameterNumber(name, tr(label), **kwargs),
                       tr(help_text), rarely, decimals)

        common.add(self, QgsProcessingParameterPoint(self.OBSERVER, tr("Observer")), tr(
            "Where you stand: a point on the DEM (click it on the map), in any CRS; it is "
            "transformed to the DEM's."))
        number(self.OBSERVER_HEIGHT, "Observer height above the ground (m)", 1.7,
               "The eye above the DEM's surface at the observer, in metres.", 0.0, decimals=2)
        number(self.SNAP_RADIUS, "Snap radius: to the highest cell within (m, 0 = off)", 0.0,
               "Moves the observer to the highest cell centre within this ground distance "
               "first (DEMs put summits below their true height).", 0.0)
        number(self.AZIMUTH, "Azimuth of the view's centre (degrees from north)", 0.0,
               "The direction at the middle of the drawing, degrees clockwise from north; a "
               "360-degree view has its seam straight behind.", -360.0, 360.0)
        number(self.FIELD_OF_VIEW, "Field of view (degrees)", 360.0,
               "How wide the view is, in degrees: more than 0, at most 360.", 0.0, 360.0)
        number(self.ANGULAR_STEP, "Angular step between rays (degrees)", 0.05,
               "Degrees between neighbouring rays: the drawing's resolution across (smaller is "
               "finer and slower).", 0.0, decimals=3)
        number(self.MIN_DISTANCE, "Minimum distance (m, 0 = two cells)", 0.0,
               "The nearest ring, in metres from the observer; 0 starts two cells away.", 0.0,
               rarely=True, decimals=0)
        number(self.MAX_DISTANCE, "Maximum distance (m, 0 = the DEM's farthest corner)", 0.0,
               "The farthest ring, in metres; 0 goes to the DEM's farthest corner. Rings beyond "
               "the DEM are empty.", 0.0, decimals=0)
        number(self.REFRACTION, "Refraction coefficient k", 0.13,
               "Earth curvature lowers a point at distance d by d^2 (1 - k) / 2R; k = 0.13 as "
               "most panorama generators.", -1.0, 1.0, rarely=True, decimals=2)
        number(self.VERTICAL_EXAGGERATION, "Vertical exaggeration", 1.5,
               "Multiplies the elevation angles in the drawing (panoramas are often drawn 1.3 "
               "to 2 times higher than true).", 0.0, decimals=2)
        number(self.FOCAL_LENGTH, "Focal length (units per radian, 0 = automatic)", 0.0,
               "The drawing's scale, layout units per radian of azimuth; 0 puts neighbouring "
               "rays one cell apart.", 0.0, rarely=True)
        common.add_core_cell_parameters(self)
        self.removeParameter(common.VIEW)  # a panorama looks from its observer
        for i, key in enumerate(corecells.TYPE_KEYS):
            self.parameterDefinition(common.tolerance_name(key)).setDefaultValue(
                PANORAMA_SHARES[i])
            self.parameterDefinition(common.extend_left_name(key)).setDefaultValue(
                PANORAMA_EXTEND[i])
            self.parameterDefinition(common.extend_right_name(key)).setDefaultValue(
                PANORAMA_EXTEND[i])
        common.add(self, QgsProcessingParameterEnum(
            self.SIMPLIFY_METHOD, tr("Simplify strokes with"),
            options=[tr("Visvalingam (area)"), tr("Douglas-Peucker (distance)")],
            defaultValue=0), tr("How the drawn strokes' vertices are thinned when a "
                                "simplification tolerance is given."), True)
        common.add(self, QgsProcessingParameterNumber(
            self.SIMPLIFY_TOLERANCE, tr("Stroke simplification tolerance (0 = off)"),
            type=QgsProcessingParameterNumber.Type.Double, defaultValue=0.0, minValue=0.0),
            tr("In layout units (an area for Visvalingam, a distance for Douglas-Peucker); 0 "
               "keeps every vertex."), True, decimals=2)
        common.add(self, QgsProcessingParameterBoolean(
            self.SKYLINE, tr("Draw the skyline"), defaultValue=True), tr(
                "Adds the upper outline of all rings as strokes of type 'skyline', drawn "
                "heavier."))
        common.add(self, QgsProcessingParameterEnum(
            self.DEPTH_CUEING, tr("Depth cueing (adds the field 'depth')"),
            options=[tr("Off"), tr("Lighter and thinner with distance"),
                     tr("Lighter with distance"), tr("Thinner with distance")],
            defaultValue=style_variants.DEPTH_LIGHTER_THINNER), tr(
                "Aerial perspective: far strokes lighter and/or thinner (field 'depth', 0 at "
                "the nearest ring, 1 at the farthest)."), True)
        common.add(self, QgsProcessingParameterFeatureSink(
            self.OUTPUT_STROKES, tr("Strokes on the ground"),
            QgsProcessing.SourceType.TypeVectorLine), tr(
                "The p-strokes along their rings on the map: 3-D lines with true elevations in "
                "the DEM's CRS."))
        common.add(self, QgsProcessingParameterFeatureSink(
            self.OUTPUT_LAYOUT, tr("Panorama layout"), QgsProcessing.SourceType.TypeVectorLine),
            tr("The drawing, hidden lines removed, centred on the observer (the DEM's CRS, or "
               "its UTM zone); it records its view."))
        for i, key in enumerate(corecells.TYPE_KEYS):
            for stat, what in STAT_NAMES:
                self.addOutput(QgsProcessingOutputNumber(
                    "{0}_{1}".format(stat, key),
                    self.tr("{0}: {1}").format(corecells.TYPES[i], self.tr(what))))

    # ------------------------------------------------------------------ checks

    def _params(self, parameters, context, point=None):
        """core.panorama.PanoramaParams from the parameters (observer: ``point``)."""
        value = lambda name: self.parameterAsDouble(parameters, name, context)  # noqa: E731
        choices = common.read_core_cell_choices(self, parameters, context)
        return panorama.PanoramaParams(
            observer=point or (0.0, 0.0),
            observer_height=value(self.OBSERVER_HEIGHT), snap_radius=value(self.SNAP_RADIUS),
            azimuth=value(self.AZIMUTH), field_of_view=value(self.FIELD_OF_VIEW),
            angular_step=value(self.ANGULAR_STEP), min_distance=value(self.MIN_DISTANCE),
            max_distance=value(self.MAX_DISTANCE), refraction=value(self.REFRACTION),
            vertical_exaggeration=value(self.VERTICAL_EXAGGERATION),
            focal_length=value(self.FOCAL_LENGTH),
            metric=self.parameterAsEnum(parameters, self.METRIC, context),
            tolerance_mode=choices.tolerance_mode, draw=choices.draw,
            tolerances=choices.tolerances, extend_left=choices.extend_left,
            extend_right=choices.extend_right,
            simplify_method=self.parameterAsEnum(parameters, self.SIMPLIFY_METHOD, context),
            simplify_tolerance=value(self.SIMPLIFY_TOLERANCE),
            skyline=self.parameterAsBoolean(parameters, self.SKYLINE, context))

    def parameterProblem(self, parameters, context):  # noqa: N802
        problem = super().parameterProblem(parameters, context)
        if problem:
            return problem
        try:
            params = self._params(parameters, context)
        except QgsProcessingException as error:
            return str(error)
        except Exception:  # noqa: BLE001 -- expressions etc.: checked again when run
            return None
        try:
            panorama.check_params(params)
        except panorama.PanoramaError as error:
            return str(error)
        return None

    # ------------------------------------------------------------------ processing

    def processAlgorithm(self, parameters, context, feedback):  # noqa: N802
        steps = QgsProcessingMultiStepFeedback(2, feedback)
        layer, band, metric, z_factor = common.read_dem_parameters(self, parameters, context)
        dem_crs = layer.crs()
        point = self.parameterAsPoint(parameters, self.OBSERVER, context, dem_crs)
        params = self._params(parameters, context, (point.x(), point.y()))
        try:
            panorama.check_params(params)
        except panorama.PanoramaError as error:
            raise QgsProcessingException(str(error)) from None
        self._desktop_names = results.panorama_names(layer.name(), params.azimuth,
                                                     params.field_of_view)
        cueing = self.parameterAsEnum(parameters, self.DEPTH_CUEING, context)
        self._renderer_for = style_variants.panorama_renderer_for(cueing)

        dem, valid, info, row_spacing, col_spacing = dem_reading.prepare_dem(
            layer, band, z_factor, steps)
        grid, layout_crs = common.make_grid(layer, dem, valid, z_factor, info, row_spacing,
                                            col_spacing, context, steps)
        frame = ground_frame(layer, info.geotransform, dem.shape)
        to_layout = QgsCoordinateTransform(dem_crs, layout_crs, context.transformContext())

        def layout_origin(x, y):
            p = to_layout.transform(QgsPointXY(x, y))
            return p.x(), p.y()

        if frame.geographic:
            def cell_size(observer):
                return panorama.geographic_cell_size(observer.lat, info.x_res, info.y_res)
        else:
            metres = info.metres_per_unit
            cell_size = math.sqrt(info.x_res * metres * info.y_res * metres)
        memory = dem_reading._physical_memory()
        max_samples = int(0.6 * memory / BYTES_PER_SAMPLE) if memory else None
        kernel = rating_input.rating_kernel(steps)

        def progress(fraction):
            steps.setProgress(100.0 * fraction)
            return not steps.isCanceled()

        try:
            result = panorama.panorama(
                grid.z, frame, params, cell_size, layout_origin, grid.height_scale, progress,
                kernel=kernel, max_samples=max_samples)
        except panorama.PanoramaError as error:
            raise QgsProcessingException(str(error)) from None
        except Cancelled:
            raise QgsProcessingException(self.tr("Cancelled: nothing was written.")) from None
        self.check_cancelled(steps)
        steps.setCurrentStep(1)
        self._report(result, params, layout_crs, steps)

        fields = panorama_fields(cueing)
        record = result.view.record(
            dem_source=layer.source(), band=band, z_factor=z_factor,
            dem_crs=dem_crs.toWkt() if dem_crs.isValid() else "",
            dem_crs_authid=dem_crs.authid() if dem_crs.isValid() else "",
            digest=view_record.dem_digest(dem, valid),
            layout_crs=layout_crs.toWkt() if layout_crs.isValid() else "",
            layout_crs_authid=layout_crs.authid() if layout_crs.isValid() else "")
        wall, cpu = self._write(parameters, context, steps, fields, result.table, dem_crs,
                                layout_crs, record)
        result.times["writing"] = (wall, cpu)
        self.stage_times = dict(result.times)
        steps.pushInfo(self.tr("Stage times (wall clock, s): {0}.").format(", ".join(
            "{0} {1:.2f}".format(name, result.times[name][0])
            for name in panorama.STAGES + ("writing",) if name in result.times)))
        self.view_record = record
        outputs = {self.OUTPUT_STROKES: self._dest_ids[0], self.OUTPUT_LAYOUT: self._dest_ids[1]}
        for i, key in enumerate(corecells.TYPE_KEYS):
            s = result.stats[i]
            values = (s.tolerance, s.n_core, s.core_share, s.n_strokes, s.n_stroke_cells)
            for (stat, _), value in zip(STAT_NAMES, values):
                outputs["{0}_{1}".format(stat, key)] = value
        return outputs

    def _write(self, parameters, context, feedback, fields, table, dem_crs, layout_crs, record):
        """Both outputs, written as arrays (line_outputs), the layout with its view record;
        (wall, cpu) seconds."""
        import time
        wall, cpu = time.perf_counter(), time.process_time()
        sink, strokes_id = self.parameterAsSink(
            parameters, self.OUTPUT_STROKES, context, fields, QgsWkbTypes.Type.LineStringZ,
            dem_crs)
        if sink is None:
            raise QgsProcessingException(self.invalidSinkError(parameters, self.OUTPUT_STROKES))
        layout_sink, layout_id = self.parameterAsSink(
            parameters, self.OUTPUT_LAYOUT, context, fields, QgsWkbTypes.Type.LineString,
            layout_crs)
        if layout_sink is None:
            raise QgsProcessingException(self.invalidSinkError(parameters, self.OUTPUT_LAYOUT))
        # Stored with the layout when the outputs are committed (none on cancel or error).
        view_record_store.attach(self, self.OUTPUT_LAYOUT, record, context, feedback)
        line_outputs.write_table(table, panorama.SKYLINE, (sink, self.OUTPUT_STROKES),
                                 (layout_sink, self.OUTPUT_LAYOUT), fields, feedback)
        self.check_cancelled(feedback)
        self._dest_ids = [strokes_id, layout_id]
        return time.perf_counter() - wall, time.process_time() - cpu

    def postProcessAlgorithm(self, context, feedback):  # noqa: N802
        styles.style_outputs(self._dest_ids, context, feedback, self._renderer_for)
        # In the desktop: one layer group and a print layout (nothing happens headless).
        strokes_id, layout_id = self._dest_ids
        results.present(context, layout_id, [layout_id, strokes_id], *self._desktop_names,
                        feedback=feedback)
        return {}

    def _report(self, result, params, layout_crs, feedback):
        view = result.view
        o = view.observer
        feedback.pushInfo(self.tr(
            "Observer at {0:.6f}, {1:.6f} (DEM's CRS){2}: ground {3:.1f} m, eye {4:.1f} m. "
            "{5} rays of {6:g} degrees from azimuth {7:g} to {8:g}; {9} rings from {10:.0f} m "
            "to {11:.0f} m (cell {12:.2f} m); {13} of {14} samples on the DEM.").format(
                o.x, o.y, self.tr(", snapped to the highest cell nearby") if o.snapped else "",
                o.ground, o.eye, view.theta.size, view.angular_step, view.theta[0],
                view.theta[-1], view.r.size, view.r[0], view.r[-1], view.cell,
                int(np.count_nonzero(view.valid)), view.valid.size))
        feedback.pushInfo(self.tr(
            "Layout in {0}: observer at ({1:.1f}, {2:.1f}), focal length {3:g} layout units "
            "per radian, vertical exaggeration {4:g}; {5} strokes on the ground, {6} visible "
            "parts in the layout.").format(
                layout_crs.authid(), view.layout_origin[0], view.layout_origin[1],
                view.focal_length, view.vertical_exaggeration, len(result.table),
                result.table.part_stroke.size))
        for s in result.stats:
            if not s.drawn:
                feedback.pushInfo(self.tr("{0}: not drawn.").format(s.stroke_type))
                continue
            feedback.pushInfo(self.tr(
                "{0}: tolerance {1:g}, {2} core cells ({3:.2f} % of the valid samples), {4} "
                "p-strokes over {5} cells.").format(s.stroke_type, s.tolerance, s.n_core,
                                                  s.core_share, s.n_strokes, s.n_stroke_cells))
