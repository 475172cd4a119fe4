"""Speed and memory of rating and sketching, measured side by side in one run.

Prints a table:
  1. rating a 1000 x 1000 DEM along rows and columns (2000 profiles, area metric) with each
     kernel, against PyPI ``simplification`` (Rust) simplifying the same 2000 profiles at one
     tolerance (ours computes every tolerance at once);
  2. rating a 4000 x 4000 DEM with each kernel, each in a fresh process, with its peak RSS
     against the DEM's size as float64;
  3. a sketch from a cached rating of the 1000 x 1000 DEM (strokes, layout, hidden lines)
     against PyPI ``ridge_map`` drawing the same DEM's 1000 profiles to an SVG;
  4. how rating time grows with size (250 ... 4000 cells a side), with the fitted exponent.
Absolute times depend on the machine and its load; the ratios much less.  Then
bench_end_to_end.py (the algorithms through processing.run, issue 15).

DEMs: a crop of the SRTM tile ../shared/data/real/N44W072.hgt (1000 x 1000) and the Alps
mosaic N43E006_N43E007_mosaic.tif mirrored into 4000 x 4000 when ../shared/data exists;
otherwise seeded synthetic fractal surfaces (said in the output).

Usage: bench_rating.py [--quick] [--against REV]
  --quick        sizes up to 2000, no 4000 x 4000 runs
  --against REV  also time the kernels of git revision REV (its core/, extracted to a
                 temporary folder and imported beside this checkout's) in turn with this
                 checkout's, in this process: what a change to the kernels costs
"""
import importlib
import importlib.util
import io
import json
import os
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
SHARED = REPO.parent / "shared" / "data" / "real"


def _import_checkout():
    """The checkout as the package terrain_sketch, whatever its folder is named (a fresh
    clone need not have run the tests, which link it under build/pkg)."""
    if "terrain_sketch" not in sys.modules:
        spec = importlib.util.spec_from_file_location(
            "terrain_sketch", REPO / "__init__.py", submodule_search_locations=[str(REPO)])
        package = importlib.util.module_from_spec(spec)
        sys.modules["terrain_sketch"] = package
        spec.loader.exec_module(package)


_import_checkout()
from terrain_sketch.core import rating, sketch  # noqa: E402

SPACING = 90.0
REPEAT = 5  # best of, for the 1000 x 1000 timings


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


