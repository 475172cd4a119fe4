"""Line features written as arrays, for the algorithms that write many (sketch, panorama).

The geometry of every feature is built in one NumPy pass (geopackage_bulk.line_blobs), then
appended to a staged GeoPackage in bulk (geopackage_bulk), or to any other sink in batches of
QgsFeatures made from that geometry: no Python object per feature where a GeoPackage is
written.
"""
import math
import sqlite3

import numpy as np
from qgis.core import QgsFeature, QgsFeatureSink, QgsGeometry
from qgis.PyQt import sip

from ..core.errors import Cancelled
from . import geopackage_bulk, outputs

# Features handed to a (non-GeoPackage) sink at a time: progress and cancel between batches.
FEATURE_BATCH = 5000


def write_all(jobs, fields, feedback):
    """Write each job, (sink, output name, rows, coords, offsets), reporting progress as the
    share of all of them.  Raises errors.Cancelled on a cancel.

    One after the other: writing two GeoPackages at once in two threads was slower (0.82 s
    against 0.52 s for a 1000 x 1000 sketch's, measured side by side), the rows' Python
    values contending for the GIL."""
    done = [0.0] * len(jobs)

    def progress_of(k):
        def progress(fraction):
            done[k] = fraction
            feedback.setProgress(100.0 * sum(done) / len(done))
            return not feedback.isCanceled()
        return progress

    for k, job in enumerate(jobs):
        write_lines(*job, fields, progress_of(k))


def write_table(table, unrated, strokes_output, layout_output, fields, feedback):
    """Write the strokes of ``table`` (a core StrokeTable): one feature per stroke (its map
    vertices) to strokes_output and one per visible part (the layout) to layout_output, each
    a (sink, output name).  Each of ``fields`` is the table's column of its name; max_rating
    is NULL for strokes of type ``unrated`` (the horizon, the skyline: they have no rating)
    and where it is NaN.  Raises errors.Cancelled on a cancel."""
    rows = table_rows(table, fields.names(), unrated)
    write_all([(*strokes_output, rows, table.xyz, table.offsets),
               (*layout_output, [rows[j] for j in table.part_stroke.tolist()], table.layout,
                table.part_offsets)], fields, feedback)


def table_rows(table, names, unrated):
    """The attribute rows of the strokes of ``table``: its columns ``names``, as plain Python
    values; max_rating NULL for strokes of type ``unrated`` and where it is NaN."""
    columns = []
    for name in names:
        if name == "max_rating":
            values = np.where(table.stroke_type == unrated, np.nan, table.max_rating).tolist()
            columns.append([None if math.isnan(v) else v for v in values])
        else:
            columns.append(getattr(table, name).tolist())
    return list(zip(*columns))


def _staged_geopackage(target):
    return target.staged_geopackage() if hasattr(target, "staged_geopackage") else None


def write_lines(target, name, rows, coords, offsets, fields, progress):
    """Append one feature per line to ``target`` (a staged sink of outputs.py), attributes
    ``rows`` in the order of ``fields``, line i being coords[offsets[i]:offsets[i + 1]].
    Raises errors.Cancelled when progress says so."""
    if not rows:
        return
    path = _staged_geopackage(target)
    if path is not None:
        target.close()  # the sink made the table; it is appended to in bulk
        try:
            blobs, envelopes = geopackage_bulk.line_blobs(coords, offsets,
                                                          geopackage_bulk.srs_id(path))
            if not geopackage_bulk.append_lines(path, fields.names(), rows, blobs, envelopes,
                                                progress):
                raise Cancelled()
            return
        except geopackage_bulk.BulkUnavailable as why:
            target = _ReopenedGeoPackage(path, target, str(why))
        except sqlite3.Error as error:
            raise outputs.write_failure(name, target.destination, str(error),
                                        target.temporary) from None
    blobs, _ = geopackage_bulk.line_blobs(coords, offsets)
    batch = []
    for i, (row, blob) in enumerate(zip(rows, blobs)):
        feature = QgsFeature(fields)
        feature.setAttributes(list(row))
        geometry = QgsGeometry()
        geometry.fromWkb(blob)
        feature.setGeometry(geometry)
        batch.append(feature)
        if len(batch) == FEATURE_BATCH or i == len(rows) - 1:
            target.addFeatures(batch, QgsFeatureSink.Flag.FastInsert)
            batch = []
            if progress((i + 1) / len(rows)) is False:
                raise Cancelled()
    if isinstance(target, _ReopenedGeoPackage):
        target.close()


class _ReopenedGeoPackage:
    """The staged GeoPackage of a closed sink, opened again to add features through QGIS
    (where geopackage_bulk cannot append)."""

    def __init__(self, path, sink, why):
        from qgis.core import QgsVectorLayer

        self._layer = QgsVectorLayer(path, "staged", "ogr")
        self.destination, self.temporary, self._name = sink.destination, sink.temporary, sink.name
        if not self._layer.isValid() or self._layer.fields().indexOf("stroke_type") < 0:
            # The sink left no usable table (a full disk, say): say why, on the user's path.
            self.close()
            raise outputs.write_failure(self._name, self.destination, why, self.temporary)

    def close(self):
        """Let go of the file now (before the staged file is renamed or removed)."""
        layer, self._layer = self._layer, None
        if layer is not None:
            sip.delete(layer)

    def addFeatures(self, features, flags=None):  # noqa: N802 (QGIS's name)
        # The layer's fields start with the GeoPackage's fid: place the values by name.
        fields = self._layer.fields()
        moved = []
        for feature in features:
            names = feature.fields().names()
            values = [None] * fields.count()
            for name, value in zip(names, feature.attributes()):
                values[fields.indexOf(name)] = value
            copy = QgsFeature(fields)
            copy.setAttributes(values)
            copy.setGeometry(feature.geometry())
            moved.append(copy)
        ok, _ = self._layer.dataProvider().addFeatures(moved)
        if not ok:
            raise outputs.write_failure(self._name, self.destination,
                                        self._layer.dataProvider().lastError(), self.temporary)
        return True
