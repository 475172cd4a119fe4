"""terrainsketch:exportlayout -- a sketch layout, print-ready, through a QGIS print layout.

Renders the sketch layout layer (and any other layers the user adds, drawn beneath it) on a
white page of the chosen size to PNG, SVG and PDF.  The layers keep their own styles; a
layer with a stroke_type field that comes without a style gets the thesis's symbolism.  SVG
and PDF are written as vectors, so the strokes stay paths that can be edited and scaled.
"""
import os
import uuid

from osgeo import gdal
from qgis.core import (
    Qgis,
    QgsFillSymbol,
    QgsLayoutExporter,
    QgsLayoutItemMap,
    QgsLayoutPoint,
    QgsLayoutSize,
    QgsPrintLayout,
    QgsProcessing,
    QgsProcessingAlgorithm,
    QgsProcessingException,
    QgsProcessingParameterExtent,
    QgsProcessingParameterFileDestination,
    QgsProcessingParameterMultipleLayers,
    QgsProcessingParameterNumber,
    QgsProcessingParameterVectorLayer,
    QgsProject,
    QgsRectangle,
    QgsUnitTypes,
    QgsVectorLayer,
)
from qgis.PyQt.QtGui import QColor

from . import common_parameters as common
from . import styles
from .base import TerrainSketchAlgorithm, _is_null

if hasattr(QgsUnitTypes, "LayoutMillimeters"):
    MILLIMETRES = QgsUnitTypes.LayoutMillimeters
else:  # QGIS 4: Qgis.LayoutUnit
    MILLIMETRES = Qgis.LayoutUnit.Millimeters
if hasattr(Qgis, "ProcessingAlgorithmFlag"):  # QGIS >= 3.36 (and 4, where the old is gone)
    NO_THREADING = Qgis.ProcessingAlgorithmFlag.NoThreading
else:
    NO_THREADING = QgsProcessingAlgorithm.Flag.FlagNoThreading


def fitted_extent(extent, width, height):
    """``extent`` padded a hair (strokes on its edge are not cut in half) and enlarged about
    its centre to the width : height shape of the map on the page."""
    pad = 0.005 * max(extent.width(), extent.height())
    w, h = extent.width() + 2 * pad, extent.height() + 2 * pad
    if w / h < width / height:
        w = h * width / height
    else:
        h = w * height / width
    centre = extent.center()
    return QgsRectangle(centre.x() - w / 2, centre.y() - h / 2, centre.x() + w / 2,
                        centre.y() + h / 2)


def check_page(alg, width, height, margin, dpi):
    """Refuse a page (mm) and resolution the drawing cannot be exported on (exportlayout and
    animate's frames)."""
    if not (width >= 10 and height >= 10):
        raise QgsProcessingException(alg.tr(
            "WIDTH and HEIGHT must be at least 10 mm, not {0:g} x {1:g}.").format(width, height))
    if not (0 <= margin and 2 * margin < min(width, height) - 5):
        raise QgsProcessingException(alg.tr(
            "MARGIN ({0:g} mm) leaves no room for the drawing on a {1:g} x {2:g} mm page; "
            "make it smaller.").format(margin, width, height))
    if not 30 <= dpi <= 2400:
        raise QgsProcessingException(
            alg.tr("DPI must be between 30 and 2400, not {0}.").format(dpi))


