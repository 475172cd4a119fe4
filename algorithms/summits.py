"""terrainsketch:summits -- the DEM's summits with their prominence, as points to label.

For a user without a peaks layer: every summit of the DEM (core.summits: 8-connected, flats as
one summit, exact prominence within the DEM), those at least MIN_PROMINENCE metres prominent,
as points at their cells' centres in the DEM's CRS, so they go straight into placelayer.
"""
import math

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

from ..core import summits
from . import common_parameters as common
from . import placement_styles
from .base import TerrainSketchAlgorithm
from .compat import FIELD_DOUBLE, FIELD_INT


def summit_fields():
    fields = QgsFields()
    fields.append(QgsField("elevation", FIELD_DOUBLE))
    fields.append(QgsField("prominence", FIELD_DOUBLE))
    fields.append(QgsField("rank", FIELD_INT))
    return fields


class Summits(TerrainSketchAlgorithm):
    MIN_PROMINENCE = "MIN_PROMINENCE"
    OUTPUT = "OUTPUT"
    N_SUMMITS = "N_SUMMITS"

    def __init__(self):
        super().__init__()
        self._style = None

    def name(self):
        return "summits"

    def displayName(self):  # noqa: N802
        return self.tr("Summits and their prominence")

    def tags(self):
        return self.tr("dem,summits,peaks,prominence,labels,mountains,points").split(",")

    def shortHelpString(self):  # noqa: N802
        return (self.tr(
            "<p>Finds the DEM's summits and their topographic prominence, to label a sketch "
            "when you have no peaks layer: give the output to <i>Place layer into sketch</i> "
            "with <i>rank</i> or <i>elevation</i> as the label field.</p>"
            "<p>A summit is a cell, or a flat region of cells of one elevation, higher than "
            "all its neighbours (8 of them); a flat summit is represented by its first cell "
            "in rows from the north. Its prominence is its elevation minus the highest col "
            "on any path to higher ground within the DEM (the lowest point of the path, the "
            "highest such over all paths); the highest summit's prominence is its height "
            "above the DEM's lowest valid cell. Nodata cells are not crossed: a region cut "
            "off by nodata has its own highest summit, measured from its own lowest cell. "
            "Summits near the DEM's edge may have higher ground beyond it that is not "
            "seen.</p>"
            "<h3>Parameters</h3>")
            + common.help_dem() + self.tr(
            "<p><b>Minimum prominence</b> in metres (elevations times the z factor): fewer, "
            "more important summits with a larger value.</p>"
            "<p><b>Summits</b>: points at the cells' centres in the DEM's CRS, with "
            "<i>elevation</i> and <i>prominence</i> in metres and <i>rank</i> (1 = most "
            "prominent; ties: the higher first).</p>"))

    def initAlgorithm(self, config=None):  # noqa: N802
        common.add_dem_parameters(self, metric=False, rating_input=False)
        common.add(self, QgsProcessingParameterNumber(
            self.MIN_PROMINENCE, self.tr("Minimum prominence (metres)"),
            type=QgsProcessingParameterNumber.Type.Double, defaultValue=50.0, minValue=0.0),
            self.tr("Summits less prominent than this (their height above the highest col "
                    "towards higher ground) are left out; 0 keeps every summit."), decimals=1)
        common.add(self, QgsProcessingParameterFeatureSink(
            self.OUTPUT, self.tr("Summits"), QgsProcessing.SourceType.TypeVectorPoint),
            self.tr("Points at the summits' cells in the DEM's CRS, with elevation, prominence "
                    "and rank (1 = most prominent)."))
        self.addOutput(QgsProcessingOutputNumber(self.N_SUMMITS, self.tr("Summits found")))

    def processAlgorithm(self, parameters, context, feedback):  # noqa: N802
        layer, band, _, z_factor = common.read_dem_parameters(self, parameters, context,
                                                               metric=0)
        minimum = self.parameterAsDouble(parameters, self.MIN_PROMINENCE, context)
        if not (math.isfinite(minimum) and minimum >= 0):
            raise QgsProcessingException(self.tr(
                "MIN_PROMINENCE must be 0 metres or more, not {0}.").format(minimum))
        dem_input = common.load_dem(layer, band, 0, z_factor, feedback)
        feedback.setProgress(20)
        self.check_cancelled(feedback)
        found = summits.summits(dem_input.dem, dem_input.valid, minimum, z_factor)
        feedback.setProgress(70)
        self.check_cancelled(feedback)
        g = dem_input.info.geotransform
        fields = summit_fields()
        sink, dest_id = self.parameterAsSink(parameters, self.OUTPUT, context, fields,
                                             QgsWkbTypes.Type.Point, layer.crs())
        if sink is None:
            raise QgsProcessingException(self.invalidSinkError(parameters, self.OUTPUT))
        for r, c, elevation, prominence, rank in zip(
                found.row.tolist(), found.col.tolist(), found.elevation.tolist(),
                found.prominence.tolist(), found.rank.tolist()):
            x = g[0] + (c + 0.5) * g[1] + (r + 0.5) * g[2]
            y = g[3] + (c + 0.5) * g[4] + (r + 0.5) * g[5]
            feature = QgsFeature(fields)
            feature.setAttributes([elevation, prominence, rank])
            feature.setGeometry(QgsGeometry.fromPointXY(QgsPointXY(x, y)))
            sink.addFeature(feature, QgsFeatureSink.Flag.FastInsert)
        feedback.pushInfo(self.tr(
            "Summits at least {1:g} m prominent: {0}{2}.").format(
                found.rank.size, minimum,
                self.tr("; the most prominent {0:g} m high, {1:g} m prominent").format(
                    found.elevation[0], found.prominence[0]) if found.rank.size else ""))
        if found.rank.size == 0:
            feedback.pushWarning(self.tr(
                "No summit is {0:g} m prominent: lower MIN_PROMINENCE.").format(minimum))
        self._style = dest_id
        feedback.setProgress(100)
        return {self.OUTPUT: dest_id, self.N_SUMMITS: int(found.rank.size)}

    def postProcessAlgorithm(self, context, feedback):  # noqa: N802
        if self._style is not None:
            placement_styles.style_summits(self._style, context, feedback)
        return {}
