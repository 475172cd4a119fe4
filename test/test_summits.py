"""core.summits against a brute force written from the definition: flat regions found by
flood fill, a summit where every neighbour is lower, and its col as the highest threshold t at
which the region of cells >= t around it reaches higher ground (one flood fill per t).

Small integer DEMs with many flats and ties, with nodata; the numba and the plain Python
kernels give the same numbers; the terrainsketch:summits algorithm on a real DEM.
"""
from collections import deque

import numpy as np
import pytest

STEPS = [(-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)]


def neighbours(r, c, shape):
    for dr, dc in STEPS:
        nr, nc = r + dr, c + dc
        if 0 <= nr < shape[0] and 0 <= nc < shape[1]:
            yield nr, nc


def flood(start, allowed):
    seen = {start}
    todo = deque([start])
    while todo:
        r, c = todo.popleft()
        for n in neighbours(r, c, allowed.shape):
            if allowed[n] and n not in seen:
                seen.add(n)
                todo.append(n)
    return seen


def brute_summits(z, valid):
    """{(row, col) of the representative: prominence} by the definition."""
    flats, flat_of = [], {}
    for r in range(z.shape[0]):
        for c in range(z.shape[1]):
            if valid[r, c] and (r, c) not in flat_of:
                region = flood((r, c), valid & (z == z[r, c]))
                for cell in region:
                    flat_of[cell] = len(flats)
                flats.append(sorted(region))  # row-major: the first is the representative
    top = max((z[f[0]], -(f[0][0] * z.shape[1] + f[0][1]), i) for i, f in enumerate(flats))[2]
    lowest = z[valid].min()
    levels = np.unique(z[valid])[::-1]
    out = {}
    for i, flat in enumerate(flats):
        h = z[flat[0]]
        around = {n for cell in flat for n in neighbours(*cell, z.shape)} - set(flat)
        if any(valid[n] and z[n] >= h for n in around):
            continue  # not a summit
        rep = flat[0]

        def higher(cell):
            other = flats[flat_of[cell]][0]
            return z[cell] > h or (z[cell] == h and other < rep)

        col = None
        for t in levels[levels < h]:
            region = flood(rep, valid & (z >= t))
            if any(higher(cell) for cell in region):
                col = t
                break
        if i == top:
            prominence = h - lowest
        elif col is None:  # cut off from higher ground by nodata
            prominence = h - min(z[cell] for cell in flood(rep, valid))
        else:
            prominence = h - col
        if prominence > 0:
            out[rep] = prominence
    return out


def small_dems():
    rng = np.random.default_rng(42)
    for n in range(40):
        rows, cols = rng.integers(4, 13, 2)
        levels = int(rng.integers(2, 7))
        z = rng.integers(0, levels, (rows, cols)).astype(float)
        valid = np.ones(z.shape, bool)
        if n % 2:
            valid &= rng.random(z.shape) > 0.2
        yield f"dem{n}", z, valid
    y, x = np.mgrid[0:14, 0:15]
    z = np.round(20 * np.sin(x / 2.0) * np.cos(y / 3.0) + 0.5 * x)
    yield "waves", z, np.ones(z.shape, bool)
    z = np.zeros((6, 7))
    z[1:3, 1:4] = 5  # a flat summit of 6 cells
    z[4, 5] = 5  # an equal one, separated by a col of 0
    yield "flat-and-twin", z, np.ones(z.shape, bool)
    # two regions cut apart by a nodata band: the highest summit (10, west) is measured from
    # the DEM's lowest cell (1, east); the east's own top (7) from the east's lowest cell
    z = np.array([[2, 3, 0, 4, 5],
                  [3, 10, 0, 7, 4],
                  [2, 3, 0, 1, 4]], dtype=float)
    valid = z > 0
    yield "islands", z, valid


@pytest.mark.parametrize("compiled", [False, True], ids=["python", "numba"])
@pytest.mark.parametrize("name, z, valid", list(small_dems()), ids=lambda v: v
                         if isinstance(v, str) else "")
def test_prominence_equals_brute_force(name, z, valid, compiled):
    from terrain_sketch.core import summits

    if compiled and summits._compiled_kernel is None:
        pytest.skip("numba is not installed")
    want = brute_summits(z, valid)
    got = summits.prominences(np.where(valid, z, np.nan), valid, compiled=compiled)
    found = {(int(r), int(c)): got[r, c] for r, c in zip(*np.nonzero(np.isfinite(got)))}
    assert found == want
    assert not np.isfinite(got[~valid]).any()


def test_flat_summit_and_equal_twin():
    from terrain_sketch.core import summits

    z = np.zeros((6, 7))
    z[1:3, 1:4] = 5
    z[4, 5] = 5
    got = summits.summits(z)
    # the flat one is first in row-major order: it is "the highest", 5 above the lowest cell;
    # its twin's col is 0 (every path to it crosses the zeros)
    assert [(int(r), int(c)) for r, c in zip(got.row, got.col)] == [(1, 1), (4, 5)]
    assert list(got.prominence) == [5.0, 5.0] and list(got.rank) == [1, 2]


def test_regions_cut_off_by_nodata():
    from terrain_sketch.core import summits

    z, valid = [(z, v) for name, z, v in small_dems() if name == "islands"][0]
    got = summits.summits(np.where(valid, z, np.nan), valid)
    assert [(int(r), int(c), p) for r, c, p in zip(got.row, got.col, got.prominence)] == [
        (1, 1, 9.0), (1, 3, 6.0)]


def test_min_prominence_rank_and_z_factor():
    from terrain_sketch.core import summits

    y, x = np.mgrid[0:40, 0:50]
    z = np.round(300 + 80 * np.sin(x / 5.0) * np.cos(y / 6.0) + 40 * np.sin((x + y) / 7.0))
    every = summits.summits(z)
    assert every.prominence[0] == z.max() - z.min()
    assert np.all(np.diff(every.prominence) <= 0)
    assert list(every.rank) == list(range(1, every.rank.size + 1))
    high = summits.summits(z, min_prominence=50.0)
    assert set(zip(high.row, high.col)) == {
        (r, c) for r, c, p in zip(every.row, every.col, every.prominence) if p >= 50.0}
    feet = summits.summits(z, z_factor=0.3048, min_prominence=50.0 * 0.3048)
    np.testing.assert_array_equal(feet.row, high.row)
    np.testing.assert_allclose(feet.prominence, high.prominence * 0.3048)
    np.testing.assert_allclose(feet.elevation, z[high.row, high.col] * 0.3048)


def test_kernels_agree_on_a_real_dem(shared_data):
    from osgeo import gdal

    from terrain_sketch.core import summits

    if summits._compiled_kernel is None:
        pytest.skip("numba is not installed")
    z = gdal.Open(str(shared_data / "real" / "sanfranciscos.dem")).ReadAsArray().astype(float)
    z = z[100:220, 80:200]
    valid = z > -32767
    a = summits.prominences(z, valid, compiled=False)
    b = summits.prominences(z, valid, compiled=True)
    np.testing.assert_array_equal(a, b)
    assert np.isfinite(a).sum() > 10