class ExportLayout(TerrainSketchAlgorithm):
    ICON = "exportlayout.svg"
    LAYOUT = "LAYOUT"
    LAYERS = "LAYERS"
    LAYERS_ABOVE = "LAYERS_ABOVE"
    WIDTH = "WIDTH"
    HEIGHT = "HEIGHT"
    MARGIN = "MARGIN"
    DPI = "DPI"
    OUTPUT_PNG = "OUTPUT_PNG"
    OUTPUT_SVG = "OUTPUT_SVG"
    OUTPUT_PDF = "OUTPUT_PDF"
    EXTENT = "EXTENT"

    def name(self):
        return "exportlayout"

    def displayName(self):  # noqa: N802
        return self.tr("Export sketch for print (PNG, SVG, PDF)")

    def tags(self):
        return self.tr("sketch,print,layout,export,png,svg,pdf,vector,illustration").split(",")

    def flags(self):
        # Print layouts render on the main thread, as QGIS's own layout exports do.
        return super().flags() | NO_THREADING

    def shortHelpString(self):  # noqa: N802
        return self.tr(
            "<p>Makes a print-ready picture of a terrain sketch: the <i>Sketch layout</i> "
            "output of <i>Sketch terrain</i> drawn on a white page through a QGIS print "
            "layout, and written as PNG (for the screen or a document), SVG (to edit in an "
            "illustration program: every stroke stays a vector path) and PDF (for print). "
            "Layers keep their own style; a sketch layer without one gets the thesis's "
            "symbolism (convex strokes black and solid, valleys grey and dotted, one thin "
            "width).</p>"
            "<h3>Parameters</h3>"
            "<p><b>Sketch layout</b>: the line layer to print, normally the sketch's layout "
            "output. Its extent sets what the page shows, enlarged to the page's shape.</p>"
            "<p><b>Other layers</b> (optional): more layers drawn beneath the sketch, e.g. "
            "the <i>Profile lines</i> baseline or a second sketch, in the sketch layout's "
            "coordinates.</p>"
            "<p><b>Layers drawn above</b> (optional): layers drawn over the sketch with their "
            "styles and labels, e.g. the output of <i>Place layer into sketch</i> (summits, "
            "rivers, contours placed into it); the first listed on top.</p>"
            "<p><b>Page width</b> and <b>Page height</b>, in millimetres (A4 landscape: 297 x "
            "210), and the white <b>Margin</b> around the drawing, in millimetres. The "
            "strokes keep their width in millimetres, so a larger page gives a finer "
            "drawing.</p>"
            "<p><b>Resolution</b>: dots per inch of the PNG (its size in pixels is the page "
            "size times the resolution) and of anything the PDF has to rasterise.</p>"
            "<p><b>PNG file</b>, <b>SVG file</b>, <b>PDF file</b>: where to write each; leave "
            "one empty to skip it, but give at least one.</p>"
            "<p><b>Map extent</b> (optional, advanced): the part of the drawing to show instead "
            "of the sketch layout's extent, enlarged to the page's shape in the same way; "
            "<i>Animate</i> records each frame's so that a frame can be remade alone.</p>")

    def initAlgorithm(self, config=None):  # noqa: N802
        common.add(self, QgsProcessingParameterVectorLayer(
            self.LAYOUT, self.tr("Sketch layout"), [QgsProcessing.SourceType.TypeVectorLine]),
            self.tr("The line layer to print, normally the sketch's layout output; its extent "
                    "sets what the page shows."))
        common.add(self, QgsProcessingParameterMultipleLayers(
            self.LAYERS, self.tr("Other layers (drawn beneath the sketch)"),
            QgsProcessing.SourceType.TypeMapLayer, optional=True),
            self.tr("Optional: more layers in the layout's coordinates, drawn beneath the "
                    "sketch (the profile lines, a second sketch)."))
        common.add(self, QgsProcessingParameterMultipleLayers(
            self.LAYERS_ABOVE, self.tr("Layers drawn above (placed layers)"),
            QgsProcessing.SourceType.TypeMapLayer, optional=True),
            self.tr("Optional: layers drawn over the sketch with their styles and labels, e.g. "
                    "the outputs of Place layer into sketch."))
        for name, label, default, minimum, text in (
                (self.WIDTH, "Page width (mm)", 297.0, 10.0, "The page's width in millimetres."),
                (self.HEIGHT, "Page height (mm)", 210.0, 10.0,
                 "The page's height in millimetres."),
                (self.MARGIN, "Margin (mm)", 10.0, 0.0,
                 "The white margin around the drawing, in millimetres.")):
            common.add(self, QgsProcessingParameterNumber(
                name, self.tr(label), type=QgsProcessingParameterNumber.Type.Double,
                defaultValue=default, minValue=minimum), self.tr(text), decimals=1)
        common.add(self, QgsProcessingParameterNumber(
            self.DPI, self.tr("Resolution (dots per inch)"),
            type=QgsProcessingParameterNumber.Type.Integer, defaultValue=300, minValue=30,
            maxValue=2400), self.tr("Dots per inch of the PNG and of anything the PDF has to "
                                    "rasterise."))
        for name, label, filter_, text in (
                (self.OUTPUT_PNG, "PNG file", "PNG files (*.png)", "A picture for the screen "
                 "or a document; empty: no PNG."),
                (self.OUTPUT_SVG, "SVG file", "SVG files (*.svg)", "Vectors to edit in an "
                 "illustration program; empty: no SVG."),
                (self.OUTPUT_PDF, "PDF file", "PDF files (*.pdf)", "Vectors for print; empty: "
                 "no PDF.")):
            common.add(self, QgsProcessingParameterFileDestination(
                name, self.tr(label), self.tr(filter_), optional=True), self.tr(text))
        common.add(self, QgsProcessingParameterExtent(
            self.EXTENT, self.tr("Map extent (default: the layout's)"), optional=True),
            self.tr("Optional: the part of the drawing to show instead of the sketch layout's "
                    "extent, enlarged to the page's shape; Animate records each frame's."),
            is_rarely_changed=True)

    def processAlgorithm(self, parameters, context, feedback):  # noqa: N802
        sketch_layer = self.parameterAsVectorLayer(parameters, self.LAYOUT, context)
        if sketch_layer is None or not sketch_layer.isValid():
            raise QgsProcessingException(self.invalidSourceError(parameters, self.LAYOUT))
        others = [layer for layer in
                  self.parameterAsLayerList(parameters, self.LAYERS, context) or []
                  if layer is not None and layer.id() != sketch_layer.id()]
        above = [layer for layer in
                 self.parameterAsLayerList(parameters, self.LAYERS_ABOVE, context) or []
                 if layer is not None and layer.id() != sketch_layer.id()]
        others = [layer for layer in others if layer.id() not in {a.id() for a in above}]
        width, height, margin = (self.parameterAsDouble(parameters, name, context)
                                 for name in (self.WIDTH, self.HEIGHT, self.MARGIN))
        dpi = self.parameterAsInt(parameters, self.DPI, context)
        check_page(self, width, height, margin, dpi)
        targets = {}
        for name in (self.OUTPUT_PNG, self.OUTPUT_SVG, self.OUTPUT_PDF):
            path = self.parameterAsFileOutput(parameters, name, context)
            if path:
                targets[name] = path
        if not targets:
            raise QgsProcessingException(self.tr(
                "No output asked for: give OUTPUT_PNG, OUTPUT_SVG or OUTPUT_PDF (or several)."))
        extent = sketch_layer.extent()
        if not _is_null(parameters.get(self.EXTENT)) and parameters.get(self.EXTENT) != "":
            extent = self.parameterAsExtent(parameters, self.EXTENT, context, sketch_layer.crs())
            if extent.isEmpty():
                raise QgsProcessingException(self.tr("EXTENT is empty: give a rectangle of "
                                                     "some width and height, or none."))
        if extent.isEmpty() or sketch_layer.featureCount() == 0:
            raise QgsProcessingException(self.tr(
                "The sketch layout layer has nothing to draw (no features or an empty extent)."))

        project = context.project() or QgsProject.instance()
        for layer in [sketch_layer] + others + above:
            self._ensure_style(layer, project, feedback)
        layout = self._layout(project, sketch_layer, others, extent, width, height, margin,
                              above)
        exporter = QgsLayoutExporter(layout)
        written = {}
        try:
            for name, path in targets.items():
                self.check_cancelled(feedback)
                written[name] = self._export(exporter, name, path, dpi)
                feedback.pushInfo(self.tr("Wrote {0}").format(path))
        except BaseException:
            for path in written.values():
                if os.path.exists(path):
                    os.remove(path)
            raise
        return dict(written)

    # ------------------------------------------------------------------ helpers

    def _ensure_style(self, layer, project, feedback):
        """Layers from the project keep their style as it is; a layer opened from a file gets
        its saved style, and a sketch layer without one the thesis's symbolism."""
        if project is not None and project.mapLayer(layer.id()) is layer:
            return
        if not isinstance(layer, QgsVectorLayer):
            return
        _, loaded = layer.loadDefaultStyle()
        if not loaded and styles.stroke_type_field(layer) in layer.fields().names():
            styles.apply_style(layer)
            feedback.pushInfo(self.tr("{0}: no saved style, drawn with the thesis's "
                                      "symbolism.").format(layer.name()))

    def _layout(self, project, sketch_layer, others, extent, width, height, margin,
                above=()):
        layout = QgsPrintLayout(project)
        layout.initializeDefaults()
        page = layout.pageCollection().page(0)
        page.setPageSize(QgsLayoutSize(width, height, MILLIMETRES))
        white = QgsFillSymbol.createSimple({"color": "255,255,255,255", "outline_style": "no"})
        page.setPageStyleSymbol(white)
        item = QgsLayoutItemMap(layout)
        item.setFrameEnabled(False)
        item.setBackgroundEnabled(True)
        item.setBackgroundColor(QColor(255, 255, 255))
        layout.addLayoutItem(item)  # first: sizes convert through the layout's units
        item.attemptMove(QgsLayoutPoint(margin, margin, MILLIMETRES))
        item.attemptResize(QgsLayoutSize(width - 2 * margin, height - 2 * margin, MILLIMETRES))
        item.setCrs(sketch_layer.crs())
        item.setLayers(list(above) + [sketch_layer] + others)  # the first is drawn on top
        item.setKeepLayerSet(True)
        # The extent enlarged to the map's shape: setExtent then keeps the map's size.
        item.setExtent(fitted_extent(extent, width - 2 * margin, height - 2 * margin))
        return layout

    def _export(self, exporter, name, path, dpi):
        """Export to a temporary file beside ``path``, then rename it there."""
        folder = os.path.dirname(os.path.abspath(path))
        os.makedirs(folder, exist_ok=True)
        stem, extension = os.path.splitext(os.path.basename(path))
        temporary = os.path.join(folder, ".{0}.{1}.part{2}".format(
            stem, uuid.uuid4().hex[:8], extension))
        try:
            if name == self.OUTPUT_PNG:
                settings = QgsLayoutExporter.ImageExportSettings()
                settings.dpi = dpi
                settings.generateWorldFile = False
                # QGIS then tries to georeference the PNG through GDAL, which cannot update
                # a PNG and says so on stderr; harmless, so keep it quiet.
                gdal.PushErrorHandler("CPLQuietErrorHandler")
                try:
                    result = exporter.exportToImage(temporary, settings)
                finally:
                    gdal.PopErrorHandler()
            elif name == self.OUTPUT_SVG:
                settings = QgsLayoutExporter.SvgExportSettings()
                settings.dpi = dpi
                settings.forceVectorOutput = True
                settings.exportAsLayers = False
                result = exporter.exportToSvg(temporary, settings)
            else:
                settings = QgsLayoutExporter.PdfExportSettings()
                settings.dpi = dpi
                settings.forceVectorOutput = True
                settings.rasterizeWholeImage = False
                result = exporter.exportToPdf(temporary, settings)
            if result != QgsLayoutExporter.ExportResult.Success or not os.path.exists(temporary):
                raise QgsProcessingException(self.tr(
                    "Could not write {0}: {1}").format(path, exporter.errorMessage()
                                                      or self.tr("the export failed")))
            os.replace(temporary, path)
        finally:
            if os.path.exists(temporary):
                os.remove(temporary)
        return path

    # ------------------------------------------------------------------ for other algorithms

    def page_layout(self, project, layer, extent, width, height, margin):
        """The print layout this algorithm exports for ``layer`` alone at ``extent`` (fitted
        to the page as here); ``terrainsketch:animate`` draws its frames with it."""
        return self._layout(project, layer, [], extent, width, height, margin)

    def write_png(self, layout, path, dpi):
        """Export ``layout`` to the PNG ``path`` as this algorithm does (written whole)."""
        return self._export(QgsLayoutExporter(layout), self.OUTPUT_PNG, path, dpi)
