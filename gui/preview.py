"""The designer's preview: the sketch's layout drawn in a QGraphicsView, one path per stroke type.

A preview of a 1000 x 1000 DEM holds some 40,000 visible pieces and 170,000 vertices.  Building a
QPainterPath vertex by vertex from Python would take longer than the whole sketch; instead the
path is assembled by NumPy in QPainterPath's own serialised form (QDataStream: a count, then per
element its type, x and y, big-endian) and read back in one call, some 20 ms for all of it (the
approach of pyqtgraph's arrayToQPath).  Drawing the five paths with thin cosmetic pens takes about
as long (measured in bench/bench_designer.py, against a QgsMapCanvas with a memory layer).
"""
import numpy as np
from qgis.PyQt.QtCore import QByteArray, QDataStream, QRectF, Qt
from qgis.PyQt.QtGui import QBrush, QColor, QPainter, QPainterPath, QPen
from qgis.PyQt.QtWidgets import QFrame, QGraphicsPathItem, QGraphicsScene, QGraphicsView

from ..algorithms import styles

_ELEMENT = np.dtype([("type", ">i4"), ("x", ">f8"), ("y", ">f8")])
_MOVE_TO, _LINE_TO = 0, 1
# The pen of each stroke type: the thesis's symbolism as the outputs' style has it.
_COLOURS = {value: colour for value, _, colour, _ in styles.SYMBOLS}
_DOTTED = {value for value, _, _, pen in styles.SYMBOLS if pen == "dot"}


def lines_to_path(points, offsets):
    """A QPainterPath of polylines: piece i is points[offsets[i]:offsets[i + 1]] ((N, 2)
    array of x, y)."""
    points = np.asarray(points, dtype=np.float64)
    offsets = np.asarray(offsets, dtype=np.int64)
    path = QPainterPath()
    n = points.shape[0]
    if n == 0 or offsets.size < 2:
        return path
    elements = np.empty(n, dtype=_ELEMENT)
    elements["x"] = points[:, 0]
    elements["y"] = points[:, 1]
    kind = np.full(n, _LINE_TO, dtype=np.int32)
    kind[offsets[:-1][offsets[:-1] < n]] = _MOVE_TO
    elements["type"] = kind
    # count, elements, then the start of the last subpath and the fill rule.
    data = (np.array([n], dtype=">i4").tobytes() + elements.tobytes()
            + np.array([offsets[-2], 0], dtype=">i4").tobytes())
    buffer = QByteArray(data)  # kept alive while the stream reads it
    stream = QDataStream(buffer)
    stream >> path
    return path


def _colour(text):
    r, g, b, a = (int(v) for v in text.split(","))
    return QColor(r, g, b, a)


class SketchPreview(QGraphicsView):
    """The sketch's layout, fitted to the view, y up, white paper; one item per stroke type."""

    def __init__(self, parent=None):
        super().__init__(parent)
        self.setObjectName("TerrainSketchPreview")
        self.setScene(QGraphicsScene(self))
        self.scene().setItemIndexMethod(QGraphicsScene.ItemIndexMethod.NoIndex)  # five items
        self.setBackgroundBrush(QBrush(QColor(255, 255, 255)))
        self.setRenderHint(QPainter.RenderHint.Antialiasing, True)
        self.setHorizontalScrollBarPolicy(Qt.ScrollBarPolicy.ScrollBarAlwaysOff)
        self.setVerticalScrollBarPolicy(Qt.ScrollBarPolicy.ScrollBarAlwaysOff)
        self.setFrameShape(QFrame.Shape.StyledPanel)
        self.setMinimumHeight(160)
        self.scale(1.0, -1.0)  # layout coordinates have y up
        self._counts = {}
        self._rect = QRectF()

    def show_lines(self, lines):
        """Draw ``lines``: core.sketch.LayoutLines, one per stroke type."""
        scene = self.scene()
        scene.clear()
        self._counts = {}
        rect = QRectF()
        for line in lines:
            path = lines_to_path(line.points, line.offsets)
            pen = QPen(_colour(_COLOURS.get(line.stroke_type, "0,0,0,255")))
            # Width 0: a one-pixel cosmetic line, and QGraphicsPathItem then bounds the path
            # by its control points; any other width makes it stroke the whole path first
            # (0.1 s on a 1000 x 1000 DEM's sketch).
            pen.setWidthF(0.0)
            pen.setCosmetic(True)
            if line.stroke_type in _DOTTED:
                pen.setStyle(Qt.PenStyle.DotLine)
            item = QGraphicsPathItem(path)
            item.setPen(pen)
            scene.addItem(item)
            rect = rect.united(path.boundingRect())
            self._counts[line.stroke_type] = (line.n_strokes, max(line.offsets.size - 1, 0))
        self._rect = rect
        scene.setSceneRect(rect)
        self._fit()

    def stroke_count(self):
        """p-strokes drawn (the horizon's runs included)."""
        return sum(n for n, _ in self._counts.values())

    def piece_count(self):
        """Visible pieces drawn."""
        return sum(n for _, n in self._counts.values())

    def counts(self):
        """{stroke_type: (p-strokes, visible pieces)} of what is drawn."""
        return dict(self._counts)

    def clear(self):
        self.scene().clear()
        self._counts = {}
        self._rect = QRectF()

    def _fit(self):
        if not self._rect.isEmpty():
            margin = 0.02 * max(self._rect.width(), self._rect.height())
            self.fitInView(self._rect.adjusted(-margin, -margin, margin, margin),
                           Qt.AspectRatioMode.KeepAspectRatio)

    def resizeEvent(self, event):  # noqa: N802 (Qt's name)
        super().resizeEvent(event)
        self._fit()
