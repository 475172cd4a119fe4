"""What the user waits for: ratecells and sketch through processing.run, outputs written, side
by side with PyPI peers in one run (issue 15).  Part of ``make bench``.

Sections (each figure the best of several runs taken in turn, so that a slow spell of a shared
machine falls on all of them; wall time, and where threads matter the CPU time of the process
and of its forked children):
  E1. ratecells, 1000 x 1000 DEM, numba and NumPy kernels, against PyPI ``simplification``
      simplifying the same 2000 profiles (rows and columns) at one tolerance;
  E2. threads: ratecells and the kernels alone on one thread and on every core, and whether
      the ratings are the same bit for bit (1000 x 1000, and ratecells on 4000 x 4000 in
      strips); "1 thread" is the whole run capped at one thread, writing included; and the
      machine's ceiling: compiled loops that share nothing (one over an array in cache, one
      of arithmetic only), the same work on one thread and then on every core at once, and
      one-thread ratecells runs in separate processes, one after the other and all at once;
  E3. output encodings of the ratings: write time, read time, size (docs/encoding.md);
  E4. sketch 1000 x 1000 from a cached rating, both GeoPackages written, against PyPI
      ``ridge_map`` drawing the same DEM's profiles to an SVG;
  E5. growth: ratecells from 1000 to 16000 cells a side, each in a fresh process: time per
      cell, peak RSS, output size, and the extrapolation to 100,000 x 100,000 cells.
Then every bench/bench_*.py that defines ``bench_section(context)`` (a hook: e.g. the sketch
designer's redraw latency), with context = {"repo", "quick", "dem_1000", "rating_1000", "tmp"}.

DEMs: the SRTM3 tile and the Alps mosaic of ../shared/data when present (as bench_rating.py),
otherwise seeded synthetic fractal surfaces; written as Int16 GeoTIFFs on a 90 m UTM grid.

Usage: bench_end_to_end.py [--quick] [--only E1,E4,...]
  --quick: growth up to 4000 cells a side, fewer repeats.
"""
import importlib.util
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

BENCH = Path(__file__).resolve().parent
REPO = BENCH.parent
sys.path.insert(0, str(BENCH))
import bench_rating  # noqa: E402  (imports the checkout as terrain_sketch)

SPACING = bench_rating.SPACING
EPSG = 32619
KEYS = ("POS_PARALLEL", "POS_ORTHOGONAL", "NEG_ORTHOGONAL", "NEG_PARALLEL")


def cpu_seconds():
    """CPU time of this process and of its children that have ended: the NumPy kernel rates
    shares in forked children, whose time time.process_time() leaves out."""
    times = os.times()
    return times.user + times.system + times.children_user + times.children_system


# ---------------------------------------------------------------------------------- QGIS

def start_qgis():
    os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
    sys.path.append("/usr/share/qgis/python/plugins")
    from qgis.core import QgsApplication
    app = QgsApplication([], False)
    app.initQgis()
    from processing.core.Processing import Processing
    Processing.initialize()
    from terrain_sketch.provider import TerrainSketchProvider
    provider = TerrainSketchProvider()
    QgsApplication.processingRegistry().addProvider(provider)
    return app, provider


def run_alg(algorithm, parameters, env=None, log=None):
    """processing.run with environment variables set for the run; (seconds, CPU seconds).
    log: a list that gets the algorithm's log lines."""
    import processing
    from qgis.core import QgsProcessingFeedback

    class Feedback(QgsProcessingFeedback):
        def pushInfo(self, info):  # noqa: N802 (QGIS's name)
            if log is not None:
                log.append(info)

    saved = {key: os.environ.get(key) for key in (env or {})}
    os.environ.update(env or {})
    try:
        wall, cpu = time.perf_counter(), cpu_seconds()
        processing.run(algorithm, parameters, feedback=Feedback())
        return time.perf_counter() - wall, cpu_seconds() - cpu
    finally:
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


def in_turn(runs, repeat):
    """{name: (best wall, best CPU, median wall)} of ``runs`` ({name: fn -> (wall, cpu)}),
    taken in turn."""
    times = {name: [] for name in runs}
    for _ in range(repeat):
        for name, fn in runs.items():
            times[name].append(fn())
    return {name: (min(t[0] for t in ts), min(t[1] for t in ts),
                   float(np.median([t[0] for t in ts]))) for name, ts in times.items()}


