"""The plugin as QGIS sees it: metadata, classFactory, the provider, the algorithms' interface."""
import configparser
import subprocess
import sys

import pytest

from conftest import REPO

# Algorithms that must be there (others may be added: the checks are for inclusion).
ALGORITHM_IDS = ["terrainsketch:ratecells"]


# ------------------------------------------------------------------------------ metadata


@pytest.fixture(scope="module")
def metadata():
    parser = configparser.ConfigParser(interpolation=None)
    parser.optionxform = str  # keys are case-sensitive (qgisMinimumVersion)
    assert parser.read(REPO / "metadata.txt", encoding="utf-8")
    return parser["general"]


def test_metadata_required_fields(metadata):
    assert metadata["name"] == "Terrain Sketch"
    assert metadata["qgisMinimumVersion"] == "3.22"
    assert metadata["qgisMaximumVersion"] == "4.99"
    assert metadata["hasProcessingProvider"] == "yes"
    assert metadata["supportsQt6"] == "yes"
    assert metadata["author"] == "Terrain Sketch developers"
    assert metadata["license"] == "GPL-2.0-or-later"
    for key in ("description", "about", "version", "email", "homepage", "tracker",
                "repository", "tags", "icon"):
        assert metadata.get(key, "").strip(), f"metadata.txt lacks {key}"


def test_metadata_values_are_plausible(metadata):
    assert len(metadata["description"]) > 30
    assert "Dowson" in metadata["about"] and len(metadata["about"]) > 200
    parts = metadata["version"].split(".")
    assert len(parts) == 3 and all(p.isdigit() for p in parts)
    assert "@" in metadata["email"]
    for key in ("homepage", "tracker", "repository"):
        assert metadata[key].startswith("https://")
    tags = [t.strip() for t in metadata["tags"].split(",")]
    assert "dem" in tags and "terrain" in tags
    assert (REPO / metadata["icon"]).is_file()


def test_licence_is_gpl2():
    text = (REPO / "LICENSE").read_text(encoding="utf-8")
    assert "GNU GENERAL PUBLIC LICENSE" in text and "Version 2, June 1991" in text


def test_icon_is_a_valid_svg(qgis_app):
    from qgis.PyQt.QtSvg import QSvgRenderer

    assert QSvgRenderer(str(REPO / "icons" / "terrain_sketch.svg")).isValid()


