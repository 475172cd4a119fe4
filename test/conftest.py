"""Make the checkout importable as the package ``terrain_sketch`` whatever its folder is named.

QGIS loads the plugin as ``terrain_sketch`` and tests import it the same way, through a symlink
in build/pkg (git-ignored).
"""
import os
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
PKG_PARENT = REPO / "build" / "pkg"
SHARED_DATA = REPO.parent / "shared" / "data"


def _link_package():
    PKG_PARENT.mkdir(parents=True, exist_ok=True)
    link = PKG_PARENT / "terrain_sketch"
    if not link.is_symlink() or link.resolve() != REPO:
        if link.is_symlink() or link.exists():
            link.unlink()
        os.symlink(REPO, link, target_is_directory=True)
    if str(PKG_PARENT) not in sys.path:
        sys.path.insert(0, str(PKG_PARENT))


_link_package()


def _numba_importable():
    import importlib.util

    return importlib.util.find_spec("numba") is not None


# Both rating kernels, for tests that must hold each of them to SPEC section 1 (rating.py's
# "auto" picks numba whenever it imports, so without this the NumPy kernel goes untested).
KERNELS = [pytest.param("numpy", id="numpy"),
           pytest.param("numba", id="numba", marks=pytest.mark.skipif(
               not _numba_importable(), reason="the numba kernel needs numba (python3-numba)"))]


@pytest.fixture(scope="session", params=KERNELS)
def kernel(request):
    """The rating kernel under test, "numpy" then "numba" (session scope: hypothesis tests
    may use it)."""
    return request.param


@pytest.fixture(scope="session")
def shared_data():
    """The folder ../shared/data, or skip: a user's fresh clone does not have it."""
    if not SHARED_DATA.is_dir():
        pytest.skip(f"shared test data not found at {SHARED_DATA}")
    return SHARED_DATA


# ---------------------------------------------------------------------------------------------
# QGIS side: the Processing provider for processing.run, qgis_process as a subprocess, and
# small GeoTIFF DEMs written on the fly.  (pytest-qgis starts QgsApplication; it loads no
# plugins, so tests register the provider themselves.)

import json  # noqa: E402
import shutil  # noqa: E402
import subprocess  # noqa: E402

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")

try:
    import pytest_qgis  # noqa: F401
except ImportError:
    # No pytest-qgis (QGIS 3.40 in the trixie chroot: 2.1.0 stops at 3.34 and Debian does not
    # package it): the same fixtures, as plainly as QGIS allows.
    @pytest.fixture(scope="session")
    def qgis_app():
        from qgis.core import QgsApplication

        app = QgsApplication([], False)
        app.initQgis()
        _KEEP.append(app)
        yield app

    @pytest.fixture(scope="session")
    def qgis_processing(qgis_app):
        sys.path.append("/usr/share/qgis/python/plugins")
        from processing.core.Processing import Processing

        Processing.initialize()

    @pytest.fixture()
    def qgis_iface(qgis_app):
        from unittest import mock

        return mock.MagicMock(name="iface")



@pytest.fixture(autouse=True, scope="session")
def _qgis_garbage_collected_before_exit(qgis_app):
    """Collect the garbage while QGIS still runs.

    pytest-qgis calls exitQgis() when its session fixture ``qgis_app`` ends.  A QGIS object
    left in a reference cycle (a layer in a test's traceback, say) is freed by the next
    garbage collection; after exitQgis() its destructor crashes the process (SIGSEGV), so a
    run whose tests all passed ended with status 139 once the results were printed.  The
    collection that did it was wherever Python next allocated enough, typically hypothesis's
    pytest plugin importing hypothesis in its end-of-run summary.  Depending on qgis_app,
    this fixture ends before it: cycles go now, destructors run on a live QGIS.  Layers that
    Python still holds (a module's list, a session fixture's value) would crash in the same way
    when the interpreter exits: they are deleted now too (QGIS raster layers crash so; vector
    layers did not here, but go the same way)."""
    yield
    import gc

    from qgis.core import QgsMapLayer
    from qgis.PyQt import sip

    gc.collect()
    for thing in gc.get_objects():
        if isinstance(thing, QgsMapLayer) and not sip.isdeleted(thing) and sip.ispyowned(thing):
            sip.delete(thing)


PROVIDER_ID = "terrainsketch"


@pytest.fixture()
def terrain_sketch_provider(qgis_processing):
    """The plugin's provider, registered in the Processing registry (added once, kept)."""
    from qgis.core import QgsApplication

    from terrain_sketch.provider import TerrainSketchProvider

    registry = QgsApplication.processingRegistry()
    provider = registry.providerById(PROVIDER_ID)
    if provider is None:
        provider = TerrainSketchProvider()
        assert registry.addProvider(provider), "could not register the terrainsketch provider"
        _KEEP.append(provider)
    return provider


