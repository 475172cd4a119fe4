"""The outputs of ``terrainsketch:animate``: numbered PNG frames, an animated GIF, an MP4.

Nothing is half-written.  The frames are drawn into a hidden staging folder: beside the frame
folder when that does not exist yet (``.NAME.part-XXXXXXXX``, renamed to NAME at the end), or
inside it when it does (``.frames.part-XXXXXXXX``, whose frames are moved into it at the end,
and frames of an earlier run beyond this run's count removed, so the folder holds exactly this
run's frames).  The GIF and the MP4 are encoded from the staged frames into temporary files
beside their destinations.  Only when everything is complete are they all moved into place; a
cancel or an error removes the staging folder and the temporary files, and leaves whatever was
there before untouched.

Frames are drawn with ``exportlayout``'s page (a white page, the map item, the layer's style),
so a frame is pixel for pixel what ``exportlayout`` gives for the same layer, page and extent.
The GIF (Pillow) is grey, 16 levels (the drawings are black and grey on white); the MP4 needs
``ffmpeg`` on PATH (H.264 when it has libx264, else MPEG-4 part 2).
"""
import json
import os
import re
import shutil
import subprocess
import tempfile
import time
import uuid

from qgis.core import (
    QgsFeature,
    QgsGeometry,
    QgsLayoutItemLabel,
    QgsLayoutPoint,
    QgsLineString,
    QgsProcessingException,
    QgsRectangle,
    QgsVectorLayer,
)
from qgis.PyQt.QtCore import QCoreApplication
from qgis.PyQt.QtGui import QColor, QFont

from . import export_layout, line_outputs

