"""How fast the sketch designer answers, on a 1000 x 1000 DEM (issue 12's target: a slider
change redraws the preview within 0.3 s once the rating is cached).

Prints, measured side by side in one run (offscreen Qt, the designer dock as in QGIS):
  1. the first preview of the DEM: read, rated, view stage (hidden lines), strokes, drawn;
  2. a tolerance changed once the rating is cached, through the designer's own widgets (its
     debounce included): from the change to the preview drawn (best and median of 7), and a
     slider dragged: from its last move to that position drawn;
  3. a vertical exaggeration change (a new view stage, the rating still cached);
  4. what a tolerance change cost before the designer: the whole 'Sketch terrain' run
     (processing.run, temporary outputs);
  5. the preview's drawing two ways, for the same lines: NumPy-built QPainterPaths in a
     QGraphicsView (what the designer uses) against a QgsMapCanvas with a memory layer of one
     WKB MultiLineString per stroke type (best of 5 each).
Absolute times depend on the machine and its load; compare the rows of one run.

DEM: a 1000 x 1000 crop of ../shared/data/real/N44W072.hgt (SRTM3, geographic) when
../shared/data exists, else a seeded synthetic fractal surface in UTM (said in the output).

Usage: QT_QPA_PLATFORM=offscreen bench_designer.py   (make bench runs it)
"""
import importlib.util
import os
import statistics
import struct
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
SHARED = REPO.parent / "shared" / "data" / "real"
SIZE = 1000
os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")


def _import_checkout():
    if "terrain_sketch" not in sys.modules:
        spec = importlib.util.spec_from_file_location(
            "terrain_sketch", REPO / "__init__.py", submodule_search_locations=[str(REPO)])
        package = importlib.util.module_from_spec(spec)
        sys.modules["terrain_sketch"] = package
        spec.loader.exec_module(package)


def make_dem(folder):
    """(path, description) of a SIZE x SIZE DEM GeoTIFF."""
    from osgeo import gdal, osr

    path = str(Path(folder) / "dem1000.tif")
    source = SHARED / "N44W072.hgt"
    if source.exists():
        gdal.Translate(path, str(source), srcWin=[0, 0, SIZE, SIZE])
        return path, f"SRTM3 {source.name}, {SIZE} x {SIZE} crop (geographic, 3 arc-seconds)"
    rng = np.random.default_rng(0)
    fy = np.fft.fftfreq(SIZE)[:, None]
    fx = np.fft.rfftfreq(SIZE)[None, :]
    amp = 1.0 / np.maximum(np.hypot(fx, fy), 1.0 / SIZE) ** 2
    z = np.fft.irfft2(amp * np.exp(2j * np.pi * rng.random(amp.shape)), s=(SIZE, SIZE))
    z = np.round((z - z.min()) / (z.max() - z.min()) * 1500.0).astype(np.float32)
    ds = gdal.GetDriverByName("GTiff").Create(path, SIZE, SIZE, 1, gdal.GDT_Float32)
    ds.SetGeoTransform((500000.0, 90.0, 0.0, 4500000.0, 0.0, -90.0))
    srs = osr.SpatialReference()
    srs.ImportFromEPSG(32611)
    ds.SetProjection(srs.ExportToWkt())
    ds.GetRasterBand(1).WriteArray(z)
    ds = None
    return path, f"synthetic fractal surface, {SIZE} x {SIZE}, 90 m (no ../shared/data)"


def wait_for(app, condition, timeout=600.0):
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise TimeoutError
        app.processEvents()
        time.sleep(0.001)


def preview_done(designer):
    return (not designer._pending and not designer.engine.is_busy()
            and designer.engine.last_result is not None)


def timed_preview(app, designer, change):
    """Seconds from a change (made through the designer's widgets, its debounce included) to
    the preview drawn on screen (the viewport repainted); starts in a fresh debounce window."""
    wait_for(app, lambda: not designer._timer.isActive())
    designer.engine.last_result = None
    started = time.perf_counter()
    change()
    wait_for(app, lambda: preview_done(designer))
    designer.preview.viewport().repaint()
    return time.perf_counter() - started


def timed_drag(app, designer, row, steps=10, every=0.03):
    """A slider dragged: ``steps`` moves ``every`` seconds apart; seconds from the last move to
    its position drawn (the debounce's trailing request)."""
    wait_for(app, lambda: not designer._timer.isActive())
    for _ in range(steps):
        row.slider.setValue(row.slider.value() + 5)
        moved = time.perf_counter()
        while time.perf_counter() - moved < every:
            app.processEvents()
    last = row.share.value()
    moved = time.perf_counter()
    wait_for(app, lambda: preview_done(designer) and not designer._timer.isActive()
             and designer.engine.last_result is not None)
    designer.preview.viewport().repaint()
    assert designer.settings().params.tolerances[row.index] == last
    return time.perf_counter() - moved


