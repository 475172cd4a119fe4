"""terrainsketch:corecells -- the core cells of a sketch as points on the map (figure 4.3).

One point per cell and stroke type at the cell's centre, in the DEM's CRS, tagged by
``stroke_type`` and carrying the cell's ratings, for comparing with contours or a hillshade.
The core-cell parameters are the sketch's own (``common_parameters``), and so is the
selection (``core.corecell_points`` on ``core.sketch``), so counts agree with the sketch's
N_CORE statistics.
"""
from qgis.core import (
    QgsFeature,
    QgsFeatureSink,
    QgsField,
    QgsFields,
    QgsGeometry,
    QgsPoint,
    QgsProcessing,
    QgsProcessingException,
    QgsProcessingOutputNumber,
    QgsProcessingParameterFeatureSink,
    QgsWkbTypes,
)

from ..core import corecell_points, corecells, views
from . import common_parameters as common
from . import styles
from .base import TerrainSketchAlgorithm
from .compat import FIELD_DOUBLE, FIELD_INT, FIELD_STRING

INT_FIELDS = ("profile", "cell", "row", "col")
RATING_FIELDS = ("elevation", "orthogonal", "parallel", "rating")


def core_cell_fields():
    fields = QgsFields()
    fields.append(QgsField("stroke_type", FIELD_STRING, len=12))
    for name in INT_FIELDS:
        fields.append(QgsField(name, FIELD_INT))
    for name in RATING_FIELDS:
        fields.append(QgsField(name, FIELD_DOUBLE))
    return fields


