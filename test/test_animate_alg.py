"""terrainsketch:animate end to end: frames, their order and sizes, the GIF, the MP4, cancel
and bad input.

The truth for a frame is terrainsketch:sketch then terrainsketch:exportlayout of its layout on
the same page with the frame's map extent (recorded in frames.json): the turntable's frame at
azimuth A must be that picture pixel for pixel, which checks the frame's content and its place
in the order at once.
"""
import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

ALG = "terrainsketch:animate"
TYPE_KEYS = ("POS_PARALLEL", "POS_ORTHOGONAL", "NEG_ORTHOGONAL", "NEG_PARALLEL")
GT = (500000.0, 30.0, 0.0, 4200000.0, 0.0, -30.0)
PAGE = {"WIDTH": 80.0, "HEIGHT": 45.0, "MARGIN": 3.0, "DPI": 100}
PIXELS = (45.0 / 25.4 * 100, 80.0 / 25.4 * 100)  # rows, columns (QGIS rounds them down)


def terrain(rows, cols, seed=1):
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:rows, 0:cols]
    z = (300 + 80 * np.sin(x / 5.0) * np.cos(y / 6.0) + 40 * np.sin((x + y) / 7.0)
         + rng.normal(0, 4, (rows, cols)))
    return np.round(z).astype(np.int16)


@pytest.fixture()
def dem(write_dem, tmp_path):
    return write_dem(tmp_path / "dem.tif", terrain(30, 40), GT, 32610)


def animate_parameters(dem, out, **extra):
    p = {"INPUT": str(dem), "BAND": 1, "METRIC": 0, "Z_FACTOR": 1.0, "KIND": 0,
         "START": 180.0, "END": 270.0, "STEP": 30.0,
         "OUTPUT_FOLDER": str(Path(out) / "frames"), "OUTPUT_GIF": str(Path(out) / "anim.gif")}
    p.update(PAGE)
    p.update(extra)
    return p


class Log:
    def __init__(self, cancel_when=None):
        from qgis.core import QgsProcessingFeedback

        log = self

        class Feedback(QgsProcessingFeedback):
            def pushInfo(self, text):  # noqa: N802
                log.info.append(text)
                if cancel_when is not None and cancel_when(text):
                    self.cancel()

            def pushWarning(self, text):  # noqa: N802
                log.warnings.append(text)

        self.info, self.warnings = [], []
        self.feedback = Feedback()


@pytest.fixture()
def animate(terrain_sketch_provider):
    import processing

    def go(dem, out, log=None, **extra):
        return processing.run(ALG, animate_parameters(dem, out, **extra),
                              feedback=None if log is None else log.feedback)

    return go


def grey(path):
    from qgis.PyQt.QtGui import QImage

    image = QImage(str(path))
    assert not image.isNull(), path
    image = image.convertToFormat(QImage.Format.Format_Grayscale8)
    data = np.frombuffer(bytes(image.constBits().asstring(image.sizeInBytes())), np.uint8)
    return data.reshape(image.height(), image.bytesPerLine())[:, :image.width()].copy()


def rgba(path):
    from qgis.PyQt.QtGui import QImage

    image = QImage(str(path)).convertToFormat(QImage.Format.Format_ARGB32)
    data = np.frombuffer(bytes(image.constBits().asstring(image.sizeInBytes())), np.uint8)
    return data.reshape(image.height(), image.bytesPerLine())[:, :4 * image.width()].copy()


def frame_files(folder):
    return sorted(p.name for p in Path(folder).iterdir() if p.suffix == ".png")


def index(folder):
    return json.loads((Path(folder) / "frames.json").read_text())


