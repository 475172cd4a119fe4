"""core.animation: the frames of a turntable and a walk, and the one page frame for all.

Hand-worked lists and paths, brute force over every drawn cell, and invariants checked against
the real layouts of core.sketch and core.azimuth.
"""
import math

import numpy as np
import pytest

from terrain_sketch.core import animation, azimuth, sketch, views


# ---------------------------------------------------------------------------- azimuths


@pytest.mark.parametrize("start, end, step, expected", [
    (180, 530, 10, [180 + 10 * i for i in range(36)]),
    (0, 350, 10, [10 * i for i in range(36)]),
    (0, 360, 10, [10 * i for i in range(37)]),  # END included when a step lands on it
    (0, 355, 10, [10 * i for i in range(36)]),  # ... and not passed when none does
    (360, 0, -90, [360, 270, 180, 90, 0]),      # the other way round
    (45, 45, 5, [45]),
    (0, 1, 0.1, [i * 0.1 for i in range(11)]),  # 1 / 0.1 is 9.999...: still 11 frames
])
def test_turntable_azimuths(start, end, step, expected):
    got = animation.turntable_azimuths(start, end, step)
    assert len(got) == len(expected)
    assert np.allclose(got, expected, rtol=0, atol=1e-12)
    assert got[0] == start
    # Each is start + i * step, not a running sum that drifts.
    assert got == [start + i * step for i in range(len(got))]


@pytest.mark.parametrize("start, end, step, words", [
    (0, 90, 0, "STEP must not be 0"),
    (90, 0, 10, "END (0) is before START (90)"),
    (0, 90, -10, "END (90) is after START (0)"),
    (0, 1e6, 0.01, "more than"),
    (float("nan"), 90, 10, "START must be a finite"),
])
def test_turntable_azimuths_refuse(start, end, step, words):
    with pytest.raises(ValueError, match=words.replace("(", r"\(").replace(")", r"\)")):
        animation.turntable_azimuths(start, end, step)


def test_repeats_first():
    assert animation.repeats_first([0, 90, 180, 270, 360])
    assert animation.repeats_first([180, 0, -180])
    assert not animation.repeats_first([180 + 10 * i for i in range(36)])
    assert not animation.repeats_first([10])


# ---------------------------------------------------------------------------- frames


def hills(rows, cols, seed=0):
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:rows, 0:cols]
    return (300 + 80 * np.sin(x / 4.0) * np.cos(y / 5.0) + 30 * np.sin((x + 2 * y) / 6.0)
            + rng.normal(0, 3, (rows, cols)))


def test_oblique_frame_brute_force():
    """The extent is that of every valid cell as the layout draws it, by a loop over cells."""
    z = hills(7, 9)
    z[0, :3] = np.nan  # nodata in a corner: the extent follows the valid cells
    z[:, 8] = np.nan
    along, across, separation, ve, hs = 30.0, 20.0, 0.0, 3.0, 1.0
    origin = (1000.0, 5000.0)
    frame = animation.oblique_frame(z, along, across, separation, ve, hs, origin, (4.0, 3.5),
                                    200.0)
    z_min = np.nanmin(z)
    sep = across / 5.0
    xs, ys = [], []
    for d in range(z.shape[0]):
        for k in range(z.shape[1]):
            if np.isfinite(z[d, k]):
                xs += [origin[0] + k * along, origin[0] + (k + 1) * along]
                ys.append(origin[1] + (d + 0.5) * sep + ve * hs * (z[d, k] - z_min))
    assert frame.extent == pytest.approx((min(xs), min(ys), max(xs), max(ys)), abs=1e-9)
    assert frame.pivot == pytest.approx(
        (origin[0] + 4.0 * along, origin[1] + 3.5 * sep + ve * (200.0 - z_min)), abs=1e-9)


def _layout_points(result):
    return np.vstack([part for stroke in result.strokes for part in stroke.layout_parts])


@pytest.mark.parametrize("view", views.VIEWS)
def test_strokes_stay_inside_the_frame_of_a_side(view):
    z = hills(30, 40, seed=view)
    grid = sketch.Grid(z=z, geotransform=(500000.0, 30.0, 0.0, 4e6, 0.0, -25.0),
                       cell_width=30.0, cell_height=25.0)
    row, col = _ratings(z, 30.0, 25.0)
    params = sketch.SketchParams(view=view)
    result = sketch.sketch(grid, row, col, params)
    z_view = views.to_view(grid.z, view)
    rows = views.profiles_are_rows(view)
    along, across = (30.0, 25.0) if rows else (25.0, 30.0)
    frame = animation.oblique_frame(z_view, along, across, 0.0, 3.0, 1.0, grid.lower_left(),
                                    (z_view.shape[1] / 2, z_view.shape[0] / 2), np.min(z))
    _inside(_layout_points(result), frame.extent)
    # The pivot is the DEM's centre, at its lowest elevation, where the layout draws it.
    x0, y0 = grid.lower_left()
    assert frame.pivot[0] == pytest.approx(x0 + z_view.shape[1] * along / 2)
    assert frame.pivot[1] == pytest.approx(y0 + z_view.shape[0] / 2 * result.separation)


def _ratings(z, width, height):
    from terrain_sketch.core import rating

    valid = np.isfinite(z)
    return rating.rate_dem(z, valid, rating.AREA, width, height, 1.0)


def _inside(points, extent):
    xmin, ymin, xmax, ymax = extent
    assert points[:, 0].min() >= xmin - 1e-6 and points[:, 0].max() <= xmax + 1e-6
    assert points[:, 1].min() >= ymin - 1e-6 and points[:, 1].max() <= ymax + 1e-6
    # ... and the strokes fill most of it (the frame is not merely a safe bound).
    assert np.ptp(points[:, 0]) > 0.6 * (xmax - xmin)
    assert np.ptp(points[:, 1]) > 0.5 * (ymax - ymin)


