"""The base class of every Terrain Sketch algorithm: the provider's group, an icon, tr(),
createInstance; parameter checks before anything runs; inputs left as they were; outputs
written whole or not at all.

QGIS's own checks answer "Incorrect parameter value for X" or "Could not load source layer";
these say which parameter is wrong, why, and what to do, for every algorithm that derives from
:class:`TerrainSketchAlgorithm`:

* raster inputs that do not exist, are vector data, or GDAL cannot read;
* numbers below their minimum or above their maximum, enums out of range;
* outputs that would overwrite an input, two outputs on one file, outputs in a folder that
  cannot be written.

Input rasters are opened here (QGIS keeps them in the context for processAlgorithm) without
GDAL writing NAME.aux.xml beside them (see ``gdal_access.no_new_sidecars``); qgis_process
opens them before us, so they are closed when the algorithm ends and what closing wrote is
undone (``input_guard.release_inputs``).

Feature sinks asked for with ``parameterAsSink`` during processAlgorithm are staged
(``outputs.StagedSinks``): written under a temporary name and renamed over their destinations
only when processAlgorithm returns, so a cancel or an error leaves no partial output and an
existing one untouched.
"""
import functools
import math
import os
import traceback

from qgis.core import (
    QgsProcessingAlgorithm,
    QgsProcessingException,
    QgsProcessingParameterBand,
    QgsProcessingParameterDefinition,
    QgsProcessingParameterEnum,
    QgsProcessingParameterFolderDestination,
    QgsProcessingParameterNumber,
    QgsProcessingParameterRasterLayer,
    QgsProcessingUtils,
)
from qgis.PyQt.QtCore import QCoreApplication
from qgis.PyQt.QtGui import QIcon

from ..core.errors import Cancelled
from . import gdal_access, input_guard, outputs

ICONS = os.path.join(os.path.dirname(os.path.dirname(__file__)), "icons")


def tr(string):
    return QCoreApplication.translate("TerrainSketch", string)


def _is_null(value):
    """None, or the NULL QVariant qgis_process passes for an empty value."""
    if value is None:
        return True
    is_null = getattr(value, "isNull", None)
    return type(value).__name__ == "QVariant" and callable(is_null) and is_null()


def _number(value):
    if isinstance(value, bool) or not isinstance(value, (int, float, str)):
        return None
    try:
        return float(value)
    except ValueError:
        return None


