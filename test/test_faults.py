"""Faults (issue 7): cancelling at any stage, failed writes, and runs over existing outputs.

* A cancel while rating, sketching or writing leaves no output and no temporary file, and an
  output that existed before is left byte-identical.
* A write that fails (a full disk) says which parameter, which path and why, and leaves
  nothing behind.
* A second run over existing outputs replaces each in one step: the new file is renamed over
  the old one (a new inode; a hard link to the old file still holds the old bytes, so the old
  file was never rewritten in place).  For a GeoPackage given as a plain path QGIS replaces the
  whole file (other tables in it go, as with QGIS's own algorithms); the ``ogr:dbname=...
  table=...`` form adds or replaces one table in an existing file instead (written in place,
  as QGIS does, so not atomic).
"""
import hashlib
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest
from osgeo import gdal, ogr

from test_bad_input import parameters, terrain, write_raster

RATECELLS, SKETCH = "terrainsketch:ratecells", "terrainsketch:sketch"


def sha(path):
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def folder_state(folder):
    return {p.name: sha(p) for p in Path(folder).iterdir() if p.is_file()}


def layer_names(path):
    dataset = ogr.Open(str(path))  # kept alive while its layers are used
    return [dataset.GetLayer(i).GetName() for i in range(dataset.GetLayerCount())]


def feature_count(path, name=None):
    dataset = ogr.Open(str(path))
    layer = dataset.GetLayerByName(name) if name else dataset.GetLayer(0)
    return layer.GetFeatureCount()


def run(algorithm, params, feedback=None):
    import processing

    return processing.run(algorithm, params, feedback=feedback)


def cancelling_feedback(threshold):
    """A feedback that cancels itself once progress passes ``threshold`` per cent."""
    from qgis.core import QgsProcessingFeedback

    feedback = QgsProcessingFeedback()
    feedback.progressChanged.connect(
        lambda progress: feedback.cancel() if progress > threshold else None)
    return feedback


@pytest.fixture()
def dem(tmp_path):
    folder = tmp_path / "in"
    folder.mkdir()
    return write_raster(folder / "dem.tif", terrain(60, 70))


@pytest.fixture()
def old_outputs(tmp_path, dem, terrain_sketch_provider):
    """Outputs of an earlier run on another DEM, in tmp_path/out: {path: sha256}."""
    other = write_raster(tmp_path / "in" / "other.tif", terrain(20, 25, seed=9))
    out = tmp_path / "out"
    run(RATECELLS, parameters("ratecells", other, out))
    run(SKETCH, parameters("sketch", other, out))
    return {str(p): sha(p) for p in out.iterdir() if p.is_file()}


# ---------------------------------------------------------------------------------- cancel

# Progress when each stage is under way: ratecells rates from 5 % to 95 % and writes after;
# sketch runs three equal steps (rating, sketching, writing).
STAGES = [("ratecells", "rating", 6), ("ratecells", "writing", 96),
          ("sketch", "rating", 1), ("sketch", "sketching", 34), ("sketch", "writing", 66.5)]


@pytest.mark.parametrize("algorithm, stage, threshold", STAGES,
                         ids=[f"{a}-{s}" for a, s, _ in STAGES])
def test_cancel_leaves_the_old_outputs_and_nothing_else(algorithm, stage, threshold, tmp_path,
                                                        dem, old_outputs):
    from qgis.core import QgsProcessingException

    out = tmp_path / "out"
    before = folder_state(out)
    feedback = cancelling_feedback(threshold)
    with pytest.raises(QgsProcessingException, match="Cancelled"):
        run(f"terrainsketch:{algorithm}", parameters(algorithm, dem, out), feedback)
    assert feedback.isCanceled()
    assert folder_state(out) == before, "a cancelled run changed the outputs folder"


