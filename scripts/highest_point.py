#!/usr/bin/python3
"""Print the highest cell centre of a DEM as a point for a Processing point parameter.

Usage: /usr/bin/python3 scripts/highest_point.py DEM.tif   ->   x,y [EPSG:code]

The first of the highest valid cells in row order; the CRS as its authority code (or without
one when the DEM's CRS has none).  Not part of the plugin: the demo and the gallery stand the
panorama's observer there.
"""
import sys

import numpy as np
from osgeo import gdal, osr


def main(argv):
    if len(argv) != 2:
        sys.exit(__doc__.split("\n\n")[1])
    ds = gdal.Open(argv[1])
    if ds is None:
        sys.exit(f"cannot open {argv[1]}")
    band = ds.GetRasterBand(1)
    z = band.ReadAsArray().astype(np.float64)
    nodata = band.GetNoDataValue()
    if nodata is not None:
        z[z == nodata] = np.nan
    row, col = np.unravel_index(int(np.nanargmax(z)), z.shape)
    g = ds.GetGeoTransform()
    x = g[0] + (col + 0.5) * g[1] + (row + 0.5) * g[2]
    y = g[3] + (col + 0.5) * g[4] + (row + 0.5) * g[5]
    srs = osr.SpatialReference(wkt=ds.GetProjection()) if ds.GetProjection() else None
    code = srs.GetAuthorityCode(None) if srs is not None else None
    name = srs.GetAuthorityName(None) if srs is not None else None
    print(f"{x!r},{y!r}" + (f" [{name}:{code}]" if code and name else ""))


if __name__ == "__main__":
    main(sys.argv)
