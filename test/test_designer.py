"""The sketch designer as the desktop user meets it (issue 12, items 3 and 4), under offscreen Qt
with pytest-qgis: the dock opens from the plugin's action, the preview follows the sliders
(computed off the GUI thread, a few changes in a burst computed once), its stroke count is the
algorithm's, and *Add to project* gives what processing.run gives."""
import threading

import numpy as np
import pytest

from desktop_helpers import DesktopStub, clear_project, wait_for
from terrain_sketch.core import sketch


@pytest.fixture()
def project_dem(write_dem, tmp_path, qgis_app):
    from qgis.core import QgsProject, QgsRasterLayer

    clear_project()
    rng = np.random.default_rng(3)
    z = np.round(np.cumsum(rng.normal(0, 4, (45, 60)), axis=0) * 2 + 400)
    path = write_dem(tmp_path / "ridges.tif", z, (300000, 25, 0, 5000000, 0, -25), 32633,
                     dtype=np.float32)
    layer = QgsRasterLayer(path, "ridges")
    assert layer.isValid()
    QgsProject.instance().addMapLayer(layer)
    yield layer
    clear_project()


@pytest.fixture()
def designer(terrain_sketch_provider, project_dem):
    from terrain_sketch.gui.designer import SketchDesigner

    dock = SketchDesigner(None)
    dock.dem.setLayer(project_dem)
    dock.show()
    ready(dock)
    yield dock
    dock.engine.cancel()
    wait_for(lambda: not dock.engine.is_busy())
    dock.close()
    dock.deleteLater()


def ready(dock):
    """Wait until the preview shows the designer's current settings."""
    wait_for(lambda: not dock._timer.isActive() and not dock._pending
             and not dock.engine.is_busy() and dock.engine.last_result is not None)


def strokes_of(settings):
    """The strokes the algorithm's core gives for ``settings`` (computed here from scratch)."""
    from osgeo import gdal

    from terrain_sketch.core import rating

    dataset = gdal.Open(settings_source(settings))
    z = dataset.GetRasterBand(1).ReadAsArray().astype(float)
    valid = np.isfinite(z)
    row, col = rating.rate_dem(z, valid, settings.metric, 25.0, 25.0, settings.z_factor)
    grid = sketch.Grid(z=z * settings.z_factor, geotransform=(300000, 25, 0, 5000000, 0, -25),
                       cell_width=25.0, cell_height=25.0)
    return sketch.sketch(grid, row, col, settings.params).strokes


def settings_source(settings):
    from qgis.core import QgsProject

    return QgsProject.instance().mapLayer(settings.dem).source()


# ------------------------------------------------------------------------------ the plugin


def test_the_dock_opens_from_its_action_in_the_menu_and_toolbar(
        no_terrain_sketch_provider, project_dem):
    from qgis.PyQt.QtCore import Qt
    from qgis.PyQt.QtWidgets import QAction, QDockWidget, QToolBar

    import terrain_sketch

    iface = DesktopStub()
    window = iface.mainWindow()
    window.show()
    plugin = terrain_sketch.classFactory(iface)
    plugin.initGui()
    try:
        action = window.findChild(QAction, "TerrainSketchDesignerAction")
        assert action is not None and action is plugin.designer_action
        assert action in iface.menus["&Terrain Sketch"]
        toolbar = window.findChild(QToolBar, "TerrainSketchToolBar")
        assert toolbar is not None and action in toolbar.actions()
        assert window.findChild(QDockWidget, "TerrainSketchDesigner") is None  # made on demand
        action.trigger()
        dock = window.findChild(QDockWidget, "TerrainSketchDesigner")
        assert dock is not None and dock is plugin.designer
        assert dock.isVisible()
        assert window.dockWidgetArea(dock) == Qt.DockWidgetArea.RightDockWidgetArea
        assert dock.layer() is project_dem
        wait_for(lambda: dock.preview.stroke_count() > 0)  # it previews the project's DEM
        dock.close()
        action.trigger()  # closed, then the action again: the same dock, open again
        assert window.findChildren(QDockWidget, "TerrainSketchDesigner") == [dock]
        assert dock.isVisible()
        wait_for(lambda: not dock.engine.is_busy() and not dock._timer.isActive())
    finally:
        plugin.unload()
    assert plugin.designer is None and plugin.designer_action is None
    assert iface.menus["&Terrain Sketch"] == []
    window.close()


# ------------------------------------------------------------------------------ the preview


def test_the_preview_is_the_algorithms_sketch(designer):
    """The first preview: the DEM rated with progress, then as many strokes as the sketch of
    the same settings has (computed independently, from the file, by core.sketch)."""
    count = designer.preview.stroke_count()
    assert count == len(strokes_of(designer.settings())) > 0
    assert "rating" in designer.engine.last_result.stages


