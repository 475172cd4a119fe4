"""The sketch's two stages (core.sketch.SketchView): a view stage made once per DEM, rating and
view, reused for any tolerances, draw toggles and extensions, must give exactly the sketch a
fresh ``sketch.sketch`` gives for the same parameters (the designer relies on it)."""
import dataclasses

import numpy as np
import pytest

from terrain_sketch.core import azimuth, corecells, rating, sketch, views


def _grid(z, cell=30.0):
    return sketch.Grid(z=z, geotransform=(500.0, cell, 0.0, 9000.0, 0.0, -cell),
                       cell_width=cell, cell_height=cell)


def _dem(rng, nodata=False):
    rows, cols = (int(v) for v in rng.integers(3, 25, 2))
    z = np.cumsum(rng.normal(0, 3, (rows, cols)), axis=0) + rng.random((rows, cols)) * 5
    if nodata:
        z[rng.random(z.shape) < 0.1] = np.nan
    valid = np.isfinite(z)
    row, col = rating.rate_dem(np.where(valid, z, 0.0), valid, 0, 30.0, 30.0, 1.0)
    return z, row, col


def _random_choices(rng, **fixed):
    choices = dict(
        tolerance_mode=int(rng.integers(0, 2)),
        draw=tuple(bool(b) for b in rng.random(4) < 0.8),
        tolerances=tuple(float(t) for t in rng.random(4) * 8),
        extend_left=tuple(int(e) for e in rng.integers(0, 3, 4)),
        extend_right=tuple(int(e) for e in rng.integers(0, 3, 4)),
        horizon=bool(rng.random() < 0.7),
        simplify_method=int(rng.integers(0, 2)),
        simplify_tolerance=float(rng.choice([0.0, 0.0, 40.0])),
        depth_detail=float(rng.choice([0.0, 0.0, 0.7])))
    choices.update(fixed)
    return sketch.SketchParams(**choices)


def _assert_same(a, b):
    assert [dataclasses.astuple(s) for s in a.stats] == [dataclasses.astuple(s) for s in b.stats]
    assert (a.separation, a.z_min) == (b.separation, b.z_min)
    assert len(a.strokes) == len(b.strokes)
    for s, t in zip(a.strokes, b.strokes):
        assert (s.stroke_type, s.profile, s.first_cell, s.last_cell, s.n_cells, s.n_core,
                s.max_rating, s.depth) == (t.stroke_type, t.profile, t.first_cell, t.last_cell,
                                           t.n_cells, t.n_core, t.max_rating, t.depth)
        assert np.array_equal(s.map_xyz, t.map_xyz)
        assert len(s.layout_parts) == len(t.layout_parts)
        for p, q in zip(s.layout_parts, t.layout_parts):
            assert np.array_equal(p, q)


@pytest.mark.parametrize("seed", range(6))
def test_one_view_stage_serves_every_tolerance_as_a_fresh_sketch_does(seed):
    """The designer's slider changes: one SketchView, parameters changed one after another
    (one type's tolerance, a toggle, an extension, back again), each result compared with a
    sketch computed from scratch."""
    rng = np.random.default_rng(seed)
    z, row, col = _dem(rng, nodata=seed % 2 == 1)
    grid = _grid(z)
    view_part = dict(view=int(rng.integers(0, 4)),
                     vertical_exaggeration=float(rng.choice([1.0, 3.0])),
                     separation=float(rng.choice([0.0, 7.5])),
                     horizon_back_edge=bool(seed % 3 == 2))
    stage = sketch.SketchView(grid, row, col, _random_choices(rng, **view_part))
    params = _random_choices(rng, **view_part)
    for step in range(12):
        i = int(rng.integers(0, 4))
        change = int(rng.integers(0, 4))
        if change == 0:
            tolerances = list(params.tolerances)
            tolerances[i] = float(rng.random() * 8)
            params = dataclasses.replace(params, tolerances=tuple(tolerances))
        elif change == 1:
            draw = list(params.draw)
            draw[i] = not draw[i]
            params = dataclasses.replace(params, draw=tuple(draw))
        elif change == 2:
            left = list(params.extend_left)
            left[i] = int(rng.integers(0, 3))
            params = dataclasses.replace(params, extend_left=tuple(left))
        else:
            params = _random_choices(rng, **view_part)
        _assert_same(stage.result(params), sketch.sketch(grid, row, col, params))


def test_layout_lines_are_the_results_layout_parts():
    """What a preview draws equals the layout parts of the strokes the algorithm writes."""
    rng = np.random.default_rng(21)
    for trial in range(8):
        z, row, col = _dem(rng, nodata=trial % 2 == 0)
        params = _random_choices(rng, view=trial % 4, horizon_back_edge=trial % 3 == 0)
        stage = sketch.SketchView(_grid(z), row, col, params)
        result = stage.result(params)
        lines = stage.layout_lines(params)
        drawn = [t for t, d in zip(corecells.TYPES, params.draw) if d]
        expected_types = drawn + ([sketch.HORIZON] if params.horizon else [])
        assert [line.stroke_type for line in lines][:len(drawn)] == drawn
        assert set(line.stroke_type for line in lines) <= set(expected_types)
        for line in lines:
            parts = [p for s in result.strokes if s.stroke_type == line.stroke_type
                     for p in s.layout_parts]
            assert line.offsets.size - 1 == len(parts)
            assert line.n_strokes == sum(s.stroke_type == line.stroke_type
                                         for s in result.strokes)
            for k, part in enumerate(parts):
                assert np.array_equal(line.points[line.offsets[k]:line.offsets[k + 1]], part)


def test_a_view_stage_refuses_parameters_of_another_view():
    rng = np.random.default_rng(4)
    z, row, col = _dem(rng)
    params = sketch.SketchParams(view=views.SOUTH)
    stage = sketch.SketchView(_grid(z), row, col, params)
    assert stage.matches(dataclasses.replace(params, tolerances=(1.0, 2.0, 3.0, 4.0)))
    for other in (dict(view=views.WEST), dict(vertical_exaggeration=2.0),
                  dict(separation=5.0), dict(horizon_back_edge=True)):
        changed = dataclasses.replace(params, **other)
        assert not stage.matches(changed)
        with pytest.raises(ValueError):
            stage.result(changed)
        with pytest.raises(ValueError):
            stage.layout_lines(changed)


def test_rated_view_then_a_view_stage_is_the_rotated_sketch():
    """An azimuth view as the designer builds it (rated_view, then SketchView of the rotated
    grid) gives what sketch_rotated gives the algorithm."""
    rng = np.random.default_rng(8)
    z, _, _ = _dem(rng)
    valid = np.isfinite(z)
    grid = _grid(z)
    params = sketch.SketchParams(tolerances=(3.0, 2.0, 2.0, 2.0))
    rated = azimuth.rated_view(grid, z, valid, 215.0)
    rparams = rated.sketch_params(params)
    stage = sketch.SketchView(rated.grid, rated.row_rating, rated.col_rating, rparams)
    _assert_same(stage.result(rparams),
                 azimuth.sketch_rotated(grid, z, valid, params, 215.0).result)
