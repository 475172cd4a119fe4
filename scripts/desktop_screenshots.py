"""Drive a real QGIS desktop the way a new user would, and take the screenshots of docs/desktop/.

Run by scripts/desktop_screenshots.sh inside ``qgis --code`` (under xvfb, a fresh profile with
the plugin enabled); not part of the plugin.  Environment: TS_SHOTS_DEM (the demo's DEM),
TS_SHOTS_OUT (where the PNGs go), TS_SHOTS_REPORT (a JSON file of what was checked).

Steps, one after another on QGIS's event loop:
1. the DEM in the project; *Sketch terrain* opened from the Processing toolbox's algorithm at
   900 px wide: its panel must not scroll sideways; shot with Advanced closed and open;
2. *Run* clicked in that dialog: the outputs land in a group named after the DEM and view, a
   print layout is added, the message bar offers to open it; the main window shot;
3. the print layout opened in its designer and shot;
4. the sketch designer opened from its action, the +parallel slider moved, the dock shot;
5. (no pictures) the designer's Add to project, and processing.runAndLoadResults from an
   azimuth while the layer tree's current node is inside a sketch's group.
"""
import json
import os
import time
import traceback

from qgis.core import QgsApplication, QgsProject, QgsRasterLayer
from qgis.PyQt.QtCore import QPoint, Qt, QTimer
from qgis.PyQt.QtGui import QImage
from qgis.PyQt.QtWidgets import QAction, QDockWidget, QGroupBox, QPushButton, QScrollArea
from qgis.utils import iface

DEM = os.environ["TS_SHOTS_DEM"]
OUT = os.environ["TS_SHOTS_OUT"]
REPORT = os.environ["TS_SHOTS_REPORT"]
MAX_BYTES = 300_000
report = {"ok": False, "checks": {}, "shots": {}, "errors": []}
keep = {}  # references the steps need to keep alive


def check(name, value):
    report["checks"][name] = value
    return value


def save(widget, name):
    """Grab ``widget`` into OUT/name.png, made smaller (a palette, then scaled) until it is
    under MAX_BYTES."""
    path = os.path.join(OUT, name + ".png")
    image = widget.grab().toImage()
    if os.environ.get("TS_SHOTS_RAW"):
        image.save(os.path.join(os.environ["TS_SHOTS_RAW"], name + ".png"), "PNG")
    candidate = image
    for attempt in range(8):
        candidate.save(path, "PNG")
        if os.path.getsize(path) <= MAX_BYTES:
            break
        if attempt == 0:
            # 256 colours, ordered dither: UI and sketch stay crisp, the DEM's greys smooth
            candidate = image.convertToFormat(QImage.Format.Format_Indexed8,
                                              Qt.ImageConversionFlag.OrderedDither)
        else:
            candidate = candidate.scaled(candidate.size() * 0.85,
                                         Qt.AspectRatioMode.KeepAspectRatio,
                                         Qt.TransformationMode.SmoothTransformation)
    report["shots"][name] = {"path": path, "bytes": os.path.getsize(path),
                             "size": [candidate.width(), candidate.height()]}


def finish():
    with open(REPORT, "w", encoding="utf-8") as f:
        json.dump(report, f, indent=1)
    QgsProject.instance().setDirty(False)
    QgsApplication.exit(0 if report["ok"] else 1)


def step(function):
    """Run a step; any error ends the run with the traceback in the report."""
    def run():
        try:
            function()
        except Exception:  # noqa: BLE001
            report["errors"].append(traceback.format_exc())
            finish()
    return run


def later(ms, function):
    QTimer.singleShot(ms, step(function))


def wait_until(condition, then, timeout=180.0, started=None):
    started = started or time.monotonic()
    if condition():
        later(300, then)
    elif time.monotonic() - started > timeout:
        raise TimeoutError(getattr(then, "__name__", "a step"))
    else:
        QTimer.singleShot(100, step(lambda: wait_until(condition, then, timeout, started)))


# ---------------------------------------------------------------------------- 1. the dialog