@pytest.mark.parametrize("az", [30.0, 135.0, 200.0, 315.0])
def test_strokes_stay_inside_the_frame_of_a_rotated_view(az):
    z = hills(30, 36, seed=2)
    gt = (500000.0, 30.0, 0.0, 4e6, 0.0, -30.0)
    grid = sketch.Grid(z=z, geotransform=gt, cell_width=30.0, cell_height=30.0)
    done = azimuth.sketch_rotated(grid, z, np.isfinite(z), sketch.SketchParams(), az)
    rot = done.rotation
    z_view = done.grid.z[::-1]
    centre = animation.rotated_centre(rot.to_dem, rot.shape, rot.dem_shape)
    frame = animation.oblique_frame(z_view, rot.cell_size, rot.cell_size, 0.0, 3.0, 1.0,
                                    grid.lower_left(), centre, np.min(z))
    _inside(_layout_points(done.result), frame.extent)
    # The centre, taken back to the DEM, is the DEM's centre.
    col, row = rot.dem_position(centre[0], rot.shape[0] - centre[1])
    assert (float(col), float(row)) == pytest.approx((36 / 2, 30 / 2), abs=1e-9)


def test_rotated_centre_at_the_cardinal_azimuths_is_the_grid_centre():
    for az in (0.0, 90.0, 180.0, 270.0):
        rot = azimuth.plan((30, 36), (0, 1, 0, 0, 0, -1), 1.0, 1.0, az)
        u, v = animation.rotated_centre(rot.to_dem, rot.shape, rot.dem_shape)
        assert (u, v) == pytest.approx((rot.shape[1] / 2, rot.shape[0] / 2), abs=1e-9)


def test_common_frames_hand_worked():
    frames = [animation.Frame(pivot=(10.0, 0.0), extent=(0.0, -2.0, 30.0, 5.0)),
              animation.Frame(pivot=(100.0, 50.0), extent=(96.0, 49.0, 104.0, 58.0))]
    # Relative to the pivots: left 10 and 4, right 20 and 4 -> 20 either side; below 2 and 1
    # -> 2; above 5 and 8 -> 8.
    assert animation.common_frames(frames) == [(-10.0, -2.0, 30.0, 8.0),
                                               (80.0, 48.0, 120.0, 58.0)]


def test_common_frames_invariants():
    rng = np.random.default_rng(5)
    frames = []
    for _ in range(20):
        px, py = rng.uniform(-1e5, 1e5, 2)
        w0, w1, h0, h1 = rng.uniform(0, 1e3, 4)
        frames.append(animation.Frame((px, py), (px - w0, py - h0, px + w1, py + h1)))
    rects = animation.common_frames(frames)
    sizes = {(round(r[2] - r[0], 6), round(r[3] - r[1], 6)) for r in rects}
    assert len(sizes) == 1  # one size
    for frame, rect in zip(frames, rects):
        px, py = frame.pivot
        assert rect[0] <= frame.extent[0] and rect[1] <= frame.extent[1]  # holds its frame
        assert rect[2] >= frame.extent[2] and rect[3] >= frame.extent[3]
        assert (rect[0] + rect[2]) / 2 == pytest.approx(px)  # the pivot on the centre line
        # ... and at one height on the page in every frame
        assert py - rect[1] == pytest.approx(frames[0].pivot[1] - rects[0][1])


# ---------------------------------------------------------------------------- walk


def test_walk_stations_hand_worked():
    path = [(0.0, 0.0), (100.0, 0.0), (100.0, 100.0)]
    stations = animation.walk_stations(path, 50.0)
    assert [s.distance for s in stations] == [0.0, 50.0, 100.0, 150.0, 200.0]
    assert [s.position for s in stations] == [(0.0, 0.0), (50.0, 0.0), (100.0, 0.0),
                                              (100.0, 50.0), (100.0, 100.0)]
    # Facing along the chord from 25 behind to 25 ahead (clamped to the ends).
    assert [s.behind for s in stations] == [(0.0, 0.0), (25.0, 0.0), (75.0, 0.0),
                                            (100.0, 25.0), (100.0, 75.0)]
    assert [s.ahead for s in stations] == [(25.0, 0.0), (75.0, 0.0), (100.0, 25.0),
                                           (100.0, 75.0), (100.0, 100.0)]
    assert [s.grid_bearing() for s in stations] == pytest.approx([90, 90, 45, 0, 0])


def test_walk_stations_short_path_and_remainder():
    assert len(animation.walk_stations([(0, 0), (30, 40)], 100.0)) == 1  # shorter than spacing
    stations = animation.walk_stations([(0, 0), (30, 40)], 20.0)  # 50 long: 0, 20, 40
    assert [s.distance for s in stations] == [0.0, 20.0, 40.0]
    assert stations[2].position == pytest.approx((24.0, 32.0))
    assert stations[1].grid_bearing() == pytest.approx(math.degrees(math.atan2(3, 4)))
    west = animation.walk_stations([(0, 0), (-10, 0)], 5.0)
    assert west[0].grid_bearing() == pytest.approx(270.0)


@pytest.mark.parametrize("path, spacing, words", [
    ([(0, 0), (0, 0), (0, 0)], 10.0, "no length"),
    ([(0, 0)], 10.0, "at least two points"),
    ([(0, 0), (10, 0)], 0.0, "SPACING must be greater than 0"),
    ([(0, 0), (1e9, 0)], 1.0, "more than"),
])
def test_walk_stations_refuse(path, spacing, words):
    with pytest.raises(ValueError, match=words):
        animation.walk_stations(path, spacing)
