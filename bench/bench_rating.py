"""Rating speed against PyPI ``simplification`` (Rust), measured side by side in one run.

Rates a 1000 x 1000 DEM along rows and columns (2000 profiles) and has simplification's
Visvalingam simplify the same 2000 profiles at one tolerance.  Prints both times and the ratio;
absolute times depend on the machine, the ratio much less.

The DEM: a 1000 x 1000 crop of the SRTM tile ../shared/data/real/N44W072.hgt when it exists,
otherwise a seeded synthetic fractal surface (said in the output).
"""
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO / "build" / "pkg"))

from terrain_sketch.core import rating  # noqa: E402

SIZE = 1000
SPACING = 90.0


def synthetic_dem(size, seed=0):
    """Integer elevations of a fractal surface (power-law spectrum, like real relief)."""
    rng = np.random.default_rng(seed)
    fy = np.fft.fftfreq(size)[:, None]
    fx = np.fft.rfftfreq(size)[None, :]
    amp = 1.0 / np.maximum(np.hypot(fx, fy), 1.0 / size) ** 2
    spectrum = amp * np.exp(2j * np.pi * rng.random(amp.shape))
    z = np.fft.irfft2(spectrum, s=(size, size))
    z = (z - z.min()) / (z.max() - z.min()) * 1500.0
    return np.round(z)


def load_dem():
    path = REPO.parent / "shared" / "data" / "real" / "N44W072.hgt"
    if path.exists():
        from osgeo import gdal
        ds = gdal.Open(str(path))
        z = ds.GetRasterBand(1).ReadAsArray(0, 0, SIZE, SIZE).astype(np.float64)
        return z, f"SRTM3 {path.name}, {SIZE} x {SIZE} crop"
    return synthetic_dem(SIZE), f"synthetic fractal {SIZE} x {SIZE} (no ../shared/data)"


def best_of(fn, repeat):
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def main():
    repeat = int(sys.argv[1]) if len(sys.argv) > 1 else 3
    dem, what = load_dem()
    print(f"DEM: {what}; best of {repeat} runs each")
    try:
        from simplification.cutil import simplify_coords_vw_idx
    except ImportError:
        sys.exit("PyPI simplification is not installed: run `make bench` (it sets up the venv)")

    x = np.arange(SIZE) * SPACING
    profiles = [np.ascontiguousarray(np.column_stack((x, p))) for p in dem] + \
               [np.ascontiguousarray(np.column_stack((x, p))) for p in dem.T]
    tolerance = 1000.0 * SPACING  # a mid-range area: about a third of the points survive

    def peer():
        for coords in profiles:
            simplify_coords_vw_idx(coords, tolerance)

    def ours():
        rating.rate_dem(dem, metric=rating.AREA, row_spacing=SPACING, col_spacing=SPACING)

    t_peer = best_of(peer, repeat)
    rows = [("simplification (Rust), 1 tolerance", t_peer)]
    rows.append(("terrain_sketch numpy, all tolerances", best_of(ours, repeat)))
    print(f"{'what':<40} {'seconds':>8} {'x peer':>7}")
    for name, t in rows:
        print(f"{name:<40} {t:8.3f} {t / t_peer:7.2f}")


if __name__ == "__main__":
    main()
