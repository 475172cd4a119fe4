"""A sketch's outputs as the desktop user sees them: one layer group and a print layout.

When a sketch (or a panorama) runs in QGIS -- the toolbox dialog, ``processing.runAndLoadResults``,
the sketch designer -- its output layers go into one group named after the DEM and the view, and
a print layout named after the sketch is added to the project (*Project > Layouts*): an A4 page
with the sketch's title and a map that holds the layout layer alone on white, fitted to it, ready
for labels and export.  The main map is not cluttered: the layout layer lives in the DEM's CRS
from the DEM's south edge, so drawn there it would lie across the DEM, and the strokes are a
tangle of hatching on the map; both start unchecked, one click away.  A message bar button opens
the print layout.

All of it happens in layer post-processors, which QGIS runs only when it loads the outputs into
a project: headless runs (``qgis_process``, ``processing.run``) are untouched.

One call from an algorithm's ``postProcessAlgorithm``, after its styles are set (it keeps
the post-processor already there and runs it first)::

    results.present(context, layout_id, [layout_id, strokes_id],
                    *results.sketch_names(dem_name, view_name), feedback)
"""
from qgis.core import (
    Qgis,
    QgsFillSymbol,
    QgsLayoutItemLabel,
    QgsLayoutItemMap,
    QgsLayoutPoint,
    QgsLayoutSize,
    QgsPrintLayout,
    QgsProcessingLayerPostProcessorInterface,
    QgsProject,
    QgsRectangle,
    QgsUnitTypes,
)
from qgis.PyQt.QtCore import QCoreApplication, QModelIndex
from qgis.PyQt.QtGui import QColor, QFont

from ..algorithms.export_layout import fitted_extent

if hasattr(QgsUnitTypes, "LayoutMillimeters"):
    MILLIMETRES = QgsUnitTypes.LayoutMillimeters
else:  # QGIS 4: Qgis.LayoutUnit
    MILLIMETRES = Qgis.LayoutUnit.Millimeters

PAGE_WIDTH, PAGE_HEIGHT = 297.0, 210.0  # A4 landscape, mm
MARGIN = 10.0
TITLE_HEIGHT = 14.0
TITLE_POINTS = 20
MESSAGE_SECONDS = 20


def tr(text):
    return QCoreApplication.translate("TerrainSketch", text)


def sketch_names(dem_name, view_name):
    """(group name, layout name) of a sketch of ``dem_name`` seen from ``view_name`` ('south',
    'azimuth 225', ...)."""
    seen = tr("{0} from the {1}").format(dem_name, view_name) if not view_name.startswith(
        "azimuth") else tr("{0} from {1}").format(dem_name, view_name)
    return seen, tr("Sketch of {0}").format(seen)


def panorama_names(dem_name, azimuth, field_of_view):
    """(group name, layout name) of a panorama of ``dem_name`` looking towards ``azimuth``
    (degrees) over ``field_of_view`` degrees."""
    seen = (tr("{0}, all round").format(dem_name) if field_of_view >= 360 else
            tr("{0}, towards {1:g} degrees").format(dem_name, azimuth))
    return seen, tr("Panorama of {0}").format(seen)


def present(context, layout_id, output_ids, group_name, layout_name, feedback=None):
    """Register the desktop presentation of one run's outputs.

    layout_id: the destination id of the layout output (it gets the print layout); output_ids:
    every output to go into the group, top first (the layout among them).  Does nothing for
    outputs QGIS will not load (headless runs)."""
    loaded = [i for i in output_ids if i and context.willLoadLayerOnCompletion(i)]
    if not loaded:
        return None
    presentation = Presentation(group_name, layout_name, layout_id, loaded,
                                panel=LayersPanelFocus(layer_tree_view()))
    for dest_id in loaded:
        details = context.layerToLoadOnCompletionDetails(dest_id)
        details.setPostProcessor(OutputPostProcessor.create(
            presentation, dest_id, details.postProcessor()))
    return presentation


class OutputPostProcessor(QgsProcessingLayerPostProcessorInterface):
    """Runs the post-processor that was there (the style), then files the layer."""

    instances = []  # QGIS does not own Python post-processors: keep them alive

    def __init__(self, presentation, dest_id, chained):
        super().__init__()
        self.presentation = presentation
        self.dest_id = dest_id
        self.chained = chained

    @classmethod
    def create(cls, presentation, dest_id, chained):
        processor = cls(presentation, dest_id, chained)
        cls.instances.append(processor)
        return processor

    def postProcessLayer(self, layer, context, feedback):  # noqa: N802 (QGIS's name)
        # Nothing may escape: QGIS 3.30+ calls post-processors with the layer tree's updates
        # switched off and switches them on only after the last one returns.
        try:
            if self.chained is not None:
                self.chained.postProcessLayer(layer, context, feedback)
            self.presentation.place(layer, self.dest_id, context, feedback)
        except Exception as error:  # noqa: BLE001 -- reported, never raised
            if feedback is not None:
                feedback.reportError(tr("Terrain Sketch could not arrange {0}: {1}").format(
                    layer.name() if layer is not None else self.dest_id, error))


