"""The bad-input matrix (issue 7): every case through processing.run and through qgis_process,
for terrainsketch:ratecells and terrainsketch:sketch.

Each case ends in one of two ways:

* refused: a QgsProcessingException (processing.run) or a non-zero exit with the message on
  stderr (qgis_process) whose text names the parameter and matches the case's pattern, never a
  Python traceback, and no output file;
* accepted: valid outputs (the ratings checked against the core where the case says what they
  must be), with a warning matching the case's pattern when the input is suspicious.

Either way the input folder is byte-identical afterwards: same files (no NAME.aux.xml left by
QGIS's statistics), same contents.

What the plugin does with each case is documented in docs/bad-input.md.
"""
import hashlib
import math
import os
import re
import subprocess
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Optional

import numpy as np
import pytest
from osgeo import gdal, ogr, osr

import terrain_sketch.core.rating as rating

ALGORITHMS = {"ratecells": "terrainsketch:ratecells", "sketch": "terrainsketch:sketch"}
SHARES = (2.5, 0.9, 1.0, 1.3)
EXTEND_LEFT, EXTEND_RIGHT = (2, 0, 1, 2), (2, 1, 0, 2)
TYPE_KEYS = ("POS_PARALLEL", "POS_ORTHOGONAL", "NEG_ORTHOGONAL", "NEG_PARALLEL")

A_WGS84 = 6378137.0
E2_WGS84 = (1 / 298.257223563) * (2 - 1 / 298.257223563)


# ---------------------------------------------------------------------------------- parameters


def parameters(algorithm, dem, out_dir, **overrides):
    """Every parameter of the algorithm, explicitly (qgis_process 3.22 wants them all)."""
    common = {"INPUT": str(dem), "BAND": 1, "METRIC": 0, "Z_FACTOR": 1.0}
    if algorithm == "ratecells":
        params = dict(common, OUTPUT=str(out_dir / "ratings.tif"))
    else:
        params = dict(common, RATING=None, VIEW=0, TOLERANCE_MODE=0)
        for i, key in enumerate(TYPE_KEYS):
            params.update({"DRAW_" + key: True, "TOL_" + key: SHARES[i],
                           "EXTEND_LEFT_" + key: EXTEND_LEFT[i],
                           "EXTEND_RIGHT_" + key: EXTEND_RIGHT[i]})
        params.update(SIMPLIFY_METHOD=0, SIMPLIFY_TOLERANCE=0.0, VERTICAL_EXAGGERATION=3.0,
                      PROFILE_SEPARATION=0.0, HORIZON=True,
                      OUTPUT_STROKES=str(out_dir / "strokes.gpkg"),
                      OUTPUT_LAYOUT=str(out_dir / "layout.gpkg"))
    for name, value in overrides.items():
        if name == "OUTPUT" and algorithm == "sketch":
            name = "OUTPUT_STROKES"  # the case's "the output" is the first one, a GeoPackage
            if value.endswith(".tif") and not os.path.exists(value):
                value = value[:-4] + ".gpkg"
        params[name] = value
    return params


def output_paths(algorithm, params):
    names = ("OUTPUT",) if algorithm == "ratecells" else ("OUTPUT_STROKES", "OUTPUT_LAYOUT")
    return [params[name] for name in names]


# ---------------------------------------------------------------------------------- inputs


def terrain(rows, cols, seed=0):
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:rows, 0:cols]
    return np.round(200 + 40 * np.sin(x / 2.5) * np.cos(y / 3.0) + rng.normal(0, 4, (rows, cols)))


def write_raster(path, bands, geotransform=(500000, 30, 0, 4000000, 0, -30), epsg=32611,
                 nodata=None, gdal_type=gdal.GDT_Float32, unit=None, driver="GTiff",
                 colours=None):
    bands = [np.asarray(b) for b in (bands if isinstance(bands, list) else [bands])]
    rows, cols = bands[0].shape
    ds = gdal.GetDriverByName("MEM").Create("", cols, rows, len(bands), gdal_type)
    if geotransform is not None:
        ds.SetGeoTransform(tuple(float(v) for v in geotransform))
    if epsg is not None:
        srs = osr.SpatialReference()
        srs.ImportFromEPSG(epsg)
        ds.SetProjection(srs.ExportToWkt())
    for i, values in enumerate(bands, start=1):
        band = ds.GetRasterBand(i)
        if nodata is not None:
            band.SetNoDataValue(float(nodata))
        if unit:
            band.SetUnitType(unit)
        if colours:
            band.SetColorInterpretation(colours[i - 1])
        band.WriteArray(values)
    gdal.GetDriverByName(driver).CreateCopy(str(path), ds)
    ds = None
    return str(path)