def test_cancel_while_writing_a_new_output_leaves_no_file(tmp_path, dem,
                                                          terrain_sketch_provider):
    from qgis.core import QgsProcessingException

    out = tmp_path / "fresh"
    for algorithm in ("ratecells", "sketch"):
        threshold = 96 if algorithm == "ratecells" else 66.5
        with pytest.raises(QgsProcessingException, match="Cancelled"):
            run(f"terrainsketch:{algorithm}", parameters(algorithm, dem, out),
                cancelling_feedback(threshold))
    assert not out.exists() or list(out.iterdir()) == []


# ---------------------------------------------------------------------------------- failed writes


def open_files_under(folder):
    """Files this process holds open under ``folder`` (from /proc)."""
    fds, held = "/proc/%d/fd" % os.getpid(), []
    for fd in os.listdir(fds):
        try:
            target = os.readlink(os.path.join(fds, fd))
        except OSError:
            continue
        if target.startswith(str(folder)):
            held.append(target)
    return held


@pytest.fixture()
def tiny_disk(tmp_path):
    """A 64 KiB tmpfs: writes fail with 'No space left on device' (needs root and mount)."""
    folder = tmp_path / "tiny"
    folder.mkdir()
    if os.geteuid() != 0:
        pytest.skip("a full disk is simulated with a tmpfs mount, which needs root")
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(folder)],
                          capture_output=True, text=True)
    if done.returncode != 0:
        pytest.skip("cannot mount a tmpfs: " + done.stderr.strip())
    try:
        yield folder
    finally:
        done = subprocess.run(["umount", str(folder)], capture_output=True, text=True)
        if done.returncode != 0:
            held = open_files_under(folder)
            pytest.fail("umount: {0}; files still open there: {1}".format(done.stderr, held))


@pytest.fixture()
def noisy_dem(tmp_path):
    """Ratings of random noise do not compress: 2 x 8 bytes x 200 x 200 cells = 640 KB."""
    folder = tmp_path / "noise"
    folder.mkdir()
    z = np.random.default_rng(5).normal(0, 100, (200, 200))
    return write_raster(folder / "noise.tif", z, gdal_type=gdal.GDT_Float64)


@pytest.mark.parametrize("algorithm, name", [("ratecells", "OUTPUT"),
                                             ("sketch", "OUTPUT_STROKES")])
def test_a_full_disk_is_reported_with_path_and_reason(algorithm, name, tiny_disk, noisy_dem,
                                                      terrain_sketch_provider):
    from qgis.core import QgsProcessingException

    params = parameters(algorithm, noisy_dem, tiny_disk)
    if algorithm == "sketch":  # everything drawn, so the strokes do not fit in 64 KiB
        params.update({f"TOL_{k}": 100.0 for k in ("POS_PARALLEL", "POS_ORTHOGONAL",
                                                   "NEG_ORTHOGONAL", "NEG_PARALLEL")})
        params["OUTPUT_LAYOUT"] = str(Path(noisy_dem).parent / "layout.gpkg")
    with pytest.raises(QgsProcessingException) as raised:
        run(f"terrainsketch:{algorithm}", params)
    message = str(raised.value)
    assert "Traceback" not in message
    assert message.startswith(f"{name}: could not write '{params[name]}': "), message
    assert params[name] in message, "the message names the user's path"
    assert "~" not in message.split(params[name])[0], "not the temporary file's name"
    assert "no space left on device" in message.lower(), message
    assert os.listdir(tiny_disk) == [], "nothing is left on the full disk"


def test_a_full_disk_keeps_the_old_output(tiny_disk, tmp_path, terrain_sketch_provider):
    """The old ratings fit; the new ones do not: the old file survives untouched."""
    from qgis.core import QgsProcessingException

    small = write_raster(tmp_path / "small.tif", terrain(10, 10))
    target = tiny_disk / "ratings.tif"
    run(RATECELLS, parameters("ratecells", small, tiny_disk, OUTPUT=str(target)))
    old = sha(target)
    big = write_raster(tmp_path / "big.tif",
                       np.random.default_rng(1).normal(0, 100, (150, 150)),
                       gdal_type=gdal.GDT_Float64)
    with pytest.raises(QgsProcessingException, match="OUTPUT: could not write"):
        run(RATECELLS, parameters("ratecells", big, tiny_disk, OUTPUT=str(target)))
    assert os.listdir(tiny_disk) == ["ratings.tif"] and sha(target) == old