@step
def start():
    window = iface.mainWindow()
    window.move(0, 0)
    window.resize(1600, 1000)
    browser = window.findChild(QDockWidget, "Browser")
    if browser is not None:  # room for the Layers panel, where the sketch's group shows
        browser.hide()
    layer = QgsRasterLayer(DEM, "jacksboro")
    check("dem_valid", layer.isValid())
    QgsProject.instance().addMapLayer(layer)
    iface.mapCanvas().setExtent(layer.extent())
    iface.mapCanvas().refresh()
    keep["layer"] = layer
    import processing

    dialog = processing.createAlgorithmDialog("terrainsketch:sketch", {"INPUT": layer.id()})
    dialog.resize(900, 760)
    dialog.show()
    keep["dialog"] = dialog
    later(1500, shoot_dialog)


def parameters_panel(dialog):
    areas = [a for a in dialog.findChildren(QScrollArea) if a.widget() is not None
             and a.isVisible() and a.widget().findChildren(QScrollArea) == []]
    return max(areas, key=lambda a: a.width()) if areas else None


def shoot_dialog():
    dialog = keep["dialog"]
    area = parameters_panel(dialog)
    scrolls = area is not None and area.horizontalScrollBar().isVisible()
    check("dialog_scrolls_sideways_at_900px", scrolls)
    if area is not None:
        check("dialog_panel_width", [area.viewport().width(),
                                     area.widget().minimumSizeHint().width()])
    save(dialog, "sketch_dialog")
    # The Advanced box opened, scrolled to it.  (Python sees QGIS's QgsCollapsibleGroupBox
    # there as a plain QGroupBox: cast it.)
    from qgis.gui import QgsCollapsibleGroupBox
    from qgis.PyQt import sip

    boxes = [sip.cast(b, QgsCollapsibleGroupBox) for b in dialog.findChildren(QGroupBox)
             if b.metaObject().className() == "QgsCollapsibleGroupBox"
             and "dvanced" in b.title()]
    check("dialog_has_advanced_box", bool(boxes))
    if boxes:
        boxes[0].setCollapsed(False)
        if area is not None:
            # its top (title, first fields) at the top of the panel
            later(300, lambda: (area.verticalScrollBar().setValue(
                boxes[0].mapTo(area.widget(), QPoint(0, 0)).y() - 8),
                later(600, shoot_advanced)))
            return
    later(300, run_from_dialog)


def shoot_advanced():
    dialog = keep["dialog"]
    area = parameters_panel(dialog)
    check("dialog_advanced_scrolls_sideways", area is not None
          and area.horizontalScrollBar().isVisible())
    save(dialog, "sketch_dialog_advanced")
    later(300, run_from_dialog)


# ---------------------------------------------------------------------------- 2. a run

def run_from_dialog():
    dialog = keep["dialog"]
    started = time.monotonic()
    keep["run_started"] = started
    dialog.runAlgorithm()  # the dialog's Run button
    project = QgsProject.instance()
    wait_until(lambda: project.layoutManager().layoutByName(
        "Sketch of jacksboro from the south") is not None, after_run)


def after_run():
    project = QgsProject.instance()
    check("run_seconds", round(time.monotonic() - keep["run_started"], 1))
    root = project.layerTreeRoot()
    group = root.findGroup("jacksboro from the south")
    check("group", group is not None and [c.name() for c in group.children()])
    check("group_unchecked", group is not None and all(
        not c.itemVisibilityChecked() for c in group.children()))
    layout = project.layoutManager().layoutByName("Sketch of jacksboro from the south")
    keep["layout"] = layout
    from qgis.core import QgsLayoutItemMap

    maps = [i for i in layout.items() if isinstance(i, QgsLayoutItemMap)]
    check("layout_map_layers", [[l.name() for l in m.layers()] for m in maps])
    buttons = [b.text() for b in iface.messageBar().findChildren(QPushButton)]
    check("message_bar_buttons", buttons)
    keep["dialog"].close()
    iface.layerTreeView().setCurrentLayer(keep["layer"])
    later(1200, lambda: (save(iface.mainWindow(), "after_run"), later(300, open_layout)))


# ---------------------------------------------------------------------------- 3. the layout

def open_layout():
    designer = iface.openLayoutDesigner(keep["layout"])
    keep["layout_designer"] = designer
    window = designer.window()
    window.resize(1400, 900)
    window.move(0, 0)
    later(1500, lambda: (designer.view().zoomFull(), later(1500, shoot_layout)))