# ---------------------------------------------------------------------------------- DEMs

def write_dem(path, z):
    from osgeo import gdal, osr
    height, width = z.shape
    ds = gdal.GetDriverByName("GTiff").Create(str(path), width, height, 1, gdal.GDT_Int16,
                                              ["TILED=YES", "COMPRESS=DEFLATE"])
    ds.SetGeoTransform((500000.0, SPACING, 0.0, 5000000.0, 0.0, -SPACING))
    srs = osr.SpatialReference()
    srs.ImportFromEPSG(EPSG)
    ds.SetProjection(srs.ExportToWkt())
    ds.GetRasterBand(1).WriteArray(np.round(z).astype(np.int16))
    ds = None
    return str(path)


def write_big_dem(path, size):
    """A size x size Int16 DEM written in strips (the Alps mosaic mirrored, or a synthetic
    surface tiled with mirrors), so that making it never holds the whole grid."""
    from osgeo import gdal, osr
    base, what = bench_rating.load_dem(min(size, 2000) if size > 2000 else size)
    if size <= base.shape[0]:
        return write_dem(path, base[:size, :size]), what
    tile = np.block([[base, base[:, ::-1]], [base[::-1, :], base[::-1, ::-1]]]).astype(np.int16)
    th, tw = tile.shape
    ds = gdal.GetDriverByName("GTiff").Create(str(path), size, size, 1, gdal.GDT_Int16,
                                              ["TILED=YES", "COMPRESS=DEFLATE", "BIGTIFF=YES"])
    ds.SetGeoTransform((500000.0, SPACING, 0.0, 5000000.0, 0.0, -SPACING))
    srs = osr.SpatialReference()
    srs.ImportFromEPSG(EPSG)
    ds.SetProjection(srs.ExportToWkt())
    band = ds.GetRasterBand(1)
    cols = np.arange(size) % tw
    for r0 in range(0, size, 1024):
        rows = np.arange(r0, min(size, r0 + 1024)) % th
        band.WriteArray(tile[rows][:, cols], 0, r0)
    ds = None
    return str(path), f"{what}, mirrored to {size} x {size}"


def ratecells_parameters(dem, out):
    return {"INPUT": dem, "BAND": 1, "METRIC": 0, "Z_FACTOR": 1.0, "OUTPUT": str(out)}


def sketch_parameters(dem, rating, strokes, layout):
    params = {"INPUT": dem, "BAND": 1, "METRIC": 0, "Z_FACTOR": 1.0, "RATING": rating,
              "VIEW": 0, "TOLERANCE_MODE": 0}
    for i, key in enumerate(KEYS):
        params.update({"DRAW_" + key: True, "TOL_" + key: (2.5, 0.9, 1.0, 1.3)[i],
                       "EXTEND_LEFT_" + key: (2, 0, 1, 2)[i],
                       "EXTEND_RIGHT_" + key: (2, 1, 0, 2)[i]})
    params.update({"SIMPLIFY_METHOD": 0, "SIMPLIFY_TOLERANCE": 0.0, "VERTICAL_EXAGGERATION": 3.0,
                   "PROFILE_SEPARATION": 0.0, "HORIZON": True, "OUTPUT_STROKES": str(strokes),
                   "OUTPUT_LAYOUT": str(layout)})
    return params


def read_bands(path):
    from osgeo import gdal
    ds = gdal.Open(str(path))
    return [ds.GetRasterBand(b).ReadAsArray() for b in (1, 2)]


def same_bits(a, b):
    return all(np.array_equal(x.view(np.int64), y.view(np.int64)) for x, y in zip(a, b))


def line(name, seconds, reference=None, note="", cpu=None):
    ratio = f"{seconds / reference:8.2f}" if reference else " " * 8
    cpu_text = f"{cpu:8.3f}" if cpu is not None else " " * 8
    print(f"  {name:<50} {seconds:8.3f} {cpu_text} {ratio}  {note}", flush=True)


