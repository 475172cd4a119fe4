"""Parameters shared by the algorithms that find core cells or draw the vertical-oblique view.

``sketch``, ``corecells``, ``profiles``, ``toleranceguide`` and ``comparemethods`` define these
parameters here, once, so that their names, labels, defaults and checks always agree: the same
values given to ``corecells`` and ``sketch`` select the same core cells.  The readers turn the
parameter values into what ``core`` takes, with the checks a user needs.
"""
import math
from dataclasses import dataclass

import numpy as np
from qgis.core import (
    Qgis,
    QgsCoordinateReferenceSystem,
    QgsCoordinateTransform,
    QgsPointXY,
    QgsProcessingException,
    QgsProcessingParameterBand,
    QgsProcessingParameterBoolean,
    QgsProcessingParameterDefinition,
    QgsProcessingParameterEnum,
    QgsProcessingParameterNumber,
    QgsProcessingParameterRasterLayer,
)
from qgis.PyQt.QtCore import QCoreApplication

from ..core import corecells, rating, sketch
from ..core.errors import Cancelled
from . import dem_reading, input_guard, rating_input

INPUT = "INPUT"
BAND = "BAND"
METRIC = "METRIC"
Z_FACTOR = "Z_FACTOR"
RATING = "RATING"
VIEW = "VIEW"
TOLERANCE_MODE = "TOLERANCE_MODE"
VERTICAL_EXAGGERATION = "VERTICAL_EXAGGERATION"
PROFILE_SEPARATION = "PROFILE_SEPARATION"
DEPTH_DETAIL = "DEPTH_DETAIL"

TYPE_LABELS = ("+parallel (silhouettes)", "+orthogonal (ridges and spurs)",
               "-orthogonal (valleys)", "-parallel (valleys behind silhouettes)")
TYPE_MEANINGS = ("convex across the line of sight: the silhouettes of hills",
                 "convex along the profile: ridges and spurs running towards the viewer",
                 "concave along the profile: valleys",
                 "concave across the line of sight: the ground behind a silhouette")
METRIC_LABELS = ("Effective area (Visvalingam)", "Perpendicular distance (Visvalingam)",
                 "Douglas-Peucker offset")
VIEW_LABELS = ("South", "West", "North", "East")
EXTENSION_LABELS = ("None", "Minimal (one cell)", "Full (to the change of curvature)")


def tr(string):
    return QCoreApplication.translate("TerrainSketch", string)


def draw_name(key):
    return "DRAW_" + key


def tolerance_name(key):
    return "TOL_" + key


def extend_left_name(key):
    return "EXTEND_LEFT_" + key


def extend_right_name(key):
    return "EXTEND_RIGHT_" + key


# ---------------------------------------------------------------------------- dialog conventions
# Every parameter gets a help text (the dialog's tooltip, `qgis_process help`), and those most
# users leave alone the Advanced flag, so the dialog opens on what a first sketch needs.  New
# algorithms use the same helpers: ``add(alg, definition, help, advanced=...)``.

if hasattr(Qgis, "ProcessingParameterFlag"):  # QGIS >= 3.36 (and 4, where the old is gone)
    ADVANCED_FLAG = Qgis.ProcessingParameterFlag.Advanced
else:
    ADVANCED_FLAG = QgsProcessingParameterDefinition.Flag.FlagAdvanced


def with_help(definition, text):
    """``definition`` with its help text (setHelp exists from QGIS 3.16); returns it."""
    if hasattr(definition, "setHelp"):
        definition.setHelp(text)
    return definition


def advanced(definition):
    """``definition`` flagged Advanced (in the dialog's collapsed Advanced box); returns it."""
    definition.setFlags(definition.flags() | ADVANCED_FLAG)
    return definition


def is_advanced(definition):
    return bool(definition.flags() & ADVANCED_FLAG)


