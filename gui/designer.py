"""The sketch designer: a dock where a sketch is tuned live and then added to the project.

The cartographer picks a DEM and a view and moves the four stroke types' tolerance sliders; the
preview redraws as they move.  Changes are debounced to at most one request per 200 ms (the
first of a burst at once, the last when the 200 ms end, so a dragged slider redraws as it moves
and its last position is always drawn); a ``PreviewTask`` computes what changed off the GUI
thread (``preview_engine``): the first rating of a DEM with progress, after that only the type
whose slider moved.  *Add to project* runs ``terrainsketch:sketch`` with the
same parameters in the background, so the result is the algorithm's, reproducible, and lands as
every desktop sketch does (a layer group and a print layout, ``results``); the equivalent
``processing.run`` call is shown for copying.

The designer's state is one ``sketch_parameters.SketchSettings``, the object the algorithm reads
its parameters into: the designer cannot offer a choice the algorithm does not know.
"""
import math

from qgis.core import (
    Qgis,
    QgsApplication,
    QgsMapLayerProxyModel,
    QgsProcessing,
    QgsProcessingAlgRunnerTask,
    QgsProcessingContext,
    QgsProcessingFeedback,
    QgsProcessingOutputLayerDefinition,
    QgsProject,
)
from qgis.gui import (
    QgsCollapsibleGroupBox,
    QgsDockWidget,
    QgsDoubleSpinBox,
    QgsMapLayerComboBox,
    QgsRasterBandComboBox,
)
from qgis.PyQt.QtCore import QCoreApplication, Qt, QTimer, pyqtSignal
from qgis.PyQt.QtGui import QFontDatabase, QGuiApplication
from qgis.PyQt.QtWidgets import (
    QButtonGroup,
    QCheckBox,
    QComboBox,
    QDial,
    QGridLayout,
    QHBoxLayout,
    QLabel,
    QPlainTextEdit,
    QProgressBar,
    QPushButton,
    QSizePolicy,
    QSlider,
    QToolButton,
    QVBoxLayout,
    QWidget,
)

from ..algorithms import common_parameters as common
from ..algorithms import sketch_parameters as sp
from ..core import azimuth as core_azimuth
from ..core import corecells, sketch, views
from .preview import SketchPreview
from .preview_engine import PreviewEngine, PreviewRequest

DEBOUNCE_MS = 200
SLIDER_STEPS = 1000
SLIDER_MAX_SHARE = 10.0  # per cent at the slider's end; the box beside it goes to 100
SIDES = ((views.SOUTH, "South", 180.0), (views.WEST, "West", 270.0),
         (views.NORTH, "North", 0.0), (views.EAST, "East", 90.0))
if hasattr(Qgis, "LayerFilter"):  # QGIS >= 3.34 (and 4)
    RASTER_LAYERS = Qgis.LayerFilter.RasterLayer
else:
    RASTER_LAYERS = QgsMapLayerProxyModel.Filter.RasterLayer


def tr(text):
    return QCoreApplication.translate("TerrainSketch", text)


def share_to_slider(share):
    """Slider position of a share: quadratic, so the small shares sketches use get most of the
    slider (2.5 % at the middle of a 0-10 % slider)."""
    fraction = min(max(share / SLIDER_MAX_SHARE, 0.0), 1.0)
    return int(round(SLIDER_STEPS * math.sqrt(fraction)))


def slider_to_share(position):
    return SLIDER_MAX_SHARE * (position / SLIDER_STEPS) ** 2


def dial_to_azimuth(value):
    """QDial with wrapping puts 0 at the bottom and grows clockwise; the dial shows where the
    viewer stands, so its bottom is the south (azimuth 180)."""
    return (value + 180) % 360


def azimuth_to_dial(azimuth):
    return int(round(azimuth + 180)) % 360


