"""Shared by the desktop tests: an empty project, waiting on Qt's event loop, and a QGIS
interface just big enough for the plugin, with a real main window that docks (pytest-qgis's stub
docks nothing, and on QGIS 3.40, without pytest-qgis, the interface is a MagicMock)."""
import time

from qgis.PyQt.QtCore import QObject


def clear_project():
    from qgis.core import QgsProject

    project = QgsProject.instance()
    project.removeAllMapLayers()
    project.layoutManager().clear()
    project.layerTreeRoot().removeAllChildren()
    return project


def wait_for(condition, timeout=120.0):
    from qgis.PyQt.QtCore import QCoreApplication

    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError("timed out")
        QCoreApplication.processEvents()
        time.sleep(0.005)


class DesktopStub(QObject):
    """The parts of QgisInterface the plugin uses, on a real QMainWindow."""

    def __init__(self):
        from qgis.PyQt.QtWidgets import QMainWindow

        super().__init__()
        self.window = QMainWindow()
        self.window.resize(1200, 800)
        self.menus = {}

    def mainWindow(self):  # noqa: N802 (QGIS's names)
        return self.window

    def addPluginToMenu(self, name, action):  # noqa: N802
        self.menus.setdefault(name, []).append(action)

    def removePluginMenu(self, name, action):  # noqa: N802
        self.menus.get(name, []).remove(action)

    def addToolBar(self, name):  # noqa: N802
        return self.window.addToolBar(name)

    def addDockWidget(self, area, dock):  # noqa: N802
        self.window.addDockWidget(area, dock)

    def removeDockWidget(self, dock):  # noqa: N802
        self.window.removeDockWidget(dock)


class LayersPanel:
    """The desktop's Layers panel as far as adding layers goes: a QgsLayerTreeView of the
    project's tree that, as QgisApp does, makes the first layer of each addition the current
    node (QgisApp::autoSelectAddedLayer) and inserts new layers at the current node
    (QgisApp::layerTreeInsertionPoint: into a current group, else above the current layer in
    its group)."""

    def __init__(self, project):
        from qgis.core import QgsLayerTreeModel
        from qgis.gui import QgsLayerTreeView

        self.project = project
        self.model = QgsLayerTreeModel(project.layerTreeRoot())
        self.view = QgsLayerTreeView()
        self.view.setModel(self.model)
        bridge = project.layerTreeRegistryBridge()
        bridge.addedLayersToLayerTree.connect(self._select_added)
        self.view.currentLayerChanged.connect(self._update_insertion_point)
        self._connections = [(bridge.addedLayersToLayerTree, self._select_added),
                             (self.view.currentLayerChanged, self._update_insertion_point)]

    def _select_added(self, layers):
        if layers:
            self.view.setCurrentLayer(layers[0])

    def _update_insertion_point(self, *args):
        from qgis.core import QgsLayerTree, QgsLayerTreeRegistryBridge

        group, index = self.project.layerTreeRoot(), 0
        node = self.view.currentNode()
        if node is not None:
            if QgsLayerTree.isGroup(node):
                group, index = node, 0
            elif node.parent() is not None:
                group, index = node.parent(), node.parent().children().index(node)
        self.project.layerTreeRegistryBridge().setLayerInsertionPoint(
            QgsLayerTreeRegistryBridge.InsertionPoint(group, index))

    def close(self):
        from qgis.core import QgsLayerTreeRegistryBridge

        for signal, slot in self._connections:
            signal.disconnect(slot)
        root = self.project.layerTreeRoot()
        self.project.layerTreeRegistryBridge().setLayerInsertionPoint(
            QgsLayerTreeRegistryBridge.InsertionPoint(root, 0))
        # The view goes now, before its model: left to deleteLater it outlived the model, and
        # the next event loop (a later test's run) crashed in its header's size hints.
        from qgis.PyQt import sip

        view, self.view = self.view, None
        sip.delete(view)
        self.model = None