def with_decimals(definition, decimals):
    """A number parameter's field showing ``decimals`` digits (the dialog shows 6 otherwise:
    2.500000 for a share of 2.5 %); returns it."""
    metadata = dict(definition.metadata())
    wrapper = dict(metadata.get("widget_wrapper") or {})
    wrapper["decimals"] = int(decimals)
    metadata["widget_wrapper"] = wrapper
    definition.setMetadata(metadata)
    return definition


def add(alg, definition, help_text, is_rarely_changed=False, decimals=None):
    """Add ``definition`` to ``alg`` with its help, Advanced when ``is_rarely_changed``, a
    number field with ``decimals`` digits when given."""
    with_help(definition, help_text)
    if is_rarely_changed:
        advanced(definition)
    if decimals is not None:
        with_decimals(definition, decimals)
    alg.addParameter(definition)
    return definition


# ---------------------------------------------------------------------------- definitions
# The dialog shows parameters in this order, those flagged Advanced in a collapsed box after the
# others.  A first sketch needs the DEM, band, z factor, view, the four types' draw toggles and
# tolerances (with what they mean: "Tolerances as"), vertical exaggeration and separation;
# the metric, a cached rating and the extensions are for the second look (thesis chapter 4
# compares metrics; table 4.3 fixes the extensions).


def add_dem_parameters(alg, metric=True, rating_input=True):
    """INPUT, BAND, METRIC, Z_FACTOR, RATING (in this order), as SPEC section 8 names them."""
    add(alg, QgsProcessingParameterRasterLayer(INPUT, tr("Elevation model (DEM)")), tr(
        "The DEM: a raster layer in a projected CRS (metres or feet) or in geographic "
        "coordinates (degrees)."))
    add(alg, QgsProcessingParameterBand(
        BAND, tr("Band"), defaultValue=1, parentLayerParameterName=INPUT),
        tr("The band of the DEM that holds the elevations."))
    if metric:
        add(alg, QgsProcessingParameterEnum(
            METRIC, tr("Rating metric"), options=[tr(label) for label in METRIC_LABELS],
            defaultValue=0), tr(
            "How the importance of a cell on its profile is measured. Effective area "
            "(Visvalingam, the thesis's choice, square metres) favours broad features; "
            "perpendicular distance and Douglas-Peucker offset (metres) favour high, narrow "
            "ones."), is_rarely_changed=True)
    add(alg, QgsProcessingParameterNumber(
        Z_FACTOR, tr("Z factor (0.3048 for elevations in feet)"),
        type=QgsProcessingParameterNumber.Type.Double, defaultValue=1.0, minValue=0.0), tr(
        "Multiplies the elevations to bring them to metres: 1 for metres, 0.3048 for feet."),
        decimals=4)
    if rating_input:
        add(alg, QgsProcessingParameterRasterLayer(
            RATING, tr("Cell ratings from 'Rate cells'"), optional=True), tr(
            "Optional: the output of 'Rate cells' for this DEM, metric and z factor, so that "
            "the slow rating runs once for many sketches. Empty: the DEM is rated now."),
            is_rarely_changed=True)


def add_view_parameter(alg):
    add(alg, QgsProcessingParameterEnum(
        VIEW, tr("View from"), options=[tr(label) for label in VIEW_LABELS], defaultValue=0),
        tr("The side of the DEM the viewer stands on. Seen from the south or north the rows are "
           "drawn as profiles, from the west or east the columns; the nearest is profile 0."))