class TypeRow:
    """One stroke type's draw toggle, tolerance slider and share box."""

    def __init__(self, index, parent):
        key = corecells.TYPE_KEYS[index]
        self.index = index
        self.draw = QCheckBox(corecells.TYPES[index], parent)
        self.draw.setObjectName("draw_" + key)
        self.draw.setChecked(True)
        self.draw.setToolTip(tr("Draw the {0} strokes: {1}.").format(
            corecells.TYPES[index], tr(common.TYPE_MEANINGS[index])))
        self.slider = QSlider(Qt.Orientation.Horizontal, parent)
        self.slider.setObjectName("slider_" + key)
        self.slider.setRange(0, SLIDER_STEPS)
        self.slider.setToolTip(tr("Share of the valid cells that become {0} core cells: "
                                  "left fewer, stronger strokes; right more.").format(
                                      corecells.TYPES[index]))
        self.share = QgsDoubleSpinBox(parent)
        self.share.setObjectName("share_" + key)
        self.share.setRange(0.0, 100.0)
        self.share.setDecimals(2)
        self.share.setSingleStep(0.1)
        self.share.setSuffix(" %")
        self.share.setClearValue(corecells.THESIS_SHARES[index])
        self.share.setToolTip(tr("The share in per cent (the thesis: {0:g} %).").format(
            corecells.THESIS_SHARES[index]))
        self.set_share(corecells.THESIS_SHARES[index])
        self.slider.valueChanged.connect(self._slid)
        self.share.valueChanged.connect(self._typed)
        self.draw.toggled.connect(self._toggled)
        self.changed = None  # set by the designer

    def set_share(self, share):
        for widget in (self.slider, self.share):
            widget.blockSignals(True)
        self.share.setValue(share)
        self.slider.setValue(share_to_slider(share))
        for widget in (self.slider, self.share):
            widget.blockSignals(False)

    def _slid(self, position):
        self.share.blockSignals(True)
        self.share.setValue(round(slider_to_share(position), 2))
        self.share.blockSignals(False)
        self._notify()

    def _typed(self, value):
        self.slider.blockSignals(True)
        self.slider.setValue(share_to_slider(value))
        self.slider.blockSignals(False)
        self._notify()

    def _toggled(self, on):
        self.slider.setEnabled(on)
        self.share.setEnabled(on)
        self._notify()

    def _notify(self):
        if self.changed is not None:
            self.changed()


