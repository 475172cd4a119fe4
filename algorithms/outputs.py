"""Writing outputs so that nothing is ever half-written.

Every file output is written under a temporary name in its destination folder and renamed over
the destination only when it is complete: a cancelled or failed run leaves no partial file, and
an existing output is either left as it was or replaced in one step (``os.replace`` is atomic
within a folder).  Formats made of several files (a shapefile's .shp, .shx, .dbf...) are
renamed file by file, which is not atomic as a whole.  Destinations that are not plain files
(TEMPORARY_OUTPUT memory layers, ``ogr:``/``postgres:`` URIs, appending to an existing layer)
are handed to QGIS unchanged.

Errors name the parameter, the destination path and the reason.
"""
import os
import re
import shutil
import tempfile
import uuid

from qgis.core import (
    QgsProcessing,
    QgsProcessingAlgorithm,
    QgsProcessingContext,
    QgsProcessingException,
    QgsProcessingOutputLayerDefinition,
    QgsProcessingUtils,
    QgsProperty,
    QgsVectorFileWriter,
)
from qgis.PyQt import sip
from qgis.PyQt.QtCore import QCoreApplication, QFileInfo

# Files an older output may have that a new one need not rewrite; left behind they would
# describe the old data (GDAL's statistics and overviews, a shapefile's spatial index).
_SHAPEFILE_SIDECARS = (".qix", ".sbn", ".sbx", ".cpg", ".prj", ".qpj")
_URI = re.compile(r"^[A-Za-z][A-Za-z0-9_]+:")  # memory:, ogr:, postgres:... (not C:\)


def tr(string):
    return QCoreApplication.translate("TerrainSketch", string)


def destination_string(value):
    """The destination of an output parameter value as a string (None for expressions)."""
    if isinstance(value, QgsProcessingOutputLayerDefinition):
        value = value.sink
    if isinstance(value, QgsProperty):
        if value.propertyType() != QgsProperty.Type.StaticProperty:
            return None
        value = value.staticValue()
    if value is None:
        return None
    return str(value)


def is_plain_file(destination):
    if not destination or destination == QgsProcessing.TEMPORARY_OUTPUT:
        return False
    return not _URI.match(destination) and "|" not in destination


def _existing_ancestor(folder):
    while folder and not os.path.exists(folder):
        parent = os.path.dirname(folder)
        if parent == folder:
            break
        folder = parent
    return folder


def folder_problem(name, path):
    """Why the output ``path`` of parameter ``name`` cannot be written, or None.

    Probes by creating a file, since permissions alone do not tell (root, read-only mounts)."""
    folder = os.path.dirname(os.path.abspath(path))
    if os.path.isdir(path):
        return tr("{0}: '{1}' is a folder; give a file name for the output.").format(name, path)
    existing = _existing_ancestor(folder)
    if not os.path.isdir(existing):
        return tr("{0}: cannot create the folder '{1}': '{2}' is a file, not a folder. Choose "
                  "another output path.").format(name, folder, existing)
    try:
        handle, probe = tempfile.mkstemp(prefix=".terrain-sketch-probe-", dir=existing)
    except OSError as error:
        return tr("{0}: cannot write '{1}': the folder '{2}' is not writable ({3}). Choose a "
                  "folder you can write to.").format(name, path, existing,
                                                     error.strerror or error)
    os.close(handle)
    os.remove(probe)
    return None


def free_space_problem(name, path, least_bytes, typical_bytes):
    """Why an output of at least ``least_bytes`` (``typical_bytes`` as a rule) cannot fit the
    disk of ``path``, or None.  Only a hopeless case is refused up front: below that, a disk
    that fills is reported when the write fails, and nothing is left on it."""
    existing = _existing_ancestor(os.path.dirname(os.path.abspath(path)))
    try:
        free = shutil.disk_usage(existing).free
    except OSError:
        return None
    if least_bytes <= free:
        return None
    return tr("{0}: cannot write '{1}': it needs at least {2} and about {3} as a rule, and "
              "'{4}' has {5} free. Clip the DEM or write to a larger disk.").format(
                  name, path, _size_text(least_bytes), _size_text(typical_bytes), existing,
                  _size_text(free))


