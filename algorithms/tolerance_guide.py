"""terrainsketch:toleranceguide -- how many core cells each tolerance selects, per stroke type.

The thesis tuned tolerances with graphs of the rating distribution (section 3.3.3, figure
3.16).  This writes that graph as an HTML page (plotly, as QGIS's own plots) and a table of
tolerance against core-cell count and share for models.  The table's tolerances come from
``core.corecells.tolerance_for_share``, the function the sketch's share mode uses.
"""
import math

import numpy as np
from qgis.core import (
    QgsCoordinateReferenceSystem,
    QgsFeature,
    QgsFeatureSink,
    QgsField,
    QgsFields,
    QgsProcessing,
    QgsProcessingException,
    QgsProcessingParameterFeatureSink,
    QgsProcessingParameterFileDestination,
    QgsProcessingParameterString,
    QgsWkbTypes,
)

from ..core import corecells, guide, views
from . import common_parameters as common
from . import html_report
from .base import TerrainSketchAlgorithm
from .compat import FIELD_DOUBLE, FIELD_INT, FIELD_STRING

DEFAULT_SHARES = "0.1, 0.25, 0.5, 0.75, 0.9, 1, 1.3, 1.5, 2, 2.5, 3, 4, 5, 7.5, 10, 15, 20"
UNITS = ("m²", "m", "m")
COLOURS = ("#000000", "#1f77b4", "#2ca02c", "#d62728")


def table_fields():
    fields = QgsFields()
    fields.append(QgsField("stroke_type", FIELD_STRING, len=12))
    fields.append(QgsField("share", FIELD_DOUBLE))
    fields.append(QgsField("tolerance", FIELD_DOUBLE))
    fields.append(QgsField("n_core", FIELD_INT))
    fields.append(QgsField("core_share", FIELD_DOUBLE))
    return fields


