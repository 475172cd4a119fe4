"""The choices of one sketch as one object, and its mapping to and from the parameter dict of
``terrainsketch:sketch``.

:class:`SketchSettings` holds everything a sketch run takes but its outputs: the DEM, band,
metric and z factor, the ``core.sketch.SketchParams`` (view, tolerances, extensions, layout...),
the azimuth of a view from any direction and the two style options.  ``to_parameters`` writes
it as the dict ``processing.run("terrainsketch:sketch", ...)`` takes; ``read`` reads such a dict
back, with the checks and messages the algorithm gives (the algorithm reads its parameters
through it).  The sketch designer keeps its state in a SketchSettings, shows and runs
``to_parameters`` of it, and restores a saved dict with ``from_parameters`` (``read`` on a
fresh algorithm): the names, options and defaults live once, in ``common_parameters``.
"""
import dataclasses
import math
import pprint
from dataclasses import dataclass, field
from typing import Optional

from qgis.core import QgsProcessing, QgsProcessingException

from ..core import azimuth as core_azimuth
from ..core import corecells, sketch, views
from . import common_parameters as common

ALGORITHM_ID = "terrainsketch:sketch"
ANY_DIRECTION = 4  # VIEW option: from AZIMUTH
DEFAULT_AZIMUTH = 180.0
SIMPLIFY_METHOD = "SIMPLIFY_METHOD"
SIMPLIFY_TOLERANCE = "SIMPLIFY_TOLERANCE"
HORIZON = "HORIZON"
AZIMUTH = "AZIMUTH"
DEPTH_CUEING = "DEPTH_CUEING"
NEG_PARALLEL_SYMBOL = "NEG_PARALLEL_SYMBOL"
OUTPUT_STROKES = "OUTPUT_STROKES"
OUTPUT_LAYOUT = "OUTPUT_LAYOUT"


@dataclass
class SketchSettings:
    """One sketch's choices.  ``azimuth`` None: the view is ``params.view`` (a side); else a view
    from that azimuth (degrees in [0, 360), never one of the four sides: those are views) and
    ``params.view`` is SOUTH, the rotated grid's side, as the algorithm sketches it."""
    dem: object = None  # a layer, a layer id or a source string
    band: int = 1
    metric: int = 0
    z_factor: float = 1.0
    params: sketch.SketchParams = field(default_factory=sketch.SketchParams)
    azimuth: Optional[float] = None
    depth_cueing: int = 0
    neg_parallel_symbol: int = 0
    rating: Optional[str] = None  # ratecells output for the DEM (cardinal views only)

    def with_view(self, side=None, azimuth=None):
        """A copy seen from ``side`` (views.SOUTH...) or from ``azimuth`` degrees (a side's
        azimuth gives that side)."""
        if azimuth is not None:
            azimuth = core_azimuth.normalise(azimuth)
            cardinal = core_azimuth.cardinal_view(azimuth)
            if cardinal is None:
                return dataclasses.replace(
                    self, azimuth=azimuth,
                    params=dataclasses.replace(self.params, view=views.SOUTH))
            side = cardinal
        return dataclasses.replace(self, azimuth=None,
                                   params=dataclasses.replace(self.params, view=int(side)))

    def view_azimuth(self):
        """The azimuth the viewer looks from (a side's: 180, 270, 0, 90)."""
        if self.azimuth is not None:
            return self.azimuth
        return {views.SOUTH: 180.0, views.WEST: 270.0, views.NORTH: 0.0,
                views.EAST: 90.0}[self.params.view]

    def view_name(self):
        """'south' ... or 'azimuth 225' (for layer group and layout names)."""
        if self.azimuth is not None:
            return "azimuth {0:g}".format(self.azimuth)
        return views.VIEW_NAMES[self.params.view]


