"""terrainsketch:animate -- a turntable around the terrain, or a walk of panoramas along a path.

KIND 0, turntable: oblique sketches from azimuths START to END by STEP (the sketch's view from
any direction: the four sides are sketched from the DEM's own rating, every other azimuth from
its rotated grid, rated once per azimuth and kept in ``core.azimuth.CACHE``).  KIND 1, walk:
panoramas (``terrainsketch:panorama``) from observers every SPACING metres along the first line
of PATH, each looking along the path.  Every frame is drawn with ``exportlayout``'s page at one
size and one scale, each showing the same rectangle about its pivot (``core.animation``), so the
drawing does not jump; the frames go into a folder of numbered PNGs, an animated GIF and, when
ffmpeg is installed, an MP4 (``frames``), all written whole or not at all.
"""
import dataclasses
import math
import os

import numpy as np
from qgis.core import (
    Qgis,
    QgsApplication,
    QgsCategorizedSymbolRenderer,
    QgsCoordinateTransform,
    QgsDistanceArea,
    QgsFeatureRequest,
    QgsPointXY,
    QgsProcessing,
    QgsProcessingException,
    QgsProcessingFeatureSource,
    QgsProcessingFeedback,
    QgsProcessingMultiStepFeedback,
    QgsProcessingOutputNumber,
    QgsProcessingParameterBoolean,
    QgsProcessingParameterDefinition,
    QgsProcessingParameterEnum,
    QgsProcessingParameterFeatureSource,
    QgsProcessingParameterFileDestination,
    QgsProcessingParameterFolderDestination,
    QgsProcessingParameterNumber,
    QgsProcessingUtils,
    QgsProject,
    QgsReferencedPointXY,
    QgsRendererCategory,
    QgsWkbTypes,
)

from ..core import animation, azimuth, corecells, sketch, views
from ..core.errors import Cancelled
from . import any_direction, frames, style_variants, styles, view_record_store
from . import common_parameters as common
from .base import TerrainSketchAlgorithm, _is_null
from .export_layout import NO_THREADING, check_page
from .sketch import Sketch, stroke_fields

PANORAMA_ID = "terrainsketch:panorama"
TURNTABLE, WALK = 0, 1

if hasattr(Qgis, "ProcessingParameterFlag"):  # QGIS >= 3.36
    OPTIONAL = Qgis.ProcessingParameterFlag.Optional
    ADVANCED = Qgis.ProcessingParameterFlag.Advanced
else:
    OPTIONAL = QgsProcessingParameterDefinition.FlagOptional
    ADVANCED = QgsProcessingParameterDefinition.FlagAdvanced

# The sketch's own parameters, taken from terrainsketch:sketch under their ids (so labels,
# defaults and help stay the sketch's); VIEW and AZIMUTH give way to START, END and STEP.
SKETCH_PARAMETERS = (
    ["TOLERANCE_MODE"]
    + [name for key in corecells.TYPE_KEYS
       for name in (common.draw_name(key), common.tolerance_name(key),
                    common.extend_left_name(key), common.extend_right_name(key))]
    + ["SIMPLIFY_METHOD", "SIMPLIFY_TOLERANCE", "VERTICAL_EXAGGERATION", "PROFILE_SEPARATION",
       "HORIZON", "DEPTH_CUEING", "DEPTH_DETAIL", "NEG_PARALLEL_SYMBOL"])
# The panorama's own (SPEC section 10): (id, label, default, minimum, maximum); a boolean when
# the default is one.  Taken from terrainsketch:panorama itself when it is installed.
PANORAMA_PARAMETERS = (
    ("OBSERVER_HEIGHT", "Eye above the ground (m)", 1.7, 0.0, None),
    ("SNAP_RADIUS", "Snap radius (m, 0 = off)", 0.0, 0.0, None),
    ("FIELD_OF_VIEW", "Field of view (degrees)", 120.0, 0.001, 360.0),
    ("ANGULAR_STEP", "Angle between rays (degrees)", 0.05, 0.0001, 10.0),
    ("MIN_DISTANCE", "Nearest ring (m, 0 = two cells)", 0.0, 0.0, None),
    ("MAX_DISTANCE", "Farthest ring (m, 0 = auto)", 0.0, 0.0, None),
    ("REFRACTION", "Refraction coefficient", 0.13, 0.0, 1.0),
    ("FOCAL_LENGTH", "Focal length (0 = automatic)", 0.0, 0.0, None),
    ("SKYLINE", "Draw the skyline", True, None, None),
)
# Digits the walk's number fields show where the panorama gives none (1 otherwise).
WALK_DECIMALS = {"OBSERVER_HEIGHT": 2, "ANGULAR_STEP": 3, "REFRACTION": 2}
# Defaults that differ between the sketch and the panorama (readable panoramas extend every
# type in full, at smaller shares, with depth cueing): empty here, the kind's own when run.
KIND_DEFAULTS = tuple(
    [name for key in corecells.TYPE_KEYS
     for name in (common.tolerance_name(key), common.extend_left_name(key),
                  common.extend_right_name(key))] + ["DEPTH_CUEING"])
WALK_FIELD_OF_VIEW = 120.0  # looking along the path, not all round
DEFAULT_EXAGGERATION = {TURNTABLE: 3.0, WALK: 1.5}  # the sketch's and the panorama's


_SKETCH_DEFAULTS = {}


def sketch_defaults():
    """terrainsketch:sketch's defaults of KIND_DEFAULTS."""
    if not _SKETCH_DEFAULTS:
        model = Sketch()
        model.initAlgorithm()
        _SKETCH_DEFAULTS.update(
            {name: model.parameterDefinition(name).defaultValue() for name in KIND_DEFAULTS})
    return dict(_SKETCH_DEFAULTS)