def mirrored(z, size):
    """z repeated with mirror images to size x size: no seams, real relief everywhere."""
    tile = np.block([[z, z[:, ::-1]], [z[::-1, :], z[::-1, ::-1]]])
    reps = (-(-size // tile.shape[0]), -(-size // tile.shape[1]))
    return np.tile(tile, reps)[:size, :size]


def load_dem(size):
    """(elevations, description) of a size x size DEM."""
    from osgeo import gdal
    small = SHARED / "N44W072.hgt"
    big = SHARED / "N43E006_N43E007_mosaic.tif"
    if size <= 1200 and small.exists():
        dataset = gdal.Open(str(small))  # keep it referenced while its band is read
        z = dataset.GetRasterBand(1).ReadAsArray(0, 0, size, size)
        return z.astype(np.float64), f"SRTM3 {small.name}, {size} x {size} crop"
    if big.exists():
        dataset = gdal.Open(str(big))
        z = dataset.GetRasterBand(1).ReadAsArray().astype(np.float64)
        z[z < -1000] = 0.0  # the mosaic's few voids: sea level, so every cell is rated
        return mirrored(z, size), f"SRTM3 {big.name} mirrored to {size} x {size}"
    return synthetic_dem(size), f"synthetic fractal {size} x {size} (no ../shared/data)"


def best_of(fn, repeat):
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def rate(dem, kernel):
    rating.rate_dem(dem, metric=rating.AREA, row_spacing=SPACING, col_spacing=SPACING,
                    kernel=kernel)


def kernels():
    return ["numpy"] + (["numba"] if rating.numba_available() else [])


def isolated_run(size, kernel):
    """Rate a size x size DEM in a fresh process: seconds, peak RSS and the RSS before."""
    code = f"""
import json, sys, time
sys.path.insert(0, {str(REPO / 'bench')!r})
import bench_rating as b
dem, _ = b.load_dem({size})
if {kernel!r} == "numba":
    b.rate(dem[:50, :50], "numba")  # compile outside the timing
def status(key):
    with open("/proc/self/status") as f:
        return [int(l.split()[1]) for l in f if l.startswith(key)][0]
before = status("VmRSS")
with open("/proc/self/clear_refs", "w") as f:
    f.write("5")  # reset the peak, so building the test DEM does not count
t = time.perf_counter()
b.rate(dem, {kernel!r})
seconds = time.perf_counter() - t
peak = status("VmHWM")
import resource
child_kb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss  # forked shares (NumPy)
print(json.dumps({{"seconds": seconds, "peak_kb": peak, "before_kb": before,
                  "child_kb": child_kb}}))
"""
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True,
                         text=True, env=dict(os.environ, PYTHONWARNINGS="ignore"))
    return json.loads(out.stdout.strip().splitlines()[-1])


def ridge_map_svg(dem, path):
    import matplotlib
    matplotlib.use("Agg")
    from matplotlib.font_manager import FontProperties
    from ridge_map import RidgeMap
    ridges = RidgeMap(bbox=(-72.0, 44.0, -71.17, 44.83), font=FontProperties())
    values = ridges.preprocess(values=dem.copy(), water_ntile=0, lake_flatness=0)
    ax = ridges.plot_map(values=values, label="", kind="gradient", line_color="black",
                         linewidth=0.5)
    ax.figure.savefig(path)
    matplotlib.pyplot.close(ax.figure)


def kernels_of_revision(revision):
    """core.rating of git revision ``revision``, imported as a separate package."""
    folder = Path(tempfile.mkdtemp(prefix="bench-kernels-"))
    archive = subprocess.run(["git", "-C", str(REPO), "archive", revision, "core",
                              "__init__.py"], check=True, capture_output=True).stdout
    with tarfile.open(fileobj=io.BytesIO(archive)) as tar:
        tar.extractall(folder)
    name = "terrain_sketch_" + "".join(c if c.isalnum() else "_" for c in revision)
    spec = importlib.util.spec_from_file_location(
        name, folder / "__init__.py", submodule_search_locations=[str(folder)])
    package = importlib.util.module_from_spec(spec)
    sys.modules[name] = package
    spec.loader.exec_module(package)
    return importlib.import_module(name + ".core.rating")


def compare_with_revision(revision, dem):
    """Each kernel of ``revision`` and of this checkout, in turn, best of 2 * REPEAT: wall
    time and CPU time of the process (all threads; less disturbed than the wall time by the
    other users of a shared machine)."""
    old = kernels_of_revision(revision)
    print(f"\n0. Kernels of {revision} against this checkout, 1000 x 1000 both ways, best of "
          f"{2 * REPEAT}, in turn")
    runs = {}
    for kernel in kernels():
        for label, module in ((revision, old), ("this checkout", rating)):
            if kernel == "numba":
                module.rate_dem(dem[:50, :50], kernel="numba")  # compile outside the timing
            runs[(kernel, label)] = (lambda m=module, k=kernel: m.rate_dem(
                dem, metric=m.AREA, row_spacing=SPACING, col_spacing=SPACING, kernel=k))
    wall = {key: [] for key in runs}
    cpu = {key: [] for key in runs}
    for _ in range(2 * REPEAT):
        for key, fn in runs.items():
            t, c = time.perf_counter(), time.process_time()
            fn()
            wall[key].append(time.perf_counter() - t)
            cpu[key].append(time.process_time() - c)
    for kernel in kernels():
        old_key, new_key = (kernel, revision), (kernel, "this checkout")
        print(f"  {kernel:<6} wall {min(wall[old_key]):.3f} s -> {min(wall[new_key]):.3f} s "
              f"(x {min(wall[new_key]) / min(wall[old_key]):.3f});  CPU "
              f"{min(cpu[old_key]):.3f} s -> {min(cpu[new_key]):.3f} s "
              f"(x {min(cpu[new_key]) / min(cpu[old_key]):.3f})")


def row(name, seconds, reference, note=""):
    print(f"  {name:<44} {seconds:9.3f} {seconds / reference:8.2f}  {note}")


def main():
    quick = "--quick" in sys.argv
    dem, what = load_dem(1000)
    print(f"Terrain Sketch benchmark ({'quick' if quick else 'full'}); "
          f"kernels: {', '.join(kernels())}")
    if "--against" in sys.argv:
        compare_with_revision(sys.argv[sys.argv.index("--against") + 1], dem)
    print(f"\n1. Rating 1000 x 1000 both ways (2000 profiles), best of {REPEAT}, taken in turn. "
          f"DEM: {what}")
    try:
        from simplification.cutil import simplify_coords_vw_idx
    except ImportError:
        sys.exit("PyPI simplification is not installed: run `make bench` (it sets up the venv)")
    x = np.arange(dem.shape[1]) * SPACING
    profiles = [np.ascontiguousarray(np.column_stack((x, p))) for p in dem] + \
               [np.ascontiguousarray(np.column_stack((x, p))) for p in dem.T]
    tolerance = 1000.0 * SPACING

    def peer():
        for coords in profiles:
            simplify_coords_vw_idx(coords, tolerance)

    if "numba" in kernels():
        rate(dem[:50, :50], "numba")  # compile outside the timing
    # In turn rather than one after the other, so that a slow spell of a shared machine
    # falls on all of them.
    runs = {"peer": peer, **{kernel: (lambda k=kernel: rate(dem, k)) for kernel in kernels()}}
    times = {name: [] for name in runs}
    for _ in range(REPEAT):
        for name, fn in runs.items():
            times[name].append(best_of(fn, 1))
    t_peer = min(times["peer"])
    print(f"  {'what':<44} {'seconds':>9} {'x peer':>8}")
    row("simplification (Rust), one tolerance", t_peer, t_peer)
    for kernel in kernels():
        row(f"terrain_sketch {kernel}, all tolerances", min(times[kernel]), t_peer,
            "target <= 3x" if kernel == "numpy" else "target <= 1x")

    print("\n2. Sketch from a cached rating, 1000 x 1000, best of 3")
    row_rating, col_rating = rating.rate_dem(dem, row_spacing=SPACING, col_spacing=SPACING)
    grid = sketch.Grid(z=dem, geotransform=(0.0, SPACING, 0.0, 1000 * SPACING, 0.0, -SPACING),
                       cell_width=SPACING, cell_height=SPACING)
    try:
        import ridge_map  # noqa: F401
        svg = REPO / "build" / "bench_ridge_map.svg"
        svg.parent.mkdir(parents=True, exist_ok=True)
        t_ridge = best_of(lambda: ridge_map_svg(dem, svg), 3)
    except ImportError:
        t_ridge = None
    t_sketch = best_of(lambda: sketch.sketch(grid, row_rating, col_rating,
                                             sketch.SketchParams()), 3)
    print(f"  {'what':<44} {'seconds':>9} {'x peer':>8}")
    if t_ridge:
        row("ridge_map, 1000 profiles to SVG", t_ridge, t_ridge)
        row("terrain_sketch sketch (strokes, layout, hiding)", t_sketch, t_ridge,
            "target < 1x")
    else:
        print(f"  terrain_sketch sketch: {t_sketch:.3f} s (ridge_map not installed)")

    sizes = [250, 500, 1000, 2000] + ([] if quick else [4000])
    print("\n3. Rating time against size (one run each; 4000 in a fresh process)")
    print(f"  {'size':>6} " + " ".join(f"{k + ' s':>10}" for k in kernels()))
    timings = {k: [] for k in kernels()}
    isolated = {}
    for size in sizes:
        z, _ = load_dem(size)
        cells = []
        for kernel in kernels():
            if size >= 4000:
                isolated[kernel] = isolated_run(size, kernel)
                seconds = isolated[kernel]["seconds"]
            else:
                seconds = best_of(lambda: rate(z, kernel), 1)
            timings[kernel].append(seconds)
            cells.append(f"{seconds:10.3f}")
        print(f"  {size:>6} " + " ".join(cells))
    for kernel in kernels():
        exponent = np.polyfit(np.log(sizes[2:]), np.log(timings[kernel][2:]), 1)[0]
        print(f"  {kernel}: time grows as size^{exponent:.2f} (fit over sizes "
              f"{sizes[2]}..{sizes[-1]}; cells grow as size^2)")

    if isolated:
        _, what4 = load_dem(4000)
        dem_mb = 4000 * 4000 * 8 / 2 ** 20
        print(f"\n4. Rating 4000 x 4000 ({what4}); DEM as float64: {dem_mb:.0f} MiB")
        for kernel, r in isolated.items():
            peak = r["peak_kb"] / 1024
            before = r["before_kb"] / 1024
            target = "60" if kernel == "numpy" else "10"
            print(f"  {kernel:<6} {r['seconds']:7.1f} s (target <= {target} s)   peak RSS "
                  f"{peak:6.0f} MiB = {peak / dem_mb:4.1f}x the DEM (target <= 8x), of which "
                  f"{before:.0f} MiB is the interpreter, libraries and the DEM itself")
            if r.get("child_kb"):
                print(f"         and a forked share's process at most {r['child_kb'] / 1024:.0f}"
                      " MiB (counting the pages it shares with the first, the DEM's among them)")


if __name__ == "__main__":
    main()
    # End to end through processing.run (bench_end_to_end.py), in a process of its own: it
    # starts QGIS.
    sys.exit(subprocess.call([sys.executable, str(REPO / "bench" / "bench_end_to_end.py")]
                             + [arg for arg in sys.argv[1:] if arg == "--quick"]))