def to_parameters(settings, strokes=QgsProcessing.TEMPORARY_OUTPUT,
                  layout=QgsProcessing.TEMPORARY_OUTPUT):
    """The parameter dict of ``terrainsketch:sketch`` for ``settings`` (every parameter given,
    so the run does not depend on defaults; RATING only when set)."""
    p = settings.params
    values = {
        common.INPUT: settings.dem,
        common.BAND: int(settings.band),
        common.METRIC: int(settings.metric),
        common.Z_FACTOR: float(settings.z_factor),
        common.VIEW: ANY_DIRECTION if settings.azimuth is not None else int(p.view),
        common.TOLERANCE_MODE: int(p.tolerance_mode),
    }
    if settings.rating:
        values[common.RATING] = settings.rating
    for i, key in enumerate(corecells.TYPE_KEYS):
        values[common.draw_name(key)] = bool(p.draw[i])
        values[common.tolerance_name(key)] = float(p.tolerances[i])
        values[common.extend_left_name(key)] = int(p.extend_left[i])
        values[common.extend_right_name(key)] = int(p.extend_right[i])
    values.update({
        SIMPLIFY_METHOD: int(p.simplify_method),
        SIMPLIFY_TOLERANCE: float(p.simplify_tolerance),
        common.VERTICAL_EXAGGERATION: float(p.vertical_exaggeration),
        common.PROFILE_SEPARATION: float(p.separation),
        HORIZON: bool(p.horizon),
        AZIMUTH: float(settings.azimuth if settings.azimuth is not None else DEFAULT_AZIMUTH),
        DEPTH_CUEING: int(settings.depth_cueing),
        common.DEPTH_DETAIL: float(p.depth_detail),
        NEG_PARALLEL_SYMBOL: int(settings.neg_parallel_symbol),
        OUTPUT_STROKES: strokes,
        OUTPUT_LAYOUT: layout,
    })
    return values


def read(alg, parameters, context):
    """The SketchSettings of a parameter dict, through ``alg``'s parameterAs... (so expressions
    and layer ids resolve as the algorithm resolves them), checked: a clear message naming the
    parameter for values the sketch cannot use.  ``dem`` and ``rating`` stay as given."""
    choices = common.read_core_cell_choices(alg, parameters, context)
    vertical_exaggeration, separation, simplify_tolerance = common.read_non_negative(
        alg, parameters, context, common.VERTICAL_EXAGGERATION, common.PROFILE_SEPARATION,
        SIMPLIFY_TOLERANCE)
    params = choices.sketch_params(
        vertical_exaggeration=vertical_exaggeration, separation=separation,
        horizon=alg.parameterAsBoolean(parameters, HORIZON, context),
        simplify_method=alg.parameterAsEnum(parameters, SIMPLIFY_METHOD, context),
        simplify_tolerance=simplify_tolerance,
        depth_detail=common.read_depth_detail(alg, parameters, context))
    settings = SketchSettings(
        dem=parameters.get(common.INPUT),
        band=alg.parameterAsInt(parameters, common.BAND, context),
        metric=alg.parameterAsEnum(parameters, common.METRIC, context),
        z_factor=alg.parameterAsDouble(parameters, common.Z_FACTOR, context),
        params=params,
        depth_cueing=_optional_enum(alg, parameters, DEPTH_CUEING, context),
        neg_parallel_symbol=_optional_enum(alg, parameters, NEG_PARALLEL_SYMBOL, context),
        rating=parameters.get(common.RATING) or None)
    if params.view != ANY_DIRECTION:
        return settings
    if parameters.get(AZIMUTH) is None:
        value = DEFAULT_AZIMUTH
    else:
        value = alg.parameterAsDouble(parameters, AZIMUTH, context)
    if not (math.isfinite(value) and 0.0 <= value <= 360.0):
        raise QgsProcessingException(common.tr(
            "AZIMUTH must be between 0 and 360 degrees (clockwise from north, the direction "
            "the viewer looks from), not {0}.").format(value))
    # A side's azimuth is that side's view: no resampling, and RATING applies.
    return settings.with_view(azimuth=value)


def _optional_enum(alg, parameters, name, context):
    if parameters.get(name) is None:
        return 0
    return alg.parameterAsEnum(parameters, name, context)


def from_parameters(parameters, context=None):
    """``read`` for a plain dict (e.g. a designer state saved as parameters), with a fresh
    sketch algorithm and context; raises QgsProcessingException for unusable values."""
    from qgis.core import QgsProcessingContext

    from .sketch import Sketch

    alg = Sketch()
    alg.initAlgorithm()
    return read(alg, parameters, context or QgsProcessingContext())


def python_call(parameters):
    """``processing.run(...)`` of ``parameters`` as Python text, to copy into the console or a
    script (layers given by their source, as QGIS's own 'Copy as Python command')."""
    shown = {}
    for name, value in parameters.items():
        if hasattr(value, "source") and callable(value.source):
            value = value.source()
        shown[name] = value
    body = pprint.pformat(shown, indent=1, width=88, sort_dicts=False)
    return "processing.run(\"{0}\", {1})".format(ALGORITHM_ID, body)