def add_core_cell_parameters(alg, extensions=True, draw=True):
    """VIEW, TOLERANCE_MODE and per stroke type DRAW_T, TOL_T (and EXTEND_LEFT_T,
    EXTEND_RIGHT_T): the thesis's table 4.3 extensions and table 4.2 shares as defaults."""
    add_view_parameter(alg)
    add(alg, QgsProcessingParameterEnum(
        TOLERANCE_MODE, tr("Tolerances as"),
        options=[tr("Share of the valid cells (%)"), tr("Rating value")], defaultValue=0), tr(
        "Share of the valid cells: each tolerance below is the per cent of the DEM's valid "
        "cells that become core cells of its type, which carries over between DEMs. Rating "
        "value: the tolerance is a rating (square metres for effective area, metres for the "
        "distance metrics)."))
    options = [tr(label) for label in EXTENSION_LABELS]
    for i, key in enumerate(corecells.TYPE_KEYS):
        label = tr(TYPE_LABELS[i])
        if draw:
            add(alg, QgsProcessingParameterBoolean(
                draw_name(key), tr("Draw {0}").format(label), defaultValue=True),
                tr("Draw the {0} strokes ({1}); switch off to leave them out.").format(
                    corecells.TYPES[i], tr(TYPE_MEANINGS[i])))
        add(alg, QgsProcessingParameterNumber(
            tolerance_name(key), tr("Tolerance of {0}").format(label),
            type=QgsProcessingParameterNumber.Type.Double,
            defaultValue=corecells.THESIS_SHARES[i], minValue=0.0), tr(
            "With 'Tolerances as' a share: the per cent of the valid cells that become {0} "
            "core cells; as a rating value: the rating beyond which a cell is one. A smaller "
            "share (a larger rating) keeps fewer, stronger features, so fewer strokes. "
            "Default: the thesis's share, {1:g} %.").format(
                corecells.TYPES[i], corecells.THESIS_SHARES[i]), decimals=3)
        if extensions:
            for name, side, default in (
                    (extend_left_name(key), tr("left"), sketch.THESIS_EXTEND_LEFT[i]),
                    (extend_right_name(key), tr("right"), sketch.THESIS_EXTEND_RIGHT[i])):
                # The bare type in the label: the Draw and Tolerance fields above give its
                # meaning, and the longer label would not fit QGIS's default dialog width.
                add(alg, QgsProcessingParameterEnum(
                    name, tr("Extend {0} to the {1}").format(corecells.TYPES[i], side),
                    options=options,
                    defaultValue=default), tr(
                    "How far strings of {0} core cells are extended along the profile to the "
                    "viewer's {1}: none; minimal, one cell (a short tick); full, up to the change "
                    "of curvature (a long flowing line). Default: the thesis's (table 4.3), "
                    "{2}.").format(corecells.TYPES[i], side,
                                   tr(EXTENSION_LABELS[default]).split(" (")[0].lower()),
                    is_rarely_changed=True)


def add_layout_parameters(alg):
    """VERTICAL_EXAGGERATION and PROFILE_SEPARATION of the vertical-oblique layout."""
    add(alg, QgsProcessingParameterNumber(
        VERTICAL_EXAGGERATION, tr("Vertical exaggeration"),
        type=QgsProcessingParameterNumber.Type.Double, defaultValue=3.0, minValue=0.0),
        tr("Multiplies the heights in the drawing (the thesis: 3)."), decimals=2)
    add(alg, QgsProcessingParameterNumber(
        PROFILE_SEPARATION, tr("Profile separation (map units, 0 = automatic)"),
        type=QgsProcessingParameterNumber.Type.Double, defaultValue=0.0, minValue=0.0), tr(
        "The vertical offset between neighbouring profiles in the drawing, in map units; 0 "
        "takes a fifth of the spacing between profiles. Equal to the cell size, the view from "
        "the south lines up with the DEM as a plan-oblique map; small (the thesis: 2 m on "
        "10 m cells) gives a landscape."), decimals=3)


def add_depth_detail_parameter(alg):
    """DEPTH_DETAIL (beyond the thesis): it changes which cells are core cells, so the sketch
    and corecells share it.  Optional: runs that do not name it get the thesis's sketch."""
    add(alg, QgsProcessingParameterNumber(
        DEPTH_DETAIL, tr("Depth-dependent detail (0 = off)"),
        type=QgsProcessingParameterNumber.Type.Double, defaultValue=0.0, minValue=0.0,
        optional=True), tr(
        "Tolerances rise with depth: at the back profile they are (1 + this) times the "
        "front's, so distant profiles keep only their main features. 0 keeps the thesis's "
        "constant tolerances."), is_rarely_changed=True, decimals=2)