class TerrainSketchAlgorithm(QgsProcessingAlgorithm):
    """Subclasses set ICON (a file in icons/) and implement name, displayName, help, ..."""

    ICON = "terrain_sketch.svg"
    # What each raster parameter should be, for messages ("Give a ... raster").
    RASTER_KINDS = {"RATING": "rating raster (the output of 'Rate cells')"}

    def __init__(self):
        super().__init__()
        self._dest_ids = []
        self._staged_sinks = None

    def tr(self, string):
        return QCoreApplication.translate(type(self).__name__, string)

    def createInstance(self):  # noqa: N802 (QGIS's name)
        return type(self)()

    def group(self):
        return self.tr("Terrain sketch")

    def groupId(self):  # noqa: N802
        return "terrainsketch"

    def icon(self):
        return QIcon(self.svgIconPath())

    def svgIconPath(self):  # noqa: N802
        return os.path.join(ICONS, self.ICON)

    def check_cancelled(self, feedback):
        if feedback is not None and feedback.isCanceled():
            raise QgsProcessingException(self.tr("Cancelled: nothing was written."))

    def parameterAsSink(self, parameters, name, context, fields,  # noqa: N802 (QGIS's name)
                        geometryType=None, crs=None, *args, **kwargs):  # noqa: N803
        """QGIS's parameterAsSink, staged while processAlgorithm runs (see the module)."""
        if self._staged_sinks is None or args or kwargs:
            extra = [v for v in (geometryType, crs) if v is not None]
            return QgsProcessingAlgorithm.parameterAsSink(
                self, parameters, name, context, fields, *extra, *args, **kwargs)
        return self._staged_sinks.open(name, fields, geometryType, crs)

    def __init_subclass__(cls, **kwargs):
        """Wrap each subclass's processAlgorithm so that, however it ends, the input rasters
        it opened are closed without leaving NAME.aux.xml beside them or statistics written
        into a VRT, and an unexpected Python error becomes a message, not a traceback."""
        super().__init_subclass__(**kwargs)
        process = cls.__dict__.get("processAlgorithm")
        if process is None or getattr(process, "closes_inputs", False):
            return

        @functools.wraps(process)
        def process_algorithm(self, parameters, context, feedback):
            guard = input_guard.guard_inputs(self, parameters)
            sinks = self._staged_sinks = outputs.StagedSinks(self, parameters, context)
            failure = None
            try:
                results = process(self, parameters, context, feedback)
                sinks.commit()  # every output complete: now they replace the old ones
                return results
            except QgsProcessingException:
                sinks.discard()
                raise
            except Cancelled:  # from a progress callback wherever it came (writing, say)
                sinks.discard()
                failure = tr("Cancelled: nothing was written.")
            except MemoryError:
                sinks.discard()
                failure = tr("Not enough memory for this DEM: clip it (Raster > Extraction > "
                             "Clip) or resample it to larger cells (gdalwarp -tr), then run "
                             "again.")
            except BaseException as error:  # noqa: BLE001 -- a message, not a bare traceback
                sinks.discard()
                if not isinstance(error, Exception):
                    raise  # KeyboardInterrupt, SystemExit
                if feedback is not None:
                    feedback.pushDebugInfo(traceback.format_exc())
                failure = tr("{0} failed unexpectedly ({1}: {2}). Nothing was written. This "
                             "is a bug in Terrain Sketch: please report it with the log.").format(
                                 self.displayName(), type(error).__name__, error)
            finally:
                self._staged_sinks = None
                input_guard.release_inputs(guard, context)
            # Raised outside the handler, so no traceback (holding open files) is chained.
            raise QgsProcessingException(failure)

        process_algorithm.closes_inputs = True
        cls.processAlgorithm = process_algorithm

    def checkParameterValues(self, parameters, context):  # noqa: N802 (QGIS's name)
        guard = input_guard.guard_inputs(self, parameters)
        problem = self.parameterProblem(parameters, context)
        if problem:
            ok = False
        else:
            ok, problem = super().checkParameterValues(
                self._with_band_defaults(parameters), context)
        if not ok:  # nothing will run: close what qgis_process opened, without sidecars
            input_guard.release_inputs(guard, context)
        return ok, problem

    def _with_band_defaults(self, parameters):
        """``parameters`` with each band parameter left out given its default.  QGIS 3.22's
        band parameter refuses a missing value even when it has a default (later versions
        take the default, as for every other parameter, and as the run itself does)."""
        filled = dict(parameters)
        for definition in self.parameterDefinitions():
            if (isinstance(definition, QgsProcessingParameterBand)
                    and _is_null(filled.get(definition.name()))
                    and definition.defaultValue() is not None):
                filled[definition.name()] = definition.defaultValue()
        return filled

    def parameterProblem(self, parameters, context):  # noqa: N802
        """The first problem with ``parameters`` as a message, or None."""
        input_paths = {}
        for definition in self.parameterDefinitions():
            name = definition.name()
            value = parameters.get(name)
            if _is_null(value):
                value = None
                if not isinstance(definition, QgsProcessingParameterRasterLayer):
                    continue
            if isinstance(definition, QgsProcessingParameterRasterLayer):
                optional = bool(definition.flags()
                                & QgsProcessingParameterDefinition.Flag.FlagOptional)
                problem = self._raster_problem(name, value, context, input_paths, optional)
            elif isinstance(definition, QgsProcessingParameterNumber):
                problem = self._number_problem(definition, value)
            elif isinstance(definition, QgsProcessingParameterEnum):
                problem = self._enum_problem(definition, value)
            elif isinstance(definition, QgsProcessingParameterBand):
                problem = self._band_problem(definition, value, parameters, context)
            else:
                problem = None
            if problem:
                return problem
        return self._destination_problem(parameters, input_paths)

    def _raster_problem(self, name, value, context, input_paths, optional=False):
        if hasattr(value, "source"):  # a layer object
            input_paths[os.path.realpath(gdal_access.source_path(value))] = name
            return None
        if value is None:
            value = ""
        if not isinstance(value, str):
            return None
        if not value.strip():
            return None if optional else tr(
                "{0}: no raster given. Give the path of a {1}.").format(
                    name, self.RASTER_KINDS.get(name, "DEM"))
        layer = QgsProcessingUtils.mapLayerFromString(value, context, False)
        if layer is not None:  # already open: a project layer, or qgis_process opened it
            input_paths[os.path.realpath(gdal_access.source_path(layer))] = name
            return None
        problem = gdal_access.raster_source_problem(
            name, value, self.RASTER_KINDS.get(name, "DEM"))
        if problem:
            return problem
        path = gdal_access.source_path(value)
        input_paths[os.path.realpath(path)] = name
        # Open it now, as QGIS would in its own check, but without a PAM sidecar; QGIS then
        # finds it in the context's temporary layers and does not open it again.
        with gdal_access.no_new_sidecars(path):
            QgsProcessingUtils.mapLayerFromString(value, context, True,
                                                  QgsProcessingUtils.LayerHint.Raster)
        return None

    def _number_problem(self, definition, value):
        number = _number(value)
        name = definition.name()
        if number is None:
            if isinstance(value, str) and value.strip():
                return tr("{0} ({1}) must be a number, not '{2}'.").format(
                    name, definition.description(), value)
            return None  # expressions, properties: QGIS evaluates them
        if math.isnan(number) or math.isinf(number):
            return tr("{0} ({1}) must be a finite number, not {2}.").format(
                name, definition.description(), value)
        if number < definition.minimum():
            return tr("{0} ({1}) must be {2:g} or more, not {3:g}.").format(
                name, definition.description(), definition.minimum(), number)
        if number > definition.maximum():
            return tr("{0} ({1}) must be {2:g} or less, not {3:g}.").format(
                name, definition.description(), definition.maximum(), number)
        return None

    def _enum_problem(self, definition, value):
        if definition.allowMultiple():
            return None
        number = _number(value)
        options = definition.options()
        if number is None or (0 <= number < len(options) and number == int(number)):
            return None
        return tr("{0} ({1}) must be one of {2}; not {3}.").format(
            definition.name(), definition.description(),
            ", ".join("{0} ({1})".format(i, option) for i, option in enumerate(options)), value)

    def _band_problem(self, definition, value, parameters, context):
        number = _number(value)
        parent = definition.parentLayerParameterName()
        source = parameters.get(parent)
        if number is None or not parent or not isinstance(source, str):
            return None
        layer = QgsProcessingUtils.mapLayerFromString(source, context, False)
        if layer is None or not hasattr(layer, "bandCount"):
            return None
        count = layer.bandCount()
        if number != int(number) or not 1 <= number <= count:
            return tr("{0}: band {1} does not exist; {2} has {3} band(s). Set {0} to a band "
                      "from 1 to {3}.").format(definition.name(), value, parent, count)
        return None

    def _destination_problem(self, parameters, input_paths):
        seen = {}
        for definition in self.destinationParameterDefinitions():
            name = definition.name()
            path = outputs.destination_string(parameters.get(name))
            if not outputs.is_plain_file(path):
                continue
            if isinstance(definition, QgsProcessingParameterFolderDestination):
                problem = outputs.output_folder_problem(name, path)
                if problem:
                    return problem
                continue
            real = os.path.realpath(path)
            if real in input_paths:
                return tr("{0} is the same file as {1} ('{2}'): the input would be "
                          "overwritten. Choose another output file.").format(
                              name, input_paths[real], path)
            if real in seen:
                return tr("{0} and {1} are the same file ('{2}'): choose a file for "
                          "each.").format(seen[real], name, path)
            seen[real] = name
            problem = outputs.folder_problem(name, path)
            if problem:
                return problem
        return None