def header(what="x peer"):
    print(f"  {'what':<50} {'wall s':>8} {'CPU s':>8} {what:>8}")


# ---------------------------------------------------------------------------------- sections

def e1_ratecells(ctx):
    from simplification.cutil import simplify_coords_vw_idx
    dem = ctx["dem_array"]
    x = np.arange(dem.shape[1]) * SPACING
    profiles = [np.ascontiguousarray(np.column_stack((x, p))) for p in dem] + \
               [np.ascontiguousarray(np.column_stack((x, p))) for p in dem.T]

    def peer():
        wall, cpu = time.perf_counter(), cpu_seconds()
        for coords in profiles:
            simplify_coords_vw_idx(coords, 1000.0 * SPACING)
        return time.perf_counter() - wall, cpu_seconds() - cpu

    out = Path(ctx["tmp"])
    runs = {"peer": peer}
    for kernel in bench_rating.kernels():
        runs[kernel] = (lambda k=kernel: run_alg(
            "terrainsketch:ratecells", ratecells_parameters(ctx["dem_1000"], out / f"r_{k}.tif"),
            {"TERRAIN_SKETCH_KERNEL": k}))
        runs[kernel]()  # compile / warm the caches outside the timing
    repeat = 2 * ctx["repeat"] - 1  # the machine's speed changes within a round: more
    best = in_turn(runs, repeat)
    print(f"\nE1. ratecells 1000 x 1000 through processing.run, GeoTIFF written, best of "
          f"{repeat} in turn (and the ratio of the medians); DEM: {ctx['dem_what']}")
    header()
    line("simplification (Rust), 2000 profiles, one tolerance", *best["peer"][:1],
         best["peer"][0], cpu=best["peer"][1])
    for kernel, target in (("numba", "<= 1.0x"), ("numpy", "<= 2.5x")):
        if kernel in best:
            line(f"ratecells, {kernel} kernel, every tolerance", best[kernel][0],
                 best["peer"][0], f"target {target}; of medians "
                 f"{best[kernel][2] / best['peer'][2]:.2f}x", cpu=best[kernel][1])
    ctx["rating_1000"] = str(out / ("r_numba.tif" if "numba" in best else "r_numpy.tif"))