# ---------------------------------------------------------------------------------- replacing


@pytest.mark.parametrize("algorithm", ["ratecells", "sketch"])
def test_a_second_run_replaces_each_output_in_one_step(algorithm, tmp_path, dem, old_outputs):
    out = tmp_path / "out"
    params = parameters(algorithm, dem, out)
    targets = [params[k] for k in ("OUTPUT", "OUTPUT_STROKES", "OUTPUT_LAYOUT") if k in params]
    witnesses = {}
    for target in targets:
        link = str(target) + ".old"
        os.link(target, link)  # a second name for the old file's inode
        witnesses[target] = (os.stat(target).st_ino, link, sha(target))
    run(f"terrainsketch:{algorithm}", params)
    for target, (inode, link, old_sha) in witnesses.items():
        assert os.stat(target).st_ino != inode, "replaced by a rename, not rewritten in place"
        assert sha(link) == old_sha, "the old file was never modified"
        assert sha(target) != old_sha
    assert not [f for f in os.listdir(out) if "~" in f], "no temporary file left"
    if algorithm == "ratecells":
        ds = gdal.Open(targets[0])
        assert (ds.RasterXSize, ds.RasterYSize) == (70, 60)
    else:
        for target in targets:  # the data, and the style QGIS saves into a GeoPackage
            assert set(layer_names(target)) <= {Path(target).stem, "layer_styles"}
            assert feature_count(target, Path(target).stem) > 0


def test_a_geopackage_path_is_replaced_whole_as_qgis_does(tmp_path, dem, terrain_sketch_provider):
    out = tmp_path / "out"
    out.mkdir()
    strokes = out / "strokes.gpkg"
    source = ogr.GetDriverByName("GPKG").CreateDataSource(str(strokes))
    source.CreateLayer("someone_elses_table", geom_type=ogr.wkbPoint)
    source = None
    run(SKETCH, parameters("sketch", dem, out))
    names = layer_names(strokes)
    assert "strokes" in names and "someone_elses_table" not in names


def test_an_ogr_uri_adds_a_table_to_an_existing_geopackage(tmp_path, dem,
                                                          terrain_sketch_provider):
    out = tmp_path / "out"
    out.mkdir()
    database = out / "project.gpkg"
    source = ogr.GetDriverByName("GPKG").CreateDataSource(str(database))
    source.CreateLayer("keep_me", geom_type=ogr.wkbPoint)
    source = None
    params = parameters("sketch", dem, out)
    params["OUTPUT_STROKES"] = f"ogr:dbname='{database}' table=\"sketch_strokes\" (geom)"
    result = run(SKETCH, params)
    assert str(database) in result["OUTPUT_STROKES"]
    assert {"keep_me", "sketch_strokes"} <= set(layer_names(database))
    assert feature_count(database, "sketch_strokes") > 0


def test_a_shapefile_is_replaced_with_all_its_parts(tmp_path, dem, terrain_sketch_provider):
    out = tmp_path / "out"
    params = parameters("sketch", dem, out, OUTPUT_STROKES=str(out / "strokes.shp"))
    run(SKETCH, params)
    (out / "strokes.qix").write_bytes(b"stale spatial index of the old file")
    first = sha(out / "strokes.dbf")
    params["VIEW"] = 2
    run(SKETCH, params)
    parts = sorted(p.name for p in out.iterdir() if p.name.startswith("strokes."))
    assert "strokes.qix" not in parts, "the old file's index is gone"
    assert {"strokes.shp", "strokes.shx", "strokes.dbf"} <= set(parts)
    assert sha(out / "strokes.dbf") != first
    assert not [p for p in out.iterdir() if "~" in p.name]
    assert feature_count(out / "strokes.shp") > 0