def read_depth_detail(alg, parameters, context):
    if parameters.get(DEPTH_DETAIL) is None:
        return 0.0
    value = alg.parameterAsDouble(parameters, DEPTH_DETAIL, context)
    if not math.isfinite(value) or value < 0:
        raise QgsProcessingException(tr("DEPTH_DETAIL must be 0 or more, not {0}.").format(value))
    return value


# ---------------------------------------------------------------------------- help texts
# Functions, so that tr() runs when QGIS asks for the help (after its translator is loaded).

def help_dem():
    return tr(
        "<p><b>Elevation model</b>: the DEM, a raster layer in a projected CRS (metres, feet) or "
        "in geographic coordinates (degrees). <b>Band</b>: the band holding the elevations. "
        "<b>Z factor</b>: multiplies the elevations to bring them to metres: 1 for metres, "
        "0.3048 for feet.</p>")


def help_metric():
    return tr(
        "<p><b>Rating metric</b>: how the importance of a cell on its profile is measured: "
        "<i>effective area</i> (Visvalingam, the thesis's choice, square metres) favours broad "
        "features; <i>perpendicular distance</i> (metres) and <i>Douglas-Peucker offset</i> "
        "(metres) favour high, narrow ones.</p>")


def help_rating():
    return tr(
        "<p><b>Cell ratings</b> (optional): the output of <i>Rate cells</i> for the same DEM and "
        "metric, so the slow rating runs once for many runs.</p>")


def help_view():
    return tr(
        "<p><b>View from</b>: the side the viewer stands on. The profiles across the line of "
        "sight are drawn: rows from the south or north, columns from the west or east; the "
        "nearest one is profile 0.</p>")


def help_tolerances():
    return tr(
        "<p><b>Tolerances as</b>: <i>share of cells</i> (default) sets each type's tolerance "
        "so that the given per cent of the DEM's valid cells become its core cells, which "
        "carries over between DEMs; <i>rating value</i> takes the tolerance as a rating "
        "(square metres for effective area, metres otherwise).</p>") + help_tolerance_values()


def help_tolerance_values():
    return tr(
        "<p><b>Tolerance</b> of each type: raising a tolerance (or lowering a share) keeps "
        "fewer, stronger features, so fewer strokes; the defaults are the thesis's shares "
        "(table 4.2).</p>"
        "<p><b>Stroke types</b>: <i>+parallel</i>, convex across the line of sight: the "
        "silhouettes of hills, the most important strokes; <i>+orthogonal</i>, convex along "
        "the profile: ridges and spurs running towards you; <i>-orthogonal</i>, concave along "
        "the profile: valleys; <i>-parallel</i>, concave across the line of sight: the ground "
        "behind a silhouette.</p>")


def help_draw():
    return tr("<p><b>Draw</b> each type: switch a type off to leave it out.</p>")


def help_extensions():
    return tr(
        "<p><b>Extend</b> to the viewer's left and right: <i>none</i> draws only the core cells; "
        "<i>minimal</i> adds one cell, a short tick that suggests light from one side; "
        "<i>full</i> follows the profile until the curvature changes sign, a long flowing line. "
        "The defaults are the thesis's (table 4.3): silhouettes full both ways, ridges one cell "
        "to the right, valleys one cell to the left.</p>")


def help_layout():
    return tr(
        "<p><b>Vertical exaggeration</b>: multiplies heights in the drawing (thesis: 3). "
        "<b>Profile separation</b>: the vertical offset between neighbouring profiles in the "
        "drawing, in map units; 0 takes a fifth of the cell size. With the separation equal to "
        "the cell size, the view from the south lines up with the DEM as a plan-oblique map.</p>")


# ---------------------------------------------------------------------------- readers