def geographic_spacing(geotransform, height):
    x0, dx, _, y0, _, dy = geotransform
    rows = []
    for i in range(height):
        phi = math.radians(y0 + (i + 0.5) * dy)
        rows.append(A_WGS84 / math.sqrt(1 - E2_WGS84 * math.sin(phi) ** 2) * math.cos(phi)
                    * math.radians(dx))
    phi_c = math.radians(y0 + height / 2 * dy)
    m = A_WGS84 * (1 - E2_WGS84) / (1 - E2_WGS84 * math.sin(phi_c) ** 2) ** 1.5
    return np.array(rows), m * math.radians(-dy)


# ---------------------------------------------------------------------------------- checks


def read_ratings(path):
    ds = gdal.Open(str(path))
    assert ds is not None and ds.RasterCount == 2, path
    return ds.GetRasterBand(1).ReadAsArray(), ds.GetRasterBand(2).ReadAsArray(), ds


def ratings_equal(z, valid, row_spacing, col_spacing, z_factor=1.0, rtol=1e-12):
    """A check: the written ratings are the core's on ``z`` with this spacing (computed here
    independently; geographic spacings agree with the plugin's to about 1e-12)."""
    def check(algorithm, params, outcome):
        if algorithm != "ratecells":
            return
        row, col, _ = read_ratings(params["OUTPUT"])
        want_row, want_col = rating.rate_dem(np.asarray(z, float), valid, 0, row_spacing,
                                             col_spacing, z_factor)
        np.testing.assert_allclose(row, want_row, rtol=rtol, atol=0)
        np.testing.assert_allclose(col, want_col, rtol=rtol, atol=0)
    return check


def stroke_layers(params):
    """(strokes, layout) features of a sketch as lists of (stroke_type, z values)."""
    result = []
    for name in ("OUTPUT_STROKES", "OUTPUT_LAYOUT"):
        ds = ogr.Open(params[name])
        assert ds is not None, params[name]
        layer = ds.GetLayer(0)
        feats = []
        for f in layer:
            g = f.GetGeometryRef()
            zs = [g.GetZ(i) for i in range(g.GetPointCount())]
            feats.append((f.GetField("stroke_type"), zs))
        result.append(feats)
    return result


def only_horizon(algorithm, params, outcome):
    if algorithm == "sketch":
        strokes, layout = stroke_layers(params)
        assert strokes, "the horizon at least"
        assert {t for t, _ in strokes} == {"horizon"}
        assert {t for t, _ in layout} <= {"horizon"}


@dataclass
class Case:
    build: Callable  # (folder for inputs) -> parameter overrides
    error: Optional[str] = None  # refused: pattern of the message
    warning: Optional[str] = None  # accepted: pattern one warning must match
    no_warning: Optional[str] = None  # accepted: pattern no warning may match
    check: Optional[Callable] = None  # accepted: (algorithm, params, outcome) -> None
    algorithms: tuple = ("ratecells", "sketch")
    needs: tuple = ()  # fixtures: "read_only_folder"


CASES = {}
# Warnings about the input or its units, which a sound input must not draw.
QUIET = r"INPUT|Z_FACTOR|feet|relief"


def case(name, **kwargs):
    def register(build):
        CASES[name] = Case(build, **kwargs)
        return build
    return register


@case("missing path", error=r"INPUT: the file '.*nothing-here\.tif' does not exist\. Give")
def _(d):
    return {"INPUT": str(d / "nothing-here.tif")}


@case("INPUT empty", error=r"INPUT: no raster given\. Give the path of a DEM|mandatory "
      r"parameters were not specified\s+INPUT")
def _(d):
    return {"INPUT": ""}


@case("a truncated GeoTIFF", error=r"INPUT: could not read band 1 of the DEM '.*cut\.tif'.* "
      r"The file may be damaged or truncated")