def e2_threads(ctx):
    from terrain_sketch.core import forking, rating
    cores = rating.available_cores()
    out = Path(ctx["tmp"])
    dem = ctx["dem_array"]
    runs = {}
    for kernel in bench_rating.kernels():
        for threads in sorted({1, cores}):
            runs[(kernel, threads, "ratecells")] = (lambda k=kernel, t=threads: run_alg(
                "terrainsketch:ratecells",
                ratecells_parameters(ctx["dem_1000"], out / f"t_{k}_{t}.tif"),
                {"TERRAIN_SKETCH_KERNEL": k, "TERRAIN_SKETCH_THREADS": str(t)}))

            def kernel_alone(k=kernel, t=threads):
                wall, cpu = time.perf_counter(), cpu_seconds()
                rating.rate_dem(dem, row_spacing=SPACING, col_spacing=SPACING, kernel=k,
                                threads=t)
                return time.perf_counter() - wall, cpu_seconds() - cpu
            runs[(kernel, threads, "kernel")] = kernel_alone
    repeat = 2 * ctx["repeat"] - 1  # the machine's speed changes within a round: more
    best = in_turn(runs, repeat)
    print(f"\nE2. One thread against every core ({cores}), 1000 x 1000, best of {repeat} in "
          f"turn; speed-ups of the best times and of the medians (one thread: the whole run "
          f"capped at one thread, writing included)")
    header("x 1 thr")
    for kernel in bench_rating.kernels():
        same = same_bits(read_bands(out / f"t_{kernel}_1.tif"),
                         read_bands(out / f"t_{kernel}_{cores}.tif"))
        for what in ("kernel", "ratecells"):
            one, one_median = best[(kernel, 1, what)][0], best[(kernel, 1, what)][2]
            for threads in sorted({1, cores}):
                wall, cpu, median = best[(kernel, threads, what)]
                note = ""
                if threads == cores and threads > 1:
                    note = (f"speed-up {one / wall:.2f}x, of medians {one_median / median:.2f}x"
                            " (target >= 1.7x)")
                    if what == "ratecells":
                        note += "; ratings bit-identical" if same else "; RATINGS DIFFER"
                unit = "thread(s)"
                if kernel == "numpy" and threads > 1 and forking.available():
                    unit = "processes"  # core/forking.py
                line(f"{what} {kernel}, {threads} {unit}", wall, one, note, cpu=cpu)
    if cores < 2 or "numba" not in bench_rating.kernels():
        return
    print(f"  the machine's ceiling, best of {repeat} in turn (no Terrain Sketch code):")
    for name, speed_up in machine_ceiling(cores, repeat).items():
        print(f"    {name:<58} speed-up {speed_up[0]:.2f}x, of medians {speed_up[1]:.2f}x")
    speed_up = separate_processes(ctx["dem_1000"], out, cores, repeat)
    print(f"    {'ratecells numba on one thread, ' + str(cores) + ' processes at once':<58} "
          f"speed-up {speed_up[0]:.2f}x, of medians {speed_up[1]:.2f}x (no threads share "
          f"a process)", flush=True)
    if ctx["quick"]:
        return
    # A DEM of many strips: reading ahead, rating and writing overlap strip by strip.
    size = 4000
    dem_big, what = write_big_dem(out / f"threads_{size}.tif", size)
    runs = {threads: (lambda t=threads: run_alg(
        "terrainsketch:ratecells", ratecells_parameters(dem_big, out / f"big_{t}.tif"),
        {"TERRAIN_SKETCH_KERNEL": "numba", "TERRAIN_SKETCH_THREADS": str(t)}))
        for threads in (1, cores)}
    best = in_turn(runs, ctx["repeat"])
    same = same_bits(read_bands(out / "big_1.tif"), read_bands(out / f"big_{cores}.tif"))
    print(f"  ratecells numba, {size} x {size} ({what}), in strips, best of {ctx['repeat']} "
          f"in turn:")
    one = best[1][0]
    line(f"ratecells numba {size}^2, 1 thread(s)", one, one, cpu=best[1][1])
    line(f"ratecells numba {size}^2, {cores} thread(s)", best[cores][0], one,
         f"speed-up {one / best[cores][0]:.2f}x, of medians {best[1][2] / best[cores][2]:.2f}x"
         f" (target >= 1.7x); " + ("ratings bit-identical" if same else "RATINGS DIFFER"),
         cpu=best[cores][1])
    for path in (dem_big, out / "big_1.tif", out / f"big_{cores}.tif"):
        os.remove(path)


def machine_ceiling(cores, repeat):
    """{what: (speed-up of the best times, of the medians)} of ``cores`` threads at once over
    one thread doing the same work in turn, on compiled loops that share nothing and release
    the GIL: what spreading the rating over the cores can give here at most."""
    import threading

    import numba

    @numba.njit(nogil=True)
    def summing(a, rounds):  # reads an array that stays in the core's cache
        total = 0.0
        for _ in range(rounds):
            for i in range(a.size):
                total += a[i]
        return total

    @numba.njit(nogil=True)
    def arithmetic(n):  # touches no memory at all
        total = 0.0
        for i in range(n):
            total += (i % 7) * 0.5
        return total

    arrays = [np.ones(1 << 14) for _ in range(cores)]  # 128 KiB each
    summing(arrays[0], 1)  # compiled outside the timing
    arithmetic(1)
    works = {"a compiled loop summing 128 KiB (in the core's cache)":
             [lambda a=a: summing(a, 3000) for a in arrays],
             "a compiled loop of arithmetic only": [lambda: arithmetic(100_000_000)] * cores}

    def at_once(fns):
        threads = [threading.Thread(target=fn) for fn in fns]
        wall = time.perf_counter()
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join()
        return time.perf_counter() - wall

    result = {}
    for name, fns in works.items():
        one, every = [], []
        for _ in range(repeat):
            one.append(sum(at_once([fn]) for fn in fns))
            every.append(at_once(fns))
        result[name] = _speed_up(one, every)
    return result


