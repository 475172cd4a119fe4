"""Many line features appended to a GeoPackage at once, without a Python object per feature.

QGIS's feature sinks take one QgsFeature per feature; making tens of thousands of them costs
more than sketching them.  A GeoPackage is an SQLite database, so the sketch lets QGIS's sink
create the table (its fields, geometry column, CRS, spatial index and OGR's triggers), closes it
empty, and appends the rows here: geometry blobs built in NumPy for all features at once
(GeoPackage binary: a header with the envelope, then ISO WKB), one ``executemany`` for the rows,
the spatial index filled from the same envelopes (its per-row triggers, which call SpatiaLite
style functions only GDAL provides, and OGR's feature-count triggers are dropped for the insert
and made again), and the extent and feature count OGR keeps set to what they would be.  Reading
the file back through OGR or QGIS gives the same features, fields and geometries as writing them
one by one through the sink (test_sketch_alg checks it).

Pure Python (sqlite3) and NumPy; no QGIS import.
"""
import contextlib
import sqlite3

import numpy as np

WKB_LINESTRING, WKB_LINESTRING_Z = 2, 1002  # ISO WKB type codes
# GeoPackage binary header flags: little-endian (bit 0), envelope [minx, maxx, miny, maxy]
# (envelope code 1 in bits 1-3).
_FLAGS = 0b011


class BulkUnavailable(Exception):
    """The GeoPackage cannot be appended to here (nothing was changed): use a feature sink."""


def line_blobs(coords, offsets, srs_id=None):
    """GeoPackage geometry blobs of line strings, all built at once (srs_id None: plain ISO
    WKB, without the GeoPackage header).

    coords: (N, 2) or (N, 3) vertices of all lines, line i being coords[offsets[i]:offsets[i+1]].
    Returns (blobs, envelopes): a list of bytes, one per line, and (lines, 4) envelopes
    [min_x, max_x, min_y, max_y].  Each blob is its line's header (one packed record of all
    the lines' headers) followed by its stretch of the vertices' bytes: two slices a line."""
    coords = np.ascontiguousarray(coords, dtype="<f8")
    offsets = np.asarray(offsets, dtype=np.int64)
    n_lines = offsets.size - 1
    if n_lines <= 0:
        return [], np.zeros((0, 4))
    dims = coords.shape[1]
    counts = np.diff(offsets)
    envelopes = np.full((n_lines, 4), np.nan)
    has_points = counts > 0
    starts_of = offsets[:-1][has_points]
    for k, (column, reduce) in enumerate(((0, np.minimum), (0, np.maximum),
                                          (1, np.minimum), (1, np.maximum))):
        envelopes[has_points, k] = reduce.reduceat(coords[:, column], starts_of)
    fields = [("order", "u1"), ("type", "<u4"), ("count", "<u4")]
    if srs_id is not None:
        fields = [("magic", "S2"), ("version", "u1"), ("flags", "u1"), ("srs_id", "<i4"),
                  ("envelope", "<f8", (4,))] + fields
    header = np.zeros(n_lines, dtype=np.dtype(fields))  # packed: no padding between fields
    if srs_id is not None:
        header["magic"] = b"GP"
        header["flags"] = _FLAGS
        header["srs_id"] = srs_id
        header["envelope"] = envelopes
    header["order"] = 1  # little-endian
    header["type"] = WKB_LINESTRING_Z if dims == 3 else WKB_LINESTRING
    header["count"] = counts
    heads = header.tobytes()
    size = header.dtype.itemsize
    vertices = coords.tobytes()
    bounds = (offsets * (8 * dims)).tolist()
    return [heads[size * i:size * (i + 1)] + vertices[bounds[i]:bounds[i + 1]]
            for i in range(n_lines)], envelopes


def srs_id(path):
    """The srs_id of the (single) geometry column of the GeoPackage at ``path``."""
    return _geometry_column(path)[2]


def _geometry_column(path):
    try:
        with contextlib.closing(sqlite3.connect(path)) as connection:  # closed, not only ended
            rows = connection.execute(
                "SELECT table_name, column_name, srs_id FROM gpkg_geometry_columns").fetchall()
    except sqlite3.Error as error:
        raise BulkUnavailable(str(error)) from None
    if len(rows) != 1:
        raise BulkUnavailable("expected one geometry column, found {0}".format(len(rows)))
    return rows[0]


