"""Terrain Sketch: a QGIS Processing plugin that draws a DEM as an artistic terrain sketch.

QGIS calls :func:`classFactory` when it loads the plugin.  Nothing here imports QGIS at module
level, so ``import terrain_sketch.core`` works in a plain Python without QGIS.

Copyright (C) the Terrain Sketch developers.  GPL-2.0-or-later (see LICENSE).
"""


def classFactory(iface):  # noqa: N802 (QGIS's name)
    """Return the plugin object; QGIS passes its interface (None under qgis_process)."""
    from .plugin import TerrainSketchPlugin

    return TerrainSketchPlugin(iface)
