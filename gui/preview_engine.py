"""The designer's computing side: stages cached per DEM, metric and view, and the QgsTask that
fills them off the GUI thread.

A preview goes through four stages; each is kept, so a change redoes only what depends on it:

1. the DEM read (per layer, band and z factor);
2. its rating (per DEM and metric; a view from any azimuth has its own rotated grid, rated
   once per azimuth in ``core.azimuth.CACHE``, which the sketch algorithm shares);
3. the view stage, ``core.sketch.SketchView`` (per rating, view, vertical exaggeration and
   separation): view grids, drawn heights, hidden-line intervals;
4. the strokes of each type, kept inside the SketchView for the tolerance last asked: a slider
   moves one type, and only that type is redone.

``PreviewTask.run`` works only on NumPy arrays and a clone of the DEM layer made on the main
thread; it touches no widget.  Its results reach the widgets through ``finished``, on the main
thread.  One task runs at a time: requests made meanwhile are coalesced, the latest wins, and a
request for another DEM or rating cancels a task still rating the old one.
"""
import time
from collections import OrderedDict
from dataclasses import dataclass, field

from qgis.core import (
    QgsApplication,
    QgsProcessingContext,
    QgsProcessingException,
    QgsProcessingFeedback,
    QgsProject,
    QgsTask,
)
from qgis.PyQt.QtCore import QCoreApplication, QObject, pyqtSignal

from ..algorithms import any_direction
from ..algorithms import common_parameters as common
from ..core import azimuth, corecells, sketch


CAN_CANCEL = QgsTask.Flag.CanCancel if hasattr(QgsTask, "Flag") else QgsTask.CanCancel


def tr(text):
    return QCoreApplication.translate("TerrainSketch", text)


@dataclass
class PreviewRequest:
    """What one preview needs; made on the main thread from the designer's settings."""
    layer_id: str
    source: str
    settings: object  # sketch_parameters.SketchSettings
    layer: object = None  # a clone of the DEM layer for the task to read (the engine makes it)

    def dem_key(self):
        s = self.settings
        return (self.layer_id, self.source, int(s.band), float(s.z_factor))

    def rating_key(self):
        return self.dem_key() + (int(self.settings.metric), self.settings.azimuth)

    def stage_params(self):
        """The SketchParams the view stage is made for (a rotated view: the rotated grid's)."""
        params = self.settings.params
        if self.settings.azimuth is not None:
            params = azimuth.RatedView.sketch_params(params)
        return params

    def view_key(self):
        return self.rating_key() + sketch.SketchView.key(self.stage_params())


@dataclass
class PreviewResult:
    """What a finished preview hands the widgets."""
    lines: list
    stats: list
    seconds: float  # the task's work, from run() starting to its end
    stages: list = field(default_factory=list)  # what was computed (not taken from the cache)
    warnings: list = field(default_factory=list)
    layout_crs: object = None


class _Lru:
    def __init__(self, size):
        self.size = size
        self.items = OrderedDict()

    def get(self, key):
        if key in self.items:
            self.items.move_to_end(key)
            return self.items[key]
        return None

    def put(self, key, value):
        self.items[key] = value
        self.items.move_to_end(key)
        while len(self.items) > self.size:
            self.items.popitem(last=False)

    def clear(self):
        self.items.clear()


class _Feedback(QgsProcessingFeedback):
    """Progress within a range of the task's, cancel from the task, messages kept."""

    def __init__(self, task):
        super().__init__()
        self.task = task
        self.low, self.high = 0.0, 100.0
        self.warnings = []
        self.progressChanged.connect(self._forward)

    def stage(self, low, high):
        self.low, self.high = low, high

    def _forward(self, value):
        self.task.setProgress(self.low + (self.high - self.low) * value / 100.0)

    def pushWarning(self, warning):  # noqa: N802 (QGIS's name)
        self.warnings.append(warning)
        super().pushWarning(warning)


def _reporter(feedback):
    """progress(fraction) for core: sets the feedback's progress, False once cancelled."""
    def report(fraction):
        feedback.setProgress(100.0 * fraction)
        return not feedback.isCanceled()
    return report