def sketch_export(dem, out, tag, extent, **sketch_extra):
    """terrainsketch:sketch, then exportlayout of its layout with ``extent``: the truth."""
    import processing

    p = {"INPUT": str(dem), "BAND": 1, "METRIC": 0, "Z_FACTOR": 1.0, "VIEW": 0,
         "TOLERANCE_MODE": 0, "SIMPLIFY_METHOD": 0, "SIMPLIFY_TOLERANCE": 0.0,
         "VERTICAL_EXAGGERATION": 3.0, "PROFILE_SEPARATION": 0.0, "HORIZON": True,
         "OUTPUT_STROKES": str(Path(out) / f"{tag}_strokes.gpkg"),
         "OUTPUT_LAYOUT": str(Path(out) / f"{tag}_layout.gpkg")}
    for key, share, left, right in zip(TYPE_KEYS, (2.5, 0.9, 1.0, 1.3), (2, 0, 1, 2),
                                       (2, 1, 0, 2)):
        p.update({"DRAW_" + key: True, "TOL_" + key: share, "EXTEND_LEFT_" + key: left,
                  "EXTEND_RIGHT_" + key: right})
    p.update(sketch_extra)
    processing.run("terrainsketch:sketch", p)
    png = Path(out) / f"{tag}.png"
    xmin, ymin, xmax, ymax = extent
    processing.run("terrainsketch:exportlayout", dict(
        PAGE, LAYOUT=p["OUTPUT_LAYOUT"], OUTPUT_PNG=str(png),
        EXTENT="{0!r},{1!r},{2!r},{3!r}".format(xmin, xmax, ymin, ymax)))
    return png


# ---------------------------------------------------------------------------- turntable


def test_turntable_frames_in_order_each_the_sketch_export(animate, dem, tmp_path):
    """Frame i is exportlayout of the sketch from azimuth START + i * STEP, pixel for pixel:
    the two sides through the cardinal views, the azimuths between through VIEW 4."""
    result = animate(dem, tmp_path)
    folder = Path(result["OUTPUT_FOLDER"])
    assert result["FRAME_COUNT"] == 4
    assert frame_files(folder) == ["frame_0000.png", "frame_0001.png", "frame_0002.png",
                                   "frame_0003.png"]
    frames = index(folder)["frames"]
    assert [f["azimuth"] for f in frames] == [180.0, 210.0, 240.0, 270.0]
    sizes = {grey(folder / name).shape for name in frame_files(folder)}
    assert len(sizes) == 1  # every frame
    assert np.allclose(sizes.pop(), PIXELS, atol=1)
    truths = {0: dict(VIEW=0), 1: dict(VIEW=4, AZIMUTH=210.0), 3: dict(VIEW=1)}
    for i, extra in truths.items():
        truth = sketch_export(dem, tmp_path, f"truth{i}", frames[i]["extent"], **extra)
        assert np.array_equal(rgba(folder / frames[i]["file"]), rgba(truth)), i
    # ... and the frames differ from each other (a wrong order would be caught).
    pictures = [grey(folder / name) for name in frame_files(folder)]
    assert all(not np.array_equal(a, b) for a, b in zip(pictures, pictures[1:]))


SKETCH_CHOICES = {"TOLERANCE_MODE": 1, "TOL_POS_PARALLEL": 2000.0, "TOL_POS_ORTHOGONAL": 3000.0,
                  "TOL_NEG_ORTHOGONAL": 3000.0, "TOL_NEG_PARALLEL": 3000.0,
                  "DRAW_NEG_PARALLEL": True, "DRAW_POS_ORTHOGONAL": False,
                  "EXTEND_LEFT_POS_PARALLEL": 1, "EXTEND_RIGHT_NEG_ORTHOGONAL": 2,
                  "SIMPLIFY_METHOD": 1, "SIMPLIFY_TOLERANCE": 3.0, "VERTICAL_EXAGGERATION": 2.0,
                  "PROFILE_SEPARATION": 12.0, "HORIZON": False, "DEPTH_CUEING": 1,
                  "DEPTH_DETAIL": 1.5, "NEG_PARALLEL_SYMBOL": 1}


def test_the_sketch_parameters_reach_every_frame(animate, dem, tmp_path):
    """Every sketch parameter under its own id, away from its default, gives the frames that
    terrainsketch:sketch gives with it."""
    result = animate(dem, tmp_path, START=180.0, END=240.0, STEP=60.0, **SKETCH_CHOICES)
    folder = Path(result["OUTPUT_FOLDER"])
    frames = index(folder)["frames"]
    for i, extra in enumerate((dict(VIEW=0), dict(VIEW=4, AZIMUTH=240.0))):
        truth = sketch_export(dem, tmp_path, f"truth{i}", frames[i]["extent"],
                              **dict(SKETCH_CHOICES, **extra))
        assert np.array_equal(rgba(folder / frames[i]["file"]), rgba(truth)), i
    default = animate(dem, tmp_path / "default", START=180.0, END=180.0)
    assert not np.array_equal(rgba(folder / "frame_0000.png"),
                              rgba(Path(default["OUTPUT_FOLDER"]) / "frame_0000.png"))