def _speed_up(one, every):
    """(of the best times, of the medians) of times ``one`` over times ``every``."""
    return min(one) / min(every), float(np.median(one) / np.median(every))


SEPARATE_CODE = """
import json, os, sys, time
sys.path.insert(0, {bench!r})
import bench_end_to_end as b
app, provider = b.start_qgis()
parameters = b.ratecells_parameters({dem!r}, {out!r})
env = dict(TERRAIN_SKETCH_KERNEL="numba", TERRAIN_SKETCH_THREADS="1")
b.run_alg("terrainsketch:ratecells", parameters, env)  # loads the compiled kernel
print("TS ready", flush=True)
for _ in sys.stdin:
    start = time.monotonic()
    b.run_alg("terrainsketch:ratecells", parameters, env)
    print("TS", json.dumps([start, time.monotonic()]), flush=True)
os._exit(0)
"""


def separate_processes(dem, out, cores, repeat, deadline=900.0):
    """(speed-up of the best times, of the medians) of ``cores`` one-thread ratecells runs of
    ``dem``, each in a process of its own, all at once, over the same runs one after the
    other: the ceiling of this very work on this machine, with nothing shared but the
    machine (no GIL, no allocator, no GDAL cache).  Each process has started QGIS and run
    once before the timing.  After ``deadline`` seconds the processes are killed and the
    section fails with what they printed last."""
    import threading

    processes, logs, late = [], [], threading.Event()

    def answer(i):  # the next line process i prints for this benchmark
        for text in processes[i].stdout:
            if text.startswith("TS "):
                return text[3:].strip()
        logs[i].seek(0)
        why = f"killed after {deadline:.0f} s" if late.is_set() else "ended early"
        raise RuntimeError(f"a benchmark process of E2 {why}: {logs[i].read()[-800:]}")

    def run(chosen):  # (start, end) of each, on the system-wide monotonic clock
        for i in chosen:
            processes[i].stdin.write("run\n")
            processes[i].stdin.flush()
        return [json.loads(answer(i)) for i in chosen]

    def kill_all():
        for process in processes:
            process.kill()

    def too_late():
        late.set()
        kill_all()

    watchdog = threading.Timer(deadline, too_late)
    watchdog.start()
    try:
        for i in range(cores):
            logs.append(tempfile.TemporaryFile("w+"))
            processes.append(subprocess.Popen(
                [sys.executable, "-c", SEPARATE_CODE.format(
                    bench=str(BENCH), dem=dem, out=str(Path(out) / f"separate_{i}.tif"))],
                stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=logs[-1], text=True,
                env=dict(os.environ, PYTHONWARNINGS="ignore")))
        for i in range(cores):
            if answer(i) != "ready":
                raise RuntimeError("a benchmark process of E2 did not start")
        one, every = [], []
        for _ in range(repeat):
            one.append(sum(end - start for i in range(cores) for start, end in run([i])))
            times = run(range(cores))
            every.append(max(end for _, end in times) - min(start for start, _ in times))
    finally:
        watchdog.cancel()
        kill_all()
        for process in processes:
            process.communicate()  # and close its pipes
        for log in logs:
            log.close()
    return _speed_up(one, every)


