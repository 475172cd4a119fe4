"""Storing a layout's view record (SPEC section 9) with the layout, and reading it back.

Where the record lives, by the kind of output:

* a GeoPackage: the layer's metadata item ``TERRAIN_SKETCH_VIEW`` (GDAL layer metadata, kept in
  the file's gpkg_metadata table), written through GDAL;
* any other file format (shapefile, GeoJSON, FlatGeobuf...): a sidecar ``NAME.tsview.json``
  beside it (NAME: the file name without its extension);
* a memory layer (TEMPORARY_OUTPUT): the layer's custom property ``TERRAIN_SKETCH_VIEW``
  (saved with the project, like any custom property).

Writing goes through the algorithm's staged outputs (``outputs.StagedSinks.finish_with``): the
record is written into the complete temporary file (or beside it, sharing its stem), which is
then renamed over the destination together with it.  A cancelled or failed run therefore leaves
neither a layout nor a record, and a layout is never committed without its record.

Reading looks at the custom property, then the GeoPackage metadata, then the sidecar; a layer
with none of them is refused by the caller, naming its parameter.
"""
import os

from osgeo import gdal, ogr
from qgis.core import (
    QgsProcessingException,
    QgsProcessingUtils,
    QgsProviderRegistry,
    QgsVectorLayer,
)
from qgis.PyQt.QtCore import QCoreApplication, QFileInfo

from ..core import view_record
from ..core.view_record import KEY, SIDECAR_SUFFIX, ViewRecordError
from . import gdal_access, outputs


def tr(string):
    return QCoreApplication.translate("TerrainSketch", string)


# ------------------------------------------------------------------------------ building

def sketch_record(dem_layer, band, z_factor, dem, valid, grid, layout_crs, params, result,
                  azimuth_deg):
    """The record of a ``sketch`` run: the DEM layer as read (dem, valid: the raw band), its
    core.sketch.Grid, the layout's CRS, the SketchParams and SketchResult, and the azimuth of
    a rotated view (None for the four sides)."""
    crs = dem_layer.crs()
    return view_record.sketch_record(
        grid, dem, valid, view=params.view, azimuth_deg=azimuth_deg,
        separation=result.separation, z_min=result.z_min,
        vertical_exaggeration=params.vertical_exaggeration, dem_source=dem_layer.source(),
        band=band, z_factor=z_factor, dem_crs=crs.toWkt() if crs.isValid() else "",
        dem_crs_authid=crs.authid() if crs.isValid() else "",
        layout_crs=layout_crs.toWkt() if layout_crs.isValid() else "",
        layout_crs_authid=layout_crs.authid() if layout_crs.isValid() else "")


# ------------------------------------------------------------------------------ writing

def sidecar_path(path):
    """NAME.tsview.json beside the file ``path`` (NAME: its name without the extension)."""
    return os.path.splitext(path)[0] + SIDECAR_SUFFIX


def _is_geopackage(path):
    return path.lower().endswith(".gpkg")


def write_geopackage(path, record, layer_name=None):
    """Set the metadata item on the layer ``layer_name`` (None: the only one) of the
    GeoPackage ``path``, through GDAL, and check it by reading it back."""
    text = view_record.to_json(record)
    dataset = gdal_access.gdal_quietly(gdal.OpenEx, path, gdal.OF_VECTOR | gdal.OF_UPDATE)
    if dataset is None:
        raise OSError(gdal_access.gdal_error_message() or "GDAL could not open it for update")
    try:
        layer = _gdal_layer(dataset, layer_name)
        if layer is None:
            raise OSError("it has no layer {0}".format(layer_name))
        gdal.ErrorReset()
        if gdal_access.gdal_quietly(layer.SetMetadataItem, KEY, text) is False:
            raise OSError(gdal_access.gdal_error_message() or "SetMetadataItem failed")
        gdal_access.gdal_quietly(dataset.FlushCache)
        if gdal.GetLastErrorType() >= gdal.CE_Failure:
            raise OSError(gdal_access.gdal_error_message())
    finally:
        layer = None
        dataset = None  # closes the file: GDAL writes gpkg_metadata now
    if read_geopackage(path, layer_name) != text:
        raise OSError("the record did not read back")


def _gdal_layer(dataset, layer_name):
    """The layer named so, else the file's only layer with geometries (QGIS adds the
    non-spatial table layer_styles when it saves a style)."""
    if layer_name:
        layer = dataset.GetLayerByName(layer_name)
        if layer is not None:
            return layer
    spatial = [dataset.GetLayer(i) for i in range(dataset.GetLayerCount())]
    spatial = [layer for layer in spatial if layer.GetGeomType() != ogr.wkbNone]
    return spatial[0] if len(spatial) == 1 else None


def read_geopackage(path, layer_name=None):
    """The metadata item's text of a GeoPackage layer, or None."""
    dataset = gdal_access.gdal_quietly(gdal.OpenEx, path, gdal.OF_VECTOR | gdal.OF_READONLY)
    if dataset is None:
        return None
    layer = _gdal_layer(dataset, layer_name)
    value = layer.GetMetadataItem(KEY) if layer is not None else None
    layer = None
    dataset = None
    return value or None