class PreviewTask(QgsTask):
    """Computes the stages a request lacks and the preview's lines (see the module)."""

    def __init__(self, request, dem_entry, rated, stage):
        super().__init__(tr("Terrain sketch preview"), CAN_CANCEL)
        self.request = request
        self.dem_entry = dem_entry  # (DemInput, Grid, layout CRS) or None
        self.rated = rated  # (Grid, row rating, column rating) or None
        self.stage = stage  # SketchView or None
        self.result = None
        self.error = None
        self.feedback = None

    def cancel(self):
        if self.feedback is not None:
            self.feedback.cancel()
        super().cancel()

    def run(self):
        started = time.perf_counter()
        feedback = self.feedback = _Feedback(self)
        if self.isCanceled():
            feedback.cancel()
        computed = []
        try:
            request, settings = self.request, self.request.settings
            todo = [name for name, have in (("dem", self.dem_entry), ("rating", self.rated),
                                            ("view", self.stage)) if have is None]
            weights = {"dem": 10.0, "rating": 60.0, "view": 25.0}
            total = sum(weights[name] for name in todo) + 5.0
            done = 0.0

            def next_stage(name):
                nonlocal done
                low = 100.0 * done / total
                done += weights[name]
                feedback.stage(low, 100.0 * done / total)
                computed.append(name)

            if self.dem_entry is None:
                next_stage("dem")
                dem_input = common.load_dem(request.layer, settings.band, settings.metric,
                                            settings.z_factor, feedback)
                grid, crs = common.grid_of(dem_input, QgsProcessingContext(), feedback)
                dem_input.layer = None  # the clone goes when the task ends; the arrays stay
                self.dem_entry = (dem_input, grid, crs)
            dem_input, grid, crs = self.dem_entry
            if self.rated is None:
                next_stage("rating")
                self.rated = self._rate(dem_input, grid, settings, feedback)
            self._check_cancelled()
            if self.stage is None:
                next_stage("view")
                rgrid, row_rating, col_rating = self.rated
                self.stage = sketch.SketchView(rgrid, row_rating, col_rating,
                                               request.stage_params(), _reporter(feedback))
            params = request.stage_params()
            lines = self.stage.layout_lines(params)
            stats = [self.stage.type_stats(i, params) for i in range(len(corecells.TYPES))]
            self.setProgress(100.0)
            self.result = PreviewResult(lines, stats, time.perf_counter() - started, computed,
                                        list(feedback.warnings), crs)
            return True
        except QgsProcessingException as error:
            self.error = error.args[0] if error.args else str(error)
        except Exception as error:  # noqa: BLE001 -- shown in the dock, not raised in a thread
            if self.isCanceled() or feedback.isCanceled():
                self.error = tr("Cancelled.")
            else:
                self.error = "{0}: {1}".format(type(error).__name__, error)
        return False

    def _check_cancelled(self):
        if self.isCanceled() or self.feedback.isCanceled():
            raise QgsProcessingException(tr("Cancelled."))

    @staticmethod
    def _rate(dem_input, grid, settings, feedback):
        if settings.azimuth is None:
            row_rating, col_rating = common.rate(dem_input, settings.metric, feedback)
            return grid, row_rating, col_rating
        key = any_direction.cache_key(grid, dem_input.dem, dem_input.valid, settings.metric,
                                      settings.z_factor)
        rated = azimuth.rated_view(
            grid, dem_input.dem, dem_input.valid, settings.azimuth, settings.metric,
            settings.z_factor, _reporter(feedback), azimuth.CACHE, key)
        return rated.grid, rated.row_rating, rated.col_rating


class PreviewEngine(QObject):
    """Runs PreviewTasks one at a time and keeps their stages (see the module)."""

    previewReady = pyqtSignal(object)  # PreviewResult
    previewFailed = pyqtSignal(str)
    progressChanged = pyqtSignal(float)
    busyChanged = pyqtSignal(bool)

    def __init__(self, parent=None, project=None, task_manager=None):
        super().__init__(parent)
        self.project = project
        self.task_manager = task_manager or QgsApplication.taskManager()
        self.dems = _Lru(2)
        self.ratings = _Lru(3)
        self.stages = _Lru(2)
        self.task = None
        self.pending = None
        self.last_result = None

    def is_busy(self):
        return self.task is not None

    def request(self, request):
        """Preview ``request`` (a PreviewRequest): now if idle, else when the running task
        ends (a newer request replaces an older pending one)."""
        if self.task is not None:
            self.pending = request
            if (self.task.request.rating_key() != request.rating_key()
                    and self.task.rated is None):
                self.task.cancel()  # still rating a DEM nobody looks at any more
            return
        self._start(request)

    def _start(self, request):
        dem_entry = self.dems.get(request.dem_key())
        layer = (self.project or QgsProject.instance()).mapLayer(request.layer_id)
        if dem_entry is None:
            if layer is None or not layer.isValid():
                self.previewFailed.emit(tr("The DEM layer is gone from the project."))
                self.busyChanged.emit(False)
                return
            # Read in the task from a layer of its own: the project's layer is the renderer's.
            request.layer = layer.clone()
        task = PreviewTask(request, dem_entry, self.ratings.get(request.rating_key()),
                           self.stages.get(request.view_key()))
        if layer is not None:
            task.setDependentLayers([layer])  # removed from the project: the task is cancelled
        task.progressChanged.connect(self.progressChanged)
        task.taskCompleted.connect(lambda task=task: self._finished(task, True))
        task.taskTerminated.connect(lambda task=task: self._finished(task, False))
        self.task = task
        self.busyChanged.emit(True)
        self.task_manager.addTask(task)

    def _finished(self, task, ok):
        if task is not self.task:
            return
        self.task = None
        request = task.request
        if task.dem_entry is not None:
            self.dems.put(request.dem_key(), task.dem_entry)
        if task.rated is not None:
            self.ratings.put(request.rating_key(), task.rated)
        if task.stage is not None:
            self.stages.put(request.view_key(), task.stage)
        if request.layer is not None:
            request.layer.deleteLater()
            request.layer = None
        pending, self.pending = self.pending, None
        if ok and task.result is not None:
            self.last_result = task.result
            if pending is None:
                self.previewReady.emit(task.result)
        elif pending is None:
            self.previewFailed.emit(task.error or tr("The preview failed."))
        if pending is not None:
            self._start(pending)
        else:
            self.busyChanged.emit(False)

    def forget(self, layer_id=None):
        """Drop the cached stages (of one layer, or all)."""
        for cache in (self.dems, self.ratings, self.stages):
            if layer_id is None:
                cache.clear()
            else:
                for key in [k for k in cache.items if k[0] == layer_id]:
                    del cache.items[key]

    def cancel(self):
        self.pending = None
        if self.task is not None:
            self.task.cancel()
