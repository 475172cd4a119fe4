"""Parameters left out take their defaults (README: "From the QGIS Python console, parameters
left out take their defaults").  QGIS 3.22's band parameter refuses a missing value even with
a default ("Incorrect parameter value for BAND"), so processing.run without BAND failed in every
algorithm that reads a DEM; the algorithms' own check supplies the band's default first."""
import numpy as np
import pytest


@pytest.fixture()
def dem_path(write_dem, tmp_path):
    rng = np.random.default_rng(3)
    z = np.round(np.cumsum(rng.normal(0, 4, (30, 40)), axis=0) + 300)
    return write_dem(tmp_path / "hills.tif", z, (400000, 30, 0, 4100000, 0, -30), 32611,
                     dtype=np.float32)


def _band_algorithms(provider):
    from qgis.core import QgsProcessingParameterBand

    found = [alg for alg in provider.algorithms()
             if any(isinstance(d, QgsProcessingParameterBand) for d in alg.parameterDefinitions())]
    assert len(found) >= 6  # ratecells, sketch, summits, animate, the toolkit's
    return found


def test_a_missing_band_takes_its_default_in_every_algorithm(terrain_sketch_provider, dem_path):
    from qgis.core import QgsProcessingContext, QgsProcessingParameterBand

    refused = []
    for alg in _band_algorithms(terrain_sketch_provider):
        band = [d for d in alg.parameterDefinitions()
                if isinstance(d, QgsProcessingParameterBand)][0]
        assert band.defaultValue() == 1
        parameters = {band.parentLayerParameterName(): dem_path}
        ok, message = alg.create().checkParameterValues(parameters, QgsProcessingContext())
        if not ok and band.name() in message:
            refused.append((alg.id(), message))
    assert not refused


def test_summits_without_band_through_processing_run(terrain_sketch_provider, dem_path,
                                                     tmp_path):
    import processing

    with_band = processing.run("terrainsketch:summits", {
        "INPUT": dem_path, "BAND": 1, "OUTPUT": str(tmp_path / "a.gpkg")})
    without = processing.run("terrainsketch:summits", {
        "INPUT": dem_path, "OUTPUT": str(tmp_path / "b.gpkg")})
    from qgis.core import QgsVectorLayer

    a, b = (QgsVectorLayer(r["OUTPUT"], "s", "ogr") for r in (with_band, without))
    assert a.featureCount() > 0
    assert [f.attributes()[1:] for f in a.getFeatures()] == \
        [f.attributes()[1:] for f in b.getFeatures()]


def test_an_explicit_bad_band_is_still_refused(terrain_sketch_provider, dem_path):
    from qgis.core import QgsProcessingContext

    alg = terrain_sketch_provider.algorithm("summits").create()
    ok, message = alg.checkParameterValues({"INPUT": dem_path, "BAND": 2}, QgsProcessingContext())
    assert not ok and "BAND" in message