def test_one_page_frame_for_all_frames(animate, dem, tmp_path):
    """Every frame shows a rectangle of one size, with the DEM's centre (on the ground) at
    one place: on the page's vertical centre line and at one height."""
    result = animate(dem, tmp_path, START=0.0, END=350.0, STEP=25.0, OUTPUT_GIF=None)
    frames = index(result["OUTPUT_FOLDER"])["frames"]
    assert len(frames) == 15
    sizes = {(round(f["extent"][2] - f["extent"][0], 6), round(f["extent"][3] - f["extent"][1],
                                                               6)) for f in frames}
    assert len(sizes) == 1
    for f in frames:
        (xmin, ymin, xmax, ymax), (px, py) = f["extent"], f["pivot"]
        assert (xmin + xmax) / 2 == pytest.approx(px)
        assert (py - ymin) / (ymax - ymin) == pytest.approx(
            (frames[0]["pivot"][1] - frames[0]["extent"][1])
            / (frames[0]["extent"][3] - frames[0]["extent"][1]))
    # The widest view (a diagonal one) sets the width: wider than the DEM seen from a side.
    assert sizes.pop()[0] > 40 * 30.0 * 1.2


def test_frame_labels_write_only_in_the_corner(animate, dem, tmp_path):
    plain = animate(dem, tmp_path / "plain", END=180.0)
    labelled = animate(dem, tmp_path / "labelled", END=180.0, FRAME_LABELS=True)
    a = grey(Path(plain["OUTPUT_FOLDER"]) / "frame_0000.png")
    b = grey(Path(labelled["OUTPUT_FOLDER"]) / "frame_0000.png")
    differ = np.argwhere(a != b)
    assert differ.size, "the label drew nothing"
    # Within the top-left quarter (the label at the margin, 10 pt)
    assert differ[:, 0].max() < a.shape[0] / 2 and differ[:, 1].max() < a.shape[1] / 2


def test_gif_frames_durations_and_loop(animate, dem, tmp_path):
    from PIL import Image

    result = animate(dem, tmp_path, FRAME_DURATION=250)
    folder = Path(result["OUTPUT_FOLDER"])
    with Image.open(result["OUTPUT_GIF"]) as gif:
        assert gif.n_frames == 4
        assert gif.info.get("loop") == 0
        durations = []
        for i in range(gif.n_frames):
            gif.seek(i)
            durations.append(gif.info["duration"])
            frame = np.asarray(gif.convert("L"))
            assert frame.shape == grey(folder / "frame_0000.png").shape
            # The GIF's frame i is the PNG frame i in grey, rounded to 16 levels.
            png = grey(folder / "frame_{0:04d}.png".format(i)).astype(float)
            assert np.array_equal(frame, (np.round(png * 15 / 255) * 17).astype(np.uint8)), i
            assert len(np.unique(frame)) > 3  # black, white and the dotted valleys' grey
    assert durations == [250] * 4


def ffprobe_frames(path):
    done = subprocess.run(["ffprobe", "-v", "error", "-count_frames", "-select_streams", "v:0",
                           "-show_entries", "stream=nb_read_frames,width,height,codec_name",
                           "-of", "json", str(path)], capture_output=True, text=True, check=True)
    return json.loads(done.stdout)["streams"][0]


@pytest.mark.skipif(shutil.which("ffmpeg") is None or shutil.which("ffprobe") is None,
                    reason="ffmpeg is not installed")
def test_mp4_with_ffmpeg(animate, dem, tmp_path):
    result = animate(dem, tmp_path, OUTPUT_MP4=str(tmp_path / "anim.mp4"))
    assert result["OUTPUT_MP4"] == str(tmp_path / "anim.mp4")
    stream = ffprobe_frames(result["OUTPUT_MP4"])
    assert int(stream["nb_read_frames"]) == 4
    # the frames' size padded to even numbers for yuv420p
    rows, cols = grey(Path(result["OUTPUT_FOLDER"]) / "frame_0000.png").shape
    assert (int(stream["width"]), int(stream["height"])) == (cols + cols % 2, rows + rows % 2)
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_no_mp4_without_ffmpeg(animate, dem, tmp_path, monkeypatch):
    empty = tmp_path / "bin"
    empty.mkdir()
    monkeypatch.setenv("PATH", str(empty))  # no ffmpeg on PATH
    log = Log()
    result = animate(dem, tmp_path, log, OUTPUT_MP4=str(tmp_path / "anim.mp4"))
    assert result["OUTPUT_MP4"] is None
    assert not (tmp_path / "anim.mp4").exists()
    assert any("ffmpeg is not installed" in w and "no MP4" in w for w in log.warnings), \
        log.warnings
    assert len(frame_files(result["OUTPUT_FOLDER"])) == 4 and os.path.isfile(result["OUTPUT_GIF"])


