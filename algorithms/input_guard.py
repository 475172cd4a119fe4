"""Inputs left as the user had them: the layers qgis_process opened are closed when an
algorithm ends, the NAME.aux.xml that closing wrote is removed, and a VRT that closing rewrote
is put back.
"""
import os
from dataclasses import dataclass

from .gdal_access import has_pam_sidecar, gdal_quietly, no_new_sidecars, open_gdal, source_path


# A VRT is its own metadata store: GDAL writes the statistics QGIS computes into the .vrt
# itself when it closes, even when it was opened read-only.  Such inputs (small XML files) are
# kept as they were and put back if closing rewrote them.
_SELF_WRITING_SUFFIXES = (".vrt",)
_MAX_KEPT_BYTES = 16 << 20


@dataclass
class InputGuard:
    """What an algorithm's file inputs were like before QGIS opened them."""
    no_sidecar: list  # real paths that had no NAME.aux.xml
    contents: dict  # real path -> bytes, for inputs that GDAL may rewrite on closing


def guard_inputs(algorithm, parameters):
    """An :class:`InputGuard` for the algorithm's raster inputs given as file names."""
    from qgis.core import QgsProcessingParameterRasterLayer

    guard = InputGuard([], {})
    for definition in algorithm.parameterDefinitions():
        value = parameters.get(definition.name())
        if isinstance(definition, QgsProcessingParameterRasterLayer) and isinstance(value, str):
            path = source_path(value)
            if not os.path.isfile(path):
                continue
            real = os.path.realpath(path)
            # The dataset's own files too: a VRT's sources get statistics of their own.
            dataset = open_gdal(path)
            files = (gdal_quietly(dataset.GetFileList) or []) if dataset is not None else []
            dataset = None
            for name in {real, *(os.path.realpath(f) for f in files if os.path.isfile(f))}:
                if not has_pam_sidecar(name) and not name.endswith(".aux.xml"):
                    guard.no_sidecar.append(name)
            if real.lower().endswith(_SELF_WRITING_SUFFIXES) and \
                    os.path.getsize(real) <= _MAX_KEPT_BYTES:
                with open(real, "rb") as f:
                    guard.contents[real] = f.read()
    return guard


def release_inputs(guard, context):
    """Close the input layers the context opened for the guarded paths, remove the
    NAME.aux.xml GDAL wrote on closing them and put back a VRT that closing rewrote.

    qgis_process opens the input layers itself, before any code of ours runs, so GDAL keeps
    the statistics QGIS computes and writes them beside the input (or into a VRT) when the
    layer closes.  A sidecar found now that was absent at the start is that one.
    """
    paths = set(guard.no_sidecar) | set(guard.contents)
    if not paths:
        return
    store = context.temporaryLayerStore()
    for layer in list(store.mapLayers().values()):
        if os.path.realpath(source_path(layer)) in paths:
            store.removeMapLayer(layer)  # deletes the layer: GDAL closes the dataset now
    for path in guard.no_sidecar:
        sidecar = path + ".aux.xml"
        if os.path.isfile(sidecar):
            try:
                os.remove(sidecar)
            except OSError:
                pass
    for path, original in guard.contents.items():
        try:
            with open(path, "rb") as f:
                if f.read() == original:
                    continue
            restored = path + ".terrain-sketch-restore"
            with open(restored, "wb") as f:
                f.write(original)
            os.chmod(restored, os.stat(path).st_mode & 0o7777)
            os.replace(restored, path)  # in one step, as the user had it
        except OSError:
            pass


def load_raster_layer(algorithm, parameters, name, context):
    """``algorithm.parameterAsRasterLayer`` without leaving a PAM sidecar beside the file."""
    value = parameters.get(name)
    path = source_path(value) if isinstance(value, str) else ""
    with no_new_sidecars(path):
        return algorithm.parameterAsRasterLayer(parameters, name, context)