def _size_text(n_bytes):
    for unit, size in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6)):
        if n_bytes >= size:
            return "{0:.1f} {1}".format(n_bytes / size, unit)
    return "{0:.0f} KB".format(n_bytes / 1e3)


def output_folder_problem(name, folder):
    """Why the output folder ``folder`` of parameter ``name`` cannot be written, or None."""
    if os.path.exists(folder) and not os.path.isdir(folder):
        return tr("{0}: '{1}' is a file, not a folder; give a folder for the output.").format(
            name, folder)
    existing = _existing_ancestor(os.path.abspath(folder))
    if not os.path.isdir(existing):
        return tr("{0}: cannot create the folder '{1}': '{2}' is a file, not a folder. Choose "
                  "another folder.").format(name, folder, existing)
    try:
        handle, probe = tempfile.mkstemp(prefix=".terrain-sketch-probe-", dir=existing)
    except OSError as error:
        return tr("{0}: cannot write into '{1}': the folder '{2}' is not writable ({3}). "
                  "Choose a folder you can write to.").format(name, folder, existing,
                                                              error.strerror or error)
    os.close(handle)
    os.remove(probe)
    return None


def os_reason(path, size=1 << 20):
    """What the operating system says when writing ``size`` bytes beside ``path`` (the
    disk is full, the folder is read-only...), or None when that works.

    GDAL and SQLite often report only their own symptom ("Write error at scanline 0", "no
    such table") after the system refused a write."""
    folder = _existing_ancestor(os.path.dirname(os.path.abspath(path)))
    try:
        with tempfile.NamedTemporaryFile(prefix=".terrain-sketch-probe-", dir=folder) as probe:
            probe.write(b"\0" * size)
            probe.flush()
            os.fsync(probe.fileno())
    except OSError as error:
        return error.strerror or str(error)
    return None


def write_failure(name, path, reason, temporary=None):
    """The exception for a failed write of output ``name`` to ``path``: the user's path, the
    system's reason when there is one, then the library's."""
    reason = " ".join(str(reason or tr("unknown error")).split())  # one line
    if temporary:
        reason = reason.replace(temporary, path)
    system = os_reason(path)
    if system and system.lower() not in reason.lower():
        reason = "{0} ({1})".format(system, reason)
    return QgsProcessingException(tr("{0}: could not write '{1}': {2}").format(
        name, path, reason))


def make_folder(name, path):
    """Create the folder of output ``path`` if needed; a clear error if that is impossible."""
    folder = os.path.dirname(os.path.abspath(path))
    try:
        os.makedirs(folder, exist_ok=True)
    except OSError as error:
        raise QgsProcessingException(tr(
            "{0}: cannot create the folder '{1}' for '{2}': {3}. Choose a folder you can write "
            "to.").format(name, folder, path, error.strerror or error)) from None


def temporary_beside(path):
    """A fresh name in the folder of ``path`` with the same (complete) suffix, which QGIS and
    GDAL use to choose the format: 'strokes.gpkg' -> 'strokes~1a2b3c4d.gpkg'."""
    info = QFileInfo(path)
    suffix = info.completeSuffix()
    name = "{0}~{1}".format(info.baseName() or "output", uuid.uuid4().hex[:8])
    return os.path.join(os.path.dirname(os.path.abspath(path)),
                        name + ("." + suffix if suffix else ""))


def _components(path):
    """The files of a temporary dataset ``path`` (from :func:`temporary_beside`): itself and
    the siblings that share its unique stem (a shapefile's .shx, .dbf...)."""
    folder = os.path.dirname(path)
    stem = QFileInfo(path).baseName()
    if "~" not in stem:
        raise ValueError("not a temporary dataset: {0}".format(path))
    found = []
    for entry in os.listdir(folder):
        if entry == os.path.basename(path) or entry.startswith(stem + "."):
            found.append(os.path.join(folder, entry))
    return found