class ToleranceGuide(TerrainSketchAlgorithm):
    ICON = "toleranceguide.svg"
    SHARES = "SHARES"
    OUTPUT_HTML = "OUTPUT_HTML"
    OUTPUT_TABLE = "OUTPUT_TABLE"

    def name(self):
        return "toleranceguide"

    def displayName(self):  # noqa: N802
        return self.tr("Tolerance guide")

    def tags(self):
        return self.tr("dem,terrain,sketch,tolerance,share,core cells,distribution,histogram,"
                       "chart,rating").split(",")

    def shortHelpString(self):  # noqa: N802
        return (self.tr(
            "<p>Helps to choose the tolerances of a sketch by eye (Dowson 1994, section 3.3.3 "
            "and figure 3.16). For each stroke type it charts how the rating magnitudes of the "
            "DEM's cells are distributed, and which share of the cells a tolerance selects as "
            "core cells: read off the tolerance that keeps the share you want, or the share a "
            "tolerance keeps. Most cells have small ratings; a sketch uses the few per cent at "
            "the top. A table lists, for the shares you ask for, the tolerance the sketch's "
            "share mode would take and how many core cells it selects.</p>"
            "<h3>Parameters</h3>")
            + common.help_dem() + common.help_metric() + common.help_rating()
            + common.help_view() + self.tr(
            "<p>The view only decides which rating each type uses (rows or columns); from the "
            "south and from the north the guide is the same, and so from the west and east."
            "</p>"
            "<p><b>Shares of the cells (%)</b>: a comma-separated list of shares for the "
            "table, e.g. 0.5, 1, 2.5. The thesis's sketches used 2.5 % (+parallel), 0.9 % "
            "(+orthogonal), 1.0 % (-orthogonal) and 1.3 % (-parallel).</p>"
            "<p><b>Tolerance chart</b>: the output HTML page, opened from the results viewer: "
            "the distribution of rating magnitudes per type, the share of cells selected "
            "against the tolerance (both on log scales, zero ratings counted but not drawn), "
            "and the table.</p>"
            "<p><b>Tolerance table</b>: the output table (no geometry), one row per type and "
            "share: <i>stroke_type</i>, <i>share</i> (asked for, %), <i>tolerance</i> (the "
            "rating value share mode takes for it), <i>n_core</i> (core cells it selects) and "
            "<i>core_share</i> (their share, %, which differs from the share asked for only "
            "where cells of equal rating make the exact share impossible).</p>"))

    def initAlgorithm(self, config=None):  # noqa: N802
        common.add_dem_parameters(self)
        common.add_view_parameter(self)
        common.add(self, QgsProcessingParameterString(
            self.SHARES, self.tr("Shares of the cells (%) for the table"),
            defaultValue=DEFAULT_SHARES), self.tr(
            "Comma-separated per cents of the valid cells; the table gives each type's "
            "tolerance for each of them."))
        common.add(self, QgsProcessingParameterFileDestination(
            self.OUTPUT_HTML, self.tr("Tolerance chart"), self.tr("HTML files (*.html)")),
            self.tr("An HTML page charting each type's tolerance against the share of core "
                    "cells it selects."))
        common.add(self, QgsProcessingParameterFeatureSink(
            self.OUTPUT_TABLE, self.tr("Tolerance table"), QgsProcessing.SourceType.TypeVector),
            self.tr("A table without geometry: for each type and share, the tolerance that "
                    "selects it."))

    def processAlgorithm(self, parameters, context, feedback):  # noqa: N802
        dem_parameters = common.read_dem_parameters(self, parameters, context)
        view = self.parameterAsEnum(parameters, common.VIEW, context)
        try:
            shares = guide.parse_shares(self.parameterAsString(parameters, self.SHARES, context))
        except ValueError as error:
            raise QgsProcessingException(self.tr(
                "SHARES must be a comma-separated list of per cents from 0 to 100 (e.g. "
                "'0.5, 1, 2.5'): {0}.").format(error)) from None
        html_path = self.parameterAsFileOutput(parameters, self.OUTPUT_HTML, context)
        dem_input = common.load_dem(*dem_parameters, feedback)
        common.read_ratings(self, parameters, context, dem_input, feedback, (0.0, 80.0))
        self.check_cancelled(feedback)

        distributions = guide.distributions(dem_input.row_rating, dem_input.col_rating, view)
        rows = guide.share_table(dem_input.row_rating, dem_input.col_rating, view, shares)
        feedback.setProgress(90)
        self.check_cancelled(feedback)
        unit = UNITS[dem_input.metric]
        page = self._page(distributions, rows, shares, view, dem_input.metric, unit, feedback)

        fields = table_fields()
        sink, table_id = self.parameterAsSink(parameters, self.OUTPUT_TABLE, context, fields,
                                              QgsWkbTypes.Type.NoGeometry,
                                              QgsCoordinateReferenceSystem())
        if sink is None:
            raise QgsProcessingException(self.invalidSinkError(parameters, self.OUTPUT_TABLE))
        for row in rows:
            feature = QgsFeature(fields)
            feature.setAttributes([row.stroke_type, row.share, row.tolerance, row.n_core,
                                   row.core_share])
            sink.addFeature(feature, QgsFeatureSink.Flag.FastInsert)
        html_report.write(html_path, page)
        feedback.setProgress(100)
        return {self.OUTPUT_HTML: html_path, self.OUTPUT_TABLE: table_id}

    # ------------------------------------------------------------------ the page

    def _page(self, distributions, rows, shares, view, metric, unit, feedback):
        title = self.tr("Tolerance guide: {0}, view from the {1}").format(
            self.tr(common.METRIC_LABELS[metric]), views.VIEW_NAMES[view])
        parts = []
        n_valid = distributions[0].n_valid if distributions else 0
        parts.append('<p class="note">{0}</p>'.format(html_report.escape(self.tr(
            "{0} valid cells. For each stroke type: how its rating magnitudes are distributed "
            "(top), and which share of the valid cells a tolerance selects as core cells "
            "(bottom): a sketch keeps the cells rated above the tolerance. Candidates per "
            "type (magnitude 0 or more): {1}.").format(
                n_valid, ", ".join("{0} {1}".format(d.stroke_type, d.magnitudes.size)
                                   for d in distributions)))))
        modules = html_report.plotly_modules()
        if modules is None:
            feedback.pushWarning(self.tr(
                "The Python library plotly is not installed: the page has the table but no "
                "chart."))
        else:
            parts.append(html_report.figure_html(
                self._figure(modules, distributions, rows, unit), modules[1]))
        parts.append("<h2>{0}</h2>".format(html_report.escape(self.tr(
            "Tolerance for a share of the cells (as the sketch's share mode takes it)"))))
        by_key = {(row.stroke_type, row.share): row for row in rows}
        headers = [self.tr("share (%)")] + [
            self.tr("{0}: tolerance ({1}), core cells").format(t, unit) for t in corecells.TYPES]
        table_rows = []
        for share in shares:
            cells = ["{0:g}".format(share)]
            for stroke_type in corecells.TYPES:
                row = by_key[(stroke_type, share)]
                cells.append("{0} ({1})".format(_number(row.tolerance), row.n_core))
            table_rows.append(cells)
        parts.append(html_report.table(headers, table_rows))
        return html_report.page(title, parts)

    def _figure(self, modules, distributions, rows, unit):
        go, _, subplots = modules
        figure = subplots.make_subplots(
            rows=2, cols=1, vertical_spacing=0.12, subplot_titles=(
                self.tr("Distribution of rating magnitudes (cells per bin)"),
                self.tr("Share of the valid cells selected by a tolerance (%)")))
        positive = [d.magnitudes[d.magnitudes > 0] for d in distributions]
        largest = max((m[0] for m in positive if m.size), default=1.0)
        smallest = min((m[-1] for m in positive if m.size), default=largest / 10.0)
        edges = np.geomspace(smallest, largest * (1 + 1e-9), num=61) if largest > smallest \
            else np.array([smallest * 0.9, largest * 1.1])
        for i, (d, m) in enumerate(zip(distributions, positive)):
            counts, _ = np.histogram(m, bins=edges)
            centres = np.sqrt(edges[:-1] * edges[1:])
            figure.add_trace(go.Scatter(
                x=centres.tolist(), y=np.where(counts > 0, counts, np.nan).tolist(),
                mode="lines+markers", name=d.stroke_type, legendgroup=d.stroke_type,
                line={"color": COLOURS[i]}, marker={"size": 4}), row=1, col=1)
            x, y = guide.curve(d)
            figure.add_trace(go.Scatter(
                x=x.tolist(), y=y.tolist(), mode="lines", name=d.stroke_type,
                legendgroup=d.stroke_type, showlegend=False, line={"color": COLOURS[i]}),
                row=2, col=1)
            mine = [r for r in rows if r.stroke_type == d.stroke_type and r.tolerance > 0]
            figure.add_trace(go.Scatter(
                x=[r.tolerance for r in mine], y=[r.core_share for r in mine], mode="markers",
                name=self.tr("{0}: table").format(d.stroke_type), legendgroup=d.stroke_type,
                showlegend=False, marker={"color": COLOURS[i], "size": 7, "symbol": "circle-open"},
                text=["{0:g} %".format(r.share) for r in mine]), row=2, col=1)
        axis = self.tr("rating magnitude ({0})").format(unit)
        figure.update_xaxes(type="log", title_text=axis, row=1, col=1)
        figure.update_xaxes(type="log", title_text=self.tr("tolerance ({0})").format(unit),
                            row=2, col=1)
        figure.update_yaxes(type="log", title_text=self.tr("cells"), row=1, col=1)
        figure.update_yaxes(type="log", title_text=self.tr("% of valid cells"), row=2, col=1)
        figure.update_layout(height=900, template="plotly_white",
                             legend={"title": {"text": self.tr("stroke type")}})
        return figure


def _number(value):
    if not math.isfinite(value):
        return ""
    return "{0:.6g}".format(value)