class Presentation:
    """The group and print layout of one run, made as its layers arrive."""

    def __init__(self, group_name, layout_name, layout_id, output_ids, panel=None):
        self.group_name = group_name
        self.layout_name = layout_name
        self.layout_id = layout_id
        self.order = list(output_ids)
        self.group = None
        self.layout = None
        self.layers = {}
        self.panel = panel  # LayersPanelFocus, or None (headless, tests)

    def place(self, layer, dest_id, context, feedback=None):
        project = context.project() or QgsProject.instance()
        root = project.layerTreeRoot()
        node = root.findLayer(layer.id())
        if node is None:
            return
        if self.group is None:
            self.group = root.insertGroup(0, unique_name(
                self.group_name, [g.name() for g in root.findGroups()]))
            self.group.setExpanded(True)
        self.layers[dest_id] = layer
        # QGIS may have put the layer anywhere, our group included (it inserts at the layer
        # tree's current node): put a copy of its node after the outputs that come before it,
        # whatever order QGIS loads them in, then take the old node out (in that order: a layer
        # whose last node goes leaves the project).
        earlier = {self.layers[other].id() for other in self.order[:self.order.index(dest_id)]
                   if other in self.layers}
        children = self.group.children()
        index = 1 + max([n for n, child in enumerate(children)
                         if getattr(child, "layerId", lambda: None)() in earlier], default=-1)
        moved = node.clone()
        moved.setItemVisibilityChecked(False)
        self.group.insertChildNode(index, moved)
        node.parent().removeChildNode(node)
        if self.panel is not None:
            self.panel.leave(self.group)
        if dest_id == self.layout_id:
            self.layout = add_print_layout(project, layer, self.layout_name, self.group.name())
            announce(self.layout, feedback)


def layer_tree_view():
    """The desktop's Layers panel (a QgsLayerTreeView), or None: headless, or a test's stub
    interface."""
    try:
        from qgis.gui import QgsLayerTreeView
        from qgis.utils import iface
    except ImportError:
        return None
    method = getattr(iface, "layerTreeView", None) if iface is not None else None
    view = method() if callable(method) else None
    return view if isinstance(view, QgsLayerTreeView) else None


class LayersPanelFocus:
    """Keeps the Layers panel's current node out of a sketch's group.

    QGIS makes a loaded layer the current node and inserts every layer added next at the
    current node (into a current group, else above the current layer in its group).  Our
    outputs are moved into the sketch's group, and the current node follows them there; left
    so, Summits, contours, a base map -- whatever the user adds next -- would land inside the
    sketch's group.  So the current node goes back to the one before the run (the DEM, usually)
    or, if that is gone or inside the group, to none (new layers then go on top)."""

    def __init__(self, view):
        self.view = view
        self.before = None  # a layer id, or a group node
        node = view.currentNode() if view is not None else None
        if node is not None:
            self.before = node.layerId() if hasattr(node, "layerId") else node

    def leave(self, group):
        from qgis.PyQt import sip

        view = self.view
        if view is None or sip.isdeleted(view) or sip.isdeleted(group):
            return
        current = view.currentNode()
        if current is None or not _inside(current, group):
            return
        root = _root_of(group)
        before = self.before
        if isinstance(before, str):
            before = root.findLayer(before) if root is not None else None
        elif before is not None and sip.isdeleted(before):
            before = None
        if before is not None and not _inside(before, group) and _root_of(before) is root:
            if hasattr(before, "layerId"):
                view.setCurrentLayer(before.layer())
                return
            index = view.node2index(before) if hasattr(view, "node2index") else None
            if index is not None and index.isValid():
                view.setCurrentIndex(index)
                return
        view.setCurrentIndex(QModelIndex())  # no current node


def _inside(node, group):
    while node is not None:
        if node is group:
            return True
        node = node.parent()
    return False


def _root_of(node):
    while node is not None and node.parent() is not None:
        node = node.parent()
    return node


def unique_name(name, taken):
    taken = set(taken)
    if name not in taken:
        return name
    n = 2
    while "{0} ({1})".format(name, n) in taken:
        n += 1
    return "{0} ({1})".format(name, n)


