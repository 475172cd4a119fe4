#!/usr/bin/python3
"""Render a sketch layout (OUTPUT_LAYOUT of terrainsketch:sketch) to a PNG with QGIS's renderer.

Usage: /usr/bin/python3 scripts/render_layout.py LAYOUT.gpkg OUTPUT.png [WIDTH_PX]

Headless (QT_QPA_PLATFORM=offscreen).  The layer is opened from the file as a user would open
it, so the style the algorithm saved with it (the thesis's symbolism) is the one drawn; white
background, the layer's extent with a margin, WIDTH_PX pixels wide (default 2000).  Not part of
the plugin: it makes the pictures of ``make demo``.
"""
import os
import sys

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")

from qgis.core import (  # noqa: E402
    QgsApplication,
    QgsMapRendererParallelJob,
    QgsMapSettings,
    QgsVectorLayer,
)
from qgis.PyQt.QtCore import QSize  # noqa: E402
from qgis.PyQt.QtGui import QColor, QImage  # noqa: E402

MARGIN = 0.03  # of the extent, on every side
DPI = 200  # the style's 0.2 mm lines are then about 1.6 px wide


def render(layout_path, png_path, width_px=2000):
    layer = QgsVectorLayer(layout_path, os.path.splitext(os.path.basename(layout_path))[0], "ogr")
    if not layer.isValid():
        raise SystemExit(f"cannot open {layout_path} as a vector layer")
    if layer.renderer() is None or layer.renderer().type() != "categorizedSymbol":
        print(f"warning: {layout_path} has no saved sketch style; QGIS's default is drawn",
              file=sys.stderr)
    extent = layer.extent()
    if extent.isEmpty():
        raise SystemExit(f"{layout_path} has no features to draw")
    extent.grow(MARGIN * max(extent.width(), extent.height()))
    height_px = max(1, round(width_px * extent.height() / extent.width()))

    settings = QgsMapSettings()
    settings.setLayers([layer])
    settings.setDestinationCrs(layer.crs())
    settings.setBackgroundColor(QColor(255, 255, 255))
    settings.setOutputSize(QSize(width_px, height_px))
    settings.setOutputDpi(DPI)
    settings.setExtent(extent)
    job = QgsMapRendererParallelJob(settings)
    job.start()
    job.waitForFinished()
    image = job.renderedImage()
    # The sketch is black, grey and white: an 8-bit grey PNG is a third of the size.
    image = image.convertToFormat(QImage.Format.Format_Grayscale8)
    if image.isNull() or not image.save(png_path, "PNG"):
        raise SystemExit(f"could not write {png_path}")
    return width_px, height_px, layer.featureCount()


def main(argv):
    if len(argv) not in (3, 4):
        raise SystemExit(__doc__.split("\n\n")[1])
    app = QgsApplication([], False)
    app.initQgis()
    try:
        width, height, n = render(argv[1], argv[2], int(argv[3]) if len(argv) == 4 else 2000)
        print(f"{argv[2]}: {width} x {height} px, {n} layout features")
    finally:
        app.exitQgis()


if __name__ == "__main__":
    main(sys.argv)