def shoot_layout():
    designer = keep["layout_designer"]
    save(designer.window(), "print_layout")
    designer.close()
    later(800, open_designer)


# ---------------------------------------------------------------------------- 4. the designer

def open_designer():
    action = iface.mainWindow().findChild(QAction, "TerrainSketchDesignerAction")
    check("designer_action", action is not None)
    action.trigger()
    dock = iface.mainWindow().findChild(QDockWidget, "TerrainSketchDesigner")
    check("designer_dock", dock is not None and dock.isVisible())
    keep["dock"] = dock
    dock.dem.setLayer(keep["layer"])
    iface.mainWindow().resizeDocks([dock], [560], Qt.Orientation.Horizontal)
    wait_until(lambda: dock.preview.stroke_count() > 0 and not dock.engine.is_busy(),
               move_slider)


def move_slider():
    dock = keep["dock"]
    keep["strokes_before"] = dock.preview.stroke_count()
    dock.types[0].slider.setValue(dock.types[0].slider.value() + 120)
    keep["slid_at"] = time.monotonic()
    wait_until(lambda: not dock._timer.isActive() and not dock.engine.is_busy()
               and dock.preview.stroke_count() != keep["strokes_before"], shoot_designer)


def shoot_designer():
    dock = keep["dock"]
    check("designer_strokes", [keep["strokes_before"], dock.preview.stroke_count()])
    check("designer_status", dock.status.text())
    python = dock.findChild(QWidget_type(), "python_group")
    if python is not None:
        python.setCollapsed(False)
    iface.messageBar().clearWidgets()  # the run's message, shown in after_run.png
    later(800, lambda: (save(iface.mainWindow(), "designer"), save(dock, "designer_dock"),
                        later(300, add_from_designer)))


# ---------------------------------------------------------------------------- 5. no pictures

def add_from_designer():
    """The designer's Add to project, then processing.runAndLoadResults from an azimuth with
    the layer tree's current node inside a sketch's group: each lands in its own group."""
    dock = keep["dock"]
    outcome = []
    dock.added.connect(lambda ok, results: outcome.append(ok))
    keep["added"] = outcome
    dock.add_button.click()
    wait_until(lambda: outcome, run_and_load)


def run_and_load():
    import processing

    project = QgsProject.instance()
    root = project.layerTreeRoot()
    check("designer_added", keep["added"] == [True] and root.findGroup(
        "jacksboro from the south (2)") is not None and [
            c.name() for c in root.findGroup("jacksboro from the south (2)").children()])
    group = root.findGroup("jacksboro from the south")
    iface.layerTreeView().setCurrentIndex(iface.layerTreeView().layerTreeModel().node2index(
        group.children()[0]))
    processing.runAndLoadResults("terrainsketch:sketch", dict(
        keep["dock"].parameters(), INPUT=keep["layer"].id(), VIEW=4, AZIMUTH=225.0))
    seen = root.findGroup("jacksboro from azimuth 225")
    check("run_and_load_results", seen is not None and [c.name() for c in seen.children()])
    check("run_and_load_results_layout", project.layoutManager().layoutByName(
        "Sketch of jacksboro from azimuth 225") is not None)
    check("layers_in_project", len(project.mapLayers()))
    done()


def QWidget_type():  # noqa: N802 -- a lazy import for the collapsible box's class
    from qgis.gui import QgsCollapsibleGroupBox

    return QgsCollapsibleGroupBox


def done():
    checks = report["checks"]
    report["ok"] = bool(
        checks.get("dem_valid") and not checks.get("dialog_scrolls_sideways_at_900px")
        and not checks.get("dialog_advanced_scrolls_sideways")
        and checks.get("group") == ["Sketch layout", "Strokes on the map"]
        and checks.get("group_unchecked") and checks.get("layout_map_layers") == [["Sketch layout"]]
        and checks.get("designer_dock")
        and checks.get("designer_added") == ["Sketch layout", "Strokes on the map"]
        and checks.get("run_and_load_results") == ["Sketch layout", "Strokes on the map"]
        and checks.get("run_and_load_results_layout") and checks.get("layers_in_project") == 7
        and all(s["bytes"] <= MAX_BYTES for s in report["shots"].values()))
    finish()


os.makedirs(OUT, exist_ok=True)
QTimer.singleShot(2500, start)