def _panorama_class():
    """The class of terrainsketch:panorama (algorithms/panorama.py), or None without it."""
    try:
        from . import panorama
    except ImportError:
        return None
    for value in vars(panorama).values():
        if (isinstance(value, type) and issubclass(value, TerrainSketchAlgorithm)
                and value is not TerrainSketchAlgorithm and value.__module__ == panorama.__name__):
            try:
                if value().name() == "panorama":
                    return value
            except Exception:  # noqa: BLE001 -- not an algorithm we can make: no definitions
                continue
    return None


class Animate(TerrainSketchAlgorithm):
    ICON = "terrain_sketch.svg"
    INPUT = "INPUT"
    BAND = "BAND"
    METRIC = "METRIC"
    Z_FACTOR = "Z_FACTOR"
    RATING = "RATING"
    KIND = "KIND"
    START = "START"
    END = "END"
    STEP = "STEP"
    PATH = "PATH"
    SPACING = "SPACING"
    VERTICAL_EXAGGERATION = "VERTICAL_EXAGGERATION"
    WIDTH = "WIDTH"
    HEIGHT = "HEIGHT"
    MARGIN = "MARGIN"
    DPI = "DPI"
    FRAME_LABELS = "FRAME_LABELS"
    FRAME_DURATION = "FRAME_DURATION"
    OUTPUT_FOLDER = "OUTPUT_FOLDER"
    OUTPUT_GIF = "OUTPUT_GIF"
    OUTPUT_MP4 = "OUTPUT_MP4"
    FRAME_COUNT = "FRAME_COUNT"

    def name(self):
        return "animate"

    def displayName(self):  # noqa: N802
        return self.tr("Animate: turntable or walk (PNG frames, GIF, MP4)")

    def tags(self):
        return self.tr("animation,turntable,rotate,walk,panorama,gif,mp4,video,frames,"
                       "sketch").split(",")

    def flags(self):
        # The frames are print layouts, which render on the main thread (as exportlayout).
        return super().flags() | NO_THREADING

    def shortHelpString(self):  # noqa: N802
        return self.tr(
            "<p>Animates a terrain sketch (the thesis: \"when this limitation [the fixed views] "
            "is removed it will be possible to consider animation\"). <i>Turntable</i>: oblique "
            "sketches from azimuths <b>Start</b> to <b>End</b> by <b>Step</b> degrees, as "
            "<i>Sketch terrain</i> draws them from any direction. <i>Walk</i>: panoramas from "
            "observers every <b>Spacing</b> metres along the first line of <b>Path</b>, each "
            "looking along the path (needs <i>Panorama</i>).</p>"
            "<p>Every frame is drawn as <i>Export sketch for print</i> draws a sketch, on one "
            "page size and at one scale for all frames: each frame shows the same rectangle "
            "about the terrain's centre (turntable: the DEM's centre on the ground; walk: the "
            "observer's eye), wide and high enough for every frame, so the drawing turns or "
            "moves without jumping. With tolerances as a <i>share of cells</i> each view keeps "
            "the same share as core cells, so the density stays steady between frames.</p>"
            "<h3>Parameters</h3>"
            "<p><b>Start</b>, <b>End</b>, <b>Step</b> (turntable): azimuths in degrees clockwise "
            "from north, the direction the viewer looks from (180 from the south); End is "
            "included when a step lands on it; a negative step turns the other way. A full turn "
            "that ends where it started shows that view twice: for a seamless loop end one step "
            "short (180, 530, 10: 36 frames).</p>"
            "<p><b>Path</b>, <b>Spacing</b> (walk): a line layer (any CRS) and the metres "
            "between observers, the first at the line's start.</p>"
            "<p>The sketch's parameters (tolerances, extensions, simplification, vertical "
            "exaggeration, separation, horizon, depth cueing, symbols) and the panorama's "
            "(observer height, field of view, angular step, distances, refraction, focal "
            "length, skyline) keep their meaning and ids. Where the sketch's and the "
            "panorama's defaults differ (tolerances, extensions, depth cueing, vertical "
            "exaggeration) the parameter is empty by default: the sketch's default in a "
            "turntable, the panorama's in a walk (exaggeration 3 and 1.5).</p>"
            "<p><b>Page width</b>, <b>Page height</b>, <b>Margin</b> (mm) and "
            "<b>Resolution</b> (dpi): as <i>Export sketch for print</i>; every frame is the "
            "page size times the resolution in pixels. <b>Frame labels</b>: the azimuth or "
            "the distance along the path in the page's top-left corner. <b>Frame "
            "duration</b>: milliseconds per frame in the GIF and the MP4.</p>"
            "<p><b>Frames folder</b>: frame_0000.png, frame_0001.png, ... in frame order, and "
            "frames.json (each frame's azimuth or station and map extent: "
            "<i>Export sketch for print</i> with that extent remakes a frame). "
            "<b>Animated GIF</b>: grey (16 levels), looping. <b>MP4 video</b> (optional): needs "
            "ffmpeg on PATH; without it the log says so and no MP4 is written. A cancelled "
            "run stops between frames and writes nothing: no frames, no GIF, no MP4.</p>")

    # ------------------------------------------------------------------ parameters

    def initAlgorithm(self, config=None):  # noqa: N802
        common.add_dem_parameters(self)
        self.addParameter(QgsProcessingParameterEnum(
            self.KIND, self.tr("Animation"),
            options=[self.tr("Turntable (oblique sketches around the terrain)"),
                     self.tr("Walk (panoramas along a path)")], defaultValue=TURNTABLE))
        for name, label, default in (
                (self.START, "Turntable: first azimuth (degrees; 180: south)", 180.0),
                (self.END, "Turntable: last azimuth (degrees, included)", 530.0),
                (self.STEP, "Turntable: step, degrees (negative: other way)", 10.0)):
            self.addParameter(common.with_decimals(QgsProcessingParameterNumber(
                name, self.tr(label), type=QgsProcessingParameterNumber.Type.Double,
                defaultValue=default, minValue=-36000.0, maxValue=36000.0), 1))
        self.addParameter(QgsProcessingParameterFeatureSource(
            self.PATH, self.tr("Walk: path (its first line)"),
            [QgsProcessing.SourceType.TypeVectorLine], optional=True))
        self.addParameter(common.with_decimals(QgsProcessingParameterNumber(
            self.SPACING, self.tr("Walk: metres between observers"),
            type=QgsProcessingParameterNumber.Type.Double, defaultValue=250.0, minValue=0.0,
            optional=True), 1))
        self._add_sketch_parameters()
        self._add_panorama_parameters()
        for name, label, default, minimum in (
                (self.WIDTH, "Page width (mm)", 160.0, 10.0),
                (self.HEIGHT, "Page height (mm)", 90.0, 10.0),
                (self.MARGIN, "Margin (mm)", 4.0, 0.0)):
            definition = QgsProcessingParameterNumber(
                name, self.tr(label), type=QgsProcessingParameterNumber.Type.Double,
                defaultValue=default, minValue=minimum)
            if name == self.MARGIN:
                definition.setFlags(definition.flags() | OPTIONAL)
            self.addParameter(common.with_decimals(definition, 1))
        self.addParameter(QgsProcessingParameterNumber(
            self.DPI, self.tr("Resolution (dots per inch)"),
            type=QgsProcessingParameterNumber.Type.Integer, defaultValue=150, minValue=30,
            maxValue=2400))
        self.addParameter(QgsProcessingParameterBoolean(
            self.FRAME_LABELS, self.tr("Frame labels (azimuth or distance)"),
            defaultValue=False, optional=True))
        duration = QgsProcessingParameterNumber(
            self.FRAME_DURATION, self.tr("Frame duration (milliseconds)"),
            type=QgsProcessingParameterNumber.Type.Integer, defaultValue=100, minValue=10,
            maxValue=60000, optional=True)
        duration.setFlags(duration.flags() | ADVANCED)
        self.addParameter(duration)
        self.addParameter(QgsProcessingParameterFolderDestination(
            self.OUTPUT_FOLDER, self.tr("Frames folder (numbered PNGs)")))
        self.addParameter(QgsProcessingParameterFileDestination(
            self.OUTPUT_GIF, self.tr("Animated GIF"), self.tr("GIF files (*.gif)"),
            optional=True, createByDefault=True))
        self.addParameter(QgsProcessingParameterFileDestination(
            self.OUTPUT_MP4, self.tr("MP4 video (needs ffmpeg)"), self.tr("MP4 files (*.mp4)"),
            optional=True, createByDefault=False))
        self.addOutput(QgsProcessingOutputNumber(self.FRAME_COUNT, self.tr("Frames written")))
        self._set_help()

    def _add_sketch_parameters(self):
        """The sketch's parameters, its own definitions under their ids, optional here (a
        headless run may leave them at their defaults).  Those whose default differs between
        the sketch and the panorama are empty by default: the kind's own default."""
        model = Sketch()
        model.initAlgorithm()
        for name in SKETCH_PARAMETERS:
            definition = model.parameterDefinition(name).clone()
            # Advanced: the dialog leads with the animation; the defaults make good frames.
            definition.setFlags(definition.flags() | OPTIONAL | ADVANCED)
            # Labels that fit QGIS's default dialog width with " [optional]": the bare stroke
            # type (its meaning is in the help), what empty or 0 means in the help.
            for index, key in enumerate(corecells.TYPE_KEYS):
                if name.endswith(key):
                    definition.setDescription(definition.description().replace(
                        self.tr(common.TYPE_LABELS[index]), corecells.TYPES[index]))
            if name == "PROFILE_SEPARATION":
                definition.setDescription(self.tr("Profile separation (0 = automatic)"))
            if name == "SIMPLIFY_TOLERANCE":
                definition.setDescription(self.tr("Simplification tolerance (0 = off)"))
            if name == self.VERTICAL_EXAGGERATION:
                common.with_help(definition, getattr(definition, "help", str)() + self.tr(
                    " Empty: 3 for a turntable, 1.5 for a walk."))
                definition.setDefaultValue(None)
            elif name in KIND_DEFAULTS:
                # The label stays the sketch's (a longer one would not fit the dialog's
                # width); what empty means goes into the help.
                common.with_help(definition, getattr(definition, "help", str)() + self.tr(
                    " Empty: the sketch's default for a turntable, the panorama's for a "
                    "walk."))
                definition.setDefaultValue(None)
            self.addParameter(definition)

    def _with_sketch_defaults(self, parameters):
        """``parameters`` with the sketch's defaults where a kind-dependent one is empty."""
        filled = dict(parameters)
        for name, value in sketch_defaults().items():
            if _is_null(filled.get(name)) or filled.get(name) == "":
                filled[name] = value
        return filled

    def _add_panorama_parameters(self):
        panorama_class = _panorama_class()
        model = None
        if panorama_class is not None:
            model = panorama_class()
            model.initAlgorithm()
        for name, label, default, minimum, maximum in PANORAMA_PARAMETERS:
            definition = model.parameterDefinition(name) if model is not None else None
            if definition is not None:
                definition = definition.clone()
            elif isinstance(default, bool):
                definition = QgsProcessingParameterBoolean(name, self.tr(label),
                                                           defaultValue=default)
            else:
                definition = QgsProcessingParameterNumber(
                    name, self.tr(label), type=QgsProcessingParameterNumber.Type.Double,
                    defaultValue=default, minValue=minimum)
                if maximum is not None:
                    definition.setMaximum(maximum)
            if name == "FIELD_OF_VIEW":
                definition.setDefaultValue(WALK_FIELD_OF_VIEW)
            # The walk's own short label: the panorama's, behind "Walk: ", may not fit.
            definition.setDescription(self.tr("Walk: {0}").format(self.tr(label)))
            definition.setFlags(definition.flags() | OPTIONAL | ADVANCED)
            if "decimals" not in (definition.metadata().get("widget_wrapper") or {}):
                # the dialog's 6 digits otherwise; the panorama's own, where it gives them
                common.with_decimals(definition, WALK_DECIMALS.get(name, 1))
            self.addParameter(definition)

    def _set_help(self):
        texts = {
            self.KIND: "Turntable: sketches from START to END by STEP degrees. Walk: panoramas "
                       "every SPACING metres along PATH (needs terrainsketch:panorama).",
            self.START: "Azimuth of the first frame: degrees clockwise from north, where the "
                        "viewer stands (180: from the south).",
            self.END: "Azimuth of the last frame, included when a step lands on it.",
            self.STEP: "Degrees between frames; negative to turn anticlockwise. Not 0.",
            self.PATH: "Walk: a line layer in any CRS; its first line is walked from its "
                       "start.",
            self.SPACING: "Walk: metres between observers along the path.",
            self.WIDTH: "Page width in millimetres (as Export sketch for print).",
            self.HEIGHT: "Page height in millimetres.",
            self.MARGIN: "White margin around the drawing, in millimetres.",
            self.DPI: "Dots per inch: each frame is the page size times this, in pixels.",
            self.FRAME_LABELS: "Write the azimuth, or the distance along the path, on each "
                               "frame.",
            self.FRAME_DURATION: "How long each frame shows in the GIF and the MP4.",
            self.OUTPUT_FOLDER: "The folder of numbered PNG frames (and frames.json).",
            self.OUTPUT_GIF: "An animated, looping, grey GIF of the frames.",
            self.OUTPUT_MP4: "An MP4 (H.264) of the frames; needs ffmpeg on PATH.",
        }
        # The walk's panorama parameters, where terrainsketch:panorama did not give its own.
        walk = {
            "OBSERVER_HEIGHT": "Walk: the eye's height above the ground at each observer, in "
                               "metres.",
            "SNAP_RADIUS": "Walk: each observer moves to the highest cell centre within this "
                           "many metres (DEMs put summits too low); 0 keeps it where it is.",
            "FIELD_OF_VIEW": "Walk: the width of each panorama, in degrees.",
            "ANGULAR_STEP": "Walk: degrees between the panorama's rays (one column each).",
            "MIN_DISTANCE": "Walk: the nearest ring drawn, in metres (0: two cells away).",
            "MAX_DISTANCE": "Walk: the farthest ring drawn, in metres (0: the DEM's farthest "
                            "corner).",
            "REFRACTION": "Walk: the refraction coefficient of the Earth's curvature "
                          "correction (0.13, as panorama generators use).",
            "FOCAL_LENGTH": "Walk: drawing units per radian of view (0: neighbouring rays one "
                            "cell apart).",
            "SKYLINE": "Walk: draw the upper outline of all rings.",
        }
        for name, text in walk.items():
            definition = self.parameterDefinition(name)
            if definition is not None and not getattr(definition, "help", str)().strip():
                texts[name] = text
        for name, text in texts.items():
            definition = self.parameterDefinition(name)
            if definition is not None and hasattr(definition, "setHelp"):
                definition.setHelp(self.tr(text))

    # ------------------------------------------------------------------ processing

    def processAlgorithm(self, parameters, context, feedback):  # noqa: N802
        kind = self.parameterAsEnum(parameters, self.KIND, context)
        page = self._page(parameters, context)
        targets = self._targets(parameters, context)
        if kind == TURNTABLE:
            azimuths = self._azimuths(parameters, context)
            count = len(azimuths)
        else:
            path_xy, path_crs = self._path(parameters, context)
            count = None
        dem_input = common.read_dem_input(self, parameters, context, feedback)
        grid, layout_crs = common.grid_of(dem_input, context, feedback)
        if kind == TURNTABLE:
            plan = self._turntable(parameters, context, feedback, dem_input, grid, azimuths)
        else:
            plan = self._walk(parameters, context, feedback, dem_input, grid, layout_crs,
                              path_xy, path_crs)
            count = len(plan.stations)
        steps = QgsProcessingMultiStepFeedback(plan.steps + 1, feedback)
        staged = frames.StagedFrames(self.OUTPUT_FOLDER, targets["folder"], count)
        temporaries, created = [], []
        try:
            writer = frames.PageWriter(context.project() or QgsProject.instance(),
                                       page["width"], page["height"], page["margin"],
                                       page["dpi"], page["labels"])
            index = plan.draw(self, writer, staged, steps, layout_crs)
            steps.setCurrentStep(plan.steps)
            self.check_cancelled(steps)
            staged.write_index(dict(index, page={k: page[k] for k in (
                "width", "height", "margin", "dpi")}, layout_crs=layout_crs.authid()))
            results = self._encode(staged, targets, page, steps, temporaries, created)
            self.check_cancelled(steps)
            # Everything is complete: move it all into place.
            results[self.OUTPUT_FOLDER] = staged.commit()
            for temporary, final in temporaries:
                os.replace(temporary, final)
            temporaries, created = [], []
        except Cancelled:
            raise QgsProcessingException(self.tr("Cancelled: nothing was written.")) from None
        finally:
            staged.discard()
            for temporary, _ in temporaries:
                if os.path.exists(temporary):
                    os.remove(temporary)
            for folder in created:  # deepest first; only if still empty
                try:
                    os.rmdir(folder)
                except OSError:
                    pass
        results[self.FRAME_COUNT] = count
        feedback.pushInfo(self.tr("Wrote {0} frames into {1}.").format(
            count, results[self.OUTPUT_FOLDER]))
        return results

    # ------------------------------------------------------------------ reading parameters

    def _page(self, parameters, context):
        width, height = (self.parameterAsDouble(parameters, name, context)
                         for name in (self.WIDTH, self.HEIGHT))
        margin = (self.parameterAsDouble(parameters, self.MARGIN, context)
                  if not _is_null(parameters.get(self.MARGIN)) else 4.0)
        dpi = self.parameterAsInt(parameters, self.DPI, context)
        check_page(self, width, height, margin, dpi)
        labels = (self.parameterAsBoolean(parameters, self.FRAME_LABELS, context)
                  if not _is_null(parameters.get(self.FRAME_LABELS)) else False)
        duration = (self.parameterAsInt(parameters, self.FRAME_DURATION, context)
                    if not _is_null(parameters.get(self.FRAME_DURATION)) else 100)
        if not 10 <= duration <= 60000:
            raise QgsProcessingException(self.tr(
                "FRAME_DURATION must be between 10 and 60000 milliseconds, not {0}.").format(
                    duration))
        return dict(width=width, height=height, margin=margin, dpi=dpi, labels=labels,
                    duration=duration)

    def _targets(self, parameters, context):
        folder = self.parameterAsString(parameters, self.OUTPUT_FOLDER, context)
        if not folder or folder == QgsProcessing.TEMPORARY_OUTPUT:
            folder = QgsProcessingUtils.generateTempFilename("frames")
        gif = self.parameterAsFileOutput(parameters, self.OUTPUT_GIF, context)
        mp4 = self.parameterAsFileOutput(parameters, self.OUTPUT_MP4, context)
        for name, path in ((self.OUTPUT_GIF, gif), (self.OUTPUT_MP4, mp4)):
            if path and os.path.isdir(path):
                raise QgsProcessingException(self.tr(
                    "{0}: '{1}' is a folder; give a file name.").format(name, path))
        if gif:
            try:
                import PIL  # noqa: F401
            except ImportError:
                raise QgsProcessingException(self.tr(
                    "OUTPUT_GIF needs the Python package Pillow (Debian: apt install "
                    "python3-pil), which is not installed; install it, or leave OUTPUT_GIF "
                    "empty for the frames alone.")) from None
        return dict(folder=folder, gif=gif or None, mp4=mp4 or None)

    def _azimuths(self, parameters, context):
        start, end, step = (self.parameterAsDouble(parameters, name, context)
                            for name in (self.START, self.END, self.STEP))
        try:
            return animation.turntable_azimuths(start, end, step)
        except ValueError as error:
            raise QgsProcessingException(str(error) + ".") from None

    def _optional(self, parameters, name, context, reader, default):
        if _is_null(parameters.get(name)):
            definition = self.parameterDefinition(name)
            value = definition.defaultValue() if definition is not None else None
            return default if value is None else value
        return reader(parameters, name, context)

    def _vertical_exaggeration(self, parameters, context, kind):
        value = self._optional(parameters, self.VERTICAL_EXAGGERATION, context,
                               self.parameterAsDouble, DEFAULT_EXAGGERATION[kind])
        if not (math.isfinite(value) and value >= 0):
            raise QgsProcessingException(self.tr(
                "VERTICAL_EXAGGERATION must be 0 or more, not {0}.").format(value))
        return float(value)

    def _sketch_params(self, parameters, context):
        """core.sketch.SketchParams as terrainsketch:sketch reads them (its view is set per
        frame), and the layout style (renderer_for, with the depth field or not)."""
        choices = common.read_core_cell_choices(self, parameters, context)
        separation, simplify_tolerance = (
            float(self._optional(parameters, name, context, self.parameterAsDouble, 0.0))
            for name in ("PROFILE_SEPARATION", "SIMPLIFY_TOLERANCE"))
        for name, value in (("PROFILE_SEPARATION", separation),
                            ("SIMPLIFY_TOLERANCE", simplify_tolerance)):
            if not (math.isfinite(value) and value >= 0):
                raise QgsProcessingException(self.tr("{0} must be 0 or more, not {1}.").format(
                    name, value))
        params = choices.sketch_params(
            vertical_exaggeration=self._vertical_exaggeration(parameters, context, TURNTABLE),
            separation=separation,
            horizon=bool(self._optional(parameters, "HORIZON", context,
                                        self.parameterAsBoolean, True)),
            simplify_method=self._optional(parameters, "SIMPLIFY_METHOD", context,
                                           self.parameterAsEnum, 0),
            simplify_tolerance=simplify_tolerance)
        params.depth_detail = common.read_depth_detail(self, parameters, context)
        cueing = self._optional(parameters, "DEPTH_CUEING", context, self.parameterAsEnum,
                                style_variants.DEPTH_OFF)
        symbol = self._optional(parameters, "NEG_PARALLEL_SYMBOL", context,
                                self.parameterAsEnum, style_variants.NEG_PARALLEL_SOLID)
        return params, cueing, style_variants.renderer_for(cueing, symbol)

    # ------------------------------------------------------------------ turntable

    def _turntable(self, parameters, context, feedback, dem_input, grid, azimuths):
        parameters = self._with_sketch_defaults(parameters)
        params, cueing, renderer_for = self._sketch_params(parameters, context)
        d = dem_input
        z_reference = float(np.nanmin(grid.z))
        views_of = []
        for value in azimuths:
            side = azimuth.cardinal_view(value)
            if side is not None:
                z_view = views.to_view(grid.z, side)
                rows = views.profiles_are_rows(side)
                along = grid.cell_width if rows else grid.cell_height
                across = grid.cell_height if rows else grid.cell_width
                centre = (z_view.shape[1] / 2.0, z_view.shape[0] / 2.0)
            else:
                rot = azimuth.plan(grid.z.shape, grid.geotransform, grid.cell_width,
                                   grid.cell_height, value)
                z_raw, ok = azimuth.resample(rot, d.dem, d.valid)
                z_view = np.where(ok, z_raw * d.z_factor, np.nan)[::-1]  # from the front
                along = across = rot.cell_size
                centre = animation.rotated_centre(rot.to_dem, rot.shape, rot.dem_shape)
            if not np.isfinite(z_view).any():
                raise QgsProcessingException(self.tr(
                    "The view from azimuth {0:g} has no valid cell.").format(value))
            frame = animation.oblique_frame(
                z_view, along, across, params.separation,
                params.vertical_exaggeration, grid.height_scale, grid.lower_left(), centre,
                z_reference)
            views_of.append((value, side, frame))
        extents = animation.common_frames([frame for _, _, frame in views_of])
        if animation.repeats_first(azimuths):
            feedback.pushWarning(self.tr(
                "The last azimuth ({0:g}) shows the same view as the first ({1:g}): a looping "
                "GIF shows it twice. For a seamless loop end one step earlier.").format(
                    azimuths[-1], azimuths[0]))
        feedback.pushInfo(self.tr(
            "Turntable: {0} frames from azimuth {1:g} to {2:g} by {3:g} degrees; every frame "
            "shows {4:g} x {5:g} layout units about the DEM's centre.").format(
                len(azimuths), azimuths[0], azimuths[-1],
                azimuths[1] - azimuths[0] if len(azimuths) > 1 else 0.0,
                extents[0][2] - extents[0][0], extents[0][3] - extents[0][1]))
        return TurntablePlan(self, parameters, context, dem_input, grid, params, cueing,
                             renderer_for, views_of, extents)

    # ------------------------------------------------------------------ walk

    def _path(self, parameters, context):
        """The first line of PATH: its vertices (N, 2) and its CRS."""
        if _is_null(parameters.get(self.PATH)) or parameters.get(self.PATH) == "":
            raise QgsProcessingException(self.tr(
                "PATH: KIND 1 (walk) needs a line layer to walk along; none was given."))
        source = self.parameterAsSource(parameters, self.PATH, context)
        if source is None:
            raise QgsProcessingException(self.invalidSourceError(parameters, self.PATH))
        if QgsWkbTypes.geometryType(source.wkbType()) != QgsWkbTypes.GeometryType.LineGeometry:
            raise QgsProcessingException(self.tr("PATH must be a line layer."))
        # A degenerate line is QGIS's "invalid geometry": say what is wrong with it here.
        skip_checks = QgsProcessingFeatureSource.Flag.FlagSkipGeometryValidityChecks
        for feature in source.getFeatures(QgsFeatureRequest(), skip_checks):
            geometry = feature.geometry()
            if geometry is None or geometry.isEmpty():
                continue
            if geometry.isMultipart():
                parts = geometry.asMultiPolyline()
                line = next((part for part in parts if len(part) >= 2), None)
            else:
                line = geometry.asPolyline()
            if line and len(line) >= 2:
                return np.array([(p.x(), p.y()) for p in line], dtype=np.float64), \
                    source.sourceCrs()
        raise QgsProcessingException(self.tr(
            "PATH has no line to walk along (no features, or only empty geometries)."))

    def _walk(self, parameters, context, feedback, dem_input, grid, layout_crs, path_xy,
              path_crs):
        spacing = self._optional(parameters, self.SPACING, context, self.parameterAsDouble,
                                 250.0)
        if not (math.isfinite(spacing) and spacing > 0):
            raise QgsProcessingException(self.tr(
                "SPACING must be greater than 0 metres, not {0}.").format(spacing))
        # A path without a CRS is taken to be in the DEM's.
        transform = QgsCoordinateTransform(
            path_crs if path_crs.isValid() else dem_input.layer.crs(), layout_crs,
            context.transformContext())
        layout_xy = np.array([(p.x(), p.y()) for p in (
            transform.transform(QgsPointXY(x, y)) for x, y in path_xy.tolist())])
        metres = grid.height_scale and 1.0 / grid.height_scale  # metres per layout unit
        try:
            stations = animation.walk_stations(layout_xy, spacing / metres)
        except ValueError as error:
            raise QgsProcessingException(self.tr("PATH: {0}.").format(error)) from None
        on_dem = self._stations_on_dem(stations, dem_input, layout_crs, context)
        if not any(on_dem):
            raise QgsProcessingException(self.tr(
                "PATH lies outside the DEM (or on its nodata): none of its {0} observers, "
                "every {1:g} m along it, stands on a valid cell.").format(len(stations),
                                                                       spacing))
        if not all(on_dem):
            feedback.pushWarning(self.tr(
                "{0} of the {1} observers along PATH are off the DEM (or on nodata) and are "
                "left out.").format(on_dem.count(False), len(stations)))
        stations = [s for s, ok in zip(stations, on_dem) if ok]
        distance_area = QgsDistanceArea()
        distance_area.setSourceCrs(layout_crs, context.transformContext())
        distance_area.setEllipsoid("WGS84")
        headings = []
        for station in stations:
            bearing = distance_area.bearing(QgsPointXY(*station.behind),
                                            QgsPointXY(*station.ahead))
            if not math.isfinite(bearing):
                bearing = math.radians(station.grid_bearing())
            headings.append(math.degrees(bearing) % 360.0)
        return WalkPlan(self, parameters, context, feedback, dem_input, layout_crs, stations,
                        headings, metres)

    def _stations_on_dem(self, stations, dem_input, layout_crs, context):
        """Whether each station stands where the DEM has a value (the four cells around it
        valid, as the panorama's bilinear z(P) needs)."""
        d = dem_input
        to_dem = QgsCoordinateTransform(layout_crs, d.layer.crs(), context.transformContext())
        x0, a, b, y0, c, e = d.info.geotransform
        det = a * e - b * c
        n_rows, n_cols = d.valid.shape
        result = []
        for station in stations:
            p = to_dem.transform(QgsPointXY(*station.position))
            dx, dy = p.x() - x0, p.y() - y0
            col, row = (e * dx - b * dy) / det, (-c * dx + a * dy) / det
            if not (0 <= col <= n_cols and 0 <= row <= n_rows):
                result.append(False)
                continue
            c0 = int(min(max(math.floor(col - 0.5), 0), n_cols - 1))
            r0 = int(min(max(math.floor(row - 0.5), 0), n_rows - 1))
            c1, r1 = min(c0 + 1, n_cols - 1), min(r0 + 1, n_rows - 1)
            result.append(bool(d.valid[r0, c0] and d.valid[r0, c1] and d.valid[r1, c0]
                               and d.valid[r1, c1]))
        return result

    # ------------------------------------------------------------------ GIF and MP4

    def _encode(self, staged, targets, page, feedback, temporaries, created):
        """The GIF and the MP4 from the staged frames, into temporary files (listed in
        ``temporaries`` with their destinations; folders made for them in ``created``)."""
        results = {self.OUTPUT_GIF: None, self.OUTPUT_MP4: None}
        ffmpeg = frames.ffmpeg_path() if targets["mp4"] else None
        if targets["mp4"] and ffmpeg is None:
            feedback.pushWarning(self.tr(
                "OUTPUT_MP4: ffmpeg is not installed (not found on PATH), so no MP4 was "
                "written; install ffmpeg (Debian: apt install ffmpeg) for one. The frames "
                "and the GIF are written."))
        jobs = [name for name, wanted in ((self.OUTPUT_GIF, targets["gif"]),
                                          (self.OUTPUT_MP4, ffmpeg)) if wanted]
        for n, name in enumerate(jobs):
            final = targets["gif"] if name == self.OUTPUT_GIF else targets["mp4"]

            def progress(fraction, n=n):
                feedback.setProgress(100.0 * (n + fraction) / len(jobs))
                return not feedback.isCanceled()

            created.extend(_make_folders(os.path.dirname(os.path.abspath(final))))
            if name == self.OUTPUT_GIF:
                feedback.pushInfo(self.tr("Encoding the GIF ..."))
                temporary = frames.write_gif(staged.staged_paths(), final, page["duration"],
                                             progress)
            else:
                feedback.pushInfo(self.tr("Encoding the MP4 with {0} ...").format(ffmpeg))
                digits = len(frames.frame_name(0, staged.count)) - len("frame_.png")
                pattern = os.path.join(staged.staging, "frame_%0{0}d.png".format(digits))
                temporary = frames.write_mp4(ffmpeg, pattern, staged.count, final,
                                             page["duration"], progress)
            if temporary is not None:
                temporaries.append((temporary, final))
            self.check_cancelled(feedback)
            results[name] = final
        return results


