"""Geometries to NumPy arrays and back through WKB: the parts of points, lines and polygon
rings as coordinate arrays, read without a Python call per vertex, and placed pieces written
back as (multi) geometries.  QGIS writes ISO WKB (type + 1000 for Z, 2000 for M, 3000 ZM)."""
import struct

import numpy as np
from qgis.core import QgsGeometry, QgsWkbTypes

POINT, LINESTRING, POLYGON = 1, 2, 3
MULTIPOINT, MULTILINESTRING, MULTIPOLYGON, COLLECTION = 4, 5, 6, 7


def _header(data, offset):
    order = "<" if data[offset] == 1 else ">"
    (code,) = struct.unpack_from(order + "I", data, offset + 1)
    has_z = bool(code & 0x80000000)
    has_m = bool(code & 0x40000000)
    code &= 0x0FFFFFFF
    base, dims = code % 1000, code // 1000
    has_z = has_z or dims in (1, 3)
    has_m = has_m or dims in (2, 3)
    if code & 0x20000000:  # EWKB SRID: skip it
        offset += 4
    return order, base, 2 + has_z + has_m, has_z, offset + 5


def _coords(data, offset, order, n, width):
    dtype = np.dtype(np.float64).newbyteorder(order)
    values = np.frombuffer(data, dtype=dtype, count=n * width, offset=offset)
    return values.reshape(n, width).astype(np.float64), offset + 8 * n * width


def _parts(data, offset, out):
    """Append (N, 3) arrays (x, y, z; z NaN without z) of every point set, line and ring."""
    order, base, width, has_z, offset = _header(data, offset)
    if base == POINT:
        xyz, offset = _coords(data, offset, order, 1, width)
        out.append((POINT, _xyz(xyz, has_z)))
    elif base == LINESTRING:
        (n,) = struct.unpack_from(order + "I", data, offset)
        xyz, offset = _coords(data, offset + 4, order, n, width)
        out.append((LINESTRING, _xyz(xyz, has_z)))
    elif base == POLYGON:
        (rings,) = struct.unpack_from(order + "I", data, offset)
        offset += 4
        for _ in range(rings):
            (n,) = struct.unpack_from(order + "I", data, offset)
            xyz, offset = _coords(data, offset + 4, order, n, width)
            out.append((POLYGON, _xyz(xyz, has_z)))
    elif base in (MULTIPOINT, MULTILINESTRING, MULTIPOLYGON, COLLECTION):
        (count,) = struct.unpack_from(order + "I", data, offset)
        offset += 4
        for _ in range(count):
            offset = _parts(data, offset, out)
    else:
        raise ValueError("geometry type {0} is not supported".format(base))
    return offset


def _xyz(coords, has_z):
    z = coords[:, 2] if has_z else np.full(coords.shape[0], np.nan)
    return np.column_stack((coords[:, 0], coords[:, 1], z))


def parts_of(geometry):
    """[(kind, (N, 3) array)] of a QgsGeometry: kind POINT for points, LINESTRING for lines,
    POLYGON for polygon rings; curves are made straight first."""
    if geometry is None or geometry.isNull() or geometry.isEmpty():
        return []
    if QgsWkbTypes.isCurvedType(geometry.wkbType()):
        geometry = QgsGeometry(geometry)
        geometry.convertToStraightSegment()
    out = []
    _parts(bytes(geometry.asWkb()), 0, out)
    return out


def multi_line(parts):
    """A MultiLineString QgsGeometry of (N, 2) arrays."""
    chunks = [struct.pack("<BII", 1, MULTILINESTRING, len(parts))]
    for part in parts:
        part = np.ascontiguousarray(part, dtype="<f8")
        chunks.append(struct.pack("<BII", 1, LINESTRING, part.shape[0]))
        chunks.append(part.tobytes())
    geometry = QgsGeometry()
    geometry.fromWkb(b"".join(chunks))
    return geometry


def points(xy, multi):
    """A Point (one row, multi False) or MultiPoint QgsGeometry of an (N, 2) array."""
    xy = np.ascontiguousarray(xy, dtype="<f8")
    if not multi:
        data = struct.pack("<BI", 1, POINT) + xy[0].tobytes()
    else:
        data = struct.pack("<BII", 1, MULTIPOINT, xy.shape[0]) + b"".join(
            struct.pack("<BI", 1, POINT) + row.tobytes() for row in xy)
    geometry = QgsGeometry()
    geometry.fromWkb(data)
    return geometry