class SketchDesigner(QgsDockWidget):
    """The dock (objectName ``TerrainSketchDesigner``); see the module."""

    OBJECT_NAME = "TerrainSketchDesigner"
    added = pyqtSignal(bool, dict)  # an Add to project run ended: ok, its results

    def __init__(self, iface=None, parent=None, project=None):
        super().__init__(tr("Terrain sketch designer"), parent)
        self.setObjectName(self.OBJECT_NAME)
        self.iface = iface
        self.project = project or QgsProject.instance()
        self.engine = PreviewEngine(self, self.project)
        self._runs = []  # Add to project runs in flight: (task, alg, context, feedback)
        self.last_added = None  # results of the last Add to project
        self._azimuth = 180.0
        self._timer = QTimer(self)
        self._timer.setSingleShot(True)
        self._timer.setInterval(DEBOUNCE_MS)
        self._timer.timeout.connect(self._window_ended)
        self._pending = False
        self._build()
        self.engine.previewReady.connect(self._show_preview)
        self.engine.previewFailed.connect(self._show_failure)
        self.engine.progressChanged.connect(lambda value: self.progress.setValue(int(value)))
        self.engine.busyChanged.connect(self._busy)
        # A layer leaving the project takes its cached DEM, ratings and view stages along.
        self.project.layersRemoved.connect(self._layers_removed)
        self._update_call()  # the first preview is asked for when the dock is shown

    # ------------------------------------------------------------------ the widgets

    def _build(self):
        body = QWidget(self)
        layout = QVBoxLayout(body)
        layout.setContentsMargins(6, 6, 6, 6)

        grid = QGridLayout()
        grid.setColumnStretch(1, 1)
        self.dem = QgsMapLayerComboBox(body)
        self.dem.setObjectName("dem")
        self.dem.setFilters(RASTER_LAYERS)
        self.dem.setToolTip(tr("The DEM to sketch (a raster layer of the project)."))
        self.band = QgsRasterBandComboBox(body)
        self.band.setObjectName("band")
        self.band.setLayer(self.dem.currentLayer())
        self.z_factor = QgsDoubleSpinBox(body)
        self.z_factor.setObjectName("z_factor")
        self.z_factor.setRange(0.0001, 10000.0)
        self.z_factor.setDecimals(4)
        self.z_factor.setValue(1.0)
        self.z_factor.setClearValue(1.0)
        self.z_factor.setToolTip(tr("Multiplies the elevations to bring them to metres: 1 for "
                                    "metres, 0.3048 for feet."))
        self.metric = QComboBox(body)
        self.metric.setObjectName("metric")
        self.metric.addItems([tr(label) for label in common.METRIC_LABELS])
        self.metric.setToolTip(tr("How a cell's importance on its profile is measured; a "
                                  "new metric rates the DEM again."))
        grid.addWidget(QLabel(tr("DEM"), body), 0, 0)
        grid.addWidget(self.dem, 0, 1, 1, 3)
        grid.addWidget(QLabel(tr("Band"), body), 1, 0)
        grid.addWidget(self.band, 1, 1)
        grid.addWidget(QLabel(tr("Z factor"), body), 1, 2)
        grid.addWidget(self.z_factor, 1, 3)
        grid.addWidget(QLabel(tr("Metric"), body), 2, 0)
        grid.addWidget(self.metric, 2, 1, 1, 3)
        layout.addLayout(grid)

        view_row = QHBoxLayout()
        view_row.addWidget(QLabel(tr("View from"), body))
        self.dial = QDial(body)
        self.dial.setObjectName("azimuth_dial")
        self.dial.setRange(0, 359)
        self.dial.setWrapping(True)
        self.dial.setNotchesVisible(True)
        self.dial.setNotchTarget(8.0)
        self.dial.setFixedSize(56, 56)
        self.dial.setValue(azimuth_to_dial(self._azimuth))
        self.dial.setToolTip(tr("Where the viewer stands, as on the map: the bottom is the "
                                "south. Close to a side it snaps onto it."))
        self.dial.valueChanged.connect(self._dial_moved)
        view_row.addWidget(self.dial)
        self.sides = QButtonGroup(self)
        sides_box = QGridLayout()
        sides_box.setSpacing(2)
        for n, (side, name, azimuth) in enumerate(SIDES):
            button = QToolButton(body)
            button.setObjectName("view_" + name.lower())
            button.setText(tr(name))
            button.setCheckable(True)
            button.setSizePolicy(QSizePolicy.Policy.Expanding, QSizePolicy.Policy.Fixed)
            self.sides.addButton(button, side)
            sides_box.addWidget(button, n // 2, n % 2)
        self.sides.button(views.SOUTH).setChecked(True)
        self.sides.buttonClicked.connect(self._side_clicked)
        view_row.addLayout(sides_box, 1)
        self.azimuth = QgsDoubleSpinBox(body)
        self.azimuth.setObjectName("azimuth")
        self.azimuth.setRange(0.0, 359.9)
        self.azimuth.setDecimals(1)
        self.azimuth.setWrapping(True)
        self.azimuth.setShowClearButton(False)
        self.azimuth.setSuffix(" °")
        self.azimuth.setValue(self._azimuth)
        self.azimuth.setToolTip(tr("Azimuth the viewer looks from, degrees clockwise from north "
                                   "(180: from the south). Other than the four sides, the DEM is "
                                   "resampled across the line of sight and rated once more."))
        self.azimuth.valueChanged.connect(self._azimuth_typed)
        view_row.addWidget(self.azimuth)
        layout.addLayout(view_row)

        strokes = QGridLayout()
        strokes.setColumnStretch(1, 1)
        strokes.addWidget(QLabel(tr("<b>Strokes</b>: share of the valid cells"), body),
                          0, 0, 1, 3)
        self.types = []
        for i in range(len(corecells.TYPES)):
            row = TypeRow(i, body)
            row.changed = self._changed
            strokes.addWidget(row.draw, i + 1, 0)
            strokes.addWidget(row.slider, i + 1, 1)
            strokes.addWidget(row.share, i + 1, 2)
            self.types.append(row)
        layout.addLayout(strokes)

        drawing = QGridLayout()
        self.exaggeration = QgsDoubleSpinBox(body)
        self.exaggeration.setObjectName("vertical_exaggeration")
        self.exaggeration.setRange(0.0, 100.0)
        self.exaggeration.setDecimals(2)
        self.exaggeration.setValue(3.0)
        self.exaggeration.setClearValue(3.0)
        self.exaggeration.setToolTip(tr("Multiplies the heights in the drawing (the thesis: 3)."))
        self.separation = QgsDoubleSpinBox(body)
        self.separation.setObjectName("separation")
        self.separation.setRange(0.0, 1e7)
        self.separation.setDecimals(2)
        self.separation.setSpecialValueText(tr("automatic"))
        self.separation.setClearValue(0.0)
        self.separation.setToolTip(tr("The vertical offset between neighbouring profiles, in "
                                      "map units; automatic: a fifth of the cell size."))
        drawing.setColumnStretch(1, 1)
        drawing.addWidget(QLabel(tr("Vertical exaggeration"), body), 0, 0)
        drawing.addWidget(self.exaggeration, 0, 1)
        drawing.addWidget(QLabel(tr("Profile separation"), body), 1, 0)
        drawing.addWidget(self.separation, 1, 1)
        layout.addLayout(drawing)

        self.preview = SketchPreview(body)
        self.preview.setSizePolicy(QSizePolicy.Policy.Expanding, QSizePolicy.Policy.Expanding)
        layout.addWidget(self.preview, 1)
        self.progress = QProgressBar(body)
        self.progress.setObjectName("progress")
        self.progress.setRange(0, 100)
        self.progress.setVisible(False)
        layout.addWidget(self.progress)
        self.status = QLabel(body)
        self.status.setObjectName("status")
        self.status.setWordWrap(True)
        self.status.setTextFormat(Qt.TextFormat.RichText)
        layout.addWidget(self.status)

        buttons = QHBoxLayout()
        self.add_button = QPushButton(tr("Add to project"), body)
        self.add_button.setObjectName("add_to_project")
        self.add_button.setToolTip(tr("Run 'Sketch terrain' with these parameters: its layers "
                                      "go into a group, its drawing into a print layout."))
        self.add_button.clicked.connect(self.add_to_project)
        self.copy_button = QPushButton(tr("Copy Python"), body)
        self.copy_button.setObjectName("copy_python")
        self.copy_button.setToolTip(tr("Copy the equivalent processing.run call."))
        self.copy_button.clicked.connect(self.copy_call)
        buttons.addWidget(self.add_button)
        buttons.addWidget(self.copy_button)
        buttons.addStretch(1)
        layout.addLayout(buttons)

        python = QgsCollapsibleGroupBox(tr("The same sketch in Python"), body)
        python.setObjectName("python_group")
        python_layout = QVBoxLayout(python)
        self.call = QPlainTextEdit(python)
        self.call.setObjectName("python_call")
        self.call.setReadOnly(True)
        self.call.setFont(QFontDatabase.systemFont(QFontDatabase.SystemFont.FixedFont))
        self.call.setMaximumHeight(110)
        python_layout.addWidget(self.call)
        python.setCollapsed(True)
        layout.addWidget(python)
        self.setWidget(body)

        self.dem.layerChanged.connect(self._dem_changed)
        for widget in (self.band,):
            widget.bandChanged.connect(self._changed)
        self.metric.currentIndexChanged.connect(self._changed)
        for spin in (self.z_factor, self.exaggeration, self.separation):
            spin.valueChanged.connect(self._changed)

    # ------------------------------------------------------------------ state

    def layer(self):
        return self.dem.currentLayer()

    def settings(self):
        """The designer's choices as the algorithm reads them (sketch_parameters)."""
        layer = self.layer()
        params = sketch.SketchParams(
            tolerance_mode=sketch.SHARE,
            draw=tuple(row.draw.isChecked() for row in self.types),
            tolerances=tuple(float(row.share.value()) for row in self.types),
            vertical_exaggeration=float(self.exaggeration.value()),
            separation=float(self.separation.value()))
        settings = sp.SketchSettings(
            dem=layer.id() if layer is not None else None,
            band=self.band.currentBand() if self.band.currentBand() > 0 else 1,
            metric=self.metric.currentIndex(), z_factor=float(self.z_factor.value()),
            params=params)
        return settings.with_view(azimuth=self._azimuth)

    def parameters(self, strokes=QgsProcessing.TEMPORARY_OUTPUT,
                   layout=QgsProcessing.TEMPORARY_OUTPUT):
        """The parameter dict of ``terrainsketch:sketch`` for what the designer shows."""
        return sp.to_parameters(self.settings(), strokes, layout)

    def python_call(self):
        """The equivalent processing.run call (the DEM by its source)."""
        values = self.parameters()
        layer = self.layer()
        if layer is not None:
            values[common.INPUT] = layer.source()
        return sp.python_call(values)

    # ------------------------------------------------------------------ view controls

    def _set_azimuth(self, azimuth):
        self._azimuth = azimuth % 360.0
        for widget in (self.dial, self.azimuth):
            widget.blockSignals(True)
        self.dial.setValue(azimuth_to_dial(self._azimuth))
        self.azimuth.setValue(self._azimuth)
        for widget in (self.dial, self.azimuth):
            widget.blockSignals(False)
        side = core_azimuth.cardinal_view(self._azimuth)  # None between the sides
        self.sides.setExclusive(False)
        for view, _, _ in SIDES:
            self.sides.button(view).setChecked(view == side)
        self.sides.setExclusive(True)

    def _side_clicked(self, button):
        for view, _, azimuth in SIDES:
            if self.sides.button(view) is button:
                self._set_azimuth(azimuth)
        self._changed()

    def _dial_moved(self, value):
        # The dial moves in whole degrees; close to a side it snaps onto it.
        azimuth = float(dial_to_azimuth(value))
        for _, _, side_azimuth in SIDES:
            if abs((azimuth - side_azimuth + 180.0) % 360.0 - 180.0) <= 2.0:
                azimuth = side_azimuth
        self._set_azimuth(azimuth)
        self._changed()

    def _azimuth_typed(self, value):
        self._set_azimuth(value)
        self._changed()

    # ------------------------------------------------------------------ preview

    def _layers_removed(self, layer_ids):
        for layer_id in layer_ids:
            self.engine.forget(layer_id)

    def _dem_changed(self, layer):
        self.band.setLayer(layer)
        self._changed()

    def _changed(self, *args):
        self._update_call()
        self._schedule()

    def _schedule(self):
        # At most one request per DEBOUNCE_MS: the first change of a burst is asked for at
        # once (a click or a typed value redraws without waiting), later ones within the window
        # are gathered and the last is asked for when it ends; so a dragged slider redraws as
        # it moves and its last position is always drawn.  (The engine also coalesces requests
        # made while it computes.)
        if self._timer.isActive():
            self._pending = True
            return
        self._pending = False
        self._timer.start()
        self.refresh()

    def _window_ended(self):
        if self._pending:
            self._pending = False
            self._timer.start()
            self.refresh()

    def refresh(self):
        """Ask for the preview of the current settings now (nothing while closed)."""
        if self.isHidden():
            return
        layer = self.layer()
        if layer is None:
            self.preview.clear()
            self.status.setText(tr("Add a DEM (a raster layer) to the project to sketch it."))
            return
        self.engine.request(PreviewRequest(layer.id(), layer.source(), self.settings()))

    def _busy(self, busy):
        self.progress.setVisible(busy)
        if busy:
            self.progress.setValue(0)
            if not self.preview.stroke_count():
                self.status.setText(tr("Rating the DEM: every cell along its row and its "
                                       "column (once per DEM and metric)..."))

    def _show_preview(self, result):
        self.preview.show_lines(result.lines)
        text = tr("{0:,} strokes ({1:,} visible pieces), computed in {2:.2f} s").format(
            self.preview.stroke_count(), self.preview.piece_count(), result.seconds)
        if "rating" in result.stages:
            text += tr("; the rating is kept for the next changes")
        unit = "m²" if self.metric.currentIndex() == 0 else "m"
        for row, stats in zip(self.types, result.stats):
            row.share.setToolTip(tr("{0} % of the valid cells: {1:,} core cells, tolerance "
                                    "{2:.4g} {3} (the thesis's share: {4:g} %).").format(
                row.share.value(), stats.n_core, stats.tolerance, unit,
                corecells.THESIS_SHARES[row.index]))
        for warning in result.warnings:
            text += "<br>" + warning
        self.status.setText(text)

    def _show_failure(self, message):
        self.preview.clear()
        self.status.setText(tr("No preview: {0}").format(message))

    # ------------------------------------------------------------------ Python and the project

    def _update_call(self):
        self.call.setPlainText(self.python_call())

    def copy_call(self):
        QGuiApplication.clipboard().setText(self.python_call())

    def add_to_project(self):
        """Run ``terrainsketch:sketch`` with the designer's parameters in the background; the
        results land in the project as any desktop run's (a group and a print layout).
        Returns the task (None when there is nothing to run)."""
        layer = self.layer()
        if layer is None:
            self.status.setText(tr("Choose a DEM first."))
            return None
        project = self.project
        parameters = self.parameters(
            QgsProcessingOutputLayerDefinition(QgsProcessing.TEMPORARY_OUTPUT, project),
            QgsProcessingOutputLayerDefinition(QgsProcessing.TEMPORARY_OUTPUT, project))
        alg = QgsApplication.processingRegistry().createAlgorithmById(sp.ALGORITHM_ID)
        if alg is None:
            self.status.setText(tr("The algorithm {0} is not registered.").format(
                sp.ALGORITHM_ID))
            return None
        context = QgsProcessingContext()
        context.setProject(project)
        feedback = _RunFeedback()
        context.setFeedback(feedback)
        ok, problem = alg.checkParameterValues(parameters, context)
        if not ok:
            self.status.setText(tr("Cannot sketch: {0}").format(problem))
            return None
        task = QgsProcessingAlgRunnerTask(alg, parameters, context, feedback)
        run = (task, alg, context, feedback, parameters)
        self._runs.append(run)
        task.executed.connect(lambda ok, results, run=run: self._added(run, ok, results))
        self.status.setText(tr("Sketching {0} with 'Sketch terrain'...").format(layer.name()))
        QgsApplication.taskManager().addTask(task)
        return task

    def _added(self, run, ok, results):
        task, alg, context, feedback, parameters = run
        if run in self._runs:
            self._runs.remove(run)
        if ok:
            try:
                from processing.gui.Postprocessing import handleAlgorithmResults
                handleAlgorithmResults(alg, context, feedback=feedback, parameters=parameters)
            except Exception as error:  # noqa: BLE001 -- the run's outputs exist; say so
                feedback.errors.append(str(error))
            self.status.setText(tr("Added to the project: a layer group and a print layout "
                                   "(Project > Layouts)."))
        else:
            self.status.setText(tr("'Sketch terrain' failed: {0}").format(
                "; ".join(feedback.errors) or tr("see the log")))
        self.last_added = dict(results or {})
        self.added.emit(bool(ok), self.last_added)

    def closeEvent(self, event):  # noqa: N802 (Qt's name)
        # A closed designer computes nothing: no pending preview, no running task.
        self._timer.stop()
        self._pending = False
        self.engine.cancel()
        super().closeEvent(event)

    def showEvent(self, event):  # noqa: N802 (Qt's name)
        super().showEvent(event)
        self._changed()  # what changed while it was closed (a new layer, say)


class _RunFeedback(QgsProcessingFeedback):
    """Keeps the errors of an Add to project run, for the dock's message."""

    def __init__(self):
        super().__init__()
        self.errors = []

    def reportError(self, error, fatalError=False):  # noqa: N802, N803 (QGIS's names)
        self.errors.append(error)
        super().reportError(error, fatalError)