def _make_folders(folder):
    """Create ``folder`` and its missing parents; the ones made, deepest first."""
    missing = []
    while folder and not os.path.isdir(folder):
        missing.append(folder)
        parent = os.path.dirname(folder)
        if parent == folder:
            break
        folder = parent
    for path in reversed(missing):
        os.mkdir(path)
    return missing


# ---------------------------------------------------------------------------- the two kinds


def _frame_layer(layout_crs, cueing, renderer_for, table):
    fields = stroke_fields()
    if cueing != style_variants.DEPTH_OFF:
        style_variants.add_depth_field(fields)
    layer = frames.layout_layer(layout_crs, fields)
    frames.add_strokes(layer, table, sketch.HORIZON)
    styles.apply_style(layer, renderer_for)
    return layer


class TurntablePlan:
    """Sketches, one a frame, each drawn as soon as it is made."""

    def __init__(self, alg, parameters, context, dem_input, grid, params, cueing,
                 renderer_for, views_of, extents):
        self.alg, self.parameters, self.context = alg, parameters, context
        self.dem_input, self.grid, self.params = dem_input, grid, params
        self.cueing, self.renderer_for = cueing, renderer_for
        self.views_of, self.extents = views_of, extents
        self.steps = len(views_of)
        self._key = None

    def _sketch(self, value, side, feedback):
        d, grid = self.dem_input, self.grid

        def progress(fraction):
            feedback.setProgress(90.0 * fraction)
            return not feedback.isCanceled()

        if side is not None:
            if d.row_rating is None:  # once, for all four sides
                common.read_ratings(self.alg, self.parameters, self.context, d, feedback)
            return sketch.sketch(grid, d.row_rating, d.col_rating,
                                 dataclasses.replace(self.params, view=side), progress), False
        if self._key is None:
            self._key = any_direction.cache_key(grid, d.dem, d.valid, d.metric, d.z_factor)
        done = azimuth.sketch_rotated(grid, d.dem, d.valid, self.params, value, d.metric,
                                      d.z_factor, progress, azimuth.CACHE, self._key)
        return done.result, done.cached

    def draw(self, alg, writer, staged, steps, layout_crs):
        entries = []
        n = len(self.views_of)
        for i, ((value, side, frame), extent) in enumerate(zip(self.views_of, self.extents)):
            steps.setCurrentStep(i)
            alg.check_cancelled(steps)
            result, cached = self._sketch(value, side, steps)
            alg.check_cancelled(steps)
            layer = _frame_layer(layout_crs, self.cueing, self.renderer_for, result.table)
            shown = azimuth.normalise(value)
            writer.write(layer, extent, staged.path(i),
                         label=alg.tr("azimuth {0:g}\u00b0").format(round(shown, 6)))
            steps.setProgress(100.0)
            steps.pushInfo(alg.tr("Frame {0} of {1}: azimuth {2:g} ({3}), {4} strokes.").format(
                i + 1, n, shown,
                views.VIEW_NAMES[side] if side is not None
                else alg.tr("rotated grid, rating cached") if cached
                else alg.tr("rotated grid rated"), len(result.table)))
            entries.append({"file": frames.frame_name(i, n), "azimuth": shown,
                            "pivot": list(frame.pivot), "extent": list(extent)})
        return {"kind": "turntable", "frames": entries}


