#!/usr/bin/python3
"""Render vector layers (e.g. a sketch layout) to a PNG with QGIS's own map renderer, headless.

Usage: QT_QPA_PLATFORM=offscreen /usr/bin/python3 scripts/render_layout.py OUTPUT.png LAYER
       [LAYER ...] [--width PIXELS] [--dpi DPI] [--grey]

Each LAYER is a vector file (a GeoPackage written by terrainsketch:sketch carries its style, which
QGIS applies on opening, as in the GUI); the first is drawn on top.  The picture covers the
layers' joint extent with a small margin, on white, in the first layer's CRS.  Widths in
millimetres follow the DPI (default 150).  Not part of the plugin: it makes the README's pictures.
"""
import argparse
import os
import sys

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")

from qgis.core import (  # noqa: E402
    QgsApplication,
    QgsMapRendererParallelJob,
    QgsMapSettings,
    QgsRectangle,
    QgsVectorLayer,
)
from qgis.PyQt.QtCore import QSize  # noqa: E402
from qgis.PyQt.QtGui import QColor, QImage  # noqa: E402


def main(argv):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("output")
    parser.add_argument("layers", nargs="+")
    parser.add_argument("--width", type=int, default=1400)
    parser.add_argument("--dpi", type=float, default=150.0)
    parser.add_argument("--grey", action="store_true",
                        help="write an 8-bit grey PNG (a third of the size; sketches are grey)")
    args = parser.parse_args(argv[1:])

    app = QgsApplication([], False)
    app.initQgis()
    layers = []
    for path in args.layers:
        layer = QgsVectorLayer(path, os.path.basename(path), "ogr")
        if not layer.isValid():
            sys.exit(f"cannot open {path} as a vector layer")
        layers.append(layer)
    extent = QgsRectangle(layers[0].extent())
    for layer in layers[1:]:
        extent.combineExtentWith(layer.extent())
    extent.scale(1.03)
    height = max(1, int(round(args.width * extent.height() / extent.width())))

    settings = QgsMapSettings()
    settings.setLayers(layers)
    settings.setDestinationCrs(layers[0].crs())
    settings.setExtent(extent)
    settings.setOutputSize(QSize(args.width, height))
    settings.setOutputDpi(args.dpi)
    settings.setBackgroundColor(QColor(255, 255, 255))
    job = QgsMapRendererParallelJob(settings)
    job.start()
    job.waitForFinished()
    image = job.renderedImage()
    if args.grey:
        image = image.convertToFormat(QImage.Format.Format_Grayscale8)
    if not image.save(args.output, "PNG"):
        sys.exit(f"could not write {args.output}")
    print(f"wrote {args.output}: {image.width()} x {image.height()} pixels")
    del job, settings, layers, layer  # before exitQgis, which would leave them dangling
    app.exitQgis()


if __name__ == "__main__":
    main(sys.argv)