@dataclass
class DemInput:
    """A DEM as the algorithms use it: the layer, its elevations and spacing, its ratings."""
    layer: object
    band: int
    metric: int
    z_factor: float
    dem: np.ndarray
    valid: np.ndarray
    info: object
    row_spacing: object
    col_spacing: float
    row_rating: np.ndarray = None
    col_rating: np.ndarray = None


def read_z_factor(alg, parameters, context):
    z_factor = alg.parameterAsDouble(parameters, Z_FACTOR, context)
    if not (z_factor > 0 and math.isfinite(z_factor)):
        raise QgsProcessingException(
            tr("Z_FACTOR must be a number greater than 0, not {0}.").format(z_factor))
    return z_factor


def read_dem_parameters(alg, parameters, context, metric=None):
    """(layer, band, metric, z_factor), checked; ``metric`` None: read METRIC."""
    layer = input_guard.load_raster_layer(alg, parameters, INPUT, context)
    if layer is None or not layer.isValid():
        raise QgsProcessingException(alg.invalidRasterError(parameters, INPUT))
    band = alg.parameterAsInt(parameters, BAND, context)
    if metric is None:
        metric = alg.parameterAsEnum(parameters, METRIC, context)
    return layer, band, metric, read_z_factor(alg, parameters, context)


def load_dem(layer, band, metric, z_factor, feedback):
    """The DEM's elevations and spacing (no ratings yet) as a :class:`DemInput`."""
    dem, valid, info, row_spacing, col_spacing = dem_reading.prepare_dem(
        layer, band, z_factor, feedback)
    return DemInput(layer, band, metric, z_factor, dem, valid, info, row_spacing, col_spacing)


def read_dem_input(alg, parameters, context, feedback, metric=None):
    """read_dem_parameters, then load_dem."""
    return load_dem(*read_dem_parameters(alg, parameters, context, metric), feedback)


def rate(dem_input, metric, feedback, progress_range=(0.0, 100.0)):
    """Row and column ratings of the DEM with ``metric``; progress within ``progress_range``."""
    low, high = progress_range
    kernel = rating_input.rating_kernel(feedback)
    threads = rating_input.rating_threads(feedback, kernel)

    def progress(fraction):
        feedback.setProgress(low + (high - low) * fraction)
        return not feedback.isCanceled()

    try:
        return rating.rate_dem(dem_input.dem, dem_input.valid, metric, dem_input.row_spacing,
                               dem_input.col_spacing, dem_input.z_factor, progress,
                               kernel=kernel, threads=threads)
    except Cancelled:
        raise QgsProcessingException(tr("Cancelled: nothing was written.")) from None


def read_ratings(alg, parameters, context, dem_input, feedback, progress_range=(0.0, 100.0)):
    """Fill ``dem_input``'s ratings: from RATING when given, otherwise by rating the DEM."""
    rating_layer = input_guard.load_raster_layer(alg, parameters, RATING, context)
    if rating_layer is not None:
        dem_input.row_rating, dem_input.col_rating = rating_input.read_rating(
            rating_layer, dem_input.layer, dem_input.valid, dem_input.metric, feedback,
            dem_input.z_factor)
    else:
        dem_input.row_rating, dem_input.col_rating = rate(
            dem_input, dem_input.metric, feedback, progress_range)
    return dem_input


@dataclass
class CoreCellChoices:
    view: int
    tolerance_mode: int
    draw: tuple
    tolerances: tuple
    extend_left: tuple
    extend_right: tuple

    def sketch_params(self, **layout):
        """core.sketch.SketchParams with these choices (and the layout values given)."""
        return sketch.SketchParams(
            view=self.view, tolerance_mode=self.tolerance_mode, draw=self.draw,
            tolerances=self.tolerances, extend_left=self.extend_left,
            extend_right=self.extend_right, **layout)