# ---------------------------------------------------------------------------- cancel


def leftovers(folder):
    return [p.name for p in Path(folder).iterdir() if ".part" in p.name or p.name.startswith(".")]


@pytest.mark.parametrize("moment", ["Frame 2 of", "Encoding the GIF", "Encoding the MP4"])
def test_cancel_writes_nothing(animate, dem, tmp_path, moment):
    from qgis.core import QgsProcessingException

    if moment == "Encoding the MP4" and shutil.which("ffmpeg") is None:
        pytest.skip("ffmpeg is not installed: no MP4 to cancel")

    out = tmp_path / "out"
    out.mkdir()
    log = Log(cancel_when=lambda text: text.startswith(moment))
    with pytest.raises(QgsProcessingException, match="Cancelled"):
        # the GIF and the MP4 into folders that do not exist yet
        animate(dem, out, log, OUTPUT_GIF=str(out / "gif" / "anim.gif"),
                OUTPUT_MP4=str(out / "videos" / "mp4" / "anim.mp4"))
    assert any(text.startswith(moment) for text in log.info)
    assert sorted(os.listdir(out)) == [], os.listdir(out)


def test_outputs_into_new_folders(animate, dem, tmp_path):
    result = animate(dem, tmp_path, OUTPUT_FOLDER=str(tmp_path / "a" / "b" / "frames"),
                     OUTPUT_GIF=str(tmp_path / "gif" / "anim.gif"),
                     OUTPUT_MP4=str(tmp_path / "videos" / "mp4" / "anim.mp4"))
    assert len(frame_files(tmp_path / "a" / "b" / "frames")) == 4
    assert os.path.isfile(tmp_path / "gif" / "anim.gif")
    assert result["OUTPUT_MP4"] is None or os.path.isfile(result["OUTPUT_MP4"])
    assert oct(os.stat(tmp_path / "a" / "b" / "frames").st_mode & 0o777) == oct(
        0o777 & ~_umask())  # a folder as any other, not mkdtemp's private one


def _umask():
    mask = os.umask(0)
    os.umask(mask)
    return mask


def test_cancel_leaves_an_existing_folder_as_it_was(animate, dem, tmp_path):
    from qgis.core import QgsProcessingException

    first = animate(dem, tmp_path, END=210.0)  # 2 frames
    folder = Path(first["OUTPUT_FOLDER"])
    before = {p.name: p.read_bytes() for p in folder.iterdir()}
    gif = Path(first["OUTPUT_GIF"]).read_bytes()
    log = Log(cancel_when=lambda text: text.startswith("Frame 3 of"))
    with pytest.raises(QgsProcessingException, match="Cancelled"):
        animate(dem, tmp_path, log, START=0.0, END=90.0, STEP=30.0)
    assert {p.name: p.read_bytes() for p in folder.iterdir()} == before
    assert Path(first["OUTPUT_GIF"]).read_bytes() == gif
    assert not leftovers(tmp_path) and not leftovers(folder)


def test_a_second_run_replaces_the_frames(animate, dem, tmp_path):
    """The folder holds exactly the new run's frames: an earlier, longer run's extra frames go,
    files that are not frames stay."""
    first = animate(dem, tmp_path, START=0.0, END=300.0, STEP=60.0)  # 6 frames
    folder = Path(first["OUTPUT_FOLDER"])
    (folder / "notes.txt").write_text("mine")
    animate(dem, tmp_path)  # 4 frames
    assert frame_files(folder) == ["frame_{0:04d}.png".format(i) for i in range(4)]
    assert (folder / "notes.txt").read_text() == "mine"
    assert [f["azimuth"] for f in index(folder)["frames"]] == [180.0, 210.0, 240.0, 270.0]
    assert not leftovers(folder)


# ---------------------------------------------------------------------------- bad input


