"""The QGIS plugin object: registers the Processing provider and nothing else.

QGIS (the desktop application) calls ``initGui()`` when the plugin is enabled and ``unload()``
when it is disabled or QGIS closes.  ``qgis_process`` has no interface: it calls
``classFactory(None)`` and then ``initProcessing()`` directly (metadata ``hasProcessingProvider``).
"""
from qgis.core import QgsApplication

from .provider import TerrainSketchProvider


class TerrainSketchPlugin:
    def __init__(self, iface):
        self.iface = iface
        self.provider = None

    def initProcessing(self):  # noqa: N802 (QGIS's name)
        """Add the provider to the Processing registry (once)."""
        if self.provider is None:
            self.provider = TerrainSketchProvider()
            QgsApplication.processingRegistry().addProvider(self.provider)

    def initGui(self):  # noqa: N802 (QGIS's name)
        self.initProcessing()

    def unload(self):
        if self.provider is not None:
            QgsApplication.processingRegistry().removeProvider(self.provider)
            self.provider = None
