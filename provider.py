"""The Processing provider ``terrainsketch`` ("Terrain sketch")."""
import os

from qgis.core import QgsProcessingProvider
from qgis.PyQt.QtCore import QCoreApplication
from qgis.PyQt.QtGui import QIcon

from .algorithms.animate import Animate
from .algorithms.compare_methods import CompareMethods
from .algorithms.core_cells import CoreCells
from .algorithms.export_layout import ExportLayout
from .algorithms.panorama import Panorama
from .algorithms.place_layer import PlaceLayer
from .algorithms.profiles import Profiles
from .algorithms.rate_cells import RateCells
from .algorithms.sketch import Sketch
from .algorithms.summits import Summits
from .algorithms.tolerance_guide import ToleranceGuide

PLUGIN_DIR = os.path.dirname(__file__)
ICON_PATH = os.path.join(PLUGIN_DIR, "icons", "terrain_sketch.svg")


def _version():
    """The plugin version from metadata.txt (no QGIS API needed)."""
    try:
        with open(os.path.join(PLUGIN_DIR, "metadata.txt"), encoding="utf-8") as f:
            for line in f:
                if line.startswith("version="):
                    return line.split("=", 1)[1].strip()
    except OSError:
        pass
    return ""


class TerrainSketchProvider(QgsProcessingProvider):
    def id(self):
        return "terrainsketch"

    def name(self):
        return QCoreApplication.translate("TerrainSketchProvider", "Terrain sketch")

    def longName(self):  # noqa: N802 (QGIS's name)
        return QCoreApplication.translate(
            "TerrainSketchProvider", "Terrain sketch (Dowson and Visvalingam's terrain sketching)")

    def versionInfo(self):  # noqa: N802 (QGIS's name)
        return _version()

    def icon(self):
        return QIcon(ICON_PATH)

    def svgIconPath(self):  # noqa: N802 (QGIS's name)
        return ICON_PATH

    def loadAlgorithms(self):  # noqa: N802 (QGIS's name)
        self.addAlgorithm(Animate())  # first: other branches append their algorithms below
        self.addAlgorithm(RateCells())
        self.addAlgorithm(Sketch())
        self.addAlgorithm(Profiles())
        self.addAlgorithm(CoreCells())
        self.addAlgorithm(ToleranceGuide())
        self.addAlgorithm(CompareMethods())
        self.addAlgorithm(ExportLayout())
        self.addAlgorithm(Panorama())
        self.addAlgorithm(PlaceLayer())
        self.addAlgorithm(Summits())