@pytest.mark.parametrize("extra, words", [
    (dict(STEP=0.0), "STEP must not be 0"),
    (dict(START=270.0, END=180.0, STEP=30.0), "END (180) is before START (270)"),
    (dict(WIDTH=5.0), "WIDTH"),
])
def test_bad_turntable_input_is_refused(animate, dem, tmp_path, extra, words):
    from qgis.core import QgsProcessingException

    with pytest.raises(QgsProcessingException) as raised:
        animate(dem, tmp_path / "out", **extra)
    assert words in str(raised.value)
    assert not (tmp_path / "out").exists()


def test_output_folder_not_writable(animate, dem, tmp_path):
    from qgis.core import QgsProcessingException

    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    with pytest.raises(QgsProcessingException, match="OUTPUT_FOLDER.*is a file"):
        animate(dem, tmp_path, OUTPUT_FOLDER=str(a_file))
    with pytest.raises(QgsProcessingException, match="OUTPUT_FOLDER.*cannot create the folder"):
        animate(dem, tmp_path, OUTPUT_FOLDER=str(a_file / "frames"))
    # /proc takes no new files, even from root (file permissions would not stop root)
    with pytest.raises(QgsProcessingException, match="OUTPUT_FOLDER.*not writable"):
        animate(dem, tmp_path, OUTPUT_FOLDER="/proc/terrain_sketch_frames")
    assert a_file.read_text() == "x"


def line_layer(tmp_path, name, points, crs=32610):
    """A GeoPackage of one line (or none when points is None)."""
    from osgeo import ogr, osr

    path = str(tmp_path / f"{name}.gpkg")
    srs = osr.SpatialReference()
    srs.ImportFromEPSG(crs)
    ds = ogr.GetDriverByName("GPKG").CreateDataSource(path)
    layer = ds.CreateLayer(name, srs, ogr.wkbLineString)
    if points is not None:
        feature = ogr.Feature(layer.GetLayerDefn())
        line = ogr.Geometry(ogr.wkbLineString)
        for x, y in points:
            line.AddPoint_2D(x, y)
        feature.SetGeometry(line)
        layer.CreateFeature(feature)
    ds = None
    return path


@pytest.mark.parametrize("points, words", [
    (None, "PATH has no line"),
    ([(500300.0, 4199500.0), (500300.0, 4199500.0)], "PATH: the path has no length"),
    ([(400000.0, 4100000.0), (401000.0, 4100500.0)], "PATH lies outside the DEM"),
])
def test_bad_walk_input_is_refused(animate, dem, tmp_path, points, words):
    from qgis.core import QgsProcessingException

    path = line_layer(tmp_path, "path", points)
    with pytest.raises(QgsProcessingException) as raised:
        animate(dem, tmp_path / "out", KIND=1, PATH=path, SPACING=100.0)
    assert words in str(raised.value)
    assert not (tmp_path / "out").exists()


def test_walk_without_a_path(animate, dem, tmp_path):
    from qgis.core import QgsProcessingException

    with pytest.raises(QgsProcessingException, match="PATH: KIND 1 .walk. needs a line layer"):
        animate(dem, tmp_path / "out", KIND=1, SPACING=100.0)


# ---------------------------------------------------------------------------- headless


def test_qgis_process_turntable(qgis_process, write_dem, tmp_path):
    """The issue's parameters, headless."""
    dem = write_dem(tmp_path / "dem.tif", terrain(30, 40), GT, 32610)
    args = animate_parameters(dem, tmp_path, END=240.0, OUTPUT_MP4=str(tmp_path / "a.mp4"))
    done, answer = qgis_process.run_json(ALG, **args)
    assert done.returncode == 0, done.stdout + done.stderr
    assert answer["results"]["FRAME_COUNT"] == 3
    folder = Path(answer["results"]["OUTPUT_FOLDER"])
    assert frame_files(folder) == ["frame_0000.png", "frame_0001.png", "frame_0002.png"]
    assert os.path.isfile(answer["results"]["OUTPUT_GIF"])


# ------------------------------------------------------------- walk (a stand-in panorama)


