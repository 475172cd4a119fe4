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