_KEEP = []  # Python references to providers handed to the registry


@pytest.fixture()
def no_terrain_sketch_provider(qgis_processing):
    """Make sure the provider is not registered (for tests of the plugin's own registration)."""
    from qgis.core import QgsApplication

    registry = QgsApplication.processingRegistry()
    if registry.providerById(PROVIDER_ID) is not None:
        registry.removeProvider(PROVIDER_ID)
    yield registry
    if registry.providerById(PROVIDER_ID) is not None:
        registry.removeProvider(PROVIDER_ID)


class QgisProcess:
    """Runs ``qgis_process.bin`` headless with the checkout as the only extra plugin."""

    def __init__(self, exe, env):
        self.exe = exe
        self.env = env

    def __call__(self, *args, timeout=900):
        return subprocess.run([self.exe, *map(str, args)], env=self.env, capture_output=True,
                              text=True, timeout=timeout, stdin=subprocess.DEVNULL)

    def run_json(self, algorithm, **parameters):
        """``--json run algorithm --NAME=value ...``: (CompletedProcess, parsed JSON or None)."""
        args = ["--json", "run", algorithm] + [f"--{k}={v}" for k, v in parameters.items()]
        done = self(*args)
        try:
            answer = json.loads(done.stdout)
        except ValueError:
            answer = None
        return done, answer


@pytest.fixture(scope="session")
def qgis_process(tmp_path_factory):
    """qgis_process.bin (not Debian's wrapper, whose --noversioncheck 3.22 rejects), with its
    own profile folder, QGIS_PLUGINPATH at build/pkg (holding the terrain_sketch symlink) and
    the plugin enabled."""
    exe = shutil.which("qgis_process.bin") or "/usr/bin/qgis_process.bin"
    if not os.path.exists(exe):
        pytest.fail("qgis_process.bin not found: install Debian's qgis package (make test does)")
    profile = tmp_path_factory.mktemp("qgis-process-profile")
    env = dict(os.environ)
    env.update(QT_QPA_PLATFORM="offscreen", QGIS_PLUGINPATH=str(PKG_PARENT),
               QGIS_CUSTOM_CONFIG_PATH=str(profile))
    runner = QgisProcess(exe, env)
    done = runner("plugins", "enable", "terrain_sketch")
    assert done.returncode == 0, f"enabling the plugin failed:\n{done.stdout}\n{done.stderr}"
    return runner


@pytest.fixture()
def write_dem():
    """write_dem(path, z, geotransform, crs=None, nodata=None, dtype=None) -> str path.

    A single-band GeoTIFF; crs is an EPSG code, a WKT string or None (no CRS)."""
    from osgeo import gdal, osr
    import numpy as np

    def write(path, z, geotransform, crs=None, nodata=None, dtype=None):
        z = np.asarray(z)
        gdal_type = {np.dtype(np.int16): gdal.GDT_Int16, np.dtype(np.int32): gdal.GDT_Int32,
                     np.dtype(np.float32): gdal.GDT_Float32,
                     np.dtype(np.float64): gdal.GDT_Float64}[np.dtype(dtype or z.dtype)]
        ds = gdal.GetDriverByName("GTiff").Create(str(path), z.shape[1], z.shape[0], 1, gdal_type)
        ds.SetGeoTransform(tuple(float(v) for v in geotransform))
        if crs is not None:
            srs = osr.SpatialReference()
            if isinstance(crs, int):
                srs.ImportFromEPSG(crs)
            else:
                srs.ImportFromWkt(crs)
            ds.SetProjection(srs.ExportToWkt())
        band = ds.GetRasterBand(1)
        if nodata is not None:
            band.SetNoDataValue(float(nodata))
        band.WriteArray(z)
        ds.FlushCache()
        ds = None
        return str(path)

    return write


class _Forks(list):
    failed = 0


@pytest.fixture()
def forked_children(monkeypatch):
    """The pids of the children forked during the test (core/forking.py), in order; .failed:
    how many of them left their share to be rated again by the parent."""
    from terrain_sketch.core import forking

    forks = _Forks()
    real_fork, real_wait = os.fork, forking._Child.wait

    def recording_fork():
        pid = real_fork()
        if pid:
            forks.append(pid)
        return pid

    def recording_wait(child, report):
        result = real_wait(child, report)
        forks.failed += result is None
        return result

    monkeypatch.setattr(forking.os, "fork", recording_fork)
    monkeypatch.setattr(forking._Child, "wait", recording_wait)
    return forks