def read_core_cell_choices(alg, parameters, context, extensions=True, draw=True):
    """VIEW, TOLERANCE_MODE and the per-type values, checked."""
    mode = alg.parameterAsEnum(parameters, TOLERANCE_MODE, context)
    drawn, tolerances, left, right = [], [], [], []
    for i, key in enumerate(corecells.TYPE_KEYS):
        drawn.append(alg.parameterAsBoolean(parameters, draw_name(key), context)
                     if draw else True)
        tol = alg.parameterAsDouble(parameters, tolerance_name(key), context)
        if not math.isfinite(tol) or tol < 0:
            raise QgsProcessingException(
                tr("TOL_{0} must be 0 or more, not {1}.").format(key, tol))
        if mode == sketch.SHARE and tol > 100:
            raise QgsProcessingException(tr(
                "TOL_{0} is a share of the cells in per cent and must be at most 100, not "
                "{1}; set TOLERANCE_MODE to 1 to give a rating value.").format(key, tol))
        tolerances.append(tol)
        if extensions:
            left.append(alg.parameterAsEnum(parameters, extend_left_name(key), context))
            right.append(alg.parameterAsEnum(parameters, extend_right_name(key), context))
        else:
            left.append(sketch.THESIS_EXTEND_LEFT[i])
            right.append(sketch.THESIS_EXTEND_RIGHT[i])
    if not any(drawn):
        raise QgsProcessingException(tr(
            "All four stroke types are switched off (DRAW_...): switch at least one on."))
    return CoreCellChoices(alg.parameterAsEnum(parameters, VIEW, context), mode, tuple(drawn),
                           tuple(tolerances), tuple(left), tuple(right))


def read_non_negative(alg, parameters, context, *names):
    """The values of number parameters that must be finite and 0 or more."""
    values = []
    for name in names:
        value = alg.parameterAsDouble(parameters, name, context)
        if not math.isfinite(value) or value < 0:
            raise QgsProcessingException(tr("{0} must be 0 or more, not {1}.").format(name, value))
        values.append(value)
    return values


def grid_of(dem_input, context, feedback):
    """make_grid for a :class:`DemInput`."""
    d = dem_input
    return make_grid(d.layer, d.dem, d.valid, d.z_factor, d.info, d.row_spacing, d.col_spacing,
                     context, feedback)


def make_grid(layer, dem, valid, z_factor, info, row_spacing, col_spacing, context, feedback):
    """The core's Grid and the layout's CRS: the DEM's own, or a UTM zone if geographic."""
    z = np.where(valid, dem * z_factor, np.nan)
    crs = layer.crs()
    if crs.isValid() and crs.isGeographic():
        extent = layer.extent()
        lon, lat = extent.center().x(), extent.center().y()
        zone = min(max(int((lon + 180.0) // 6.0) + 1, 1), 60)
        epsg = (32600 if lat >= 0 else 32700) + zone
        if abs(lat) > 84.0:  # UTM stops at 84 N / 80 S: Universal Polar Stereographic
            epsg = 32661 if lat > 0 else 32761
        layout_crs = QgsCoordinateReferenceSystem("EPSG:{0}".format(epsg))
        transform = QgsCoordinateTransform(crs, layout_crs, context.transformContext())
        corner = transform.transform(QgsPointXY(extent.xMinimum(), extent.yMinimum()))
        centre_row = min(max(int(dem.shape[0] // 2), 0), dem.shape[0] - 1)
        cell_width = float(np.atleast_1d(row_spacing)[centre_row])
        feedback.pushInfo(tr(
            "Geographic DEM: the layout is drawn in {0} (metres), {1:.3f} m between cells "
            "along rows (at the central latitude) and {2:.3f} m along columns.").format(
                layout_crs.authid(), cell_width, col_spacing))
        return sketch.Grid(z=z, geotransform=info.geotransform, cell_width=cell_width,
                           cell_height=float(col_spacing), height_scale=1.0,
                           origin=(corner.x(), corner.y())), layout_crs
    metres = info.metres_per_unit
    return sketch.Grid(z=z, geotransform=info.geotransform, cell_width=info.x_res,
                       cell_height=info.y_res, height_scale=1.0 / metres), crs

