"""Style variants of the sketch outputs (issue 6): depth cueing and tick symbolism.

Depth cueing is data: each stroke carries ``depth`` (0 at the front profile, 1 at the back) and
the symbols' colour and/or width are data-defined properties reading that field through a
colour-ramp and a size transformer, so a user changes the ramp in QGIS (Symbol layer > Stroke
colour or Stroke width > Edit > Assistant) without running the sketch again.  Far strokes fade
towards white (the thesis's section 2.4.2.8: depth cueing mixes in the background colour) and
thin down.

Tick symbolism (thesis appendix C.3): ``-parallel`` strokes drawn as rows of short vertical
ticks, a marker line of vertical line markers at a fixed interval that do not turn with the
line, so they stay upright in the layout.
"""
from qgis.core import (
    QgsCategorizedSymbolRenderer,
    QgsColorRampTransformer,
    QgsField,
    QgsGradientColorRamp,
    QgsLineSymbol,
    QgsMarkerLineSymbolLayer,
    QgsMarkerSymbol,
    QgsProperty,
    QgsRendererCategory,
    QgsSizeScaleTransformer,
    QgsSymbolLayer,
)
from qgis.PyQt.QtGui import QColor

from . import styles

DEPTH_OFF, DEPTH_LIGHTER_THINNER, DEPTH_LIGHTER, DEPTH_THINNER = 0, 1, 2, 3
NEG_PARALLEL_SOLID, NEG_PARALLEL_TICKS = 0, 1

DEPTH_FIELD = "depth"
FAR_TO_WHITE = 0.75  # at depth 1 a stroke's colour is this far towards white
NEAR_WIDTH_MM, FAR_WIDTH_MM = 0.3, 0.1
TICK_INTERVAL_MM = "0.8"
TICK_LENGTH_MM = "1.2"


def add_depth_field(fields):
    """Append the field ``depth`` (a double, typed like max_rating whatever the QGIS version's
    type system) to the stroke fields; only with depth cueing, so that other sketches keep the
    fields of SPEC section 8 exactly."""
    depth = QgsField(fields.field("max_rating"))
    depth.setName(DEPTH_FIELD)
    fields.append(depth)


def _property_key(name):
    """A data-defined property key on QGIS 3.22 (PropertyStrokeColor) and 4.x
    (Property.StrokeColor)."""
    scoped = getattr(QgsSymbolLayer, "Property", None)
    for owner, attribute in ((scoped, name), (scoped, "Property" + name),
                             (QgsSymbolLayer, "Property" + name)):
        if owner is not None and hasattr(owner, attribute):
            return getattr(owner, attribute)
    raise AttributeError(name)


def _colour(text):
    r, g, b, a = (int(v) for v in text.split(","))
    return QColor(r, g, b, a)


def far_colour(colour):
    """The colour a stroke fades to at depth 1."""
    c = _colour(colour)
    mix = lambda v: int(round(v + FAR_TO_WHITE * (255 - v)))  # noqa: E731
    return QColor(mix(c.red()), mix(c.green()), mix(c.blue()), c.alpha())


def depth_colour_property(colour):
    prop = QgsProperty.fromField(DEPTH_FIELD)
    prop.setTransformer(QgsColorRampTransformer(
        0.0, 1.0, QgsGradientColorRamp(_colour(colour), far_colour(colour)), _colour(colour)))
    return prop


def depth_width_property(near=NEAR_WIDTH_MM, far=FAR_WIDTH_MM):
    prop = QgsProperty.fromField(DEPTH_FIELD)
    prop.setTransformer(QgsSizeScaleTransformer(
        QgsSizeScaleTransformer.ScaleType.Linear, 0.0, 1.0, near, far, near, 1.0))
    return prop


def tick_symbol(colour):
    """Rows of short vertical ticks (appendix C.3)."""
    marker = QgsMarkerSymbol.createSimple({
        "name": "line", "size": TICK_LENGTH_MM, "size_unit": "MM", "angle": "0",
        "color": colour, "outline_color": colour, "outline_width": styles.STROKE_WIDTH_MM,
        "outline_width_unit": "MM"})
    layer = QgsMarkerLineSymbolLayer.create({
        "placement": "interval", "interval": TICK_INTERVAL_MM, "interval_unit": "MM",
        "offset_along_line": str(float(TICK_INTERVAL_MM) / 2), "offset_along_line_unit": "MM",
        "rotate": "0"})
    layer.setSubSymbol(marker)
    symbol = QgsLineSymbol()
    symbol.changeSymbolLayer(0, layer)
    return symbol


