"""One object for a sketch's choices (algorithms.sketch_parameters): the designer writes the
parameter dict with ``to_parameters``, the algorithm reads it with ``read``; both must agree on
every parameter, and the designer must start where the dialog starts."""
import ast
import dataclasses

import numpy as np
import pytest

from terrain_sketch.core import azimuth, sketch, views


@pytest.fixture()
def sketch_alg(terrain_sketch_provider):
    return terrain_sketch_provider.algorithm("sketch")


def _random_settings(rng, sp):
    params = sketch.SketchParams(
        view=int(rng.integers(0, 4)), tolerance_mode=int(rng.integers(0, 2)),
        draw=tuple(bool(b) for b in rng.random(4) < 0.7) or (True,) * 4,
        tolerances=tuple(float(round(t, 3)) for t in rng.random(4) * 9),
        extend_left=tuple(int(e) for e in rng.integers(0, 3, 4)),
        extend_right=tuple(int(e) for e in rng.integers(0, 3, 4)),
        vertical_exaggeration=float(rng.choice([0.5, 3.0, 7.25])),
        separation=float(rng.choice([0.0, 12.5])), horizon=bool(rng.random() < 0.5),
        simplify_method=int(rng.integers(0, 2)), simplify_tolerance=float(rng.choice([0, 3.5])),
        depth_detail=float(rng.choice([0.0, 1.5])))
    if not any(params.draw):
        params = dataclasses.replace(params, draw=(True, False, False, False))
    settings = sp.SketchSettings(
        dem="/somewhere/dem.tif", band=int(rng.integers(1, 3)), metric=int(rng.integers(0, 3)),
        z_factor=float(rng.choice([1.0, 0.3048])), params=params,
        depth_cueing=int(rng.integers(0, 4)), neg_parallel_symbol=int(rng.integers(0, 2)))
    if rng.random() < 0.4:
        settings = settings.with_view(azimuth=float(rng.choice([37.5, 180.0, 225.0, 359.0])))
    return settings


def test_read_gives_back_what_to_parameters_wrote(sketch_alg):
    from qgis.core import QgsProcessingContext

    from terrain_sketch.algorithms import sketch_parameters as sp

    rng = np.random.default_rng(12)
    for _ in range(60):
        settings = _random_settings(rng, sp)
        parameters = sp.to_parameters(settings)
        assert sp.read(sketch_alg, parameters, QgsProcessingContext()) == settings
        assert sp.from_parameters(parameters) == settings


def test_to_parameters_names_every_parameter_of_the_algorithm(sketch_alg):
    """A parameter added to the sketch must be added to the designer's mapping too."""
    from terrain_sketch.algorithms import sketch_parameters as sp

    names = {d.name() for d in sketch_alg.parameterDefinitions()}
    written = set(sp.to_parameters(sp.SketchSettings(dem="x.tif")))
    assert written == names - {"RATING"}
    assert "RATING" in sp.to_parameters(sp.SketchSettings(dem="x.tif", rating="r.tif"))


def test_the_designer_starts_with_the_dialogs_defaults(sketch_alg):
    from terrain_sketch.algorithms import sketch_parameters as sp

    values = sp.to_parameters(sp.SketchSettings(dem="x.tif"))
    for definition in sketch_alg.parameterDefinitions():
        name = definition.name()
        if definition.isDestination() or name in ("INPUT", "RATING"):
            continue
        default = definition.defaultValue()
        assert values[name] == default or float(values[name]) == float(default), name


def test_a_sides_azimuth_is_that_side_and_other_azimuths_are_rotated_views():
    from terrain_sketch.algorithms import sketch_parameters as sp

    base = sp.SketchSettings(dem="x.tif")
    for value, side in azimuth.CARDINAL_AZIMUTHS.items():
        seen = base.with_view(azimuth=value)
        assert seen.azimuth is None and seen.params.view == side
        assert seen.view_azimuth() == value
        assert sp.to_parameters(seen)["VIEW"] == side
    seen = base.with_view(azimuth=-135.0)
    assert seen.azimuth == 225.0 and seen.params.view == views.SOUTH
    assert seen.view_name() == "azimuth 225"
    values = sp.to_parameters(seen)
    assert (values["VIEW"], values["AZIMUTH"]) == (4, 225.0)
    assert base.with_view(side=views.EAST).view_name() == "east"


def test_python_call_is_python_that_gives_the_dict():
    from terrain_sketch.algorithms import sketch_parameters as sp

    class Layer:
        def source(self):
            return "/data/dem.tif"

    values = sp.to_parameters(sp.SketchSettings(dem=Layer()))
    text = sp.python_call(values)
    assert text.startswith('processing.run("terrainsketch:sketch", {')
    call = ast.parse(text).body[0].value
    shown = ast.literal_eval(call.args[1])
    assert shown == dict(values, INPUT="/data/dem.tif")


def test_read_refuses_what_the_algorithm_refuses(sketch_alg):
    from qgis.core import QgsProcessingContext, QgsProcessingException

    from terrain_sketch.algorithms import sketch_parameters as sp

    good = sp.to_parameters(sp.SketchSettings(dem="x.tif"))
    for bad in ({"VIEW": 4, "AZIMUTH": 400.0}, {"TOL_POS_PARALLEL": 120.0},
                {"VERTICAL_EXAGGERATION": -1.0}, {"DEPTH_DETAIL": -2.0},
                {"DRAW_POS_PARALLEL": False, "DRAW_POS_ORTHOGONAL": False,
                 "DRAW_NEG_ORTHOGONAL": False, "DRAW_NEG_PARALLEL": False}):
        with pytest.raises(QgsProcessingException):
            sp.read(sketch_alg, dict(good, **bad), QgsProcessingContext())
