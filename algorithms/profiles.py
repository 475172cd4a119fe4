"""terrainsketch:profiles -- the DEM as profile lines in the sketch's vertical-oblique layout.

The thesis's figures 3.1 and 3.8 (every profile, every other one); what ridgeline ("joy plot")
tools draw, so the baseline a sketch is compared with.  Same layout and hidden-line removal as
the sketch (``core.profiles`` on ``core.layout``), so both drawings lie on top of each other.
"""
from qgis.core import (
    QgsFeature,
    QgsFeatureSink,
    QgsField,
    QgsFields,
    QgsGeometry,
    QgsPointXY,
    QgsProcessing,
    QgsProcessingException,
    QgsProcessingOutputNumber,
    QgsProcessingParameterFeatureSink,
    QgsProcessingParameterNumber,
    QgsWkbTypes,
)

from ..core import profiles, views
from ..core.errors import Cancelled
from . import common_parameters as common
from . import styles
from .base import TerrainSketchAlgorithm
from .compat import FIELD_INT


def profile_fields():
    fields = QgsFields()
    for name in ("profile", "first_cell", "last_cell"):
        fields.append(QgsField(name, FIELD_INT))
    return fields


class Profiles(TerrainSketchAlgorithm):
    ICON = "profiles.svg"
    EVERY_NTH = "EVERY_NTH"
    OUTPUT = "OUTPUT"
    N_PROFILES = "N_PROFILES"
    SEPARATION = "SEPARATION"

    def name(self):
        return "profiles"

    def displayName(self):  # noqa: N802
        return self.tr("Profile lines (ridgeline baseline)")

    def tags(self):
        return self.tr("dem,terrain,profiles,ridgeline,joy plot,oblique,hidden lines,"
                       "baseline,landscape").split(",")

    def shortHelpString(self):  # noqa: N802
        return (self.tr(
            "<p>Draws the DEM as a stack of terrain profiles in the same vertical-oblique view "
            "as <i>Sketch terrain</i>, with hidden lines removed the same way (Dowson 1994, "
            "figures 3.1 and 3.8). This is what ridgeline or \"joy plot\" drawings show: the "
            "baseline to compare a sketch with. With the same view, vertical exaggeration and "
            "profile separation the profiles lie exactly under the sketch's strokes.</p>"
            "<h3>Parameters</h3>")
            + common.help_dem() + common.help_view() + self.tr(
            "<p><b>Draw every n-th profile</b>: 1 draws every row or column; 2 every other one "
            "(the thesis's figure 3.8), and so on, counting from the front profile (0, n, 2n, "
            "...). Only the drawn profiles hide the ones behind them: a profile left out hides "
            "nothing, as on a drawing that never had it. Fewer profiles give a lighter, more "
            "legible drawing; the profile separation stays that of the full stack, so the "
            "drawing keeps lining up with the sketch.</p>")
            + common.help_layout() + self.tr(
            "<p><b>Profile lines</b>: the output, one line per visible part of a profile, with "
            "<i>profile</i> (index from the front) and <i>first_cell</i>, <i>last_cell</i> "
            "(the run of valid cells it belongs to, counted from the viewer's left), in the "
            "DEM's CRS (a UTM zone for a geographic DEM), drawn black and thin.</p>"))

    def initAlgorithm(self, config=None):  # noqa: N802
        common.add_dem_parameters(self, metric=False, rating_input=False)
        common.add_view_parameter(self)
        common.add(self, QgsProcessingParameterNumber(
            self.EVERY_NTH, self.tr("Draw every n-th profile"),
            type=QgsProcessingParameterNumber.Type.Integer, defaultValue=1, minValue=1),
            self.tr("1 draws every row or column, 2 every other one (the thesis's figure 3.8), "
                    "counting from the front; a profile left out hides nothing."))
        common.add_layout_parameters(self)
        common.add(self, QgsProcessingParameterFeatureSink(
            self.OUTPUT, self.tr("Profile lines"), QgsProcessing.SourceType.TypeVectorLine),
            self.tr("One line per visible part of a profile, in the sketch's layout "
                    "coordinates, with the fields profile, first_cell and last_cell."))
        self.addOutput(QgsProcessingOutputNumber(self.N_PROFILES, self.tr("Profiles drawn")))
        self.addOutput(QgsProcessingOutputNumber(
            self.SEPARATION, self.tr("Profile separation used (map units)")))

    def processAlgorithm(self, parameters, context, feedback):  # noqa: N802
        dem_parameters = common.read_dem_parameters(self, parameters, context, metric=0)
        view = self.parameterAsEnum(parameters, common.VIEW, context)
        step = self.parameterAsInt(parameters, self.EVERY_NTH, context)
        if step < 1:
            raise QgsProcessingException(
                self.tr("EVERY_NTH must be 1 or more (1 draws every profile), not {0}.")
                .format(step))
        vertical_exaggeration, separation = common.read_non_negative(
            self, parameters, context, common.VERTICAL_EXAGGERATION, common.PROFILE_SEPARATION)
        dem_input = common.load_dem(*dem_parameters, feedback)
        grid, layout_crs = common.grid_of(dem_input, context, feedback)

        def progress(fraction):
            feedback.setProgress(90.0 * fraction)
            return not feedback.isCanceled()

        try:
            lines, drawing = profiles.profile_lines(grid, view, step, vertical_exaggeration,
                                                    separation, progress)
        except Cancelled:
            raise QgsProcessingException(self.tr("Cancelled: nothing was written.")) from None
        self.check_cancelled(feedback)
        n_drawn = len(profiles.drawn_profiles(drawing.y.shape[0], step))
        feedback.pushInfo(self.tr(
            "View from the {0}: {1} of {2} profiles drawn (every {3}), profile separation "
            "{4:g} map units, vertical exaggeration {5:g}.").format(
                views.VIEW_NAMES[view], n_drawn, drawing.y.shape[0], step,
                drawing.separation, vertical_exaggeration))

        fields = profile_fields()
        sink, dest_id = self.parameterAsSink(parameters, self.OUTPUT, context, fields,
                                             QgsWkbTypes.Type.LineString, layout_crs)
        if sink is None:
            raise QgsProcessingException(self.invalidSinkError(parameters, self.OUTPUT))
        for line in lines:
            for part in line.parts:
                feature = QgsFeature(fields)
                feature.setAttributes([line.profile, line.first_cell, line.last_cell])
                feature.setGeometry(QgsGeometry.fromPolylineXY(
                    [QgsPointXY(x, y) for x, y in part.tolist()]))
                sink.addFeature(feature, QgsFeatureSink.Flag.FastInsert)
        self._dest_ids = [dest_id]
        feedback.setProgress(100)
        return {self.OUTPUT: dest_id, self.N_PROFILES: n_drawn,
                self.SEPARATION: drawing.separation}

    def postProcessAlgorithm(self, context, feedback):  # noqa: N802
        styles.style_outputs(self._dest_ids, context, feedback, styles.profile_renderer_for)
        return {}
