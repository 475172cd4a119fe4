"""terrainsketch:comparemethods -- the thesis's chapter 4 in one run.

Sketches the DEM with each of the three rating metrics at tolerances that select the same
number of core cells of each type (the share mode), and reports tables 4.2 and 4.4 side by
side: tolerance and core cells, then p-strokes and the cells they cover, per type and method.
Optionally the three sketches themselves, side by side in one layer.
"""
import math

from qgis.core import (
    QgsCoordinateReferenceSystem,
    QgsFeature,
    QgsFeatureSink,
    QgsField,
    QgsFields,
    QgsGeometry,
    QgsPointXY,
    QgsProcessing,
    QgsProcessingException,
    QgsProcessingParameterFeatureSink,
    QgsProcessingParameterFileDestination,
    QgsWkbTypes,
)

from ..core import compare, corecells, sketch, views
from ..core.errors import Cancelled
from . import common_parameters as common
from . import html_report, styles
from .base import TerrainSketchAlgorithm
from .sketch import stroke_fields
from .compat import FIELD_DOUBLE, FIELD_INT, FIELD_STRING

METRICS = (0, 1, 2)
UNITS = ("m²", "m", "m")
GAP = 0.1  # between the sketches drawn side by side, a share of the DEM's width


def table_fields():
    fields = QgsFields()
    fields.append(QgsField("metric", FIELD_STRING, len=24))
    fields.append(QgsField("stroke_type", FIELD_STRING, len=12))
    fields.append(QgsField("tolerance", FIELD_DOUBLE))
    for name in ("n_core",):
        fields.append(QgsField(name, FIELD_INT))
    fields.append(QgsField("core_share", FIELD_DOUBLE))
    for name in ("n_strokes", "n_cells"):
        fields.append(QgsField(name, FIELD_INT))
    fields.append(QgsField("cell_share", FIELD_DOUBLE))
    return fields


def layout_fields():
    fields = QgsFields()
    fields.append(QgsField("metric", FIELD_STRING, len=24))
    for field in stroke_fields():
        fields.append(field)
    return fields