def test_moving_a_slider_changes_the_stroke_count(designer):
    before = designer.preview.stroke_count()
    row = designer.types[0]  # +parallel
    row.slider.setValue(row.slider.value() + 250)
    assert row.share.value() > 2.5
    ready(designer)
    after = designer.preview.stroke_count()
    assert after != before
    assert after == len(strokes_of(designer.settings()))
    # Only the moved type was computed again: the rating and the view stage came from the cache.
    assert designer.engine.last_result.stages == []
    row.draw.setChecked(False)
    ready(designer)
    expected = strokes_of(designer.settings())
    assert designer.preview.stroke_count() == len(expected)
    assert all(s.stroke_type != "+parallel" for s in expected)
    assert "+parallel" not in designer.preview.counts()


def test_a_burst_of_changes_is_computed_first_and_last_off_the_gui_thread(designer, monkeypatch):
    """Five changes within the designer's 200 ms window: the first is computed at once, the
    last when the window ends, the three between never; all in the task's thread."""
    main = threading.current_thread()
    seen = []
    original = sketch.SketchView.layout_lines

    def recording(self, params):
        seen.append((threading.current_thread() is not main, params.tolerances[1]))
        return original(self, params)

    monkeypatch.setattr(sketch.SketchView, "layout_lines", recording)
    row = designer.types[1]
    wait_for(lambda: not designer._timer.isActive())  # a fresh window
    for share in (1.0, 1.2, 1.4, 1.6, 1.8):  # within the 200 ms the designer gathers
        row.share.setValue(share)
    ready(designer)
    assert seen == [(True, 1.0), (True, 1.8)]


def test_the_view_controls(designer):
    from terrain_sketch.core import views

    designer.sides.button(views.WEST).click()
    settings = designer.settings()
    assert (settings.azimuth, settings.params.view) == (None, views.WEST)
    assert designer.azimuth.value() == 270.0
    designer.azimuth.setValue(225.0)
    settings = designer.settings()
    assert settings.azimuth == 225.0 and designer.sides.checkedButton() is None
    designer.dial.setValue(1)  # one degree from the bottom of the dial: snaps onto the south
    assert designer.settings().azimuth is None
    assert designer.sides.checkedButton() is designer.sides.button(views.SOUTH)
    ready(designer)


def test_a_layer_removed_from_the_project_leaves_no_cached_stages(designer, project_dem):
    from qgis.core import QgsProject

    engine = designer.engine
    assert engine.dems.items and engine.ratings.items and engine.stages.items
    QgsProject.instance().removeMapLayer(project_dem.id())
    assert not engine.dems.items and not engine.ratings.items and not engine.stages.items
    ready(designer)


def test_python_call_names_the_dem_by_its_source(designer, project_dem):
    text = designer.call.toPlainText()
    assert text == designer.python_call()
    assert text.startswith('processing.run("terrainsketch:sketch", {')
    assert repr(project_dem.source()) in text
    designer.types[2].share.setValue(3.25)
    assert "'TOL_NEG_ORTHOGONAL': 3.25" in designer.call.toPlainText()
    ready(designer)


# ------------------------------------------------------------------------------ Add to project


FIELDS = ("stroke_type", "profile", "first_cell", "last_cell", "n_cells", "n_core",
          "max_rating")


def features(layer):
    """The features' SPEC fields and geometry (a GeoPackage adds its fid, a memory layer
    does not), sorted."""
    rows = []
    for feature in layer.getFeatures():
        rows.append((tuple(feature[name] for name in FIELDS), feature.geometry().asWkt(6)))
    return sorted(rows, key=repr)


def test_add_to_project_gives_what_processing_run_gives(designer, project_dem, tmp_path):
    import processing
    from qgis.core import QgsProject, QgsVectorLayer

    designer.types[3].share.setValue(2.0)
    designer.sides.button(1).click()  # from the west
    ready(designer)
    outcome = []
    designer.added.connect(lambda ok, results: outcome.append((ok, results)))
    assert designer.add_to_project() is not None
    wait_for(lambda: outcome)
    ok, results = outcome[0]
    assert ok
    project = QgsProject.instance()
    group = project.layerTreeRoot().findGroup("ridges from the west")
    assert group is not None and len(group.children()) == 2
    assert project.layoutManager().layoutByName("Sketch of ridges from the west") is not None
    added = {node.name(): project.mapLayer(node.layerId()) for node in group.children()}

    direct = processing.run("terrainsketch:sketch", designer.parameters(
        str(tmp_path / "strokes.gpkg"), str(tmp_path / "layout.gpkg")))
    for name, output in (("Strokes on the map", "OUTPUT_STROKES"),
                         ("Sketch layout", "OUTPUT_LAYOUT")):
        expected = QgsVectorLayer(direct[output], "expected", "ogr")
        assert features(added[name]) == features(expected), name
    assert len(features(added["Strokes on the map"])) == designer.preview.stroke_count()
