#!/usr/bin/python3
"""Write matplotlib's Jacksboro fault sample DEM as a georeferenced GeoTIFF (EPSG:4326).

Usage: /usr/bin/python3 scripts/make_sample_dem.py OUTPUT.tif

Provenance.  matplotlib ships ``jacksboro_fault_dem.npz`` among its sample data (Debian:
python3-matplotlib, /usr/share/matplotlib/mpl-data/sample_data/; PyPI matplotlib: the package's
mpl-data folder); it is found here through ``matplotlib.cbook.get_sample_data``.  It is a
3 arc-second (dx = dy = 1/1200 degree) elevation grid of 344 rows x 403 columns, int16 metres
(236-1076), around the Jacksboro fault in the Cumberland Mountains, Tennessee/Kentucky, USA; its
keys ``xmin``/``xmax`` are the western and eastern edges of the grid and ``ymin``/``ymax``, despite
their names, the NORTHERN (36.733) and southern (36.446) edges, in that order.  Row 0 is the
northern row: matplotlib's examples draw the array with imshow's default origin='upper' (row 0
at the top) and build latitudes as ``np.linspace(ymin, ymax, nrows)`` (row 0 at ymin = 36.733).
The script checks that the edges agree with the grid size and cell size before writing.

Not part of the plugin: it only makes sample data for ``make demo``.
"""
import sys

import numpy as np
from matplotlib import cbook
from osgeo import gdal, osr


def load_sample():
    path = cbook.get_sample_data("jacksboro_fault_dem.npz", asfileobj=False)
    with np.load(path) as data:
        return path, {key: data[key] for key in data.files}


def main(argv):
    if len(argv) != 2:
        sys.exit(__doc__.split("\n\n")[1])
    output = argv[1]
    source, dem = load_sample()
    z = dem["elevation"]
    rows, cols = z.shape
    dx, dy = float(dem["dx"]), float(dem["dy"])
    west, east = float(dem["xmin"]), float(dem["xmax"])
    north, south = float(dem["ymin"]), float(dem["ymax"])  # sic: ymin is the northern edge

    # The keys are edges of the grid (not cell centres), north before south.
    if not north > south:
        sys.exit(f"unexpected sample: ymin {north} is not north of ymax {south}")
    for name, extent, n, size in (("x", east - west, cols, dx), ("y", north - south, rows, dy)):
        if abs(extent - n * size) > 1e-6 * size:
            sys.exit(f"unexpected sample: {name} extent {extent} is not {n} cells of {size}")

    driver = gdal.GetDriverByName("GTiff")
    ds = driver.Create(output, cols, rows, 1, gdal.GDT_Int16, ["COMPRESS=DEFLATE"])
    ds.SetGeoTransform((west, dx, 0.0, north, 0.0, -dy))
    srs = osr.SpatialReference()
    srs.ImportFromEPSG(4326)
    ds.SetProjection(srs.ExportToWkt())
    ds.SetMetadata({
        "TIFFTAG_IMAGEDESCRIPTION": "Jacksboro fault DEM, matplotlib sample data",
        "SOURCE": f"{source} (matplotlib sample data); row 0 is the northern row",
    })
    band = ds.GetRasterBand(1)
    band.SetDescription("Elevation")
    band.SetUnitType("m")
    band.WriteArray(z)
    ds.FlushCache()
    ds = None
    print(f"wrote {output}: {cols} x {rows} cells, 3 arc-seconds, EPSG:4326, "
          f"lon {west:.5f} to {east:.5f}, lat {south:.5f} to {north:.5f}, "
          f"elevation {z.min()}-{z.max()} m (from {source})")


if __name__ == "__main__":
    main(sys.argv)