def _stub_panorama_class():
    """A stand-in for terrainsketch:panorama with SPEC section 10's parameter ids: it records
    what it is asked and draws a 'skyline' as the panorama's mapping would place one, X = x_P +
    F (theta - AZIMUTH), Y = y_P + F VE alpha, with a made-up elevation angle."""
    import math

    from qgis.core import (QgsFeature, QgsFeatureSink, QgsField, QgsFields, QgsGeometry,
                           QgsPointXY, QgsProcessing, QgsProcessingAlgorithm,
                           QgsProcessingParameterBand, QgsProcessingParameterEnum,
                           QgsProcessingParameterFeatureSink, QgsProcessingParameterNumber,
                           QgsProcessingParameterPoint, QgsProcessingParameterRasterLayer,
                           QgsWkbTypes)
    from terrain_sketch.algorithms.compat import FIELD_STRING

    class StubPanorama(QgsProcessingAlgorithm):
        calls = []
        FOCAL = 1000.0

        def name(self):
            return "panorama"

        def displayName(self):  # noqa: N802
            return "stub panorama"

        def createInstance(self):  # noqa: N802
            return StubPanorama()

        def initAlgorithm(self, config=None):  # noqa: N802
            self.addParameter(QgsProcessingParameterRasterLayer("INPUT", "DEM"))
            self.addParameter(QgsProcessingParameterBand("BAND", "Band", 1, "INPUT"))
            self.addParameter(QgsProcessingParameterEnum("METRIC", "Metric", ["a", "b", "c"]))
            self.addParameter(QgsProcessingParameterPoint("OBSERVER", "Observer"))
            for name, default in (("Z_FACTOR", 1.0), ("AZIMUTH", 0.0), ("FIELD_OF_VIEW", 360.0),
                                  ("VERTICAL_EXAGGERATION", 1.5), ("OBSERVER_HEIGHT", 1.7),
                                  ("TOL_POS_PARALLEL", 7.0)):  # unlike the sketch's
                self.addParameter(QgsProcessingParameterNumber(
                    name, name, QgsProcessingParameterNumber.Type.Double, default))
            for name in ("OUTPUT_STROKES", "OUTPUT_LAYOUT"):
                self.addParameter(QgsProcessingParameterFeatureSink(
                    name, name, QgsProcessing.SourceType.TypeVectorLine))

        def processAlgorithm(self, parameters, context, feedback):  # noqa: N802
            dem = self.parameterAsRasterLayer(parameters, "INPUT", context)
            observer = self.parameterAsPoint(parameters, "OBSERVER", context, dem.crs())
            values = {name: self.parameterAsDouble(parameters, name, context) for name in (
                "AZIMUTH", "FIELD_OF_VIEW", "VERTICAL_EXAGGERATION", "OBSERVER_HEIGHT",
                "TOL_POS_PARALLEL")}
            StubPanorama.calls.append(dict(values, x=observer.x(), y=observer.y()))
            fields = QgsFields()
            fields.append(QgsField("stroke_type", FIELD_STRING))
            outputs = {}
            for name in ("OUTPUT_STROKES", "OUTPUT_LAYOUT"):
                sink, outputs[name] = self.parameterAsSink(
                    parameters, name, context, fields, QgsWkbTypes.Type.LineString, dem.crs())
                fov = math.radians(values["FIELD_OF_VIEW"])
                points = []
                for j in range(41):
                    offset = -fov / 2 + fov * j / 40
                    alpha = 0.02 + 0.01 * math.sin(3 * offset + len(StubPanorama.calls))
                    points.append(QgsPointXY(
                        observer.x() + self.FOCAL * offset,
                        observer.y() + self.FOCAL * values["VERTICAL_EXAGGERATION"] * alpha))
                feature = QgsFeature(fields)
                feature.setAttributes(["skyline"])
                feature.setGeometry(QgsGeometry.fromPolylineXY(points))
                sink.addFeature(feature, QgsFeatureSink.Flag.FastInsert)
            return outputs

    return StubPanorama


@pytest.fixture()
def stub_panorama(terrain_sketch_provider, monkeypatch):
    """The stand-in as terrainsketch:panorama, in place of the real one if that is installed
    (the provider's algorithms reloaded with the stand-in swapped in, and back afterwards)."""
    from qgis.core import QgsApplication, QgsProcessingProvider

    stub = _stub_panorama_class()
    stub.calls.clear()
    provider_class = type(terrain_sketch_provider)

    def add_algorithm(self, algorithm, *args):
        if algorithm.name() == "panorama":
            algorithm = stub()
        return QgsProcessingProvider.addAlgorithm(self, algorithm, *args)

    monkeypatch.setattr(provider_class, "addAlgorithm", add_algorithm, raising=False)
    terrain_sketch_provider.refreshAlgorithms()
    if QgsApplication.processingRegistry().algorithmById("terrainsketch:panorama") is None:
        assert QgsProcessingProvider.addAlgorithm(terrain_sketch_provider, stub())
    assert QgsApplication.processingRegistry().algorithmById(
        "terrainsketch:panorama").displayName() == "stub panorama"
    yield stub
    monkeypatch.undo()
    terrain_sketch_provider.refreshAlgorithms()  # the provider's own algorithms again
    assert QgsApplication.processingRegistry().algorithmById(
        "terrainsketch:panorama") is None or QgsApplication.processingRegistry().algorithmById(
        "terrainsketch:panorama").displayName() != "stub panorama"