FRAME_PATTERN = re.compile(r"^frame_\d{4,}\.png$")
INDEX_NAME = "frames.json"
LABEL_POINT_SIZE = 10
GIF_LEVELS = 16  # grey levels: plenty for black and grey strokes on white, half the bytes of 256
GIF_GREYS = [round(v * (GIF_LEVELS - 1) / 255.0) * (255 // (GIF_LEVELS - 1)) for v in range(256)]


def tr(string):
    return QCoreApplication.translate("TerrainSketch", string)


def frame_name(index, count):
    """'frame_0007.png': numbered from 0, at least 4 digits, as many as the count needs, so
    the names sort in frame order."""
    digits = max(4, len(str(max(count - 1, 0))))
    return "frame_{0:0{1}d}.png".format(index, digits)


def ffmpeg_path():
    """The ffmpeg on PATH, or None."""
    return shutil.which("ffmpeg")


# ---------------------------------------------------------------------------- staging


class StagedFrames:
    """A frame folder written whole or not at all (see the module)."""

    def __init__(self, name, folder, count):
        self.name = name
        self.folder = os.path.abspath(folder)
        self.count = count
        if os.path.exists(self.folder) and not os.path.isdir(self.folder):
            raise QgsProcessingException(tr(
                "{0}: '{1}' is a file, not a folder; give a folder for the frames.").format(
                    name, folder))
        self.existed = os.path.isdir(self.folder)
        try:
            if self.existed:
                self.staging = tempfile.mkdtemp(prefix=".frames.part-", dir=self.folder)
            else:
                parent = os.path.dirname(self.folder)
                os.makedirs(parent, exist_ok=True)
                self.staging = tempfile.mkdtemp(
                    prefix=".{0}.part-".format(os.path.basename(self.folder)), dir=parent)
        except OSError as error:
            raise QgsProcessingException(tr(
                "{0}: cannot write the frames into '{1}': {2}. Choose a folder you can write "
                "to.").format(name, folder, error.strerror or error)) from None

    def path(self, index):
        return os.path.join(self.staging, frame_name(index, self.count))

    def staged_paths(self):
        return [self.path(i) for i in range(self.count)]

    def final_paths(self):
        return [os.path.join(self.folder, frame_name(i, self.count)) for i in range(self.count)]

    def write_index(self, index):
        with open(os.path.join(self.staging, INDEX_NAME), "w", encoding="utf-8") as f:
            json.dump(index, f, indent=1)

    def commit(self):
        """Move the frames into the folder; returns the folder."""
        try:
            if not self.existed and not os.path.exists(self.folder):
                os.rename(self.staging, self.folder)
                os.chmod(self.folder, 0o777 & ~_umask())  # mkdtemp made it private
            else:
                keep = {os.path.basename(p) for p in self.final_paths()} | {INDEX_NAME}
                for entry in sorted(os.listdir(self.staging)):
                    os.replace(os.path.join(self.staging, entry),
                               os.path.join(self.folder, entry))
                for entry in os.listdir(self.folder):
                    if FRAME_PATTERN.match(entry) and entry not in keep:
                        os.remove(os.path.join(self.folder, entry))  # an earlier run's
                os.rmdir(self.staging)
        except OSError as error:
            raise QgsProcessingException(tr(
                "{0}: could not move the frames into '{1}': {2}.").format(
                    self.name, self.folder, error.strerror or error)) from None
        return self.folder

    def discard(self):
        shutil.rmtree(self.staging, ignore_errors=True)


def _umask():
    mask = os.umask(0)
    os.umask(mask)
    return mask


def temporary_beside(path):
    """A hidden temporary name beside ``path`` with its extension (ffmpeg picks the format by
    it)."""
    folder = os.path.dirname(os.path.abspath(path))
    stem, extension = os.path.splitext(os.path.basename(path))
    return os.path.join(folder, ".{0}.part-{1}{2}".format(stem, uuid.uuid4().hex[:8], extension))


# ---------------------------------------------------------------------------- drawing


def layout_layer(crs, fields, name="frame"):
    """An empty memory line layer for one frame's layout."""
    layer = QgsVectorLayer("LineString?crs={0}".format(crs.authid() or "") if crs.authid()
                           else "LineString", name, "memory")
    if not crs.authid():
        layer.setCrs(crs)
    provider = layer.dataProvider()
    provider.addAttributes(fields.toList())
    layer.updateFields()
    return layer


def add_strokes(layer, table, horizon_name):
    """The layout features of a sketch's StrokeTable, as ``terrainsketch:sketch`` writes them
    (same attributes, the layer's fields being the table's columns; same geometries, same
    order)."""
    fields = layer.fields()
    rows = line_outputs.table_rows(table, fields.names(), horizon_name)
    x, y = table.layout[:, 0].tolist(), table.layout[:, 1].tolist()
    bounds = table.part_offsets.tolist()
    features = []
    for p, stroke in enumerate(table.part_stroke.tolist()):
        piece = QgsFeature(fields)
        piece.setAttributes(list(rows[stroke]))
        a, b = bounds[p], bounds[p + 1]
        piece.setGeometry(QgsGeometry(QgsLineString(x[a:b], y[a:b])))
        features.append(piece)
    layer.dataProvider().addFeatures(features)
    layer.updateExtents()
    return layer


class PageWriter:
    """Draws frames on ``exportlayout``'s page: one size, one resolution."""

    def __init__(self, project, width, height, margin, dpi, labels):
        self.project = project
        self.width, self.height, self.margin, self.dpi = width, height, margin, dpi
        self.labels = labels
        self._exporter = export_layout.ExportLayout()

    def write(self, layer, extent, path, label=None):
        """Draw ``layer`` showing ``extent`` ((xmin, ymin, xmax, ymax), fitted to the page as
        exportlayout fits a layer's extent) to the PNG ``path``."""
        rectangle = QgsRectangle(*extent)
        layout = self._exporter.page_layout(self.project, layer, rectangle, self.width,
                                            self.height, self.margin)
        if self.labels and label:
            self._add_label(layout, label)
        return self._exporter.write_png(layout, path, self.dpi)

    def _add_label(self, layout, text):
        item = QgsLayoutItemLabel(layout)
        item.setText(text)
        font = QFont()
        font.setPointSizeF(LABEL_POINT_SIZE)
        if hasattr(item, "setTextFormat") and hasattr(item, "textFormat"):  # QGIS >= 3.24
            text_format = item.textFormat()
            text_format.setFont(font)
            text_format.setSize(LABEL_POINT_SIZE)
            text_format.setColor(QColor(0, 0, 0))
            item.setTextFormat(text_format)
        else:
            item.setFont(font)
            item.setFontColor(QColor(0, 0, 0))
        item.setBackgroundEnabled(False)
        item.setFrameEnabled(False)
        layout.addLayoutItem(item)
        item.adjustSizeToText()
        item.attemptMove(QgsLayoutPoint(self.margin, self.margin, export_layout.MILLIMETRES))


# ---------------------------------------------------------------------------- GIF and MP4


def write_gif(frame_paths, path, duration_ms, progress):
    """An endlessly looping grey GIF of the frames (GIF_LEVELS levels of grey),
    ``duration_ms`` each, into a temporary file beside ``path``; returns that file (the caller
    moves it into place), or None when progress(fraction) returned False (cancelled)."""
    from PIL import Image  # Debian's python3-pil

    palette = [level for grey in range(256) for level in (grey, grey, grey)]
    images = []
    for i, frame in enumerate(frame_paths):
        if progress(0.9 * i / len(frame_paths)) is False:
            return None
        with Image.open(frame) as image:
            grey = image.convert("L").point(GIF_GREYS)
        # Palette images with a grey palette (Pillow 9.4 cannot write "L" frames after the
        # first: it looks for a palette they do not have).
        indexed = Image.frombytes("P", grey.size, grey.tobytes())
        indexed.putpalette(palette)
        images.append(indexed)
    temporary = temporary_beside(path)
    try:
        images[0].save(temporary, format="GIF", save_all=True, append_images=images[1:],
                       duration=int(duration_ms), loop=0, optimize=False)
    except BaseException:
        if os.path.exists(temporary):
            os.remove(temporary)
        raise
    return temporary


def _encoders(ffmpeg):
    try:
        done = subprocess.run([ffmpeg, "-hide_banner", "-encoders"], capture_output=True,
                              text=True, timeout=60, stdin=subprocess.DEVNULL)
    except (OSError, subprocess.SubprocessError):
        return ""
    return done.stdout


def write_mp4(ffmpeg, pattern, count, path, duration_ms, progress):
    """An MP4 of the ``count`` numbered frames ``pattern`` (an ffmpeg %0Nd pattern) at 1000 /
    duration_ms frames a second, into a temporary file beside ``path``; returns it, or None
    when progress(fraction) returned False (ffmpeg is stopped and its file removed).  Raises
    QgsProcessingException when ffmpeg fails."""
    codec = (["-c:v", "libx264", "-crf", "20", "-preset", "medium"]
             if "libx264" in _encoders(ffmpeg) else ["-c:v", "mpeg4", "-q:v", "3"])
    temporary = temporary_beside(path)
    report = temporary_beside(path + ".progress")
    command = [ffmpeg, "-nostdin", "-y", "-loglevel", "error", "-progress", report,
               "-framerate", "1000/{0:d}".format(int(duration_ms)), "-i", pattern,
               # yuv420p wants even sizes: pad with white
               "-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2:color=white,format=yuv420p",
               *codec, "-movflags", "+faststart", temporary]
    stderr = tempfile.TemporaryFile()
    finished = False
    try:
        process = subprocess.Popen(command, stdin=subprocess.DEVNULL,
                                   stdout=subprocess.DEVNULL, stderr=stderr)
        while process.poll() is None:
            if progress(_frames_done(report) / max(count, 1)) is False:
                process.kill()
                process.wait()
                return None
            time.sleep(0.05)
        if process.returncode != 0 or not os.path.isfile(temporary):
            stderr.seek(0)
            message = stderr.read().decode("utf-8", "replace").strip().splitlines()
            raise QgsProcessingException(tr("OUTPUT_MP4: ffmpeg could not write '{0}': "
                                            "{1}").format(path, message[-1] if message
                                                          else process.returncode))
        finished = True
        return temporary
    finally:
        stderr.close()
        if os.path.exists(report):
            os.remove(report)
        if not finished and os.path.exists(temporary):
            os.remove(temporary)


def _frames_done(report):
    """The last 'frame=N' ffmpeg's -progress wrote so far (0 before the first)."""
    try:
        with open(report, encoding="ascii", errors="replace") as f:
            found = re.findall(r"^frame=(\d+)", f.read(), re.MULTILINE)
    except OSError:
        return 0
    return int(found[-1]) if found else 0
