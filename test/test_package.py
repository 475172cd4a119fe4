"""make package: the zip holds only the plugin, with the metadata the plugin repository checks,
and installs into a clean QGIS profile, where every algorithm runs headless from it."""
import configparser
import csv
import os
import shutil
import subprocess
import zipfile
from pathlib import Path

import pytest
from osgeo import gdal

import toolkit_helpers as th
from conftest import REPO

ALGORITHM_IDS = ["terrainsketch:" + name for name in (
    "ratecells", "sketch", "profiles", "corecells", "toleranceguide", "comparemethods",
    "exportlayout")]
REQUIRED_METADATA = ("name", "qgisMinimumVersion", "description", "about", "version", "author",
                     "email", "repository", "tracker", "homepage", "license", "icon", "tags",
                     "changelog")


def metadata_of(text):
    parser = configparser.ConfigParser(interpolation=None)
    parser.optionxform = str
    parser.read_string(text)
    return parser["general"]


@pytest.fixture(scope="module")
def plugin_zip(tmp_path_factory):
    dist = tmp_path_factory.mktemp("dist")
    done = subprocess.run(["make", "-s", "-C", str(REPO), "package", f"DIST_DIR={dist}"],
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stdout + done.stderr
    zips = list(dist.glob("*.zip"))
    assert len(zips) == 1, zips
    return zips[0]


def test_zip_is_named_by_version_and_holds_one_folder(plugin_zip):
    with zipfile.ZipFile(plugin_zip) as archive:
        names = archive.namelist()
        metadata = metadata_of(archive.read("terrain_sketch/metadata.txt").decode("utf-8"))
    assert plugin_zip.name == "terrain_sketch-{0}.zip".format(metadata["version"])
    assert all(name.startswith("terrain_sketch/") for name in names)
    for required in ("__init__.py", "plugin.py", "provider.py", "metadata.txt", "LICENSE",
                     "algorithms/sketch.py", "algorithms/export_layout.py", "core/rating.py",
                     "core/profiles.py", "gui/__init__.py", "gui/designer.py",
                     "gui/results.py", metadata["icon"]):
        assert "terrain_sketch/" + required in names, required


def test_zip_holds_only_what_a_user_needs(plugin_zip):
    with zipfile.ZipFile(plugin_zip) as archive:
        names = [name[len("terrain_sketch/"):] for name in archive.namelist()]
    forbidden_tops = {"test", "bench", "scripts", "docs", "build", "dist", ".ci", ".git",
                      ".venv", "Makefile", "pytest.ini", "README.md"}
    for name in names:
        parts = Path(name).parts
        assert parts[0] not in forbidden_tops, name
        assert not any(part.startswith(".") for part in parts), name
        assert "__pycache__" not in parts and not name.endswith(".pyc"), name
        assert not name.startswith("requirements"), name
    # every Python module of the plugin is in (nothing the provider imports is missing)
    for folder in ("algorithms", "core", "gui"):
        for path in (REPO / folder).glob("*.py"):
            assert f"{folder}/{path.name}" in names, path


def test_zip_metadata_has_what_the_plugin_repository_checks(plugin_zip):
    with zipfile.ZipFile(plugin_zip) as archive:
        metadata = metadata_of(archive.read("terrain_sketch/metadata.txt").decode("utf-8"))
        names = archive.namelist()
    for key in REQUIRED_METADATA:
        assert metadata.get(key, "").strip(), key
    assert "terrain_sketch/" + metadata["icon"] in names
    assert metadata["hasProcessingProvider"] == "yes"
    for key in ("repository", "tracker", "homepage"):
        assert metadata[key].startswith("https://")
    assert metadata["version"] in metadata["changelog"]


def test_make_package_refuses_incomplete_metadata(tmp_path):
    """The packager checks the metadata: a copy of the repository without an email fails."""
    copy = tmp_path / "repo"
    shutil.copytree(REPO, copy, ignore=shutil.ignore_patterns(
        ".git", ".venv", "build", "dist", "test", "bench", "docs", ".hypothesis"))
    text = (copy / "metadata.txt").read_text(encoding="utf-8")
    (copy / "metadata.txt").write_text(
        "\n".join(line for line in text.splitlines() if not line.startswith("email=")),
        encoding="utf-8")
    done = subprocess.run(["/usr/bin/python3", str(copy / "scripts" / "package.py"),
                           "--dist", str(tmp_path / "dist")], capture_output=True, text=True)
    assert done.returncode != 0 and "email" in done.stdout + done.stderr
    assert not (tmp_path / "dist").exists() or not list((tmp_path / "dist").glob("*.zip"))


# ------------------------------------------------------------------------------ installed


@pytest.fixture(scope="module")
def installed(plugin_zip, tmp_path_factory):
    """The zip unpacked into a fresh profile's plugin folder, as "Install from ZIP" does, and
    qgis_process.bin with only that profile: no QGIS_PLUGINPATH, no checkout on the path."""
    config = tmp_path_factory.mktemp("clean-config")
    plugins = config / "profiles" / "default" / "python" / "plugins"
    plugins.mkdir(parents=True)
    with zipfile.ZipFile(plugin_zip) as archive:
        archive.extractall(plugins)
    assert (plugins / "terrain_sketch" / "metadata.txt").is_file()
    # Bytecode on: the __pycache__ it leaves shows which copy of the plugin ran.
    env = {k: v for k, v in os.environ.items()
           if k not in ("QGIS_PLUGINPATH", "PYTHONPATH", "PYTHONDONTWRITEBYTECODE")}
    env.update(QT_QPA_PLATFORM="offscreen", QGIS_CUSTOM_CONFIG_PATH=str(config))
    exe = shutil.which("qgis_process.bin") or "/usr/bin/qgis_process.bin"

    def qgis_process(*args):
        return subprocess.run([exe, *map(str, args)], env=env, capture_output=True, text=True,
                              timeout=600, stdin=subprocess.DEVNULL)

    done = qgis_process("plugins", "enable", "terrain_sketch")
    assert done.returncode == 0, done.stdout + done.stderr
    return qgis_process, plugins / "terrain_sketch"


def run_json(qgis_process, algorithm, params):
    import json

    args = ["--json", "run", algorithm] + [
        f"--{k}={v}" for k, v in th.qgis_process_args(params).items()]
    done = qgis_process(*args)
    assert done.returncode == 0, f"{algorithm}:\n{done.stdout}\n{done.stderr}"
    return json.loads(done.stdout)["results"]


def test_installed_plugin_lists_every_algorithm(installed):
    qgis_process, folder = installed
    done = qgis_process("list")
    assert done.returncode == 0, done.stderr
    for algorithm_id in ALGORITHM_IDS:
        assert algorithm_id in done.stdout, algorithm_id
    done = qgis_process("plugins")
    assert "terrain_sketch" in done.stdout


def test_every_algorithm_runs_from_the_installed_zip(installed, shared_data, tmp_path):
    qgis_process, folder = installed
    dem = th.crop(shared_data / "real" / "bigtujunga_crop600.tif", tmp_path / "dem.tif",
                  250, 250, 70, 60)

    rating = tmp_path / "ratings.tif"
    run_json(qgis_process, "terrainsketch:ratecells", {
        "INPUT": dem, "BAND": 1, "METRIC": 0, "Z_FACTOR": 1.0, "OUTPUT": rating})
    assert gdal.Open(str(rating)).RasterCount == 2

    results = run_json(qgis_process, "terrainsketch:sketch", th.sketch_params(
        dem, tmp_path / "strokes.gpkg", tmp_path / "layout.gpkg", RATING=str(rating)))
    layout, _ = th.read_features(tmp_path / "layout.gpkg")
    assert layout and results["N_CORE_POS_PARALLEL"] == round(0.025 * 70 * 60)

    results = run_json(qgis_process, "terrainsketch:corecells", th.corecells_params(
        dem, tmp_path / "cells.gpkg", RATING=str(rating)))
    cells, _ = th.read_features(tmp_path / "cells.gpkg")
    assert len(cells) == sum(results["N_CORE_" + key] for key in th.KEYS) > 0

    results = run_json(qgis_process, "terrainsketch:profiles", th.profiles_params(
        dem, tmp_path / "profiles.gpkg", EVERY_NTH=2))
    assert results["N_PROFILES"] == 30
    assert th.read_features(tmp_path / "profiles.gpkg")[0]

    run_json(qgis_process, "terrainsketch:toleranceguide", th.guide_params(
        dem, tmp_path / "guide.html", tmp_path / "guide.csv", RATING=str(rating)))
    with open(tmp_path / "guide.csv", newline="") as f:
        assert len(list(csv.DictReader(f))) == 24
    assert "Plotly.newPlot" in (tmp_path / "guide.html").read_text(encoding="utf-8")

    run_json(qgis_process, "terrainsketch:comparemethods", th.compare_params(
        dem, tmp_path / "compare.html", tmp_path / "compare.csv"))
    with open(tmp_path / "compare.csv", newline="") as f:
        assert len(list(csv.DictReader(f))) == 15

    results = run_json(qgis_process, "terrainsketch:exportlayout", th.export_params(
        tmp_path / "layout.gpkg", svg=tmp_path / "sketch.svg", pdf=tmp_path / "sketch.pdf"))
    assert set(results) == {"OUTPUT_SVG", "OUTPUT_PDF"}
    svg = (tmp_path / "sketch.svg").read_text(encoding="utf-8")
    assert svg.count("<path") >= len(layout) and "<image" not in svg
    # the run used the installed copy: Python compiled its modules there
    assert list((folder / "algorithms").glob("__pycache__/export_layout*.pyc"))
