"""The QGIS plugin object: registers the Processing provider and, in the desktop, the sketch
designer (an action in the plugin's menu and toolbar that opens its dock).

QGIS (the desktop application) calls ``initGui()`` when the plugin is enabled and ``unload()``
when it is disabled or QGIS closes.  ``qgis_process`` has no interface: it calls
``classFactory(None)`` and then ``initProcessing()`` directly (metadata ``hasProcessingProvider``).
"""
import os

from qgis.core import QgsApplication
from qgis.PyQt.QtCore import QCoreApplication, Qt
from qgis.PyQt.QtGui import QIcon
from qgis.PyQt.QtWidgets import QWidget

try:
    from qgis.PyQt.QtWidgets import QAction
except ImportError:  # Qt6 has it in QtGui (QGIS's qgis.PyQt shim usually re-exports it)
    from qgis.PyQt.QtGui import QAction

from .provider import TerrainSketchProvider

ICON = os.path.join(os.path.dirname(__file__), "icons", "terrain_sketch.svg")
DESIGNER_ACTION = "TerrainSketchDesignerAction"
SKETCH_ACTION = "TerrainSketchAlgorithmAction"
TOOLBAR = "TerrainSketchToolBar"


def tr(text):
    return QCoreApplication.translate("TerrainSketch", text)


class TerrainSketchPlugin:
    def __init__(self, iface):
        self.iface = iface
        self.provider = None
        self.designer = None
        self.designer_action = None
        self.sketch_action = None
        self.toolbar = None
        self.menu = tr("&Terrain Sketch")

    def initProcessing(self):  # noqa: N802 (QGIS's name)
        """Add the provider to the Processing registry (once)."""
        if self.provider is None:
            self.provider = TerrainSketchProvider()
            QgsApplication.processingRegistry().addProvider(self.provider)

    def initGui(self):  # noqa: N802 (QGIS's name)
        self.initProcessing()
        if self.iface is None:
            return
        window = self._main_window()
        self.designer_action = QAction(QIcon(ICON), tr("Sketch designer"), window)
        self.designer_action.setObjectName(DESIGNER_ACTION)
        self.designer_action.setToolTip(tr("Terrain sketch designer: tune a sketch live, then "
                                           "add it to the project"))
        self.designer_action.triggered.connect(self.show_designer)
        self.sketch_action = QAction(QIcon(ICON), tr("Sketch terrain (Processing)..."), window)
        self.sketch_action.setObjectName(SKETCH_ACTION)
        self.sketch_action.triggered.connect(self.open_sketch_dialog)
        for action in (self.designer_action, self.sketch_action):
            self.iface.addPluginToMenu(self.menu, action)
        self.toolbar = self.iface.addToolBar(tr("Terrain Sketch"))
        self.toolbar.setObjectName(TOOLBAR)
        self.toolbar.addAction(self.designer_action)

    def _iface_call(self, name, *args):
        """iface.name(*args) where the interface has it (test stubs lack some)."""
        method = getattr(self.iface, name, None) if self.iface is not None else None
        if callable(method):
            method(*args)

    def _main_window(self):
        window = self.iface.mainWindow() if self.iface is not None else None
        return window if isinstance(window, QWidget) else None

    def show_designer(self, checked=False):
        """Open the sketch designer dock (made on first use) and bring it to the front."""
        if self.designer is None:
            from .gui.designer import SketchDesigner

            self.designer = SketchDesigner(self.iface, self._main_window())
            self.iface.addDockWidget(Qt.DockWidgetArea.RightDockWidgetArea, self.designer)
        self.designer.show()
        self.designer.raise_()
        return self.designer

    def open_sketch_dialog(self, checked=False):
        import processing

        processing.execAlgorithmDialog("terrainsketch:sketch", {})

    def unload(self):
        if self.designer is not None:
            self.designer.engine.cancel()
            self._iface_call("removeDockWidget", self.designer)
            self.designer.deleteLater()
            self.designer = None
        for action in (self.designer_action, self.sketch_action):
            if action is not None:
                self._iface_call("removePluginMenu", self.menu, action)
                action.deleteLater()
        self.designer_action = self.sketch_action = None
        if self.toolbar is not None:
            self.toolbar.deleteLater()
            self.toolbar = None
        if self.provider is not None:
            QgsApplication.processingRegistry().removeProvider(self.provider)
            self.provider = None