def write_sidecar(path, record):
    text = view_record.to_json(record)
    target = sidecar_path(path)
    temporary = target + ".part"
    try:
        with open(temporary, "w", encoding="utf-8") as handle:
            handle.write(text)
        os.replace(temporary, target)
    finally:
        if os.path.exists(temporary):
            os.remove(temporary)


def write_file(path, record, layer_name=None):
    """Store the record with the file dataset ``path``: GeoPackage metadata or a sidecar."""
    if _is_geopackage(path):
        write_geopackage(path, record, layer_name)
    else:
        write_sidecar(path, record)


def write_layer(layer, record):
    """The record as the custom property of a layer (memory layers; any layer in a session)."""
    layer.setCustomProperty(KEY, view_record.to_json(record))


def attach(algorithm, name, record, context, feedback=None):
    """Store ``record`` with output ``name`` of ``algorithm`` when its outputs are committed
    (see the module); called during processAlgorithm, after the sink is made."""
    view_record.validate(record)

    def finish(temporary, destination):
        try:
            if temporary is not None:
                write_file(temporary, record, QFileInfo(destination).baseName())
                return
            layer = QgsProcessingUtils.mapLayerFromString(destination, context)
            if isinstance(layer, QgsVectorLayer):
                write_layer(layer, record)
                path, layer_name = layer_file(layer)
                if path and os.path.isfile(path):  # an ogr: URI to a file, for instance
                    write_file(path, record, layer_name)
                return
            path = outputs.destination_string(destination)
            if outputs.is_plain_file(path) and os.path.isfile(path):
                write_file(path, record)
                return
            if feedback is not None:
                feedback.pushWarning(tr(
                    "{0}: the view record (TERRAIN_SKETCH_VIEW) could not be stored with {1}; "
                    "Place layer into sketch will refuse this layout. Write it to a GeoPackage "
                    "or a shapefile instead.").format(name, destination))
        except (OSError, ViewRecordError) as error:
            raise QgsProcessingException(tr(
                "{0}: could not store the view record (TERRAIN_SKETCH_VIEW) with '{1}': {2}. "
                "Nothing was written.").format(name, destination, error)) from None

    sinks = getattr(algorithm, "_staged_sinks", None)
    if sinks is None:
        raise RuntimeError("view_record_store.attach is for TerrainSketchAlgorithm."
                           "processAlgorithm, whose outputs are staged")
    sinks.finish_with(name, finish)


# ------------------------------------------------------------------------------ reading

def layer_file(layer):
    """(file path, layer name) of a vector layer's source; ('', None) if not a file."""
    if layer.providerType() != "ogr":
        return "", None
    parts = QgsProviderRegistry.instance().decodeUri("ogr", layer.source())
    return parts.get("path", "") or "", parts.get("layerName") or None


def read_text(layer):
    """(JSON text, where it was found) of a layer's record, or (None, None)."""
    value = layer.customProperty(KEY)
    if value:
        return str(value), tr("its custom property {0}").format(KEY)
    path, layer_name = layer_file(layer)
    if not path or not os.path.isfile(path):
        return None, None
    if _is_geopackage(path):
        value = read_geopackage(path, layer_name)
        if value:
            return value, tr("the GeoPackage metadata item {0}").format(KEY)
    for candidate in (sidecar_path(path),
                      os.path.join(os.path.dirname(path),
                                   QFileInfo(path).baseName() + SIDECAR_SUFFIX)):
        if os.path.isfile(candidate):
            with open(candidate, encoding="utf-8") as handle:
                return handle.read(), candidate
    return None, None


def read(layer):
    """The layer's view record (validated), or None if it has none.  A damaged record raises
    ViewRecordError."""
    text, _ = read_text(layer)
    if text is None:
        return None
    return view_record.from_json(text)


def load(layer, parameter):
    """The view record of the layer given as ``parameter``; refuses by name a layer without
    one or with a damaged one."""
    name = layer.name() if layer is not None else ""
    if layer is None or not layer.isValid():
        raise QgsProcessingException(tr("{0}: the layer could not be opened.").format(parameter))
    text, where = read_text(layer)
    if text is None:
        raise QgsProcessingException(tr(
            "{0}: '{1}' has no view record ({2}): it is not a layout written by Sketch terrain "
            "or Panorama (OUTPUT_LAYOUT), or it was copied without it (a shapefile needs its "
            "NAME{3} beside it). Run Sketch terrain again and give its layout.").format(
                parameter, name, KEY, SIDECAR_SUFFIX))
    try:
        return view_record.from_json(text)
    except ViewRecordError as error:
        raise QgsProcessingException(tr(
            "{0}: the view record of '{1}' (in {2}) is damaged: {3}. Run Sketch terrain again "
            "and give its layout.").format(parameter, name, where, error)) from None