def replace_with(name, temporary, destination):
    """Move the complete dataset ``temporary`` over ``destination``.

    One file: a single atomic os.replace.  Several (shapefile): each renamed in turn."""
    temp_stem = QFileInfo(temporary).baseName()
    final_stem = QFileInfo(destination).baseName()
    folder = os.path.dirname(os.path.abspath(destination))
    produced = set()
    try:
        for part in sorted(_components(temporary)):
            target = os.path.join(folder, final_stem + os.path.basename(part)[len(temp_stem):])
            os.replace(part, target)
            produced.add(target)
    except OSError as error:
        raise QgsProcessingException(tr(
            "{0}: could not replace '{1}': {2}.").format(
                name, destination, error.strerror or error)) from None
    # A view record beside the old file (view_record_store) describes the old layout.
    stale = [destination + ".aux.xml", destination + ".ovr",
             os.path.splitext(destination)[0] + ".tsview.json"]
    if QFileInfo(destination).suffix().lower() == "shp":
        stale += [os.path.join(folder, final_stem + ext) for ext in _SHAPEFILE_SIDECARS]
    for path in stale:
        if path not in produced and os.path.isfile(path):
            try:
                os.remove(path)
            except OSError:
                pass


def remove_dataset(path):
    """Remove the files of a partly written dataset; quietly."""
    if not path or not os.path.isdir(os.path.dirname(os.path.abspath(path))):
        return
    for part in _components(path):
        try:
            os.remove(part)
        except OSError:
            pass


class _Sink:
    """A feature sink whose failures raise, naming the parameter and the destination."""

    def __init__(self, sink, name, destination, temporary=None):
        self._sink = sink
        self.name = name
        self.destination = destination
        self.temporary = temporary

    def addFeature(self, feature, flags=None):  # noqa: N802 (QGIS's name)
        ok = self._sink.addFeature(feature) if flags is None else \
            self._sink.addFeature(feature, flags)
        if not ok:
            reason = self._sink.lastError() if hasattr(self._sink, "lastError") else ""
            raise write_failure(self.name, self.destination, reason, self.temporary)
        return True

    def addFeatures(self, features, flags=None):  # noqa: N802 (QGIS's name)
        ok = self._sink.addFeatures(features) if flags is None else \
            self._sink.addFeatures(features, flags)
        if not ok:
            reason = self._sink.lastError() if hasattr(self._sink, "lastError") else ""
            raise write_failure(self.name, self.destination, reason, self.temporary)
        return True

    def staged_geopackage(self):
        """The temporary GeoPackage this sink writes, or None (another format, or not
        staged: a memory layer, a URI)."""
        if self.temporary and QFileInfo(self.temporary).suffix().lower() == "gpkg":
            return self.temporary
        return None

    def close(self):
        sink, self._sink = self._sink, None
        if sink is None:
            return
        error = sink.lastError() if hasattr(sink, "lastError") else ""
        if sip.ispyowned(sink):
            sip.delete(sink)  # closes the file now, not when Python gets round to it
        if error:
            raise write_failure(self.name, self.destination, error, self.temporary)


