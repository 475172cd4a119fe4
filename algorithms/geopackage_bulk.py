"""Many line features appended to a GeoPackage at once, without a Python object per feature.

QGIS's feature sinks take one QgsFeature per feature; making tens of thousands of them costs
more than sketching them.  A GeoPackage is an SQLite database, so the sketch lets QGIS's sink
create the table (its fields, geometry column, CRS, spatial index and OGR's triggers), closes it
empty, and appends the rows here: geometry blobs built in NumPy for all features at once
(GeoPackage binary: a header with the envelope, then ISO WKB), one ``executemany`` for the rows,
the spatial index packed whole from the same envelopes (its per-row triggers, which call SpatiaLite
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
                ids = (np.arange(len(rows)) + first)[finite]
                if not _pack_rtree(connection, rtree, ids, envelopes[finite]):
                    connection.executemany(
                        'INSERT INTO "{0}" VALUES (?, ?, ?, ?, ?)'.format(_quoted(rtree)),
                        ((i, *box) for i, box in zip(ids.tolist(),
                                                     envelopes[finite].tolist())))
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


# ------------------------------------------------------------------ a packed R-tree
#
# Filling the spatial index row by row through SQLite's R*-tree costs about 11 microseconds a
# feature, most of a bulk append.  An empty index is instead written whole, packed by
# Sort-Tile-Recursive (the leaves tiles of the envelopes sorted by x, then y), straight into the
# three tables in which SQLite's rtree module keeps a tree (its documented format: nodes of
# a fixed size holding a 2-byte depth (the root's), a 2-byte count and cells of a 64-bit id
# and 32-bit float bounds, all big-endian; a row per entry naming its leaf; a row per node
# naming its parent).  SQLite's own rtreecheck() approves the result (test_sketch_alg.py) and
# any later insert or delete works on it as on a tree SQLite built.

_CELL = np.dtype([("id", ">i8"), ("box", ">f4", (4,))])


def _pack_rtree(connection, rtree, ids, envelopes):
    """Write the index of ``ids`` (int array) with ``envelopes`` (n, 4: min x, max x, min y,
    max y) into the empty R-tree ``rtree``; False (nothing written) when it is not empty or
    not of the expected shape, so that rows are inserted instead."""
    quoted = _quoted(rtree)
    try:
        root = connection.execute(
            'SELECT data FROM "{0}_node" WHERE nodeno = 1'.format(quoted)).fetchone()
        if root is None or connection.execute(
                'SELECT 1 FROM "{0}_rowid" LIMIT 1'.format(quoted)).fetchone() is not None:
            return False
    except sqlite3.Error:
        return False
    node_size = len(root[0])
    capacity = (node_size - 4) // _CELL.itemsize
    if capacity < 4 or bytes(root[0][2:4]) != b"\x00\x00":
        return False  # not the empty root of a 2-D tree: rows are inserted instead
    if len(ids) == 0:
        return True
    boxes = _float32_outwards(envelopes)
    ids = np.asarray(ids, dtype=np.int64)
    # Bottom up: each level's (cell ids, cell boxes, node sizes), cells in node order; a
    # level above the leaves holds as ids the indices of the nodes of the level below.
    levels = []
    while True:
        order, sizes = _str_groups(boxes, capacity)
        levels.append((ids[order], boxes[order], sizes))
        if sizes.size == 1:
            break
        starts = np.concatenate(([0], np.cumsum(sizes)[:-1]))
        sorted_boxes = boxes[order]
        boxes = np.column_stack((np.minimum.reduceat(sorted_boxes[:, 0], starts),
                                 np.maximum.reduceat(sorted_boxes[:, 1], starts),
                                 np.minimum.reduceat(sorted_boxes[:, 2], starts),
                                 np.maximum.reduceat(sorted_boxes[:, 3], starts)))
        ids = np.arange(sizes.size, dtype=np.int64)
    depth = len(levels) - 1
    # Node numbers top down: the root is 1, then each level's nodes in order.
    counts = [level[2].size for level in levels]
    first_number = {}
    number = 1
    for height in range(depth, -1, -1):
        first_number[height] = number
        number += counts[height]
    nodes, parents, leaf_of = [], [], None
    for height in range(depth, -1, -1):
        cell_ids, cell_boxes, sizes = levels[height]
        if height > 0:  # the cells point at nodes of the level below: their numbers
            cell_ids = cell_ids + first_number[height - 1]
        numbers = np.arange(sizes.size, dtype=np.int64) + first_number[height]
        owner = np.repeat(numbers, sizes)
        if height > 0:
            parents.append(np.column_stack((cell_ids, owner)))
        else:
            leaf_of = np.column_stack((cell_ids, owner))
        cells = np.zeros(cell_ids.size, dtype=_CELL)
        cells["id"] = cell_ids
        cells["box"] = cell_boxes
        data = cells.tobytes()
        start = 0
        for k, size in enumerate(sizes.tolist()):
            head = (depth if height == depth else 0).to_bytes(2, "big") + size.to_bytes(2, "big")
            body = data[start * _CELL.itemsize:(start + size) * _CELL.itemsize]
            nodes.append((int(numbers[k]), head + body + bytes(node_size - 4 - len(body))))
            start += size
    connection.execute('DELETE FROM "{0}_node"'.format(quoted))
    connection.executemany('INSERT INTO "{0}_node" (nodeno, data) VALUES (?, ?)'.format(quoted),
                           nodes)
    connection.executemany(
        'INSERT INTO "{0}_rowid" (rowid, nodeno) VALUES (?, ?)'.format(quoted),
        leaf_of.tolist())
    if parents:
        connection.executemany(
            'INSERT INTO "{0}_parent" (nodeno, parentnode) VALUES (?, ?)'.format(quoted),
            np.concatenate(parents).tolist())
    return True


def _str_groups(boxes, capacity):
    """Sort-Tile-Recursive: (order, sizes) putting ``boxes`` into nodes of at most
    ``capacity``: vertical slices by the centres' x, each sorted by y and cut in nodes."""
    n = len(boxes)
    n_nodes = -(-n // capacity)
    slices = int(np.ceil(np.sqrt(n_nodes)))
    per_slice = slices * capacity
    x = boxes[:, 0].astype(np.float64) + boxes[:, 1]
    y = boxes[:, 2].astype(np.float64) + boxes[:, 3]
    by_x = np.argsort(x, kind="stable")
    slice_of = np.empty(n, dtype=np.int64)
    slice_of[by_x] = np.arange(n) // per_slice
    order = np.lexsort((y, slice_of))
    slice_sizes = np.bincount(slice_of, minlength=slice_of.max() + 1)
    sizes = []
    for size in slice_sizes.tolist():
        full, rest = divmod(size, capacity)
        sizes.extend([capacity] * full + ([rest] if rest else []))
    return order, np.array(sizes, dtype=np.int64)


def _float32_outwards(envelopes):
    """Bounds as SQLite's rtree module keeps them (rtreeValueDown and rtreeValueUp): 32-bit
    floats, a minimum that rounded up moved down (a maximum that rounded down moved up) by
    scaling it by 1 -+ 2^-23 before rounding again, so the entries are the ones SQLite would
    store for the same envelopes."""
    e = np.asarray(envelopes, dtype=np.float64)
    towards, away = 1.0 - 1.0 / 8388608.0, 1.0 + 1.0 / 8388608.0
    out = e.astype(np.float32)
    low, high = e[:, [0, 2]], e[:, [1, 3]]
    f_low, f_high = out[:, [0, 2]], out[:, [1, 3]]
    f_low = np.where(f_low > low, (low * np.where(low < 0, away, towards)).astype(np.float32),
                     f_low)
    f_high = np.where(f_high < high,
                      (high * np.where(high < 0, towards, away)).astype(np.float32), f_high)
    return np.column_stack((f_low[:, 0], f_high[:, 0], f_low[:, 1], f_high[:, 1]))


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
