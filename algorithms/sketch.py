"""terrainsketch:sketch -- the main job: a DEM drawn as the strokes a cartographer would sketch.

Reads the DEM (and optionally its rating from ``ratecells``), lets ``core.sketch`` find the
core cells, p-strokes and the vertical-oblique layout with hidden lines removed, and writes two
styled line layers: the strokes on the map and the layout drawing.  Nothing is written until
everything is computed, so a cancelled run leaves no output behind.
"""
import math

import numpy as np
from qgis.core import (
    QgsField,
    QgsFields,
    QgsProcessing,
    QgsProcessingException,
    QgsProcessingMultiStepFeedback,
    QgsProcessingOutputNumber,
    QgsProcessingParameterBoolean,
    QgsProcessingParameterEnum,
    QgsProcessingParameterFeatureSink,
    QgsProcessingParameterNumber,
    QgsWkbTypes,
)

from ..core import corecells, rating, sketch, views
from ..core.errors import Cancelled
from ..gui import results
from . import (any_direction, dem_reading, input_guard, line_outputs, rating_input,
               sketch_parameters, style_variants, styles, view_record_store)
from . import common_parameters as common
from .base import TerrainSketchAlgorithm
from .compat import FIELD_DOUBLE, FIELD_INT, FIELD_STRING
from .common_parameters import TYPE_LABELS  # noqa: F401  (kept importable from here)

STAT_NAMES = (("TOLERANCE", "tolerance used"), ("N_CORE", "core cells"),
              ("CORE_SHARE", "core cells, % of valid cells"), ("N_STROKES", "p-strokes"),
              ("N_STROKE_CELLS", "cells in p-strokes"))


def stroke_fields():
    fields = QgsFields()
    fields.append(QgsField("stroke_type", FIELD_STRING, len=12))
    for name in ("profile", "first_cell", "last_cell", "n_cells", "n_core"):
        fields.append(QgsField(name, FIELD_INT))
    fields.append(QgsField("max_rating", FIELD_DOUBLE))
    return fields