def e3_encodings(ctx):
    from osgeo import gdal
    rows, cols = read_bands(ctx["rating_1000"])
    height, width = rows.shape
    cases = [("none", [])]
    cases += [(f"DEFLATE, predictor {p}", ["COMPRESS=DEFLATE", f"PREDICTOR={p}"])
              for p in (1, 3)]
    cases += [("DEFLATE level 1, predictor 3", ["COMPRESS=DEFLATE", "PREDICTOR=3", "ZLEVEL=1"]),
              ("LZW, predictor 3", ["COMPRESS=LZW", "PREDICTOR=3"])]
    cases += [(f"ZSTD level 1, predictor {p}", ["COMPRESS=ZSTD", "ZSTD_LEVEL=1", f"PREDICTOR={p}"])
              for p in (1, 2, 3)]
    cases += [("ZSTD level 9, predictor 3", ["COMPRESS=ZSTD", "ZSTD_LEVEL=9", "PREDICTOR=3"]),
              ("LERC lossless (MAX_Z_ERROR=0)", ["COMPRESS=LERC", "MAX_Z_ERROR=0"]),
              ("LERC_ZSTD lossless", ["COMPRESS=LERC_ZSTD", "MAX_Z_ERROR=0"])]
    base = ["TILED=YES", "INTERLEAVE=BAND", "BLOCKXSIZE=256", "BLOCKYSIZE=256"]
    path = str(Path(ctx["tmp"]) / "encoding.tif")
    print(f"\nE3. Writing the 2-band Float64 ratings of 1000 x 1000 cells (GTiff, 256 tiles), "
          f"best of {ctx['repeat']}")
    print(f"  {'encoding':<34} {'threads':>8} {'write s':>8} {'read s':>8} {'MB':>7}  lossless")
    for name, options in cases:
        for threads in (["1"] if name == "none" else ["1", "ALL_CPUS"]):
            writes, reads = [], []
            for _ in range(ctx["repeat"]):
                if os.path.exists(path):
                    os.remove(path)
                t = time.perf_counter()
                ds = gdal.GetDriverByName("GTiff").Create(
                    path, width, height, 2, gdal.GDT_Float64,
                    base + options + [f"NUM_THREADS={threads}"])
                ds.GetRasterBand(1).WriteArray(rows)
                ds.GetRasterBand(2).WriteArray(cols)
                ds.FlushCache()
                ds = None
                writes.append(time.perf_counter() - t)
                t = time.perf_counter()
                back = read_bands(path)
                reads.append(time.perf_counter() - t)
            print(f"  {name:<34} {threads:>8} {min(writes):8.3f} {min(reads):8.3f} "
                  f"{os.path.getsize(path) / 1e6:7.2f}  {same_bits(back, (rows, cols))}",
                  flush=True)


def e4_sketch(ctx):
    out = Path(ctx["tmp"])
    params = sketch_parameters(ctx["dem_1000"], ctx["rating_1000"], out / "strokes.gpkg",
                               out / "layout.gpkg")
    runs = {"sketch": lambda: run_alg("terrainsketch:sketch", params)}
    try:
        import ridge_map  # noqa: F401

        def peer():
            wall, cpu = time.perf_counter(), cpu_seconds()
            bench_rating.ridge_map_svg(ctx["dem_array"], out / "ridge_map.svg")
            return time.perf_counter() - wall, cpu_seconds() - cpu
        runs["peer"] = peer
    except ImportError:
        pass
    for fn in runs.values():
        fn()  # warm up
    repeat = ctx["repeat"] + 2  # the spread between runs here is wide: more of them
    best = in_turn(runs, repeat)
    print(f"\nE4. sketch 1000 x 1000 from a cached rating through processing.run, both "
          f"GeoPackages written, best of {repeat} in turn")
    header()
    peer = best.get("peer", (None,))[0]
    if peer:
        line("ridge_map, 1000 profiles to an SVG", peer, peer, cpu=best["peer"][1])
    line("sketch (defaults: thesis shares, from the south)", best["sketch"][0], peer,
         "target <= 0.5x" if peer else "(ridge_map not installed)", cpu=best["sketch"][1])


GROWTH_CODE = """
import json, os, sys, time
sys.path.insert(0, {bench!r})
import bench_end_to_end as b
app, provider = b.start_qgis()
warm = b.write_dem({warm!r}, b.np.arange(2500.0).reshape(50, 50) % 97)
b.run_alg("terrainsketch:ratecells", b.ratecells_parameters(warm, {warm!r} + ".r.tif"))
def status(key):
    with open("/proc/self/status") as f:
        return [int(l.split()[1]) for l in f if l.startswith(key)][0]
before = status("VmRSS")
with open("/proc/self/clear_refs", "w") as f:
    f.write("5")
log = []
wall, cpu = b.run_alg("terrainsketch:ratecells", b.ratecells_parameters({dem!r}, {out!r}),
                      log=log)
where = [line for line in log if line.startswith("Read the DEM")]
print(json.dumps({{"seconds": wall, "cpu": cpu, "peak_kb": status("VmHWM"), "before_kb": before,
                  "where": where[0] if where else ""}}))
"""


