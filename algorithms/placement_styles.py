"""Styles of placed layers (placelayer) that read on a sketch's black and grey strokes: points
as small filled markers with their labels above them (none for hidden points), lines in a
plain blue, their hidden parts (when kept) dashed and lighter.  Both read the field
``visible``; the style is saved into the output so headless runs carry it."""
import os

from qgis.core import (
    Qgis,
    QgsLineSymbol,
    QgsMarkerSymbol,
    QgsPalLayerSettings,
    QgsProcessingLayerPostProcessorInterface,
    QgsProcessingUtils,
    QgsProperty,
    QgsRuleBasedRenderer,
    QgsSingleSymbolRenderer,
    QgsTextBufferSettings,
    QgsTextFormat,
    QgsUnitTypes,
    QgsVectorLayer,
    QgsVectorLayerSimpleLabeling,
)
from qgis.PyQt.QtGui import QColor, QFont

VISIBLE_FIELD = "visible"
LINE_COLOUR = "31,100,170,255"
HIDDEN_LINE_COLOUR = "31,100,170,150"
LINE_WIDTH_MM = "0.35"
LABEL_SIZE_PT = 8.0

POINTS, LINES = "points", "lines"


def _enum(owner, *names):
    """The first attribute found: QGIS renames enums between 3.22 and 4.x."""
    for name in names:
        scope, _, attribute = name.rpartition(".")
        target = owner
        for part in filter(None, scope.split(".")):
            target = getattr(target, part, None)
            if target is None:
                break
        if target is not None and hasattr(target, attribute):
            return getattr(target, attribute)
    raise AttributeError(names)


def _rules(visible_symbol, hidden_symbol):
    root = QgsRuleBasedRenderer.Rule(None)
    for symbol, expression, label in ((visible_symbol, '"{0}"', "visible"),
                                      (hidden_symbol, 'NOT "{0}"', "hidden")):
        rule = QgsRuleBasedRenderer.Rule(symbol, 0, 0, expression.format(VISIBLE_FIELD), label)
        root.appendChild(rule)
    return QgsRuleBasedRenderer(root)


def point_renderer():
    visible = QgsMarkerSymbol.createSimple({
        "name": "circle", "color": "0,0,0,255", "outline_color": "255,255,255,255",
        "outline_width": "0.2", "outline_width_unit": "MM", "size": "1.6", "size_unit": "MM"})
    hidden = QgsMarkerSymbol.createSimple({
        "name": "circle", "color": "0,0,0,0", "outline_color": "120,120,120,255",
        "outline_width": "0.2", "outline_width_unit": "MM", "size": "1.4", "size_unit": "MM"})
    return _rules(visible, hidden)


def line_renderer():
    visible = QgsLineSymbol.createSimple({
        "line_color": LINE_COLOUR, "line_width": LINE_WIDTH_MM, "line_width_unit": "MM",
        "line_style": "solid", "capstyle": "round", "joinstyle": "round"})
    hidden = QgsLineSymbol.createSimple({
        "line_color": HIDDEN_LINE_COLOUR, "line_width": "0.25", "line_width_unit": "MM",
        "line_style": "dash", "capstyle": "flat", "joinstyle": "round"})
    return _rules(visible, hidden)


def point_labels(field, visible_only=True, expression=False):
    """Labels of ``field`` above each visible point (none for hidden ones), all shown."""
    settings = QgsPalLayerSettings()
    settings.fieldName = field
    settings.isExpression = expression
    # Qgis.* enums from 3.26/3.30 (QGIS 4 has only those), the class's own before.
    settings.placement = _enum(Qgis, "LabelPlacement.OverPoint") if hasattr(
        Qgis, "LabelPlacement") else QgsPalLayerSettings.OverPoint
    settings.quadOffset = _enum(Qgis, "LabelQuadrantPosition.Above") if hasattr(
        Qgis, "LabelQuadrantPosition") else QgsPalLayerSettings.QuadrantAbove
    settings.yOffset = -0.6  # millimetres, upwards: clear of the marker
    settings.offsetUnits = _enum(Qgis, "RenderUnit.Millimeters") if hasattr(
        Qgis, "RenderUnit") else QgsUnitTypes.RenderMillimeters
    if hasattr(settings, "placementSettings") and hasattr(settings.placementSettings(),
                                                          "setOverlapHandling"):
        placement = settings.placementSettings()
        placement.setOverlapHandling(Qgis.LabelOverlapHandling.AllowOverlapIfRequired)
        settings.setPlacementSettings(placement)
    else:
        settings.displayAll = True  # QGIS < 3.26: never drop a summit's name
    text = QgsTextFormat()
    font = QFont()
    font.setPointSizeF(LABEL_SIZE_PT)
    text.setFont(font)
    text.setSize(LABEL_SIZE_PT)
    text.setColor(QColor(0, 0, 0))
    buffer = QgsTextBufferSettings()
    buffer.setEnabled(True)
    buffer.setSize(0.6)
    buffer.setColor(QColor(255, 255, 255))
    text.setBuffer(buffer)
    settings.setFormat(text)
    if visible_only:
        show = _enum(QgsPalLayerSettings, "Property.Show", "Show")
        properties = settings.dataDefinedProperties()
        properties.setProperty(show, QgsProperty.fromExpression('"{0}"'.format(VISIBLE_FIELD)))
        settings.setDataDefinedProperties(properties)
    return QgsVectorLayerSimpleLabeling(settings)


