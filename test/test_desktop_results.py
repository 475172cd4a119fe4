"""What a desktop run leaves in the project (issue 12, item 1): the outputs in one layer group
named after the DEM and the view, both unchecked, and a print layout whose map holds the layout
layer alone, fitted to it; headless runs leave nothing of that."""
import numpy as np
import pytest

from desktop_helpers import clear_project


@pytest.fixture()
def dem_layer(write_dem, tmp_path, qgis_app):
    from qgis.core import QgsProject, QgsRasterLayer

    clear_project()
    rng = np.random.default_rng(7)
    z = np.round(np.cumsum(rng.normal(0, 4, (40, 50)), axis=0) + 300)
    path = write_dem(tmp_path / "hills.tif", z, (400000, 30, 0, 4100000, 0, -30), 32611,
                     dtype=np.float32)
    layer = QgsRasterLayer(path, "hills")
    assert layer.isValid()
    QgsProject.instance().addMapLayer(layer)
    yield layer
    clear_project()


def sketch_parameters(layer, **changes):
    from terrain_sketch.algorithms import sketch_parameters as sp

    return dict(sp.to_parameters(sp.SketchSettings(dem=layer)), **changes)


def test_run_and_load_results_files_the_outputs_and_adds_a_print_layout(
        terrain_sketch_provider, dem_layer):
    import processing
    from qgis.core import QgsLayoutItemMap, QgsProject

    project = QgsProject.instance()
    results = processing.runAndLoadResults("terrainsketch:sketch", sketch_parameters(dem_layer))
    root = project.layerTreeRoot()
    group = root.findGroup("hills from the south")
    assert group is not None, [c.name() for c in root.children()]
    assert root.children()[0] is group  # on top, where the user looks
    names = [child.name() for child in group.children()]
    assert names == ["Sketch layout", "Strokes on the map"]
    assert all(not child.itemVisibilityChecked() for child in group.children())
    # The DEM stays where it was, visible: the main map shows what it showed before.
    dem_node = root.findLayer(dem_layer.id())
    assert dem_node.parent() is root and dem_node.itemVisibilityChecked()

    layout_layer = project.mapLayer(group.children()[0].layerId())
    assert layout_layer.source().split("|")[0] == results["OUTPUT_LAYOUT"].split("|")[0] or \
        layout_layer.id() == results["OUTPUT_LAYOUT"]
    layout = project.layoutManager().layoutByName("Sketch of hills from the south")
    assert layout is not None
    maps = [item for item in layout.items() if isinstance(item, QgsLayoutItemMap)]
    assert len(maps) == 1
    item = maps[0]
    assert item.keepLayerSet() and [layer.id() for layer in item.layers()] == [layout_layer.id()]
    # Fitted: the whole drawing inside the map, the map of the drawing's shape (a hair of
    # padding each side).
    extent, drawing = item.extent(), layout_layer.extent()
    assert extent.contains(drawing)
    assert extent.width() < 1.02 * drawing.width() and extent.height() < 1.05 * drawing.height()
    assert item.backgroundColor().name() == "#ffffff"
    labels = [item for item in layout.items() if hasattr(item, "text") and callable(item.text)]
    assert any(label.text() == "hills from the south" for label in labels)
    # The layers carry the thesis's style (the style post-processor still runs first).
    from qgis.core import QgsCategorizedSymbolRenderer
    assert isinstance(layout_layer.renderer(), QgsCategorizedSymbolRenderer)


def test_a_second_run_gets_its_own_group_and_layout(terrain_sketch_provider, dem_layer):
    import processing
    from qgis.core import QgsProject

    project = QgsProject.instance()
    processing.runAndLoadResults("terrainsketch:sketch", sketch_parameters(dem_layer))
    processing.runAndLoadResults("terrainsketch:sketch", sketch_parameters(dem_layer))
    processing.runAndLoadResults("terrainsketch:sketch",
                                 sketch_parameters(dem_layer, VIEW=4, AZIMUTH=225.0))
    root = project.layerTreeRoot()
    groups = [child.name() for child in root.children() if child.nodeType() == 0]
    assert groups == ["hills from azimuth 225", "hills from the south (2)",
                      "hills from the south"]
    layouts = sorted(layout.name() for layout in project.layoutManager().layouts())
    assert layouts == ["Sketch of hills from azimuth 225", "Sketch of hills from the south",
                       "Sketch of hills from the south (2)"]
    for name in groups:
        assert len(root.findGroup(name).children()) == 2


def test_headless_runs_add_nothing_to_the_project(terrain_sketch_provider, dem_layer, tmp_path):
    import processing
    from qgis.core import QgsProject

    project = QgsProject.instance()
    before = [child.name() for child in project.layerTreeRoot().children()]
    processing.run("terrainsketch:sketch", sketch_parameters(
        dem_layer, OUTPUT_STROKES=str(tmp_path / "s.gpkg"), OUTPUT_LAYOUT=str(tmp_path / "l.gpkg")))
    assert [child.name() for child in project.layerTreeRoot().children()] == before
    assert project.layoutManager().layouts() == []