def test_core_imports_without_qgis():
    """``import terrain_sketch`` and ``terrain_sketch.core`` must not need QGIS."""
    code = ("import sys; sys.modules['qgis'] = None; sys.modules['osgeo'] = None\n"
            "import terrain_sketch, terrain_sketch.core, terrain_sketch.core.rating\n"
            "assert callable(terrain_sketch.classFactory)\n"
            "assert not [m for m in sys.modules if m.startswith(('qgis.', 'PyQt'))]\n")
    done = subprocess.run([sys.executable, "-c", code], cwd=REPO / "build" / "pkg",
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr


# ------------------------------------------------------------------------------ plugin object


def test_class_factory_without_iface_registers_and_unregisters(no_terrain_sketch_provider):
    """qgis_process calls classFactory(None) and then initProcessing()."""
    import terrain_sketch

    registry = no_terrain_sketch_provider
    plugin = terrain_sketch.classFactory(None)
    plugin.initProcessing()
    plugin.initProcessing()  # qgis_process and initGui may both call it: still one provider
    provider = registry.providerById("terrainsketch")
    assert provider is not None
    assert provider.name() == "Terrain sketch"
    assert not provider.icon().isNull()
    ids = [a.id() for a in provider.algorithms()]
    assert set(ALGORITHM_IDS) <= set(ids)
    assert all(i.startswith("terrainsketch:") for i in ids)
    for algorithm_id in ALGORITHM_IDS:
        assert registry.algorithmById(algorithm_id) is not None
    plugin.unload()
    assert registry.providerById("terrainsketch") is None
    assert registry.algorithmById("terrainsketch:ratecells") is None


def test_init_gui_with_iface(no_terrain_sketch_provider, qgis_iface):
    import terrain_sketch

    registry = no_terrain_sketch_provider
    plugin = terrain_sketch.classFactory(qgis_iface)
    plugin.initGui()
    assert registry.providerById("terrainsketch") is not None
    plugin.unload()
    assert registry.providerById("terrainsketch") is None


def test_algorithms_appear_in_the_toolbox_model(terrain_sketch_provider):
    """The toolbox and the modeller list what the registry's provider offers."""
    from qgis.core import QgsProcessingAlgorithm

    from terrain_sketch.algorithms.rate_cells import RateCells

    alg = terrain_sketch_provider.algorithm("ratecells")
    assert alg is not None
    assert alg.group() == "Terrain sketch" and alg.groupId() == "terrainsketch"
    assert not (alg.flags() & QgsProcessingAlgorithm.Flag.FlagHideFromToolbox)
    assert not (alg.flags() & QgsProcessingAlgorithm.Flag.FlagHideFromModeler)
    assert isinstance(alg.createInstance(), RateCells)


# ------------------------------------------------------------------------------ parameters


def test_ratecells_parameters(terrain_sketch_provider):
    from qgis.core import QgsApplication

    alg = QgsApplication.processingRegistry().createAlgorithmById("terrainsketch:ratecells")
    assert alg is not None
    names = [p.name() for p in alg.parameterDefinitions()]
    assert names == ["INPUT", "BAND", "METRIC", "Z_FACTOR", "OUTPUT"]

    def param(name):
        return alg.parameterDefinition(name)

    assert param("INPUT").type() == "raster"
    assert param("BAND").type() == "band"
    assert param("BAND").defaultValue() == 1
    assert param("BAND").parentLayerParameterName() == "INPUT"
    assert param("METRIC").type() == "enum"
    assert param("METRIC").defaultValue() == 0
    options = [o.lower() for o in param("METRIC").options()]
    assert len(options) == 3
    assert "area" in options[0] and "distance" in options[1] and "douglas" in options[2]
    assert param("Z_FACTOR").type() == "number"
    assert param("Z_FACTOR").defaultValue() == 1
    assert param("OUTPUT").type() == "rasterDestination"
    assert [o.name() for o in alg.outputDefinitions()] == ["OUTPUT"]


def test_ratecells_help_explains_every_parameter(terrain_sketch_provider):
    alg = terrain_sketch_provider.algorithm("ratecells")
    text = alg.shortHelpString()
    for parameter in alg.parameterDefinitions():
        assert parameter.description().split(" (")[0] in text, parameter.name()
    assert "0.3048" in text and "nodata" in text


# ------------------------------------------------------------------------------ qgis_process


def test_qgis_process_lists_the_algorithms(qgis_process):
    done = qgis_process("list")
    assert done.returncode == 0, done.stderr
    for algorithm_id in ALGORITHM_IDS:
        assert algorithm_id in done.stdout


def test_qgis_process_help(qgis_process):
    done = qgis_process("help", "terrainsketch:ratecells")
    assert done.returncode == 0, done.stderr
    for name in ("INPUT", "BAND", "METRIC", "Z_FACTOR", "OUTPUT"):
        assert f"{name}:" in done.stdout


# ------------------------------------------------------------------------------ modeller


def test_ratecells_runs_inside_a_model(terrain_sketch_provider, write_dem, tmp_path):
    """The graphical modeller's model algorithm can hold and run ratecells."""
    import numpy as np
    from osgeo import gdal
    from qgis.core import (
        QgsProcessingContext,
        QgsProcessingFeedback,
        QgsProcessingModelAlgorithm,
        QgsProcessingModelChildAlgorithm,
        QgsProcessingModelChildParameterSource,
        QgsProcessingModelOutput,
        QgsProcessingModelParameter,
        QgsProcessingParameterRasterLayer,
    )

    z = (np.add.outer(np.arange(8), np.arange(9)) % 5 * 10).astype(np.int16)
    dem = write_dem(tmp_path / "dem.tif", z, (0, 30, 0, 0, 0, -30), 32611)

    model = QgsProcessingModelAlgorithm("rate a dem", "tests")
    model.addModelParameter(QgsProcessingParameterRasterLayer("DEM", "DEM"),
                            QgsProcessingModelParameter("DEM"))
    child = QgsProcessingModelChildAlgorithm("terrainsketch:ratecells")
    child.setChildId("rate")
    child.addParameterSources("INPUT", [QgsProcessingModelChildParameterSource
                                        .fromModelParameter("DEM")])
    for name, value in (("BAND", 1), ("METRIC", 0), ("Z_FACTOR", 1.0)):
        child.addParameterSources(name, [QgsProcessingModelChildParameterSource
                                         .fromStaticValue(value)])
    output = QgsProcessingModelOutput("RATINGS", "Ratings")
    output.setChildId("rate")
    output.setChildOutputName("OUTPUT")
    child.setModelOutputs({"RATINGS": output})
    model.addChildAlgorithm(child)
    model.updateDestinationParameters()
    assert child.algorithm() is not None

    out = tmp_path / "ratings.tif"
    context, feedback = QgsProcessingContext(), QgsProcessingFeedback()
    results, ok = model.run({"DEM": dem, "rate:RATINGS": str(out)}, context, feedback)
    assert ok
    ds = gdal.Open(str(out))
    assert ds.RasterCount == 2 and ds.RasterXSize == 9 and ds.RasterYSize == 8