class CompareMethods(TerrainSketchAlgorithm):
    ICON = "comparemethods.svg"
    OUTPUT_HTML = "OUTPUT_HTML"
    OUTPUT_TABLE = "OUTPUT_TABLE"
    OUTPUT_LAYOUTS = "OUTPUT_LAYOUTS"

    def name(self):
        return "comparemethods"

    def displayName(self):  # noqa: N802
        return self.tr("Compare rating methods")

    def tags(self):
        return self.tr("dem,terrain,sketch,compare,metric,visvalingam,douglas-peucker,"
                       "effective area,statistics").split(",")

    def shortHelpString(self):  # noqa: N802
        return (self.tr(
            "<p>Compares the three rating methods as the thesis's chapter 4 does (Dowson "
            "1994, tables 4.2 and 4.4): the DEM is rated with the effective area, the "
            "perpendicular distance and Douglas-Peucker offsets, and sketched with each at "
            "tolerances that select the <i>same number of core cells</i> of each type, with "
            "the same sketching parameters. What differs is which cells are chosen: the "
            "report shows, side by side, each method's tolerance and core cells, and the "
            "number of p-strokes and of the cells they cover per stroke type. In the thesis "
            "the Douglas-Peucker core cells line up more, giving fewer, shorter strokes, and "
            "the effective area's are more scattered, giving more strokes. The DEM is rated "
            "three times, so this takes about three times as long as one sketch.</p>"
            "<h3>Parameters</h3>")
            + common.help_dem() + common.help_view() + self.tr(
            "<p><b>Tolerances as</b>: <i>share of cells</i> (default) gives every method the "
            "same share of core cells per type. <i>Rating value</i> takes each tolerance as "
            "an effective area (square metres, as the thesis's table 4.3: 1000 and 4000 m²): "
            "the effective-area sketch uses them as they are, and the other two methods get "
            "the tolerances that select as many core cells as the effective area did. The "
            "stroke types, tolerances and extension rules are those of <i>Sketch terrain</i>."
            "</p>")
            + common.help_tolerance_values() + common.help_draw() + common.help_extensions()
            + common.help_layout()
            + self.tr(
            "<p><b>Comparison report</b>: an HTML page with the two tables, for the results "
            "viewer. <b>Comparison table</b>: the same numbers as a table without geometry, "
            "one row per method and stroke type plus a 'total' row per method: "
            "<i>metric</i>, <i>stroke_type</i>, <i>tolerance</i>, <i>n_core</i> and "
            "<i>core_share</i> (core cells and % of the valid cells), <i>n_strokes</i> "
            "(p-strokes), <i>n_cells</i> and <i>cell_share</i> (cells covered by the "
            "p-strokes, and their %). <b>Sketches side by side</b> (optional): the three "
            "sketch layouts in one layer, effective area on the left, then perpendicular "
            "distance, then Douglas-Peucker, with a field <i>metric</i>, styled as the "
            "sketch.</p>"))

    def initAlgorithm(self, config=None):  # noqa: N802
        common.add_dem_parameters(self, metric=False, rating_input=False)
        common.add_core_cell_parameters(self)
        common.add_layout_parameters(self)
        common.add(self, QgsProcessingParameterFileDestination(
            self.OUTPUT_HTML, self.tr("Comparison report"), self.tr("HTML files (*.html)")),
            self.tr("An HTML page comparing the three rating metrics' core cells and "
                    "strokes, with their sketches."))
        common.add(self, QgsProcessingParameterFeatureSink(
            self.OUTPUT_TABLE, self.tr("Comparison table"), QgsProcessing.SourceType.TypeVector),
            self.tr("A table without geometry: per metric and type, the tolerance, core cells "
                    "and strokes."))
        common.add(self, QgsProcessingParameterFeatureSink(
            self.OUTPUT_LAYOUTS, self.tr("Sketches side by side"),
            QgsProcessing.SourceType.TypeVectorLine, optional=True, createByDefault=False),
            self.tr("Optional: the three metrics' sketch layouts side by side in one layer, "
                    "tagged by the field metric."))

    def processAlgorithm(self, parameters, context, feedback):  # noqa: N802
        dem_parameters = common.read_dem_parameters(self, parameters, context, metric=0)
        choices = common.read_core_cell_choices(self, parameters, context)
        vertical_exaggeration, separation = common.read_non_negative(
            self, parameters, context, common.VERTICAL_EXAGGERATION, common.PROFILE_SEPARATION)
        html_path = self.parameterAsFileOutput(parameters, self.OUTPUT_HTML, context)
        params = choices.sketch_params(vertical_exaggeration=vertical_exaggeration,
                                       separation=separation)
        dem_input = common.load_dem(*dem_parameters, feedback)
        ratings = {}
        for n, metric in enumerate(METRICS):
            feedback.pushInfo(self.tr("Rating with the {0}...").format(
                compare.METRIC_NAMES[metric]))
            ratings[metric] = common.rate(dem_input, metric, feedback,
                                          (80.0 * n / 3, 80.0 * (n + 1) / 3))
            self.check_cancelled(feedback)
        grid, layout_crs = common.grid_of(dem_input, context, feedback)

        def progress(fraction):
            feedback.setProgress(80.0 + 15.0 * fraction)
            return not feedback.isCanceled()

        try:
            comparison = compare.compare(grid, ratings, params, reference=0, progress=progress)
        except Cancelled:
            raise QgsProcessingException(self.tr("Cancelled: nothing was written.")) from None
        rows = compare.table(comparison)
        for row in rows:
            if row.stroke_type == compare.TOTAL:
                feedback.pushInfo(self.tr(
                    "{0}: {1} core cells, {2} p-strokes over {3} cells ({4:.1f} %).").format(
                        compare.METRIC_NAMES[row.metric], row.n_core, row.n_strokes,
                        row.n_cells, row.cell_share))
        page = self._page(comparison, rows, choices)

        fields = table_fields()
        sink, table_id = self.parameterAsSink(parameters, self.OUTPUT_TABLE, context, fields,
                                              QgsWkbTypes.Type.NoGeometry,
                                              QgsCoordinateReferenceSystem())
        if sink is None:
            raise QgsProcessingException(self.invalidSinkError(parameters, self.OUTPUT_TABLE))
        for row in rows:
            feature = QgsFeature(fields)
            feature.setAttributes([
                compare.METRIC_NAMES[row.metric], row.stroke_type,
                None if math.isnan(row.tolerance) else row.tolerance, row.n_core,
                row.core_share, row.n_strokes, row.n_cells, row.cell_share])
            sink.addFeature(feature, QgsFeatureSink.Flag.FastInsert)
        outputs = {self.OUTPUT_HTML: html_path, self.OUTPUT_TABLE: table_id}
        self._dest_ids = []
        layouts_id = self._write_layouts(parameters, context, comparison, grid, choices,
                                         layout_crs)
        if layouts_id:  # optional: not asked for, no sink
            outputs[self.OUTPUT_LAYOUTS] = layouts_id
            self._dest_ids = [layouts_id]
        html_report.write(html_path, page)
        feedback.setProgress(100)
        return outputs

    def postProcessAlgorithm(self, context, feedback):  # noqa: N802
        styles.style_outputs(self._dest_ids, context, feedback)
        return {}

    # ------------------------------------------------------------------ outputs

    def _write_layouts(self, parameters, context, comparison, grid, choices, layout_crs):
        fields = layout_fields()
        sink, dest_id = self.parameterAsSink(parameters, self.OUTPUT_LAYOUTS, context, fields,
                                             QgsWkbTypes.Type.LineString, layout_crs)
        if sink is None:
            return None
        rows = views.profiles_are_rows(choices.view)
        n_cells = grid.z.shape[1] if rows else grid.z.shape[0]
        width = n_cells * (grid.cell_width if rows else grid.cell_height)
        for n, metric in enumerate(sorted(comparison.results)):
            shift = n * width * (1.0 + GAP)
            for stroke in comparison.results[metric].strokes:
                attributes = [compare.METRIC_NAMES[metric], stroke.stroke_type, stroke.profile,
                              stroke.first_cell, stroke.last_cell, stroke.n_cells,
                              stroke.n_core,
                              None if stroke.stroke_type == sketch.HORIZON
                              else stroke.max_rating]
                for part in stroke.layout_parts:
                    feature = QgsFeature(fields)
                    feature.setAttributes(attributes)
                    feature.setGeometry(QgsGeometry.fromPolylineXY(
                        [QgsPointXY(x + shift, y) for x, y in part.tolist()]))
                    sink.addFeature(feature, QgsFeatureSink.Flag.FastInsert)
        return dest_id

    def _page(self, comparison, rows, choices):
        metrics = sorted(comparison.results)
        names = [compare.METRIC_NAMES[m] for m in metrics]
        by_key = {(row.metric, row.stroke_type): row for row in rows}
        types = list(corecells.TYPES) + [compare.TOTAL]
        mode = self.tr("the same share of core cells per type") \
            if choices.tolerance_mode == sketch.SHARE else \
            self.tr("the core-cell counts of the effective-area tolerances")
        parts = ['<p class="note">{0}</p>'.format(html_report.escape(self.tr(
            "View from the {0}; {1} valid cells; every method at {2}. Figures in brackets, as "
            "in the thesis's table 4.4, are the cells covered by the p-strokes of each type."
            ).format(views.VIEW_NAMES[choices.view], comparison.n_valid, mode)))]

        parts.append("<h2>{0}</h2>".format(html_report.escape(self.tr(
            "P-strokes drawn (cells in the p-strokes), as table 4.4"))))
        table_rows, totals = [], set()
        for stroke_type in types:
            cells = [self.tr("Total") if stroke_type == compare.TOTAL else stroke_type]
            for metric in metrics:
                row = by_key[(metric, stroke_type)]
                if stroke_type == compare.TOTAL:
                    cells.append(self.tr("{0} strokes, {1} cells ({2:.1f} %)").format(
                        row.n_strokes, row.n_cells, row.cell_share))
                elif not choices.draw[corecells.TYPES.index(stroke_type)]:
                    cells.append(self.tr("not drawn"))
                else:
                    cells.append("{0} ({1})".format(row.n_strokes, row.n_cells))
            if stroke_type == compare.TOTAL:
                totals.add(len(table_rows))
            table_rows.append(cells)
        parts.append(html_report.table([self.tr("stroke type")] + names, table_rows, totals))

        parts.append("<h2>{0}</h2>".format(html_report.escape(self.tr(
            "Tolerances and core cells, as tables 4.1 and 4.2"))))
        table_rows, totals = [], set()
        for stroke_type in types:
            cells = [self.tr("Total") if stroke_type == compare.TOTAL else stroke_type]
            for metric in metrics:
                row = by_key[(metric, stroke_type)]
                if stroke_type == compare.TOTAL:
                    cells.append("{0} ({1:.1f} %)".format(row.n_core, row.core_share))
                else:
                    cells.append(self.tr("{0:.6g} {1}: {2} ({3:.2f} %)").format(
                        row.tolerance, UNITS[metric], row.n_core, row.core_share))
            if stroke_type == compare.TOTAL:
                totals.add(len(table_rows))
            table_rows.append(cells)
        parts.append(html_report.table([self.tr("stroke type")] + names, table_rows, totals))
        return html_report.page(self.tr("Rating methods compared"), parts)