def test_a_failing_arrangement_is_reported_not_raised(terrain_sketch_provider, dem_layer):
    """QGIS 3.30+ freezes the layer tree if a post-processor raises: ours never do."""
    from qgis.core import QgsProcessingContext, QgsProcessingFeedback

    from terrain_sketch.gui import results

    class Broken:
        def place(self, *args):
            raise RuntimeError("planted")

    messages = []

    class Feedback(QgsProcessingFeedback):
        def reportError(self, error, fatalError=False):  # noqa: N802, N803
            messages.append(error)

    processor = results.OutputPostProcessor(Broken(), "id", None)
    processor.postProcessLayer(dem_layer, QgsProcessingContext(), Feedback())
    assert messages and "planted" in messages[0]


@pytest.mark.parametrize("first", ["layout", "strokes"])
def test_outputs_keep_their_order_wherever_qgis_puts_them(qgis_app, first):
    """QGIS inserts a loaded layer at the layer tree's current node, which after the first
    output is in our group: the second must still land in its place, and no layer may leave
    the project on the way (a layer whose last tree node goes is removed)."""
    from qgis.core import QgsProcessingContext, QgsVectorLayer
    from qgis.PyQt.QtCore import QCoreApplication

    from terrain_sketch.gui import results

    project = clear_project()
    context = QgsProcessingContext()
    context.setProject(project)
    layers = {name: QgsVectorLayer("LineString?crs=EPSG:32611", name, "memory")
              for name in ("layout", "strokes")}
    presentation = results.Presentation("a group", "a layout", "layout", ["layout", "strokes"])
    second = "strokes" if first == "layout" else "layout"
    project.addMapLayer(layers[first])
    presentation.place(layers[first], first, context)
    project.addMapLayer(layers[second], False)
    presentation.group.insertLayer(0, layers[second])  # where QGIS would put it
    presentation.place(layers[second], second, context)
    QCoreApplication.processEvents()  # the layer tree removes orphaned layers later
    group = project.layerTreeRoot().findGroup("a group")
    assert [child.name() for child in group.children()] == ["layout", "strokes"]
    assert all(project.mapLayer(layer.id()) is layer for layer in layers.values())
    assert project.layoutManager().layoutByName("a layout") is not None
    clear_project()


def test_layers_added_after_a_run_land_outside_its_group(terrain_sketch_provider, dem_layer,
                                                         monkeypatch):
    """QGIS makes a loaded layer the Layers panel's current node and inserts the next layers
    there; our outputs are moved into the sketch's group, so the current node must not be left
    inside it, or everything added next (Summits, contours, a base map) lands in the sketch's
    group.  It goes back to what it was before the run, the DEM here."""
    import processing
    from qgis.core import QgsProject, QgsVectorLayer

    from desktop_helpers import LayersPanel
    from terrain_sketch.gui import results

    project = QgsProject.instance()
    panel = LayersPanel(project)
    monkeypatch.setattr(results, "layer_tree_view", lambda: panel.view, raising=False)
    try:
        panel.view.setCurrentLayer(dem_layer)
        processing.runAndLoadResults("terrainsketch:sketch", sketch_parameters(dem_layer))
        root = project.layerTreeRoot()
        group = root.findGroup("hills from the south")
        assert [child.name() for child in group.children()] == ["Sketch layout",
                                                                "Strokes on the map"]
        assert panel.view.currentLayer() is dem_layer
        later = QgsVectorLayer("Point?crs=EPSG:32611", "summits", "memory")
        project.addMapLayer(later)
        assert root.findLayer(later.id()).parent() is root
        assert len(group.children()) == 2
    finally:
        panel.close()


def test_a_panorama_gets_its_group_and_print_layout(terrain_sketch_provider, dem_layer):
    """The panorama is presented as the sketch is: its two outputs in one group, layout on top,
    and a print layout of the panorama's drawing."""
    import processing
    from qgis.core import QgsLayoutItemMap, QgsProject

    project = QgsProject.instance()
    centre = dem_layer.extent().center()
    processing.runAndLoadResults("terrainsketch:panorama", {
        "INPUT": dem_layer, "BAND": 1, "OBSERVER": f"{centre.x()},{centre.y()} [EPSG:32611]",
        "ANGULAR_STEP": 2.0, "OUTPUT_STROKES": "TEMPORARY_OUTPUT",
        "OUTPUT_LAYOUT": "TEMPORARY_OUTPUT"})
    root = project.layerTreeRoot()
    group = root.findGroup("hills, all round")
    assert group is not None, [c.name() for c in root.children()]
    assert [child.name() for child in group.children()] == ["Panorama layout",
                                                            "Strokes on the ground"]
    layout = project.layoutManager().layoutByName("Panorama of hills, all round")
    assert layout is not None
    maps = [item for item in layout.items() if isinstance(item, QgsLayoutItemMap)]
    drawing = project.mapLayer(group.children()[0].layerId())
    assert [layer.id() for layer in maps[0].layers()] == [drawing.id()]
    assert maps[0].extent().contains(drawing.extent())