def apply(layer, kind, label_field=None):
    layer.setRenderer(point_renderer() if kind == POINTS else line_renderer())
    if kind == POINTS and label_field:
        layer.setLabeling(point_labels(label_field))
        layer.setLabelsEnabled(True)
    else:
        layer.setLabelsEnabled(False)
    layer.triggerRepaint()


def save(layer, kind, label_field=None, feedback=None):
    """Apply the style and store it in the output (GeoPackage style table, or NAME.qml)."""
    apply(layer, kind, label_field)
    _save(layer, "Terrain Sketch: placed layer", feedback)


def _save(layer, description, feedback):
    path = layer.source().split("|")[0]
    if layer.providerType() == "memory" or not os.path.isfile(path):
        return
    if path.lower().endswith(".gpkg"):
        error = layer.saveStyleToDatabase(layer.name(), description, True, "")
        if error and feedback is not None:
            feedback.pushWarning("Could not save the style into {0}: {1}".format(path, error))
        return
    message, ok = layer.saveNamedStyle(os.path.splitext(path)[0] + ".qml")
    if not ok and feedback is not None:
        feedback.pushWarning("Could not write the style file for {0}: {1}".format(path, message))


class PlacedStylePostProcessor(QgsProcessingLayerPostProcessorInterface):
    """Applies the placed layer's style to the output loaded into the project (GUI runs)."""

    instances = []  # QGIS does not own Python post-processors: keep them alive

    def __init__(self, kind, label_field):
        super().__init__()
        self.kind, self.label_field = kind, label_field

    def postProcessLayer(self, layer, context, feedback):  # noqa: N802 (QGIS's name)
        if isinstance(layer, QgsVectorLayer) and layer.isValid():
            apply(layer, self.kind, self.label_field)


def style_output(dest_id, kind, label_field, context, feedback):
    if not dest_id:
        return
    layer = QgsProcessingUtils.mapLayerFromString(dest_id, context)
    if isinstance(layer, QgsVectorLayer) and layer.isValid():
        save(layer, kind, label_field, feedback)
    if context.willLoadLayerOnCompletion(dest_id):
        processor = PlacedStylePostProcessor(kind, label_field)
        PlacedStylePostProcessor.instances.append(processor)
        context.layerToLoadOnCompletionDetails(dest_id).setPostProcessor(processor)


def summit_style(layer):
    """Summits on the map: small black triangles labelled with their elevation."""
    symbol = QgsMarkerSymbol.createSimple({
        "name": "triangle", "color": "0,0,0,255", "outline_color": "255,255,255,255",
        "outline_width": "0.2", "outline_width_unit": "MM", "size": "2.2", "size_unit": "MM"})
    layer.setRenderer(QgsSingleSymbolRenderer(symbol))
    layer.setLabeling(point_labels('format_number("elevation", 0)', visible_only=False,
                                   expression=True))
    layer.setLabelsEnabled(True)
    layer.triggerRepaint()


def style_summits(dest_id, context, feedback):
    if not dest_id:
        return
    layer = QgsProcessingUtils.mapLayerFromString(dest_id, context)
    if isinstance(layer, QgsVectorLayer) and layer.isValid():
        summit_style(layer)
        _save(layer, "Terrain Sketch: summits", feedback)
    if context.willLoadLayerOnCompletion(dest_id):
        processor = SummitStylePostProcessor()
        SummitStylePostProcessor.instances.append(processor)
        context.layerToLoadOnCompletionDetails(dest_id).setPostProcessor(processor)


class SummitStylePostProcessor(QgsProcessingLayerPostProcessorInterface):
    instances = []

    def postProcessLayer(self, layer, context, feedback):  # noqa: N802 (QGIS's name)
        if isinstance(layer, QgsVectorLayer) and layer.isValid():
            summit_style(layer)