def append_lines(path, field_names, rows, blobs, envelopes, progress=None, batch=20000):
    """Append features to the one feature table of the GeoPackage at ``path``.

    field_names: the attribute columns, in the order of each row's values; rows: tuples of
    plain Python values (None for NULL); blobs, envelopes: from line_blobs.  progress(fraction)
    is called between batches; if it returns False the append is rolled back and False
    returned.  Raises BulkUnavailable (nothing changed) when the file is not as expected, and
    sqlite3.Error when a write fails."""
    table, column, _ = _geometry_column(path)
    connection = sqlite3.connect(path, isolation_level=None)
    try:
        columns = [row[1] for row in connection.execute(
            'PRAGMA table_info("{0}")'.format(_quoted(table)))]
        keys = [row[1] for row in connection.execute(
            'PRAGMA table_info("{0}")'.format(_quoted(table))) if row[5]]
        missing = [name for name in field_names if name not in columns]
        if missing or len(keys) != 1:
            raise BulkUnavailable("columns {0} missing or no single key".format(missing))
        fid = keys[0]
        rtree = "rtree_{0}_{1}".format(table, column)
        has_rtree = connection.execute(
            "SELECT 1 FROM sqlite_master WHERE type = 'table' AND name = ?",
            (rtree,)).fetchone() is not None
        # The R-tree's triggers and OGR's feature-count triggers fire once a row; both are
        # brought up to date at the end instead (half the time of the rows' insert).
        triggers = [(name, sql) for name, sql in connection.execute(
            "SELECT name, sql FROM sqlite_master WHERE type = 'trigger' AND tbl_name = ?",
            (table,)) if name.startswith(rtree + "_") or "feature_count" in name]
        connection.execute("BEGIN IMMEDIATE")
        try:
            first = connection.execute('SELECT COALESCE(MAX("{0}"), 0) FROM "{1}"'.format(
                _quoted(fid), _quoted(table))).fetchone()[0] + 1
            for name, _ in triggers:
                connection.execute('DROP TRIGGER "{0}"'.format(_quoted(name)))
            names = [fid, column] + list(field_names)
            insert = 'INSERT INTO "{0}" ({1}) VALUES ({2})'.format(
                _quoted(table), ", ".join('"{0}"'.format(_quoted(n)) for n in names),
                ", ".join("?" * len(names)))
            total = max(len(rows), 1)
            for start in range(0, len(rows), batch):
                stop = min(start + batch, len(rows))
                connection.executemany(insert, (
                    (first + i, blobs[i]) + tuple(rows[i]) for i in range(start, stop)))
                if progress is not None and progress(0.8 * stop / total) is False:
                    connection.execute("ROLLBACK")
                    return False
            finite = np.isfinite(envelopes).all(axis=1)
            if has_rtree:
                ids = (np.arange(len(rows)) + first)[finite].tolist()
                connection.executemany(
                    'INSERT INTO "{0}" VALUES (?, ?, ?, ?, ?)'.format(_quoted(rtree)),
                    ((i, *box) for i, box in zip(ids, envelopes[finite].tolist())))
            for _, sql in triggers:
                connection.execute(sql)
            if finite.any():
                _widen_extent(connection, table, envelopes[finite])
            if connection.execute("SELECT 1 FROM sqlite_master WHERE type = 'table' AND "
                                  "name = 'gpkg_ogr_contents'").fetchone():
                connection.execute(
                    'UPDATE gpkg_ogr_contents SET feature_count = (SELECT COUNT(*) FROM "{0}") '
                    'WHERE lower(table_name) = lower(?)'.format(_quoted(table)), (table,))
            connection.execute("COMMIT")
        except BaseException:
            if connection.in_transaction:
                connection.execute("ROLLBACK")
            raise
        if progress is not None:
            progress(1.0)
        return True
    finally:
        connection.close()


def _widen_extent(connection, table, envelopes):
    """gpkg_contents' extent of ``table`` grown to hold ``envelopes`` (OGR reads it back as
    the layer's extent)."""
    row = connection.execute(
        "SELECT min_x, min_y, max_x, max_y FROM gpkg_contents WHERE table_name = ?",
        (table,)).fetchone()
    min_x, max_x = float(envelopes[:, 0].min()), float(envelopes[:, 1].max())
    min_y, max_y = float(envelopes[:, 2].min()), float(envelopes[:, 3].max())
    if row is not None and None not in row:
        min_x, min_y = min(min_x, row[0]), min(min_y, row[1])
        max_x, max_y = max(max_x, row[2]), max(max_y, row[3])
    # Through SQLite's printf, as OGR writes it (sqlite3_mprintf("%.18g")), so that the
    # stored numbers are OGR's to the last bit.
    connection.execute(
        "UPDATE gpkg_contents SET min_x = CAST(printf('%.18g', ?) AS REAL), "
        "min_y = CAST(printf('%.18g', ?) AS REAL), max_x = CAST(printf('%.18g', ?) AS REAL), "
        "max_y = CAST(printf('%.18g', ?) AS REAL), "
        "last_change = strftime('%Y-%m-%dT%H:%M:%fZ', 'now') WHERE table_name = ?",
        (min_x, min_y, max_x, max_y, table))


def _quoted(name):
    return str(name).replace('"', '""')