def fitted_size(extent, width, height):
    """(w, h) in mm of a map of ``extent``'s shape inside a width x height box."""
    if extent.isEmpty() or extent.width() <= 0 or extent.height() <= 0:
        return width, height
    shape = extent.width() / extent.height()
    if shape >= width / height:
        return width, width / shape
    return height * shape, height


def padded(extent):
    """The extent with a hair of room, so strokes on its edge are not cut in half."""
    pad = 0.005 * max(extent.width(), extent.height())
    return QgsRectangle(extent.xMinimum() - pad, extent.yMinimum() - pad,
                        extent.xMaximum() + pad, extent.yMaximum() + pad)


def add_print_layout(project, layer, name, title):
    """A print layout named ``name`` (made unique) in ``project``: an A4 landscape page, the
    ``title`` on top and a map of ``layer`` alone on white, of the layer's shape; returns it."""
    manager = project.layoutManager()
    layout = QgsPrintLayout(project)
    layout.initializeDefaults()
    layout.setName(unique_name(name, [item.name() for item in manager.layouts()]))
    page = layout.pageCollection().page(0)
    page.setPageSize(QgsLayoutSize(PAGE_WIDTH, PAGE_HEIGHT, MILLIMETRES))
    page.setPageStyleSymbol(QgsFillSymbol.createSimple(
        {"color": "255,255,255,255", "outline_style": "no"}))

    label = QgsLayoutItemLabel(layout)
    label.setText(title)
    font = QFont()
    font.setPointSize(TITLE_POINTS)
    if hasattr(label, "setTextFormat"):  # QGIS >= 3.24; setFont goes in QGIS 4
        text_format = label.textFormat()
        text_format.setFont(font)
        text_format.setSize(TITLE_POINTS)
        label.setTextFormat(text_format)
    else:
        label.setFont(font)
    layout.addLayoutItem(label)
    label.attemptMove(QgsLayoutPoint(MARGIN, MARGIN, MILLIMETRES))
    label.attemptResize(QgsLayoutSize(PAGE_WIDTH - 2 * MARGIN, TITLE_HEIGHT, MILLIMETRES))

    item = QgsLayoutItemMap(layout)
    item.setFrameEnabled(False)
    item.setBackgroundEnabled(True)
    item.setBackgroundColor(QColor(255, 255, 255))
    layout.addLayoutItem(item)  # first: sizes convert through the layout's units
    extent = padded(layer.extent())
    box_width = PAGE_WIDTH - 2 * MARGIN
    box_height = PAGE_HEIGHT - 3 * MARGIN - TITLE_HEIGHT
    width, height = fitted_size(extent, box_width, box_height)
    item.attemptMove(QgsLayoutPoint(MARGIN + (box_width - width) / 2,
                                    2 * MARGIN + TITLE_HEIGHT, MILLIMETRES))
    item.attemptResize(QgsLayoutSize(width, height, MILLIMETRES))
    item.setCrs(layer.crs())
    item.setLayers([layer])
    item.setKeepLayerSet(True)
    if not extent.isEmpty():
        # The extent enlarged to the map's exact shape: setExtent then keeps the map's size.
        item.setExtent(fitted_extent(layer.extent(), width, height))  # pads as padded()
    manager.addLayout(layout)
    return layout


def announce(layout, feedback=None):
    """'Print layout ... added' in the QGIS message bar, with a button that opens it."""
    if feedback is not None:
        feedback.pushInfo(tr("Print layout '{0}' added (Project > Layouts).").format(
            layout.name()))
    try:
        from qgis.utils import iface
    except ImportError:
        return
    if iface is None or not hasattr(iface, "messageBar"):
        return
    bar = iface.messageBar()
    text = tr("print layout '{0}' added (Project > Layouts)").format(layout.name())
    if not hasattr(bar, "createMessage") or not hasattr(iface, "openLayoutDesigner"):
        bar.pushMessage(tr("Terrain sketch"), text, Qgis.MessageLevel.Info, MESSAGE_SECONDS)
        return
    from qgis.PyQt.QtWidgets import QPushButton

    message = bar.createMessage(tr("Terrain sketch"), text)
    button = QPushButton(tr("Open print layout"), message)
    button.setObjectName("TerrainSketchOpenLayout")
    button.clicked.connect(lambda _=False: open_layout(layout))
    message.layout().addWidget(button)
    bar.pushWidget(message, Qgis.MessageLevel.Info, MESSAGE_SECONDS)


def open_layout(layout):
    """Open ``layout`` in its layout designer (nothing if it was deleted meanwhile)."""
    from qgis.PyQt import sip
    from qgis.utils import iface

    if iface is not None and layout is not None and not sip.isdeleted(layout):
        iface.openLayoutDesigner(layout)
