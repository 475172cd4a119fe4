"""What every toolkit algorithm shares: the provider's group, an icon, tr(), createInstance."""
import os

from qgis.core import QgsProcessingAlgorithm, QgsProcessingException
from qgis.PyQt.QtCore import QCoreApplication
from qgis.PyQt.QtGui import QIcon

ICONS = os.path.join(os.path.dirname(os.path.dirname(__file__)), "icons")


class TerrainSketchAlgorithm(QgsProcessingAlgorithm):
    """Subclasses set ICON (a file in icons/) and implement name, displayName, help, ..."""

    ICON = "terrain_sketch.svg"

    def __init__(self):
        super().__init__()
        self._dest_ids = []

    def tr(self, string):
        return QCoreApplication.translate(type(self).__name__, string)

    def createInstance(self):  # noqa: N802 (QGIS's name)
        return type(self)()

    def group(self):
        return self.tr("Terrain sketch")

    def groupId(self):  # noqa: N802
        return "terrainsketch"

    def icon(self):
        return QIcon(self.svgIconPath())

    def svgIconPath(self):  # noqa: N802
        return os.path.join(ICONS, self.ICON)

    def check_cancelled(self, feedback):
        if feedback is not None and feedback.isCanceled():
            raise QgsProcessingException(self.tr("Cancelled: nothing was written."))