class WalkPlan:
    """Panoramas first (their extents are known only once drawn), then the frames."""

    def __init__(self, alg, parameters, context, feedback, dem_input, layout_crs, stations,
                 headings, metres):
        self.alg, self.parameters, self.context = alg, parameters, context
        self.dem_input, self.layout_crs = dem_input, layout_crs
        self.stations, self.headings, self.metres = stations, headings, metres
        self.steps = 2 * len(stations)

    def panorama_parameters(self, station, heading):
        """The panorama's parameters for one observer: this algorithm's values under the
        panorama's ids (its own defaults for what it defines and this one does not)."""
        alg, parameters = self.alg, self.parameters
        panorama = QgsApplication.processingRegistry().algorithmById(PANORAMA_ID)
        d = self.dem_input
        walk_own = {name for name, *_ in PANORAMA_PARAMETERS}
        values = {}
        for definition in panorama.parameterDefinitions():
            name = definition.name()
            if name in (Animate.INPUT, Animate.BAND, Animate.METRIC, Animate.Z_FACTOR):
                continue
            mine = alg.parameterDefinition(name)
            if name == Animate.VERTICAL_EXAGGERATION:
                values[name] = alg._vertical_exaggeration(parameters, self.context, WALK)
            elif not _is_null(parameters.get(name)) and parameters.get(name) != "":
                values[name] = parameters[name]
            elif name in walk_own and mine is not None and mine.defaultValue() is not None:
                values[name] = mine.defaultValue()  # the walk's (FIELD_OF_VIEW 120)
            # else: the panorama's own default
        values.update({
            "INPUT": d.layer, "BAND": d.band, "METRIC": d.metric, "Z_FACTOR": d.z_factor,
            "OBSERVER": QgsReferencedPointXY(QgsPointXY(*station.position), self.layout_crs),
            "AZIMUTH": heading, "OUTPUT_STROKES": QgsProcessing.TEMPORARY_OUTPUT,
            "OUTPUT_LAYOUT": QgsProcessing.TEMPORARY_OUTPUT})
        return values

    def _panorama(self, station, heading, feedback):
        import processing

        child = _ChildFeedback(feedback)
        try:
            result = processing.run(PANORAMA_ID, self.panorama_parameters(station, heading),
                                    context=self.context, feedback=child,
                                    is_child_algorithm=True)
        except QgsProcessingException as error:
            if feedback.isCanceled():
                raise Cancelled() from None
            raise QgsProcessingException(self.alg.tr(
                "The panorama {0:g} m along PATH failed: {1}").format(
                    station.distance * self.metres, error)) from None
        finally:
            child.detach()
        layer = QgsProcessingUtils.mapLayerFromString(result["OUTPUT_LAYOUT"], self.context)
        strokes = QgsProcessingUtils.mapLayerFromString(result["OUTPUT_STROKES"], self.context)
        if strokes is not None:  # not needed: free it now
            self.context.temporaryLayerStore().removeMapLayer(strokes.id())
        if layer is None or not layer.isValid():
            raise QgsProcessingException(self.alg.tr(
                "The panorama {0:g} m along PATH gave no layout layer.").format(
                    station.distance * self.metres))
        if not isinstance(layer.renderer(), QgsCategorizedSymbolRenderer):
            styles.apply_style(layer, _panorama_renderer)  # unstyled: the thesis's symbols
        return layer

    def draw(self, alg, writer, staged, steps, layout_crs):
        n = len(self.stations)
        layers, built = [], []
        try:
            for i, (station, heading) in enumerate(zip(self.stations, self.headings)):
                steps.setCurrentStep(i)
                alg.check_cancelled(steps)
                layer = self._panorama(station, heading, steps)
                alg.check_cancelled(steps)
                layers.append(layer)
                pivot = _observer_in_layout(layer, station.position)
                extent = layer.extent()
                built.append(animation.Frame(pivot=pivot, extent=(
                    extent.xMinimum(), extent.yMinimum(), extent.xMaximum(),
                    extent.yMaximum())))
                steps.pushInfo(alg.tr("Panorama {0} of {1}: {2:g} m along the path, looking "
                                      "towards {3:.1f} degrees.").format(
                                          i + 1, n, station.distance * self.metres, heading))
            extents = animation.common_frames(built)
            entries = []
            for i, (station, heading, layer, extent) in enumerate(
                    zip(self.stations, self.headings, layers, extents)):
                steps.setCurrentStep(n + i)
                alg.check_cancelled(steps)
                metres = station.distance * self.metres
                label = (alg.tr("{0:.2f} km").format(metres / 1000.0) if metres >= 1000
                         else alg.tr("{0:.0f} m").format(metres))
                writer.write(layer, extent, staged.path(i), label=label)
                entries.append({"file": frames.frame_name(i, n), "distance": metres,
                                "observer": list(station.position), "azimuth": heading,
                                "pivot": list(built[i].pivot), "extent": list(extent)})
        finally:
            store = self.context.temporaryLayerStore()
            for layer in layers:
                if layer is not None and store.mapLayer(layer.id()) is not None:
                    store.removeMapLayer(layer.id())
        return {"kind": "walk", "frames": entries}