class StagedSinks:
    """Feature sinks for an algorithm's outputs, made final together by :meth:`commit`.

    with StagedSinks(alg, parameters, context) as sinks:
        strokes, strokes_id = sinks.open("OUTPUT", fields, wkb_type, crs)
        ... strokes.addFeature(f) ...
        sinks.commit()

    Leaving the block by an exception (a cancel, a failed write) removes what was written.
    """

    def __init__(self, algorithm, parameters, context):
        self.algorithm = algorithm
        self.parameters = parameters
        self.context = context
        self._staged = []  # (handle, temporary, final, name, definition value)
        self._direct = []
        self._finishers = []  # (output name, function): see finish_with

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, traceback):
        if exc_type is not None:
            self.discard()
        return False

    def open(self, name, fields, wkb_type, crs):
        value = self.parameters.get(name)
        definition = self.algorithm.parameterDefinition(name)
        destination = destination_string(value)
        remapping = isinstance(value, QgsProcessingOutputLayerDefinition) and \
            getattr(value, "useRemapping", lambda: False)()
        if destination is not None and is_plain_file(destination) and not remapping:
            if not QFileInfo(destination).completeSuffix():
                destination += "." + definition.defaultFileExtension()
            suffix = QFileInfo(destination).completeSuffix()
            if QgsVectorFileWriter.driverForExtension(suffix):
                return self._open_staged(name, destination, value, fields, wkb_type, crs)
            make_folder(name, destination)  # QGIS picks the format; the folder is ours to make
        # QGIS's own (the algorithm's parameterAsSink may be the staging one, which calls this)
        sink, dest_id = QgsProcessingAlgorithm.parameterAsSink(
            self.algorithm, self.parameters, name, self.context, fields, wkb_type, crs)
        if sink is None:  # an optional output not asked for: QGIS's answer, as it gives it
            return sink, dest_id
        handle = _Sink(sink, name, dest_id)
        handle.dest_id = dest_id
        self._direct.append(handle)
        return handle, dest_id

    def _open_staged(self, name, destination, value, fields, wkb_type, crs):
        final = os.path.abspath(destination)
        make_folder(name, final)
        temporary = temporary_beside(final)
        options = {}
        if isinstance(value, QgsProcessingOutputLayerDefinition):
            options.update(value.createOptions or {})
        # The layer name QGIS gives a new file (what a GeoPackage's table is called).
        options["layerName"] = QFileInfo(final).baseName()
        try:
            sink, _ = QgsProcessingUtils.createFeatureSink(temporary, self.context, fields,
                                                           wkb_type, crs, options)
        except QgsProcessingException as error:
            remove_dataset(temporary)
            raise write_failure(name, final, error, temporary) from None
        if sink is None:
            remove_dataset(temporary)
            raise write_failure(name, final, None)
        handle = _Sink(sink, name, final, temporary)
        self._staged.append((handle, temporary, final, name, value))
        return handle, final

    def finish_with(self, name, function):
        """Call ``function(temporary, destination)`` for output ``name`` at commit, after its
        sink is closed and before it replaces its destination: ``temporary`` is the complete
        staged file (None when the output is not staged: a memory layer, a URI), destination
        the output's id.  What it adds to the temporary file (metadata, a sidecar sharing its
        stem) is renamed with it; if it raises, nothing is committed."""
        self._finishers.append((name, function))

    def commit(self):
        """Close every sink, finish them, and move the staged files over their destinations."""
        for handle in self._direct:
            handle.close()
        for handle, _, _, _, _ in self._staged:
            handle.close()
        for output, function in self._finishers:
            for _, temporary, final, name, _ in self._staged:
                if name == output:
                    function(temporary, final)
            for handle in self._direct:
                if handle.name == output:
                    function(None, handle.dest_id)
        self._finishers = []
        for _, temporary, final, name, value in self._staged:
            replace_with(name, temporary, final)
            if isinstance(value, QgsProcessingOutputLayerDefinition) and \
                    value.destinationProject is not None:
                definition = self.algorithm.parameterDefinition(name)
                self.context.addLayerToLoadOnCompletion(final, QgsProcessingContext.LayerDetails(
                    value.destinationName or definition.description(),
                    value.destinationProject, name))
        self._staged = []
        self._direct = []

    def discard(self):
        self._finishers = []
        for handle, temporary, _, _, _ in self._staged:
            try:
                handle.close()
            except QgsProcessingException:
                pass
            remove_dataset(temporary)
        self._staged = []
        for handle in self._direct:
            try:
                handle.close()
            except QgsProcessingException:
                pass
        self._direct = []