def _cue(symbol, colour, cueing):
    """Make a symbol's strokes (lines or tick markers) lighter and/or thinner with depth."""
    lighter = cueing in (DEPTH_LIGHTER_THINNER, DEPTH_LIGHTER)
    thinner = cueing in (DEPTH_LIGHTER_THINNER, DEPTH_THINNER)
    for layer in symbol.symbolLayers():
        targets = [layer]
        if isinstance(layer, QgsMarkerLineSymbolLayer):
            targets = list(layer.subSymbol().symbolLayers())
            if thinner:  # distant ticks are shorter too
                length = float(TICK_LENGTH_MM)
                for marker in targets:
                    marker.setDataDefinedProperty(_property_key("Size"),
                                                  depth_width_property(length, length / 2))
        for target in targets:
            if lighter:
                target.setDataDefinedProperty(_property_key("StrokeColor"),
                                              depth_colour_property(colour))
            if thinner:
                target.setDataDefinedProperty(_property_key("StrokeWidth"),
                                              depth_width_property())


def sketch_renderer(depth_cueing=DEPTH_OFF, neg_parallel=NEG_PARALLEL_SOLID,
                    attribute=styles.STROKE_TYPE_FIELD):
    """The thesis's symbolism (styles.SYMBOLS), with the chosen variants, categorised on
    ``attribute`` (the stroke type's field as the format stored it)."""
    if depth_cueing == DEPTH_OFF and neg_parallel == NEG_PARALLEL_SOLID:
        return styles.sketch_renderer(attribute)
    categories = []
    for value, label, colour, pen in styles.SYMBOLS:
        if value == "-parallel" and neg_parallel == NEG_PARALLEL_TICKS:
            symbol = tick_symbol(colour)
            label += " (ticks)"
        else:
            symbol = styles.stroke_symbol(colour, pen)
        if depth_cueing != DEPTH_OFF:
            _cue(symbol, colour, depth_cueing)
        categories.append(QgsRendererCategory(value, symbol, label))
    return QgsCategorizedSymbolRenderer(attribute, categories)


def renderer_for(depth_cueing=DEPTH_OFF, neg_parallel=NEG_PARALLEL_SOLID):
    """What styles.style_outputs takes: a function of the layer making its renderer."""
    if depth_cueing == DEPTH_OFF and neg_parallel == NEG_PARALLEL_SOLID:
        return styles.sketch_renderer_for
    return lambda layer: sketch_renderer(depth_cueing, neg_parallel,
                                         styles.stroke_type_field(layer))


# ---------------------------------------------------------------------------- the panorama

SKYLINE_WIDTH_MM = 0.45  # the skyline a little heavier than the strokes
SKYLINE_FAR_WIDTH_MM = 0.3


def skyline_symbol(depth_cueing=DEPTH_OFF):
    """Black and solid, heavier than the strokes; depth cueing makes it thinner far away but
    never lighter: it is the drawing's outline, mostly at the back."""
    symbol = QgsLineSymbol.createSimple({
        "line_color": "0,0,0,255", "line_width": str(SKYLINE_WIDTH_MM), "line_width_unit": "MM",
        "line_style": "solid", "capstyle": "round", "joinstyle": "round"})
    thinner = depth_cueing in (DEPTH_LIGHTER_THINNER, DEPTH_THINNER)
    for layer in symbol.symbolLayers():
        if thinner:
            layer.setDataDefinedProperty(_property_key("StrokeWidth"), depth_width_property(
                SKYLINE_WIDTH_MM, SKYLINE_FAR_WIDTH_MM))
    return symbol


def panorama_renderer(depth_cueing=DEPTH_OFF, attribute=styles.STROKE_TYPE_FIELD):
    """The thesis's symbols for the four types (with depth cueing as chosen) and the skyline,
    heavier, categorised on ``attribute``."""
    categories = []
    for value, label, colour, pen in styles.SYMBOLS:
        if value == "horizon":
            continue
        symbol = styles.stroke_symbol(colour, pen)
        if depth_cueing != DEPTH_OFF:
            _cue(symbol, colour, depth_cueing)
        categories.append(QgsRendererCategory(value, symbol, label))
    categories.append(QgsRendererCategory("skyline", skyline_symbol(depth_cueing), "skyline"))
    return QgsCategorizedSymbolRenderer(attribute, categories)


def panorama_renderer_for(depth_cueing=DEPTH_OFF):
    return lambda layer: panorama_renderer(depth_cueing, styles.stroke_type_field(layer))
