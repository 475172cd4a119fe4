"""Speed of placing a real contour layer into sketches, side by side with sketching them.

A 1000 x 1000 crop of the SRTM3 tile ../shared/data/real/N44W072.hgt (White Mountains,
geographic), its 20 m contours from gdal_contour (about 6,000 lines, 830,000 vertices), placed
with hidden parts kept, from the south and from azimuth 225:

  1. core.placement alone: building the frame, draping, and draping plus the hidden parts;
  2. end to end through processing.run: terrainsketch:sketch (both outputs written) and
     terrainsketch:placelayer (GeoPackage written), and terrainsketch:summits.

Absolute times depend on the machine and its load; compare the columns of one run.
Usage: /usr/bin/python3 bench/bench_placement.py   (needs ../shared/data, gdal_translate and
gdal_contour)
"""
import importlib.util
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
SHARED = REPO.parent / "shared" / "data" / "real"


def _import_checkout():
    """The checkout as the package terrain_sketch (as bench_rating.py does)."""
    if "terrain_sketch" not in sys.modules:
        spec = importlib.util.spec_from_file_location(
            "terrain_sketch", REPO / "__init__.py", submodule_search_locations=[str(REPO)])
        package = importlib.util.module_from_spec(spec)
        sys.modules["terrain_sketch"] = package
        spec.loader.exec_module(package)


def main():
    if not (SHARED / "N44W072.hgt").is_file():
        print(f"bench_placement: skipped, it needs {SHARED / 'N44W072.hgt'}")
        return
    os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
    sys.path.insert(0, str(REPO / "test"))
    _import_checkout()
    from osgeo import gdal, ogr
    from qgis.core import QgsApplication

    import toolkit_helpers as th
    from terrain_sketch.core import azimuth, placement, spacing

    work = Path(tempfile.mkdtemp(prefix="bench-placement-"))
    dem = work / "nh1000.tif"
    subprocess.run(["gdal_translate", "-q", "-srcwin", "100", "100", "1000", "1000",
                    str(SHARED / "N44W072.hgt"), str(dem)], check=True)
    contours = work / "contours.gpkg"
    subprocess.run(["gdal_contour", "-q", "-i", "20", "-a", "elev", str(dem), str(contours)],
                   check=True)
    ds = gdal.Open(str(dem))
    z = ds.ReadAsArray().astype(float)
    gt = ds.GetGeoTransform()
    ds = None
    source = ogr.Open(str(contours))
    xs, ys, offsets = [], [], [0]
    for feature in source.GetLayer(0):
        points = np.array(feature.GetGeometryRef().GetPoints())
        xs.append(points[:, 0])
        ys.append(points[:, 1])
        offsets.append(offsets[-1] + len(points))
    source = None
    x, y, offsets = np.concatenate(xs), np.concatenate(ys), np.array(offsets)
    print(f"{len(offsets) - 1} contours, {x.size} vertices, on {z.shape[1]} x {z.shape[0]} "
          "cells")
    rows, col_spacing = spacing.geographic_spacing(gt[3], gt[1], -gt[5], z.shape[0])
    cw, ch = float(rows[z.shape[0] // 2]), col_spacing
    views = (("south", 0, None), ("azimuth 225", 4, 225.0))
    print("\ncore.placement           frame    drape    drape + hidden   draped vertices")
    for name, view, az in views:
        along = azimuth.frame(z.shape, gt, cw, ch, az)[2] if az else cw
        t0 = time.perf_counter()
        frame = placement.ObliqueFrame(
            z, np.ones(z.shape, bool), z_factor=1.0, geotransform=gt, view=view,
            azimuth_deg=az or 180.0, cell_width=cw, cell_height=ch, origin=(0.0, 0.0),
            separation=ch / 5, cell_along=along, vertical_exaggeration=3.0, height_scale=1.0,
            z_min=float(z.min()))
        t1 = time.perf_counter()
        draped = placement.drape(frame, x, y, offsets)
        t2 = time.perf_counter()
        placement.place_lines(frame, x, y, offsets, keep_hidden=True)
        t3 = time.perf_counter()
        print(f"{name:<22} {t1 - t0:6.2f} s {t2 - t1:6.2f} s {t3 - t2:9.2f} s "
              f"{draped.u.size:14d}")

    app = QgsApplication([], False)
    app.initQgis()
    sys.path.append("/usr/share/qgis/python/plugins")
    from processing.core.Processing import Processing

    Processing.initialize()
    import processing

    from terrain_sketch.provider import TerrainSketchProvider

    provider = TerrainSketchProvider()
    QgsApplication.processingRegistry().addProvider(provider)
    print("\nprocessing.run          sketch   placelayer   summits")
    for name, view, az in views:
        layout = work / f"layout_{view}.gpkg"
        params = th.sketch_params(dem, work / f"strokes_{view}.gpkg", layout, VIEW=view)
        if az is not None:
            params["AZIMUTH"] = az
        t0 = time.perf_counter()
        processing.run("terrainsketch:sketch", params)
        t1 = time.perf_counter()
        processing.run("terrainsketch:placelayer", {
            "SKETCH": str(layout), "INPUT": str(contours), "DEM": None, "ELEVATION": 0,
            "HEIGHT_OFFSET": 0.0, "HIDDEN": 1, "LABEL_FIELD": None,
            "OUTPUT": str(work / f"placed_{view}.gpkg")})
        t2 = time.perf_counter()
        processing.run("terrainsketch:summits", {
            "INPUT": str(dem), "BAND": 1, "Z_FACTOR": 1.0, "MIN_PROMINENCE": 50.0,
            "OUTPUT": str(work / f"summits_{view}.gpkg")})
        t3 = time.perf_counter()
        print(f"{name:<22} {t1 - t0:6.2f} s {t2 - t1:9.2f} s {t3 - t2:7.2f} s")
    QgsApplication.processingRegistry().removeProvider(provider)


if __name__ == "__main__":
    main()