class _ChildFeedback(QgsProcessingFeedback):
    """A child run's progress, cancel, warnings and errors, without its log (the walk writes
    one line a frame; a panorama's own log is some twenty)."""

    def __init__(self, parent):
        super().__init__()
        self._parent = parent
        self.progressChanged.connect(parent.setProgress)
        parent.canceled.connect(self.cancel)
        if parent.isCanceled():
            self.cancel()

    def detach(self):
        self.progressChanged.disconnect(self._parent.setProgress)
        self._parent.canceled.disconnect(self.cancel)

    def pushInfo(self, info):  # noqa: N802 (QGIS's name)
        pass

    def pushCommandInfo(self, info):  # noqa: N802
        pass

    def pushDebugInfo(self, info):  # noqa: N802
        pass

    def pushConsoleInfo(self, info):  # noqa: N802
        pass

    def pushWarning(self, warning):  # noqa: N802
        self._parent.pushWarning(warning)

    def reportError(self, error, fatalError=False):  # noqa: N802, N803
        self._parent.reportError(error, fatalError)


def _panorama_renderer(layer):
    """The sketch's symbols and the skyline (black, solid) for a panorama layout."""
    renderer = styles.sketch_renderer_for(layer)
    renderer.addCategory(QgsRendererCategory(
        "skyline", styles.stroke_symbol("0,0,0,255", "solid"), "skyline"))
    return renderer


def _observer_in_layout(layer, fallback):
    """The observer (x_P, y_P) in the panorama layout's coordinates: from the view record the
    layout carries (SPEC section 9) when there is one, else the station itself."""
    try:
        record = view_record_store.read(layer) if layer is not None else None
        observer = record["observer"]
        return (float(observer["layout_x"]), float(observer["layout_y"]))
    except Exception:  # noqa: BLE001 -- no record, or not a panorama's: the station
        return tuple(fallback)