def e5_growth(ctx):
    from terrain_sketch.core import rating
    sizes = [1000, 2000, 4000] + ([] if ctx["quick"] else [8000, 16000])
    print("\nE5. ratecells against size, numba kernel, each in a fresh process (QGIS started "
          "and a 50 x 50 DEM rated first, not timed); streamed in strips")
    print(f"  {'size':>6} {'cells':>12} {'wall s':>8} {'CPU s':>8} {'ns/cell':>8} "
          f"{'CPU ns/cell':>11} {'peak RSS MiB':>13} {'RSS before':>11} {'output MB':>10}")
    per_cell = []
    for size in sizes:
        dem = Path(ctx["tmp"]) / f"growth_{size}.tif"
        out = Path(ctx["tmp"]) / f"growth_{size}_rating.tif"
        path, what = write_big_dem(dem, size)
        code = GROWTH_CODE.format(bench=str(BENCH), dem=path, out=str(out),
                                  warm=str(Path(ctx["tmp"]) / "warm.tif"))
        done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                              env=dict(os.environ, PYTHONWARNINGS="ignore"))
        if done.returncode != 0:
            print(f"  {size:>6} failed: {done.stderr[-500:]}")
            break
        r = json.loads(done.stdout.strip().splitlines()[-1])
        cells = size * size
        per_cell.append(r["seconds"] / cells)
        print(f"  {size:>6} {cells:>12,} {r['seconds']:8.2f} {r['cpu']:8.2f} "
              f"{1e9 * r['seconds'] / cells:8.1f} {1e9 * r['cpu'] / cells:11.1f} "
              f"{r['peak_kb'] / 1024:13.0f} {r['before_kb'] / 1024:11.0f} "
              f"{os.path.getsize(out) / 1e6:10.1f}", flush=True)
        print(f"         log: {r['where']}", flush=True)
        os.remove(dem)
        os.remove(out)
    if per_cell:
        cores = rating.available_cores()
        mosaic = 1e10 * per_cell[-1]
        print(f"  DEMs: {what.split(',')[0]} ...; {cores} cores here.  100,000 x 100,000 "
              f"cells at the largest size's rate: {mosaic / 60:.0f} min on this machine, "
              f"{mosaic * cores / 16 / 60:.0f} min on 16 cores if reading, rating and writing "
              f"all scaled with the cores (they do not: see docs/performance.md)")


def hooks(ctx):
    for path in sorted(BENCH.glob("bench_*.py")):
        if path.name in ("bench_rating.py", "bench_end_to_end.py"):
            continue
        spec = importlib.util.spec_from_file_location(path.stem, path)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        if hasattr(module, "bench_section"):
            print(f"\n{path.name}:")
            module.bench_section(ctx)


SECTIONS = {"E1": e1_ratecells, "E2": e2_threads, "E3": e3_encodings, "E4": e4_sketch,
            "E5": e5_growth}


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    quick = "--quick" in argv
    only = None
    if "--only" in argv:
        only = argv[argv.index("--only") + 1].split(",")
    app, provider = start_qgis()
    with tempfile.TemporaryDirectory(prefix="terrain-sketch-bench-") as tmp:
        dem, what = bench_rating.load_dem(1000)
        ctx = {"repo": str(REPO), "quick": quick, "tmp": tmp, "repeat": 3 if quick else 5,
               "dem_array": np.round(dem), "dem_what": what,
               "dem_1000": write_dem(Path(tmp) / "dem1000.tif", dem)}
        print(f"\nEnd to end (bench_end_to_end.py, {'quick' if quick else 'full'}), "
              f"kernels: {', '.join(bench_rating.kernels())}")
        if only and "E1" not in only:
            e1 = dict(ctx, repeat=1)
            with open(os.devnull, "w") as devnull:
                stdout, sys.stdout = sys.stdout, devnull
                try:
                    e1_ratecells(e1)  # the rating the later sections read
                finally:
                    sys.stdout = stdout
            ctx["rating_1000"] = e1["rating_1000"]
        for key, section in SECTIONS.items():
            if only is None or key in only:
                section(ctx)
        if only is None:
            hooks(ctx)
    del provider, app


if __name__ == "__main__":
    main()