def test_walk_frames_one_per_observer_in_order(animate, dem, tmp_path, stub_panorama):
    """A path east then north across the DEM (30 x 40 cells of 30 m): observers every 200 m
    from its start, each looking along the path, in the path's order."""
    x0, y_top = GT[0], GT[3]
    path = line_layer(tmp_path, "path", [(x0 + 100, y_top - 800), (x0 + 700, y_top - 800),
                                         (x0 + 700, y_top - 200)])  # 600 m east, 600 m north
    log = Log()
    result = animate(dem, tmp_path, log, KIND=1, PATH=path, SPACING=200.0, TOL_POS_PARALLEL=4.0,
                     FRAME_LABELS=True)
    folder = Path(result["OUTPUT_FOLDER"])
    assert result["FRAME_COUNT"] == 7
    assert frame_files(folder) == ["frame_{0:04d}.png".format(i) for i in range(7)]
    frames = index(folder)["frames"]
    assert [f["distance"] for f in frames] == pytest.approx([0, 200, 400, 600, 800, 1000, 1200])
    calls = stub_panorama.calls
    assert [(c["x"], c["y"]) for c in calls] == pytest.approx(
        [(x0 + 100 + 200 * i, y_top - 800) for i in range(4)]
        + [(x0 + 700, y_top - 800 + 200 * i) for i in range(1, 4)])
    # Facing along the path: east, at the corner north-east (the chord across it), then north
    # (true bearings: the DEM lies on UTM 10's central meridian, where grid north is true).
    assert [c["AZIMUTH"] for c in calls] == pytest.approx([90, 90, 90, 45, 0, 0, 0], abs=0.05)
    # The panorama's parameters: this run's tolerance, the walk's defaults for the rest.
    assert {c["TOL_POS_PARALLEL"] for c in calls} == {4.0}
    assert {c["VERTICAL_EXAGGERATION"] for c in calls} == {1.5}
    assert {c["FIELD_OF_VIEW"] for c in calls} == {120.0}
    assert [c["OBSERVER_HEIGHT"] for c in calls] == pytest.approx([1.7] * 7)
    # One size, and the observer's eye at one place on every frame: the centre line, one height
    sizes = {grey(folder / f["file"]).shape for f in frames}
    assert len(sizes) == 1
    for f in frames:
        (xmin, ymin, xmax, _), (px, py) = f["extent"], f["pivot"]
        assert (px, py) == pytest.approx(f["observer"])
        assert (xmin + xmax) / 2 == pytest.approx(px)
        assert (py - ymin) == pytest.approx(frames[0]["pivot"][1] - frames[0]["extent"][1])
    # The GIF has them all.
    from PIL import Image

    with Image.open(result["OUTPUT_GIF"]) as gif:
        assert gif.n_frames == 7


def test_walk_leaves_out_observers_off_the_dem(animate, dem, tmp_path, stub_panorama):
    x0, y_top = GT[0], GT[3]
    # 400 m on the DEM, then 600 m beyond its eastern edge (40 cells of 30 m: 1200 m wide)
    path = line_layer(tmp_path, "path", [(x0 + 800, y_top - 450), (x0 + 1800, y_top - 450)])
    log = Log()
    result = animate(dem, tmp_path, log, KIND=1, PATH=path, SPACING=200.0)
    # Observers 800, 1000 and 1200 m east of the DEM's west edge (the last on its east edge)
    assert result["FRAME_COUNT"] == 3
    assert any("3 of the 6 observers" in w for w in log.warnings), log.warnings
    assert [f["distance"] for f in index(result["OUTPUT_FOLDER"])["frames"]] == \
        pytest.approx([0, 200, 400])
    # A tolerance left empty is the panorama's own default, not the sketch's.
    assert {c["TOL_POS_PARALLEL"] for c in stub_panorama.calls} == {7.0}


