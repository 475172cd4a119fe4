"""The thesis's symbolism (SPEC section 6) as QGIS styles that travel with the outputs.

Convex strokes black and solid, concave -orthogonal strokes grey and dotted, all one thin
width; -parallel black and solid (or short vertical ticks, appendix C.3); the horizon black.
A style that must survive headless runs goes into the output itself: into the GeoPackage as
its default style, or a sidecar .qml for other formats.  In the GUI a layer post-processor
also applies it to the loaded layer.
"""
import os

from qgis.core import (
    QgsCategorizedSymbolRenderer,
    QgsLineSymbol,
    QgsMarkerSymbol,
    QgsProcessingLayerPostProcessorInterface,
    QgsProcessingUtils,
    QgsRendererCategory,
    QgsSingleSymbolRenderer,
    QgsVectorLayer,
)

STROKE_WIDTH_MM = "0.2"
# (stroke_type, label, colour, pen style)
SYMBOLS = (
    ("+parallel", "+parallel (silhouettes)", "0,0,0,255", "solid"),
    ("+orthogonal", "+orthogonal (ridges, spurs)", "0,0,0,255", "solid"),
    ("-orthogonal", "-orthogonal (valleys)", "128,128,128,255", "dot"),
    ("-parallel", "-parallel", "0,0,0,255", "solid"),
    ("horizon", "horizon", "0,0,0,255", "solid"),
)


def stroke_symbol(colour, pen_style):
    return QgsLineSymbol.createSimple({
        "line_color": colour, "line_width": STROKE_WIDTH_MM, "line_width_unit": "MM",
        "line_style": pen_style, "capstyle": "round", "joinstyle": "round"})


STROKE_TYPE_FIELD = "stroke_type"


def sketch_renderer(attribute=STROKE_TYPE_FIELD):
    categories = [QgsRendererCategory(value, stroke_symbol(colour, pen), label)
                  for value, label, colour, pen in SYMBOLS]
    return QgsCategorizedSymbolRenderer(attribute, categories)


def stroke_type_field(layer):
    """The stroke type's field as the format stored it: a shapefile cuts field names to 10
    characters ('stroke_typ'), and a renderer on the full name would draw nothing."""
    names = layer.fields().names()
    if STROKE_TYPE_FIELD in names:
        return STROKE_TYPE_FIELD
    for name in names:
        if len(name) >= 8 and STROKE_TYPE_FIELD.startswith(name.lower()):
            return name
    return STROKE_TYPE_FIELD


def sketch_renderer_for(layer):
    return sketch_renderer(stroke_type_field(layer))


def apply_style(layer, renderer_for=sketch_renderer_for):
    """renderer_for(layer) makes the renderer: the sketch's unless another is given."""
    layer.setRenderer(renderer_for(layer))
    layer.triggerRepaint()


def save_style_with_output(layer, feedback=None, renderer_for=sketch_renderer_for):
    """Store the style in the output so that QGIS applies it whenever the layer is opened."""
    apply_style(layer, renderer_for)
    source = layer.source()
    path = source.split("|")[0]
    if layer.providerType() == "memory" or not os.path.isfile(path):
        return
    if path.lower().endswith(".gpkg"):
        error = layer.saveStyleToDatabase(layer.name(), "Terrain Sketch: thesis symbolism",
                                          True, "")
        if error and feedback is not None:
            feedback.pushWarning("Could not save the style into {0}: {1}".format(path, error))
        return
    qml = os.path.splitext(path)[0] + ".qml"
    message, ok = layer.saveNamedStyle(qml)
    if not ok and feedback is not None:
        feedback.pushWarning("Could not write the style file {0}: {1}".format(qml, message))


class StylePostProcessor(QgsProcessingLayerPostProcessorInterface):
    """Applies the sketch style to an output layer loaded into the project (GUI runs)."""

    instances = []  # QGIS does not own Python post-processors: keep them alive

    def __init__(self, renderer_for=sketch_renderer_for):
        super().__init__()
        self.renderer_for = renderer_for

    def postProcessLayer(self, layer, context, feedback):  # noqa: N802 (QGIS's name)
        if isinstance(layer, QgsVectorLayer) and layer.isValid():
            apply_style(layer, self.renderer_for)

    @classmethod
    def create(cls, renderer_for=sketch_renderer_for):
        processor = cls(renderer_for)
        cls.instances.append(processor)
        return processor


def style_outputs(dest_ids, context, feedback, renderer_for=sketch_renderer_for):
    """Style each written output (by its destination id), in the file and in the GUI."""
    for dest_id in dest_ids:
        if not dest_id:
            continue
        layer = QgsProcessingUtils.mapLayerFromString(dest_id, context)
        if isinstance(layer, QgsVectorLayer) and layer.isValid():
            save_style_with_output(layer, feedback, renderer_for)
        if context.willLoadLayerOnCompletion(dest_id):
            context.layerToLoadOnCompletionDetails(dest_id).setPostProcessor(
                StylePostProcessor.create(renderer_for))


# ---------------------------------------------------------------------------- the toolkit's layers

# Thesis figure 4.3: convex core cells shaded black, concave ones as hollow outlines; here the
# parallel types as squares and the orthogonal types as diamonds, so all four tell apart.
CORE_CELL_SYMBOLS = (
    ("+parallel", "+parallel (silhouettes)", "square", "0,0,0,255"),
    ("+orthogonal", "+orthogonal (ridges, spurs)", "diamond", "0,0,0,255"),
    ("-orthogonal", "-orthogonal (valleys)", "diamond", "0,0,0,0"),
    ("-parallel", "-parallel", "square", "0,0,0,0"),
)


def profile_renderer_for(layer):
    """Profile lines: black, solid, the strokes' thin width."""
    return QgsSingleSymbolRenderer(stroke_symbol("0,0,0,255", "solid"))


def core_cell_renderer(cell_size):
    """Categorised on stroke_type; markers of ``cell_size`` map units, one cell wide."""
    categories = []
    for value, label, shape, fill in CORE_CELL_SYMBOLS:
        symbol = QgsMarkerSymbol.createSimple({
            "name": shape, "color": fill, "outline_color": "0,0,0,255",
            "outline_width": "0.15", "outline_width_unit": "MM",
            "size": repr(0.8 * cell_size), "size_unit": "MapUnit"})
        categories.append(QgsRendererCategory(value, symbol, label))
    return QgsCategorizedSymbolRenderer(STROKE_TYPE_FIELD, categories)


def core_cell_renderer_for(cell_size):
    def renderer_for(layer):
        renderer = core_cell_renderer(cell_size)
        renderer.setClassAttribute(stroke_type_field(layer))
        return renderer
    return renderer_for