def canvas_layer(lines, crs):
    """A memory layer of one WKB MultiLineString per stroke type."""
    from qgis.core import QgsFeature, QgsField, QgsGeometry, QgsVectorLayer

    from terrain_sketch.algorithms.compat import FIELD_STRING

    layer = QgsVectorLayer("MultiLineString?crs=" + crs, "preview", "memory")
    layer.dataProvider().addAttributes([QgsField("stroke_type", FIELD_STRING)])
    layer.updateFields()
    features = []
    for line in lines:
        parts = [line.points[a:b] for a, b in zip(line.offsets[:-1], line.offsets[1:])]
        wkb = [struct.pack("<BII", 1, 5, len(parts))]
        for part in parts:
            wkb.append(struct.pack("<BII", 1, 2, len(part)))
            wkb.append(np.ascontiguousarray(part, dtype="<f8").tobytes())
        geometry = QgsGeometry()
        geometry.fromWkb(b"".join(wkb))
        feature = QgsFeature(layer.fields())
        feature.setAttributes([line.stroke_type])
        feature.setGeometry(geometry)
        features.append(feature)
    layer.dataProvider().addFeatures(features)
    layer.updateExtents()
    return layer


def main():
    _import_checkout()
    from qgis.core import QgsApplication, QgsProject, QgsRasterLayer

    app = QgsApplication([], True)
    app.initQgis()
    sys.path.append("/usr/share/qgis/python/plugins")
    from processing.core.Processing import Processing

    Processing.initialize()
    from terrain_sketch.provider import TerrainSketchProvider

    provider = TerrainSketchProvider()
    QgsApplication.processingRegistry().addProvider(provider)
    import processing
    from qgis.PyQt.QtCore import QSize
    from qgis.gui import QgsMapCanvas

    from terrain_sketch.core import rating
    from terrain_sketch.gui.designer import SketchDesigner
    from terrain_sketch.gui.preview import SketchPreview

    with tempfile.TemporaryDirectory() as folder:
        path, what = make_dem(folder)
        layer = QgsRasterLayer(path, "dem")
        QgsProject.instance().addMapLayer(layer)
        print(f"DEM: {what}; rating kernel {rating.choose_kernel()}")
        designer = SketchDesigner(None)
        designer.resize(560, 900)
        designer.show()
        designer.dem.setLayer(layer)
        rows = []
        first = timed_preview(app, designer, lambda: None)
        rows.append(("first preview (read, rate, view stage, strokes, draw)", first, None))
        row = designer.types[0]
        moves = []
        for k, share in enumerate((3.0, 2.0, 3.5, 1.5, 2.8, 2.2, 4.0)):
            moves.append(timed_preview(app, designer,
                                       lambda share=share: row.share.setValue(share)))
        counts = designer.preview.stroke_count()
        rows.append(("a tolerance changed, rating cached: best of 7", min(moves), None))
        rows.append(("a tolerance changed, rating cached: median of 7", statistics.median(moves),
                     None))
        drag = timed_drag(app, designer, row)
        rows.append(("a slider dragged (10 moves, 30 ms apart): its last position drawn "
                     "after", drag, None))
        exaggeration = timed_preview(app, designer,
                                     lambda: designer.exaggeration.setValue(2.5))
        rows.append(("vertical exaggeration changed (new view stage)", exaggeration, None))

        started = time.perf_counter()
        processing.run("terrainsketch:sketch", designer.parameters())
        whole_run = time.perf_counter() - started
        rows.append(("the whole 'Sketch terrain' run (before the designer)", whole_run, None))

        lines = designer.engine.last_result.lines
        n_points = sum(line.points.shape[0] for line in lines)
        preview = SketchPreview()
        preview.resize(QSize(540, 300))
        preview.show()
        view_times = []
        for _ in range(5):
            started = time.perf_counter()
            preview.show_lines(lines)
            preview.viewport().repaint()
            view_times.append(time.perf_counter() - started)
        canvas = QgsMapCanvas()
        canvas.resize(QSize(540, 300))
        canvas.show()
        crs = designer.engine.last_result.layout_crs.authid()
        canvas_times = []
        for _ in range(5):
            done = []
            canvas.mapCanvasRefreshed.connect(lambda: done.append(True))
            started = time.perf_counter()
            memory = canvas_layer(lines, crs)
            canvas.setLayers([memory])
            canvas.setExtent(memory.extent())
            canvas.refresh()
            wait_for(app, lambda: done)
            canvas_times.append(time.perf_counter() - started)
            canvas.mapCanvasRefreshed.disconnect()
            canvas.setLayers([])
            del memory
        rows.append((f"draw {n_points:,} vertices: QGraphicsView, NumPy-built paths (best of 5)",
                     min(view_times), None))
        rows.append(("draw them: QgsMapCanvas, memory layer of WKB lines (best of 5)",
                     min(canvas_times), None))

        width = max(len(name) for name, _, _ in rows)
        print(f"preview: {counts:,} strokes after the last slider move")
        for name, seconds, _ in rows:
            print(f"  {name:<{width}}  {seconds:7.3f} s")
        print(f"  slider target (0.3 s): {'met' if min(moves) <= 0.3 else 'NOT met'} "
              f"(best), {'met' if statistics.median(moves) <= 0.3 else 'NOT met'} (median)")
        print(f"  a slider move (median) takes {statistics.median(moves) / whole_run:.0%} of a "
              f"run of the algorithm; the QGraphicsView draws "
              f"{min(canvas_times) / min(view_times):.0f} x faster than the map canvas")
        designer.engine.cancel()
        QgsApplication.taskManager().cancelAll()
        wait_for(app, lambda: QgsApplication.taskManager().countActiveTasks() == 0)
        designer.close()
        QgsProject.instance().removeAllMapLayers()
    # The figures are printed: leave without Qt's and QGIS's teardown of the designer's
    # widgets, which crashes at interpreter exit (whatever the order of deletion tried), so
    # that `make bench` goes on to the next benchmark.
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)


if __name__ == "__main__":
    main()