# ---------------------------------------------------------------------------- real DEMs


@pytest.mark.parametrize("name, z_factor, azimuths, truths", [
    # 10 m, metres: south, a diagonal, west
    ("msh_2_nad83.tif", 1.0, (180.0, 270.0, 45.0), {0: dict(VIEW=0), 1: dict(VIEW=4,
                                                                              AZIMUTH=225.0),
                                                   2: dict(VIEW=1)}),
    # 30 m, elevations in feet, a collar of nodata; turning the other way: east, north
    ("sanfranciscos.dem", 0.3048, (90.0, 0.0, -45.0), {0: dict(VIEW=3), 1: dict(VIEW=4,
                                                                                 AZIMUTH=45.0),
                                                      2: dict(VIEW=2)}),
])
def test_turntable_on_real_dems(animate, shared_data, tmp_path, name, z_factor, azimuths, truths):
    from PIL import Image

    dem = shared_data / "real" / name
    start, end, step = azimuths
    result = animate(dem, tmp_path, START=start, END=end, STEP=step, Z_FACTOR=z_factor)
    folder = Path(result["OUTPUT_FOLDER"])
    frames = index(folder)["frames"]
    assert result["FRAME_COUNT"] == len(frames) == 3
    assert frame_files(folder) == [f["file"] for f in frames]
    assert len({grey(folder / f["file"]).shape for f in frames}) == 1
    for i, extra in truths.items():
        truth = sketch_export(dem, tmp_path, f"truth{i}", frames[i]["extent"], Z_FACTOR=z_factor,
                              **extra)
        assert np.array_equal(rgba(folder / frames[i]["file"]), rgba(truth)), (name, i)
    with Image.open(result["OUTPUT_GIF"]) as gif:
        assert gif.n_frames == 3


# ---------------------------------------------------------------------------- walk (real)


@pytest.fixture()
def panorama_installed(terrain_sketch_provider):
    from qgis.core import QgsApplication

    assert QgsApplication.processingRegistry().algorithmById("terrainsketch:panorama")


def test_walk_on_a_real_dem_frame_by_frame(animate, shared_data, tmp_path, panorama_installed):
    """Mount St Helens (10 m), walked north through the crater: one frame per kilometre, each
    exactly the panorama from its observer looking along the path, exported with the frame's
    extent."""
    import processing

    dem = shared_data / "real" / "msh_2_nad83.tif"
    path = line_layer(tmp_path, "path", [(562700.0, 5115500.0), (562700.0, 5118900.0)], 26910)
    walk = dict(KIND=1, PATH=path, SPACING=1000.0, ANGULAR_STEP=0.2, FIELD_OF_VIEW=90.0)
    result = animate(dem, tmp_path, **walk)
    folder = Path(result["OUTPUT_FOLDER"])
    frames = index(folder)["frames"]
    assert result["FRAME_COUNT"] == len(frames) == 4
    assert frame_files(folder) == [f["file"] for f in frames]
    assert [f["distance"] for f in frames] == pytest.approx([0, 1000, 2000, 3000])
    assert len({grey(folder / f["file"]).shape for f in frames}) == 1
    for i in (0, 2, 3):
        f = frames[i]
        layout = str(tmp_path / f"pano{i}_layout.gpkg")
        processing.run("terrainsketch:panorama", {
            "INPUT": str(dem), "BAND": 1, "METRIC": 0, "Z_FACTOR": 1.0,
            "OBSERVER": "{0!r},{1!r} [EPSG:26910]".format(*f["observer"]),
            "AZIMUTH": f["azimuth"], "FIELD_OF_VIEW": 90.0, "ANGULAR_STEP": 0.2,
            "OUTPUT_STROKES": str(tmp_path / f"pano{i}_strokes.gpkg"), "OUTPUT_LAYOUT": layout})
        png = tmp_path / f"pano{i}.png"
        xmin, ymin, xmax, ymax = f["extent"]
        processing.run("terrainsketch:exportlayout", dict(
            PAGE, LAYOUT=layout, OUTPUT_PNG=str(png),
            EXTENT="{0!r},{1!r},{2!r},{3!r}".format(xmin, xmax, ymin, ymax)))
        assert np.array_equal(rgba(folder / f["file"]), rgba(png)), i
    from PIL import Image

    with Image.open(result["OUTPUT_GIF"]) as gif:
        assert gif.n_frames == 4
