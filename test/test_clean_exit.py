"""A pytest run ends with the status of its tests, never a crash after the results.

QGIS raster layers that outlive pytest-qgis's exitQgis() crash the process when they are freed
(SIGSEGV, status 139 whatever the tests did): a layer in a failed test's traceback, in a
reference cycle, or kept in a module.  conftest's ``_qgis_garbage_collected_before_exit`` frees
them while QGIS still runs.  Here a separate pytest run, with this suite's conftest, leaves
such layers behind.
"""
import os
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("pytest_qgis",
                    reason="only pytest-qgis ends QGIS (exitQgis) before Python exits")

TEST_DIR = Path(__file__).resolve().parent

LEAVES_LAYERS = '''
KEPT = []


def _raster(tmp_path):
    from osgeo import gdal
    import numpy as np
    path = str(tmp_path / "dem.tif")
    ds = gdal.GetDriverByName("GTiff").Create(path, 8, 8, 1, gdal.GDT_Float32)
    ds.SetGeoTransform((0, 30, 0, 240, 0, -30))
    ds.GetRasterBand(1).WriteArray(np.arange(64, dtype=np.float32).reshape(8, 8))
    ds = None
    from qgis.core import QgsRasterLayer
    layer = QgsRasterLayer(path, "dem")
    assert layer.isValid()
    return layer


def test_keeps_a_layer_in_a_module(qgis_app, tmp_path):
    KEPT.append(_raster(tmp_path))


def test_leaves_a_layer_in_a_cycle(qgis_app, tmp_path):
    class Holder:
        pass
    holder = Holder()
    holder.self, holder.layer = holder, _raster(tmp_path)


def test_FAILS_holding_a_layer(qgis_app, tmp_path):
    layer = _raster(tmp_path)
    assert {fail}, "a failure whose traceback holds the layer"
'''


@pytest.mark.parametrize("fail, status", [(False, 0), (True, 1)])
def test_a_run_ends_with_its_tests_status(tmp_path, fail, status):
    tests = tmp_path / "test_leaves_layers.py"
    tests.write_text(LEAVES_LAYERS.replace("{fail}", "False" if fail else "True"))
    env = dict(os.environ, QT_QPA_PLATFORM="offscreen",
               PYTHONPATH=os.pathsep.join([str(TEST_DIR), os.environ.get("PYTHONPATH", "")]))
    done = subprocess.run(
        [sys.executable, "-m", "pytest", "-p", "conftest", "-q", "-p", "no:cacheprovider",
         "--qgis_disable_gui", "-o", "addopts=", str(tests)],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    summary = done.stdout.strip().splitlines()[-1] if done.stdout.strip() else ""
    assert done.returncode == status, (done.returncode, done.stdout[-2000:], done.stderr[-2000:])
    assert ("1 failed, 2 passed" if fail else "3 passed") in summary