class CoreCells(TerrainSketchAlgorithm):
    ICON = "corecells.svg"
    OUTPUT = "OUTPUT"

    def name(self):
        return "corecells"

    def displayName(self):  # noqa: N802
        return self.tr("Core cells as points")

    def tags(self):
        return self.tr("dem,terrain,sketch,core cells,silhouette,ridge,valley,rating,"
                       "points,contours").split(",")

    def shortHelpString(self):  # noqa: N802
        return (self.tr(
            "<p>Shows on the map which cells a sketch is built from: the <i>core cells</i>, "
            "cells rated beyond a tolerance, one point per cell and stroke type (Dowson 1994, "
            "figure 4.3). Lay them over contours or a hillshade to see what each stroke type "
            "picks out and to tune the tolerances before sketching. The parameters are those "
            "of <i>Sketch terrain</i>, with the same names and defaults, so the same values "
            "select exactly the cells the sketch counts (its N_CORE statistics).</p>"
            "<h3>Parameters</h3>")
            + common.help_dem() + common.help_metric() + common.help_rating()
            + common.help_view() + common.help_tolerances() + common.help_draw()
            + self.tr(
            "<p><b>Depth-dependent detail</b> s (optional, 0 = off, as in the sketch): each "
            "type's tolerance rises with depth, tol(d) = tol &times; (1 + s &times; depth(d)), "
            "depth 0 at the front profile and 1 at the back, so distant profiles keep only "
            "their main features; the tolerances reported are the front's.</p>"
            "<p>The extension rules of the sketch do not change which cells are core cells, so "
            "they are not asked here; nor is the sketch's <i>any direction</i> view, whose "
            "core cells lie on a resampled grid, not on the DEM's cells.</p>"
            "<p><b>Core cells</b>: the output, points at the cell centres in the DEM's CRS, "
            "with <i>stroke_type</i> ('+parallel', '+orthogonal', '-orthogonal', "
            "'-parallel'), <i>profile</i> and <i>cell</i> (the cell's place in the view: "
            "profile from the front, cell from the viewer's left), <i>row</i> and <i>col</i> "
            "(the DEM's own row and column), <i>elevation</i>, the cell's <i>orthogonal</i> "
            "and <i>parallel</i> ratings in this view, and <i>rating</i>, the one its type "
            "uses. A cell can be a core cell of a parallel and of an orthogonal type, so it "
            "can give two points. Convex types are drawn filled black, concave ones as "
            "hollow outlines (squares: parallel, diamonds: orthogonal).</p>"))

    def initAlgorithm(self, config=None):  # noqa: N802
        common.add_dem_parameters(self)
        common.add_core_cell_parameters(self, extensions=False)
        common.add_depth_detail_parameter(self)
        common.add(self, QgsProcessingParameterFeatureSink(
            self.OUTPUT, self.tr("Core cells"), QgsProcessing.SourceType.TypeVectorPoint),
            self.tr("One point per core cell at the cell's centre on the map, tagged by "
                    "stroke_type, with its rating and profile."))
        for i, key in enumerate(corecells.TYPE_KEYS):
            self.addOutput(QgsProcessingOutputNumber(
                "N_CORE_" + key, self.tr("{0}: core cells").format(corecells.TYPES[i])))
            self.addOutput(QgsProcessingOutputNumber(
                "TOLERANCE_" + key, self.tr("{0}: tolerance used").format(corecells.TYPES[i])))

    def processAlgorithm(self, parameters, context, feedback):  # noqa: N802
        dem_parameters = common.read_dem_parameters(self, parameters, context)
        choices = common.read_core_cell_choices(self, parameters, context, extensions=False)
        depth_detail = common.read_depth_detail(self, parameters, context)
        dem_input = common.load_dem(*dem_parameters, feedback)
        common.read_ratings(self, parameters, context, dem_input, feedback, (0.0, 90.0))
        self.check_cancelled(feedback)
        grid, _ = common.grid_of(dem_input, context, feedback)
        found = corecell_points.core_cells(grid, dem_input.row_rating, dem_input.col_rating,
                                           choices.sketch_params(depth_detail=depth_detail))
        n_valid = int(dem_input.valid.sum())
        feedback.pushInfo(self.tr("View from the {0}.").format(views.VIEW_NAMES[choices.view]))
        for cells in found:
            feedback.pushInfo(self.tr(
                "{0}: tolerance {1:g}, {2} core cells ({3:.2f} % of the valid cells).").format(
                    cells.stroke_type, cells.tolerance, cells.profile.size,
                    100.0 * cells.profile.size / n_valid))

        fields = core_cell_fields()
        sink, dest_id = self.parameterAsSink(parameters, self.OUTPUT, context, fields,
                                             QgsWkbTypes.Type.Point, dem_input.layer.crs())
        if sink is None:
            raise QgsProcessingException(self.invalidSinkError(parameters, self.OUTPUT))
        outputs = {self.OUTPUT: dest_id}
        by_type = {cells.stroke_type: cells for cells in found}
        for i, key in enumerate(corecells.TYPE_KEYS):
            cells = by_type.get(corecells.TYPES[i])
            outputs["N_CORE_" + key] = 0 if cells is None else int(cells.profile.size)
            outputs["TOLERANCE_" + key] = None if cells is None else cells.tolerance
        for cells in found:
            columns = [getattr(cells, name).tolist() for name in INT_FIELDS]
            values = [cells.z.tolist(), cells.orthogonal.tolist(), cells.parallel.tolist(),
                      cells.rating.tolist()]
            for j, (x, y) in enumerate(zip(cells.x.tolist(), cells.y.tolist())):
                feature = QgsFeature(fields)
                feature.setAttributes([cells.stroke_type] + [c[j] for c in columns]
                                      + [v[j] for v in values])
                feature.setGeometry(QgsGeometry(QgsPoint(x, y)))
                sink.addFeature(feature, QgsFeatureSink.Flag.FastInsert)
        self._cell_size = min(dem_input.info.x_res, dem_input.info.y_res)
        self._dest_ids = [dest_id]
        feedback.setProgress(100)
        return outputs

    def postProcessAlgorithm(self, context, feedback):  # noqa: N802
        styles.style_outputs(self._dest_ids, context, feedback,
                             styles.core_cell_renderer_for(getattr(self, "_cell_size", 1.0)))
        return {}