def _(d):
    whole = write_raster(d / "whole.tif", np.random.default_rng(2).normal(0, 50, (300, 300)))
    data = Path(whole).read_bytes()
    os.remove(whole)
    (d / "cut.tif").write_bytes(data[:len(data) // 2])
    return {"INPUT": str(d / "cut.tif")}


def huge_vrt(d):
    ds = gdal.GetDriverByName("VRT").Create(str(d / "huge.vrt"), 300000, 300000, 1,
                                            gdal.GDT_Float32)
    ds.SetGeoTransform((0, 1, 0, 0, 0, -1))
    ds = None
    return {"INPUT": str(d / "huge.vrt")}


# ratecells reads and writes in strips (bounded memory, issue 5), so what stops it is the
# disk: 2,000,000 cells a side need at least 2 TB of ratings (half a byte a cell), more than
# any disk here has free; refused before anything is written.
@case("a DEM whose ratings cannot fit the disk", algorithms=("ratecells",),
      error=r"OUTPUT: cannot write '.*ratings\.tif': it needs at least 2\.0 TB and about "
      r"16\.0 TB as a rule, and '.*' has .* free\. Clip the DEM or write to a larger disk\.")
def _(d):
    ds = gdal.GetDriverByName("VRT").Create(str(d / "huge.vrt"), 2000000, 2000000, 1,
                                            gdal.GDT_Float32)
    ds.SetGeoTransform((0, 1, 0, 0, 0, -1))
    ds = None
    return {"INPUT": str(d / "huge.vrt")}


@case("a DEM too large for the memory", algorithms=("sketch",),
      error=r"INPUT has 300000 x 300000 cells, which need about \d+\.\d GB of memory; this "
      r"machine has .* Clip the DEM")
def _(d):
    return huge_vrt(d)


@case("vector layer", error=r"INPUT: '.*points\.gpkg' holds vector data .* not a raster")
def _(d):
    ds = ogr.GetDriverByName("GPKG").CreateDataSource(str(d / "points.gpkg"))
    layer = ds.CreateLayer("points", geom_type=ogr.wkbPoint)
    f = ogr.Feature(layer.GetLayerDefn())
    f.SetGeometry(ogr.CreateGeometryFromWkt("POINT (1 2)"))
    layer.CreateFeature(f)
    ds = None
    return {"INPUT": str(d / "points.gpkg")}


@case("RGB image, not a DEM", error=r"INPUT band 1 is the red channel of a colour image, not "
      r"elevations\. Give a DEM")
def _(d):
    rng = np.random.default_rng(1)
    bands = [rng.integers(0, 255, (12, 16)).astype(np.uint8) for _ in range(3)]
    return {"INPUT": write_raster(d / "photo.png", bands, geotransform=None, epsg=None,
                                  gdal_type=gdal.GDT_Byte, driver="PNG",
                                  colours=[gdal.GCI_RedBand, gdal.GCI_GreenBand,
                                           gdal.GCI_BlueBand])}


@case("BAND beyond the bands", error=r"BAND: band 2 does not exist; INPUT has 1 band\(s\)\. "
      r"Set BAND to a band from 1 to 1")
def _(d):
    return {"INPUT": write_raster(d / "dem.tif", terrain(8, 9)), "BAND": 2}


@case("BAND 0", error=r"BAND: band 0 does not exist")
def _(d):
    return {"INPUT": write_raster(d / "dem.tif", terrain(8, 9)), "BAND": 0}


@case("elevations beyond what can be rated (an undeclared nodata of 1e300)",
      error=r"INPUT holds elevations of 1e\+300 \(after Z_FACTOR\), beyond the 1e\+100 that "
      r"can be rated: is it an undeclared nodata value")
def _(d):
    z = terrain(8, 9)
    z[3, 4] = 1e300
    return {"INPUT": write_raster(d / "dem.tif", z, gdal_type=gdal.GDT_Float64)}


@case("cells wider than can be rated (a broken geotransform)",
      error=r"INPUT's cells are 1e\+120 m wide, beyond the 1e\+100 m that can be rated: its "
      r"georeferencing is wrong")
def _(d):
    return {"INPUT": write_raster(d / "dem.tif", terrain(8, 9),
                                  geotransform=(0, 1e120, 0, 0, 0, -1e120))}


MULTI = [terrain(9, 11, seed=s) + 1000 * s for s in range(3)]


def rated_or_sketched_band_2(algorithm, params, outcome):
    """Ratings of band 2; a sketch's stroke vertices all within band 2's elevations (bands 1
    and 3 lie 1000 m away)."""
    ratings_equal(MULTI[1], None, 30.0, 30.0)(algorithm, params, outcome)
    if algorithm == "sketch":
        strokes, _ = stroke_layers(params)
        zs = np.concatenate([z for _, z in strokes])
        assert zs.size and zs.min() >= MULTI[1].min() and zs.max() <= MULTI[1].max()


@case("multi-band raster: BAND chooses", no_warning=QUIET, check=rated_or_sketched_band_2)
def _(d):
    return {"INPUT": write_raster(d / "three.tif", MULTI), "BAND": 2}


@case("a VRT of two files (GDAL would write statistics into it)", no_warning=QUIET,
      check=rated_or_sketched_band_2)
def _(d):
    parts = [write_raster(d / f"part{i}.tif", MULTI[i]) for i in range(2)]
    gdal.BuildVRT(str(d / "stack.vrt"), parts, separate=True).FlushCache()
    return {"INPUT": str(d / "stack.vrt"), "BAND": 2}


@case("every cell nodata", error=r"INPUT band 1 holds no valid elevations: every cell is nodata "
      r"\(its nodata value is -9999\)\. Check .*nodata value.* or choose another BAND")
def _(d):
    return {"INPUT": write_raster(d / "void.tif", np.full((6, 7), -9999.0), nodata=-9999)}


@case("1 x 1 raster", error=r"INPUT has only 1 x 1 cells: rating needs a row or a column of at "
      r"least 3 cells\. Give a larger DEM")
def _(d):
    return {"INPUT": write_raster(d / "one.tif", np.array([[5.0]]))}


@case("2 x 2 raster", error=r"INPUT has only 2 x 2 cells")
def _(d):
    return {"INPUT": write_raster(d / "four.tif", np.array([[5.0, 6.0], [7.0, 9.0]]))}


ROW = np.array([[10.0, 14.0, 11.0, 19.0, 12.0, 13.0, 20.0]])


@case("1 x N raster (one row)", warning=r"1 cells: profiles of fewer than 3 cells",
      check=ratings_equal(ROW, None, 30.0, 30.0))
def _(d):
    return {"INPUT": write_raster(d / "row.tif", ROW)}


@case("N x 1 raster (one column)", warning=r"INPUT has 1 x 7 cells: profiles of fewer than 3",
      check=ratings_equal(ROW.T, None, 30.0, 30.0))
def _(d):
    return {"INPUT": write_raster(d / "column.tif", ROW.T)}


def all_zero(algorithm, params, outcome):
    if algorithm == "ratecells":
        row, col, _ = read_ratings(params["OUTPUT"])
        assert np.all(row == 0) and np.all(col == 0)
    else:
        only_horizon(algorithm, params, outcome)


@case("constant DEM", warning=r"INPUT is flat \(every elevation is 250\): every rating is 0",
      check=all_zero)
def _(d):
    return {"INPUT": write_raster(d / "flat.tif", np.full((8, 9), 250.0))}


NAN_INF = terrain(10, 12, seed=3)
NAN_INF[2, 3], NAN_INF[5, 7], NAN_INF[7, 1] = np.nan, np.inf, -np.inf


@case("NaN and +/-inf values", warning=r"INPUT holds 1 NaN and 2 infinite values: they are "
      r"treated as nodata", check=ratings_equal(NAN_INF, np.isfinite(NAN_INF), 30.0, 30.0))
def _(d):
    return {"INPUT": write_raster(d / "naninf.tif", NAN_INF)}


# Elevations around 0 m (a coast) with nodata 0: the real 0 m cells become nodata too.
COAST = (terrain(10, 12, seed=4) - 200).astype(np.int16)
COAST[3, 4] = COAST[6, 6] = COAST[6, 7] = 0
N_COAST_ZEROS = int(np.count_nonzero(COAST == 0))
assert N_COAST_ZEROS > 0 and COAST.min() < 0 < COAST.max()


@case("nodata value that is also a real elevation",
      warning=r"INPUT's nodata value 0 lies within its elevations .* every cell equal to 0 "
      r"\(%d cells\) is treated as nodata, also where it is a real elevation" % N_COAST_ZEROS,
      check=ratings_equal(COAST, COAST != 0, 30.0, 30.0))
def _(d):
    return {"INPUT": write_raster(d / "coast.tif", COAST, nodata=0, gdal_type=gdal.GDT_Int16)}


NON_SQUARE = terrain(9, 13, seed=5)


@case("non-square cells", no_warning=QUIET,
      check=ratings_equal(NON_SQUARE, None, 30.0, 20.0))
def _(d):
    return {"INPUT": write_raster(d / "oblong.tif", NON_SQUARE,
                                  geotransform=(400000, 30, 0, 3800000, 0, -20))}


@case("rotated geotransform", error=r"INPUT has a rotated or sheared grid .* Warp the DEM to a "
      r"north-up grid first")
def _(d):
    return {"INPUT": write_raster(d / "rotated.tif", terrain(9, 10),
                                  geotransform=(400000, 25, 5, 3800000, 5, -25))}


SOUTH_UP = terrain(8, 10, seed=6)


@case("south-up geotransform (read flipped, as QGIS does)", no_warning=QUIET,
      check=ratings_equal(SOUTH_UP[::-1], None, 30.0, 30.0))
def _(d):
    return {"INPUT": write_raster(d / "southup.tif", SOUTH_UP,
                                  geotransform=(400000, 30, 0, 3800000, 0, 30))}


POLE = terrain(12, 10, seed=7)
POLE_GT = (10.0, 3 / 3600, 0, 90.0, 0, -3 / 3600)


@case("geographic, at the north pole", warning=r"reproject the DEM to a polar CRS",
      check=ratings_equal(POLE, None, *geographic_spacing(POLE_GT, 12), rtol=1e-9))
def _(d):
    return {"INPUT": write_raster(d / "pole.tif", POLE, geotransform=POLE_GT, epsg=4326)}


@case("geographic, beyond the pole", error=r"INPUT is in geographic coordinates but reaches "
      r"latitude 91, beyond the poles")
def _(d):
    return {"INPUT": write_raster(d / "beyond.tif", terrain(10, 10),
                                  geotransform=(10.0, 0.1, 0, 91.0, 0, -0.1), epsg=4326)}


DATELINE = terrain(10, 14, seed=8)
DATELINE_GT = (179.99, 1 / 1200, 0, -16.0, 0, -1 / 1200)  # 179.99 E to 180.0017 E


@case("geographic, across the antimeridian", no_warning=QUIET,
      check=ratings_equal(DATELINE, None, *geographic_spacing(DATELINE_GT, 10),
                                 rtol=1e-9))
def _(d):
    return {"INPUT": write_raster(d / "dateline.tif", DATELINE, geotransform=DATELINE_GT,
                                  epsg=4326)}


FEET = terrain(9, 9, seed=9) * 3


@case("DEM in feet without Z_FACTOR", warning=r"INPUT's elevations are in feet \(GDAL reports "
      r"the unit 'ft'\) but Z_FACTOR is 1: .* Set Z_FACTOR to 0\.3048",
      check=ratings_equal(FEET, None, 30.0, 30.0, 1.0))
def _(d):
    return {"INPUT": write_raster(d / "feet.tif", FEET, unit="ft")}


@case("DEM in feet with Z_FACTOR 0.3048", no_warning=QUIET,
      check=ratings_equal(FEET, None, 30.0, 30.0, 0.3048))
def _(d):
    return {"INPUT": write_raster(d / "feet.tif", FEET, unit="ft"), "Z_FACTOR": 0.3048}


@case("implausible relief (centimetres?)", warning=r"INPUT's relief is \d+ m after Z_FACTOR 1, "
      r"more than any relief on Earth")
def _(d):
    return {"INPUT": write_raster(d / "cm.tif", terrain(9, 9) * 1000)}


@case("relief beyond the extent (degrees as metres?)", warning=r"exceeds its horizontal extent")
def _(d):
    return {"INPUT": write_raster(d / "nocrs.tif", terrain(9, 9),
                                  geotransform=(-72.0, 1 / 1200, 0, 45.0, 0, -1 / 1200),
                                  epsg=None)}


@case("Z_FACTOR negative", error=r"Z_FACTOR \(.*\) must be 0 or more, not -1")
def _(d):
    return {"INPUT": write_raster(d / "dem.tif", terrain(8, 9)), "Z_FACTOR": -1}


@case("Z_FACTOR 0", error=r"Z_FACTOR must be a number greater than 0, not 0")
def _(d):
    return {"INPUT": write_raster(d / "dem.tif", terrain(8, 9)), "Z_FACTOR": 0}


@case("Z_FACTOR not a number", error=r"Z_FACTOR \(.*\) must be a number, not 'abc'")
def _(d):
    return {"INPUT": write_raster(d / "dem.tif", terrain(8, 9)), "Z_FACTOR": "abc"}


VOIDS = terrain(10, 12, seed=10).astype(np.int16)
VOIDS[3:5, 4:6] = -32768


@case("voids without a nodata value", warning=r"INPUT has no nodata value, but 4 cells hold "
      r"-32768, a usual nodata value: they are taken as elevations",
      check=ratings_equal(VOIDS, None, 30.0, 30.0))
def _(d):
    return {"INPUT": write_raster(d / "voids.tif", VOIDS, gdal_type=gdal.GDT_Int16)}


@case("METRIC out of range", error=r"METRIC \(Rating metric\) must be one of 0 \(Effective area")
def _(d):
    return {"INPUT": write_raster(d / "dem.tif", terrain(8, 9)), "METRIC": 5}


@case("RATING from another grid", algorithms=("sketch",),
      error=r"RATING has 10 x 9 cells but the DEM 9 x 8: rate this DEM with 'Rate cells' or "
      r"leave RATING empty")
def _(d):
    other = write_raster(d / "other_ratings.tif", [np.zeros((9, 10)), np.zeros((9, 10))],
                         gdal_type=gdal.GDT_Float64)
    return {"INPUT": write_raster(d / "dem.tif", terrain(8, 9)), "RATING": other}


@case("RATING with the wrong band count", algorithms=("sketch",),
      error=r"RATING must be the two-band output of 'Rate cells' .* this raster has 1 band\(s\)")
def _(d):
    return {"INPUT": write_raster(d / "dem.tif", terrain(8, 9)),
            "RATING": write_raster(d / "one_band.tif", terrain(8, 9))}


@case("RATING missing", algorithms=("sketch",),
      error=r"RATING: the file '.*gone\.tif' does not exist\. Give the path of an existing "
      r"rating raster")
def _(d):
    return {"INPUT": write_raster(d / "dem.tif", terrain(8, 9)), "RATING": str(d / "gone.tif")}


@case("tolerance negative", algorithms=("sketch",),
      error=r"TOL_NEG_PARALLEL \(Tolerance of -parallel.*\) must be 0 or more, not -2")
def _(d):
    return {"INPUT": write_raster(d / "dem.tif", terrain(8, 9)), "TOL_NEG_PARALLEL": -2}


@case("tolerance above 100 % (share mode)", algorithms=("sketch",),
      error=r"TOL_POS_ORTHOGONAL is a share of the cells in per cent and must be at most 100, "
      r"not 150.*set TOLERANCE_MODE to 1")
def _(d):
    return {"INPUT": write_raster(d / "dem.tif", terrain(8, 9)), "TOL_POS_ORTHOGONAL": 150}


@case("tolerances beyond every rating", algorithms=("sketch",),
      warning=r"\+parallel: no core cells, so no strokes of this type: no rating is beyond the "
      r"tolerance 1e\+12\. Lower TOL_POS_PARALLEL", check=only_horizon)
def _(d):
    overrides = {"INPUT": write_raster(d / "dem.tif", terrain(8, 9)), "TOLERANCE_MODE": 1}
    overrides.update({"TOL_" + key: 1e12 for key in TYPE_KEYS})
    return overrides


@case("VIEW out of range", algorithms=("sketch",), error=r"VIEW \(View from\) must be one of "
      r"0 \(South\), 1 \(West\), 2 \(North\), 3 \(East\), 4 \(.*\); not 9")
def _(d):
    return {"INPUT": write_raster(d / "dem.tif", terrain(8, 9)), "VIEW": 9}


@case("two outputs on one file", algorithms=("sketch",),
      error=r"OUTPUT_STROKES and OUTPUT_LAYOUT are the same file")
def _(d):
    same = str(d.parent / "out" / "both.gpkg")
    return {"INPUT": write_raster(d / "dem.tif", terrain(8, 9)), "OUTPUT_STROKES": same,
            "OUTPUT_LAYOUT": same}


@case("output onto the input", error=r"(OUTPUT|OUTPUT_STROKES) is the same file as INPUT "
      r"\('.*dem\.tif'\): the input would be overwritten")
def _(d):
    dem = write_raster(d / "dem.tif", terrain(8, 9))
    return {"INPUT": dem, "OUTPUT": dem}


@case("output in a format GDAL cannot create", algorithms=("ratecells",),
      error=r"OUTPUT: cannot write ratings in the format of '.*ratings\.xyz'; use a GeoTIFF")
def _(d):
    return {"INPUT": write_raster(d / "dem.tif", terrain(8, 9)),
            "OUTPUT": str(d.parent / "out" / "ratings.xyz")}


@case("output in a folder that does not exist (created)", no_warning=QUIET)
def _(d):
    return {"INPUT": write_raster(d / "dem.tif", terrain(8, 9)),
            "OUTPUT": str(d.parent / "out" / "new" / "deeper" / "result.tif")}


def _new_folder_output(algorithm, params, outcome):
    path = output_paths(algorithm, params)[0]
    assert os.path.isfile(path), "the folder is created and the output written"


CASES["output in a folder that does not exist (created)"].check = _new_folder_output


@case("output path is a folder", error=r"(OUTPUT|OUTPUT_STROKES): '.*' is a folder; give a "
      r"file name")
def _(d):
    (d.parent / "out" / "a_folder.tif").mkdir(parents=True)
    return {"INPUT": write_raster(d / "dem.tif", terrain(8, 9)),
            "OUTPUT": str(d.parent / "out" / "a_folder.tif")}


@case("output under a file, not a folder", error=r"(OUTPUT|OUTPUT_STROKES): cannot create the "
      r"folder '.*': '.*plain_file' is a file, not a folder")
def _(d):
    (d.parent / "out").mkdir(exist_ok=True)
    (d.parent / "out" / "plain_file").write_text("x")
    return {"INPUT": write_raster(d / "dem.tif", terrain(8, 9)),
            "OUTPUT": str(d.parent / "out" / "plain_file" / "result.tif")}


@case("output in a read-only folder", needs=("read_only_folder",),
      error=r"(OUTPUT|OUTPUT_STROKES): cannot write '.*': the folder '.*' is not writable "
      r"\((Read-only file system|Permission denied)\)\. Choose a folder you can write to")
def _(d, read_only_folder):
    return {"INPUT": write_raster(d / "dem.tif", terrain(8, 9)),
            "OUTPUT": str(read_only_folder / "result.tif")}


# ---------------------------------------------------------------------------------- runners


@dataclass
class Outcome:
    ok: bool
    message: str = ""
    warnings: list = field(default_factory=list)
    results: dict = field(default_factory=dict)


@pytest.fixture()
def via_processing_run(terrain_sketch_provider):
    import processing
    from qgis.core import QgsProcessingException, QgsProcessingFeedback

    class Feedback(QgsProcessingFeedback):
        def __init__(self):
            super().__init__()
            self.warnings = []

        def pushWarning(self, text):  # noqa: N802 (QGIS's name)
            self.warnings.append(text)
            super().pushWarning(text)

    def run(algorithm, params):
        feedback = Feedback()
        try:
            results = processing.run(ALGORITHMS[algorithm], params, feedback=feedback)
        except QgsProcessingException as error:
            message = str(error)
            # processing.run prefixes the check's message with this line
            message = re.sub(r"^Unable to execute algorithm\n", "", message)
            return Outcome(False, message, feedback.warnings)
        return Outcome(True, "", feedback.warnings, results)

    return run


@pytest.fixture()
def via_qgis_process(qgis_process):
    def run(algorithm, params):
        args = {k: ("" if v is None else int(v) if isinstance(v, bool) else v)
                for k, v in params.items()}
        done, answer = qgis_process.run_json(ALGORITHMS[algorithm], **args)
        assert "Traceback" not in done.stderr + done.stdout, done.stderr
        if done.returncode != 0:
            assert answer is None or not answer.get("results")
            return Outcome(False, done.stderr, [])
        assert answer is not None, done.stdout
        return Outcome(True, "", answer.get("log", {}).get("warning", []), answer["results"])

    return run


@pytest.fixture()
def read_only_folder(tmp_path):
    """A folder nobody can write into, root included: a read-only tmpfs where mounting is
    possible, else a folder without write permission (enough when not root)."""
    folder = tmp_path / "read_only"
    folder.mkdir()
    if os.geteuid() != 0:
        folder.chmod(0o555)
        yield folder
        folder.chmod(0o755)
        return
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", "ro,size=64k", "tmpfs", str(folder)],
                          capture_output=True, text=True)
    if done.returncode != 0:
        pytest.skip("running as root and cannot mount a read-only tmpfs: " + done.stderr.strip())
    try:
        yield folder
    finally:
        subprocess.run(["umount", str(folder)], check=True)


def snapshot(folder):
    """{relative path: sha256} of every file under ``folder``."""
    found = {}
    for root, _, files in os.walk(folder):
        for name in files:
            path = Path(root) / name
            found[str(path.relative_to(folder))] = hashlib.sha256(path.read_bytes()).hexdigest()
    return found


def output_files(out_dir):
    if not out_dir.exists():
        return []
    return sorted(str(p.relative_to(out_dir)) for p in out_dir.rglob("*") if p.is_file())


MATRIX = [(name, algorithm, runner) for name, c in CASES.items() for algorithm in c.algorithms
          for runner in ("processing.run", "qgis_process")]


@pytest.mark.parametrize("name, algorithm, runner", MATRIX,
                         ids=[f"{a}-{r}-{n}" for n, a, r in MATRIX])
def test_bad_input(name, algorithm, runner, request, tmp_path):
    spec = CASES[name]
    run = request.getfixturevalue("via_processing_run" if runner == "processing.run"
                                  else "via_qgis_process")
    inputs, out_dir = tmp_path / "in", tmp_path / "out"
    inputs.mkdir()
    extra = [request.getfixturevalue(need) for need in spec.needs]
    overrides = spec.build(inputs, *extra)
    params = parameters(algorithm, overrides.pop("INPUT"), out_dir, **overrides)
    before = snapshot(inputs)
    outputs_before = snapshot(out_dir) if out_dir.is_dir() else {}
    outcome = run(algorithm, params)
    assert snapshot(inputs) == before, "the input folder changed (files or contents)"
    assert "Traceback" not in outcome.message
    if spec.error:
        assert not outcome.ok, f"accepted, expected a refusal matching {spec.error!r}"
        assert re.search(spec.error, outcome.message), outcome.message
        after = snapshot(out_dir) if out_dir.is_dir() else {}
        assert after == outputs_before, "a refused run wrote something"
        return
    assert outcome.ok, outcome.message
    for path in output_paths(algorithm, params):
        assert os.path.isfile(path), path
    if spec.warning:
        assert any(re.search(spec.warning, w) for w in outcome.warnings), outcome.warnings
    if spec.no_warning:
        assert not [w for w in outcome.warnings if re.search(spec.no_warning, w)], \
            outcome.warnings
    if spec.check:
        spec.check(algorithm, params, outcome)
    leftovers = [f for f in output_files(out_dir) if "~" in f]
    assert not leftovers, f"temporary files left: {leftovers}"


def test_the_matrix_covers_issue_7():
    """Every case issue 7 lists is in the matrix, for both algorithms where it applies."""
    assert len(CASES) >= 48
    by_algorithm = {a: [n for n, c in CASES.items() if a in c.algorithms] for a in ALGORITHMS}
    assert len(by_algorithm["ratecells"]) >= 35 and len(by_algorithm["sketch"]) >= 42


def test_every_algorithm_gets_the_checks(terrain_sketch_provider):
    """Algorithms added to the provider must derive from TerrainSketchAlgorithm, where the
    parameter checks live."""
    from terrain_sketch.algorithms.base import TerrainSketchAlgorithm

    algorithms = terrain_sketch_provider.algorithms()
    assert len(algorithms) >= 2
    for alg in algorithms:
        assert isinstance(alg, TerrainSketchAlgorithm), alg.id()


def test_real_dem_in_feet_warns(shared_data, via_processing_run, tmp_path):
    """sanfranciscos.dem: USGS ASCII DEM whose header says feet (GDAL: unit 'ft')."""
    dem = shared_data / "real" / "sanfranciscos.dem"
    listing = sorted(os.listdir(dem.parent))
    params = parameters("ratecells", dem, tmp_path)
    outcome = via_processing_run("ratecells", params)
    assert outcome.ok
    assert any("in feet" in w and "Z_FACTOR" in w for w in outcome.warnings), outcome.warnings
    params["Z_FACTOR"] = 0.3048
    outcome = via_processing_run("ratecells", params)
    assert outcome.ok and not [w for w in outcome.warnings if "feet" in w]
    assert sorted(os.listdir(dem.parent)) == listing


def test_every_algorithm_names_a_missing_dem(terrain_sketch_provider, tmp_path):
    """The checks live in the base class, so every algorithm with a DEM gets them: a missing
    file is named before anything else is looked at."""
    import processing
    from qgis.core import QgsProcessingException, QgsProcessingParameterRasterLayer

    checked = []
    for alg in terrain_sketch_provider.algorithms():
        definition = alg.parameterDefinition("INPUT")
        if not isinstance(definition, QgsProcessingParameterRasterLayer):
            continue
        with pytest.raises(QgsProcessingException, match=r"INPUT: the file '.*gone\.tif' does "
                           r"not exist\. Give the path of an existing DEM"):
            processing.run(alg.id(), {"INPUT": str(tmp_path / "gone.tif")})
        checked.append(alg.name())
    assert {"ratecells", "sketch"} <= set(checked) and len(checked) >= 4, checked