class Sketch(TerrainSketchAlgorithm):
    INPUT = "INPUT"
    BAND = "BAND"
    METRIC = "METRIC"
    Z_FACTOR = "Z_FACTOR"
    RATING = "RATING"
    VIEW = "VIEW"
    TOLERANCE_MODE = "TOLERANCE_MODE"
    SIMPLIFY_METHOD = "SIMPLIFY_METHOD"
    SIMPLIFY_TOLERANCE = "SIMPLIFY_TOLERANCE"
    VERTICAL_EXAGGERATION = "VERTICAL_EXAGGERATION"
    PROFILE_SEPARATION = "PROFILE_SEPARATION"
    HORIZON = "HORIZON"
    OUTPUT_STROKES = "OUTPUT_STROKES"
    OUTPUT_LAYOUT = "OUTPUT_LAYOUT"
    AZIMUTH = "AZIMUTH"
    DEPTH_CUEING = "DEPTH_CUEING"
    DEPTH_DETAIL = "DEPTH_DETAIL"
    NEG_PARALLEL_SYMBOL = "NEG_PARALLEL_SYMBOL"
    ANY_DIRECTION = 4  # VIEW option: from AZIMUTH

    def __init__(self):
        super().__init__()
        self._dest_ids = []
        self._renderer_for = styles.sketch_renderer_for
        self._view_text = ""
        self._desktop_names = ("", "")

    def name(self):
        return "sketch"

    def displayName(self):  # noqa: N802
        return self.tr("Sketch terrain")

    def tags(self):
        return self.tr("dem,terrain,sketch,strokes,silhouette,ridge,valley,oblique,profile,"
                       "hidden lines,landscape,pictorial").split(",")

    def shortHelpString(self):  # noqa: N802
        # The shared parameters are explained once, in common_parameters, for every tool.
        return (self.tr(
            "<p>Draws a DEM as a terrain sketch: the few pencil strokes a cartographer would "
            "draw to show silhouettes, ridges and valleys (Dowson 1994, after Visvalingam). "
            "Every cell is rated along its row and its column; cells rated beyond a tolerance "
            "become <i>core cells</i> of four stroke types; strings of core cells are extended "
            "along the profiles into <i>p-strokes</i>; the strokes are drawn in a "
            "vertical-oblique view with hidden lines removed. <i>Tolerance guide</i> and "
            "<i>Core cells as points</i> help to choose the tolerances.</p>"
            "<h3>Parameters</h3>")
            + common.help_dem() + common.help_metric() + common.help_rating()
            + common.help_view() + common.help_tolerances() + common.help_draw()
            + common.help_extensions() + self.tr(
            "<p><b>Simplify strokes with</b> Visvalingam (an area) or Douglas-Peucker (a "
            "distance), and the <b>Stroke simplification tolerance</b> in layout units (0 = "
            "off): thins the strokes' vertices for small drawings; the strokes keep their "
            "ends and stay on their profiles.</p>")
            + common.help_layout() + self.tr(
            "<p><b>Draw the horizon</b>: adds the most distant profile (as far as it is "
            "visible).</p>"
            "<p><b>Strokes on the map</b>: the p-strokes along their rows or columns, 3-D lines "
            "in the DEM's CRS. <b>Sketch layout</b>: the vertical-oblique drawing with hidden "
            "parts clipped away, in the DEM's CRS (a UTM zone for a geographic DEM); "
            "<i>Export sketch for print</i> makes a PNG, SVG or PDF of it. Both are styled "
            "with the thesis's symbolism and tagged by <i>stroke_type</i>.</p>")
            + any_direction.help_text())

    def initAlgorithm(self, config=None):  # noqa: N802
        # Shared with corecells and the other tools, so names and defaults always agree.
        common.add_dem_parameters(self)
        common.add_core_cell_parameters(self)
        common.add(self, QgsProcessingParameterEnum(
            self.SIMPLIFY_METHOD, self.tr("Simplify strokes with"),
            options=[self.tr("Visvalingam (area)"), self.tr("Douglas-Peucker (distance)")],
            defaultValue=0), self.tr(
            "How the strokes' vertices are thinned when the simplification tolerance is above "
            "0: Visvalingam (the tolerance is an area) or Douglas-Peucker (a distance)."),
            is_rarely_changed=True)
        common.add(self, QgsProcessingParameterNumber(
            self.SIMPLIFY_TOLERANCE, self.tr("Stroke simplification tolerance (0 = off)"),
            type=QgsProcessingParameterNumber.Type.Double, defaultValue=0.0, minValue=0.0),
            self.tr("In layout units (square units for Visvalingam): thins the strokes' "
                    "vertices for small drawings; strokes keep their ends and stay on their "
                    "profiles. 0 keeps every vertex."), is_rarely_changed=True, decimals=3)
        common.add_layout_parameters(self)
        common.add(self, QgsProcessingParameterBoolean(
            self.HORIZON, self.tr("Draw the horizon"), defaultValue=True),
            self.tr("Adds the most distant profile, as far as it is visible."),
            is_rarely_changed=True)
        common.add(self, QgsProcessingParameterFeatureSink(
            self.OUTPUT_STROKES, self.tr("Strokes on the map"),
            QgsProcessing.SourceType.TypeVectorLine), self.tr(
            "The p-strokes along their rows or columns: 3-D lines in the DEM's CRS, tagged by "
            "stroke_type."))
        common.add(self, QgsProcessingParameterFeatureSink(
            self.OUTPUT_LAYOUT, self.tr("Sketch layout"), QgsProcessing.SourceType.TypeVectorLine),
            self.tr("The vertical-oblique drawing with hidden parts clipped away, in the DEM's "
                    "CRS (a UTM zone for a geographic DEM). In QGIS it also gets a print "
                    "layout of its own (Project > Layouts)."))
        for i, key in enumerate(corecells.TYPE_KEYS):
            for stat, what in STAT_NAMES:
                self.addOutput(QgsProcessingOutputNumber(
                    "{0}_{1}".format(stat, key),
                    self.tr("{0}: {1}").format(corecells.TYPES[i], self.tr(what))))
        # Beyond the thesis (issue 6).  Optional, so that runs and models that do not name
        # them keep working (qgis_process 3.22 rejects a missing non-optional parameter).
        view = self.parameterDefinition(self.VIEW)
        view.setOptions(view.options() + [self.tr("Any direction (Azimuth, in Advanced)")])
        common.with_help(view, getattr(view, "help", str)() + " " + self.tr(
            "Any direction: the viewer looks from the Azimuth (among the Advanced parameters); "
            "the DEM is resampled across that line of sight and rated anew."))
        common.add(self, QgsProcessingParameterNumber(
            self.AZIMUTH, self.tr("Azimuth for 'Any direction' (degrees)"),
            type=QgsProcessingParameterNumber.Type.Double, defaultValue=180.0, minValue=0.0,
            maxValue=360.0, optional=True), self.tr(
            "With View from 'Any direction': where the viewer looks from, in degrees "
            "clockwise from north (180 from the south, 225 from the south-west)."),
            is_rarely_changed=True, decimals=1)
        common.add(self, QgsProcessingParameterEnum(
            self.DEPTH_CUEING, self.tr("Depth cueing (adds the field 'depth')"),
            options=[self.tr("Off"), self.tr("Lighter and thinner with distance"),
                     self.tr("Lighter with distance"), self.tr("Thinner with distance")],
            defaultValue=0, optional=True), self.tr(
            "Strokes lighter and/or thinner with distance: both outputs get a field depth (0 "
            "at the front, 1 at the back) and a data-defined style reading it."),
            is_rarely_changed=True)
        common.add_depth_detail_parameter(self)  # shared with corecells: it moves core cells
        common.add(self, QgsProcessingParameterEnum(
            self.NEG_PARALLEL_SYMBOL, self.tr("Symbol of -parallel strokes"),
            options=[self.tr("Solid line"), self.tr("Short vertical ticks (appendix C.3)")],
            defaultValue=0, optional=True), self.tr(
            "A solid line, as the thesis's sketches, or rows of short vertical ticks (its "
            "appendix C.3)."), is_rarely_changed=True)

    # ------------------------------------------------------------------ processing

    def processAlgorithm(self, parameters, context, feedback):  # noqa: N802
        steps = QgsProcessingMultiStepFeedback(3, feedback)
        dem_layer = input_guard.load_raster_layer(self, parameters, self.INPUT, context)
        if dem_layer is None or not dem_layer.isValid():
            raise QgsProcessingException(self.invalidRasterError(parameters, self.INPUT))
        band = self.parameterAsInt(parameters, self.BAND, context)
        metric = self.parameterAsEnum(parameters, self.METRIC, context)
        z_factor = self.parameterAsDouble(parameters, self.Z_FACTOR, context)
        if not (z_factor > 0 and math.isfinite(z_factor)):
            raise QgsProcessingException(
                self.tr("Z_FACTOR must be a number greater than 0, not {0} (1 for elevations in "
                        "metres, 0.3048 for feet).").format(z_factor))
        params = self._sketch_params(parameters, context)
        rotated, cueing = self._beyond_the_thesis(parameters, context, params)
        self._desktop_names = results.sketch_names(dem_layer.name(), self._settings.view_name())

        dem, valid, info, row_spacing, col_spacing = dem_reading.prepare_dem(
            dem_layer, band, z_factor, feedback)
        rating_layer = input_guard.load_raster_layer(self, parameters, self.RATING, context)
        if rotated is not None:
            if rating_layer is not None:
                feedback.pushWarning(self.tr(
                    "RATING does not apply to a view from azimuth {0:g}: the DEM is resampled "
                    "across that line of sight and rated anew; RATING is ignored.").format(rotated))
        elif rating_layer is not None:
            row_rating, col_rating = rating_input.read_rating(rating_layer, dem_layer, valid,
                                                              metric, feedback, z_factor)
        else:
            kernel = rating_input.rating_kernel(steps)
            threads = rating_input.rating_threads(steps, kernel)

            def rating_progress(fraction):
                steps.setProgress(100.0 * fraction)
                return not steps.isCanceled()

            try:
                row_rating, col_rating = rating.rate_dem(
                    dem, valid, metric, row_spacing, col_spacing, z_factor, rating_progress,
                    kernel=kernel, threads=threads)
            except Cancelled:
                raise QgsProcessingException(self.tr("Cancelled: nothing was written.")) from None
        steps.setCurrentStep(1)

        grid, layout_crs = self._grid(dem_layer, dem, valid, z_factor, info, row_spacing,
                                      col_spacing, context, feedback)

        def sketch_progress(fraction):
            steps.setProgress(100.0 * fraction)
            return not steps.isCanceled()

        try:
            if rotated is not None:
                result = any_direction.sketch(grid, dem, valid, metric, z_factor, params,
                                              rotated, steps)
            else:
                result = sketch.sketch(grid, row_rating, col_rating, params, sketch_progress)
        except Cancelled:
            raise QgsProcessingException(self.tr("Cancelled: nothing was written.")) from None
        if steps.isCanceled():
            raise QgsProcessingException(self.tr("Cancelled: nothing was written."))
        steps.setCurrentStep(2)
        self._report(result, params, steps)

        # Everything is computed: write both outputs.  The base class stages the sinks: they
        # replace their destinations only when this method returns (none on cancel or error).
        fields = stroke_fields()
        if cueing != style_variants.DEPTH_OFF:
            style_variants.add_depth_field(fields)
        sink, strokes_id = self.parameterAsSink(
            parameters, self.OUTPUT_STROKES, context, fields, QgsWkbTypes.Type.LineStringZ,
            dem_layer.crs())
        if sink is None:
            raise QgsProcessingException(self.invalidSinkError(parameters, self.OUTPUT_STROKES))
        layout_sink, layout_id = self.parameterAsSink(
            parameters, self.OUTPUT_LAYOUT, context, fields, QgsWkbTypes.Type.LineString,
            layout_crs)
        if layout_sink is None:
            raise QgsProcessingException(self.invalidSinkError(parameters, self.OUTPUT_LAYOUT))
        # The layout records its view (SPEC section 9), stored with it when it is committed.
        view_record_store.attach(self, self.OUTPUT_LAYOUT, view_record_store.sketch_record(
            dem_layer, band, z_factor, dem, valid, grid, layout_crs, params, result, rotated),
            context, feedback)
        self._write_features(sink, layout_sink, fields, result, steps)
        self._dest_ids = [strokes_id, layout_id]

        outputs = {self.OUTPUT_STROKES: strokes_id, self.OUTPUT_LAYOUT: layout_id}
        for i, key in enumerate(corecells.TYPE_KEYS):
            s = result.stats[i]
            values = (s.tolerance, s.n_core, s.core_share, s.n_strokes, s.n_stroke_cells)
            for (stat, _), value in zip(STAT_NAMES, values):
                outputs["{0}_{1}".format(stat, key)] = value
        return outputs

    # ------------------------------------------------------------------ writing the features
    #
    # Both outputs get one row per stroke (on the map, 3-D) or per visible part of a stroke
    # (the layout), all built as arrays: the geometry of every feature in one NumPy pass, then
    # appended to a staged GeoPackage in bulk (geopackage_bulk), or to any other sink in
    # batches of QgsFeatures made from that geometry.

    def _write_features(self, sink, layout_sink, fields, result, feedback):
        line_outputs.write_table(result.table, sketch.HORIZON,
                                 (sink, self.OUTPUT_STROKES),
                                 (layout_sink, self.OUTPUT_LAYOUT), fields, feedback)
        self.check_cancelled(feedback)

    def postProcessAlgorithm(self, context, feedback):  # noqa: N802
        styles.style_outputs(self._dest_ids, context, feedback, self._renderer_for)
        # In the desktop: one layer group and a print layout (nothing happens headless).
        strokes_id, layout_id = self._dest_ids
        results.present(context, layout_id, [layout_id, strokes_id], *self._desktop_names,
                        feedback=feedback)
        return {}

    # ------------------------------------------------------------------ helpers

    def _sketch_params(self, parameters, context):
        # One reader for the algorithm and the sketch designer (sketch_parameters).
        self._settings = sketch_parameters.read(self, parameters, context)
        return self._settings.params

    def _beyond_the_thesis(self, parameters, context, params):
        """Issue 6's parameters: (azimuth of a rotated view or None, depth cueing option);
        sets the outputs' style and the view's text for the log."""
        azimuth_deg = self._settings.azimuth
        self._view_text = "" if azimuth_deg is None else self.tr(
            "View from azimuth {0:g} degrees").format(azimuth_deg)
        return azimuth_deg, self._style_options(parameters, context)

    def _style_options(self, parameters, context):
        cueing = (self.parameterAsEnum(parameters, self.DEPTH_CUEING, context)
                  if parameters.get(self.DEPTH_CUEING) is not None else style_variants.DEPTH_OFF)
        symbol = (self.parameterAsEnum(parameters, self.NEG_PARALLEL_SYMBOL, context)
                  if parameters.get(self.NEG_PARALLEL_SYMBOL) is not None
                  else style_variants.NEG_PARALLEL_SOLID)
        self._renderer_for = style_variants.renderer_for(cueing, symbol)
        return cueing

    def _grid(self, layer, dem, valid, z_factor, info, row_spacing, col_spacing, context,
              feedback):
        return common.make_grid(layer, dem, valid, z_factor, info, row_spacing, col_spacing,
                                context, feedback)

    def _report(self, result, params, feedback):
        view_text = self._view_text or self.tr("View from the {0}").format(
            views.VIEW_NAMES[params.view])
        feedback.pushInfo(self.tr("{0}; profile separation {1:g} map units; lowest elevation "
                                  "(z_min of the layout) {2:g}.")
                          .format(view_text, result.separation, result.z_min))
        for s in result.stats:
            if not s.drawn:
                feedback.pushInfo(self.tr("{0}: not drawn.").format(s.stroke_type))
                continue
            feedback.pushInfo(self.tr(
                "{0}: tolerance {1:g}, {2} core cells ({3:.2f} % of the valid cells), {4} "
                "p-strokes over {5} cells.").format(s.stroke_type, s.tolerance, s.n_core,
                                                  s.core_share, s.n_strokes, s.n_stroke_cells))
            if s.n_core == 0:
                key = corecells.TYPE_KEYS[corecells.TYPES.index(s.stroke_type)]
                feedback.pushWarning(self.tr(
                    "{0}: no core cells, so no strokes of this type: no rating is beyond the "
                    "tolerance {1:g}. {2} TOL_{3} to draw some.").format(
                        s.stroke_type, s.tolerance,
                        self.tr("Raise the share") if params.tolerance_mode == sketch.SHARE
                        else self.tr("Lower"), key))
        if not np.any(result.table.stroke_type != sketch.HORIZON):
            feedback.pushWarning(self.tr(
                "The sketch has no strokes (at most the horizon): the outputs are valid but "
                "empty of strokes."))
