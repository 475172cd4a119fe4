"""Speed of terrainsketch:panorama end to end, with the time of each stage.

The issue's case: 360 degrees at 0.05 degrees out to 100 km on the 3" Alps mosaic
../shared/data/real/N43E006_N43E007_mosaic.tif, from the Cime du Cheiron (1758 m), through
processing.run with both outputs written to GeoPackages.  Prints, per run, the wall-clock time
end to end and of each stage the algorithm reports (sampling, rating, hidden lines, strokes,
writing; 'other' is the rest: reading the DEM, checks, the view record, styling), the process's
CPU time, and the machine's load (the 1-minute load average before and after: this 2-core
machine is shared, and a load above 2 means other processes took CPU from the run).  The first
run in a process also loads the compiled kernels; the best of the others is what a user waits
for on repeated runs.

Usage: bench_panorama.py [--runs N] [--dem PATH] [--step DEGREES] [--distance METRES]
"""
import argparse
import importlib.util
import json
import os
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
STAGES = ("sampling", "rating", "hidden lines", "strokes", "writing")
CHEIRON = "6.969166666666667,43.815 [EPSG:4326]"


def _import_checkout():
    if "terrain_sketch" not in sys.modules:
        spec = importlib.util.spec_from_file_location(
            "terrain_sketch", REPO / "__init__.py", submodule_search_locations=[str(REPO)])
        package = importlib.util.module_from_spec(spec)
        sys.modules["terrain_sketch"] = package
        spec.loader.exec_module(package)


def default_dem():
    for base in (REPO.parent / "shared" / "data", os.environ.get("TERRAIN_SKETCH_SHARED_DATA")):
        if base and (Path(base) / "real" / "N43E006_N43E007_mosaic.tif").exists():
            return Path(base) / "real" / "N43E006_N43E007_mosaic.tif"
    return None


def load():
    with open("/proc/loadavg") as handle:
        return float(handle.read().split()[0])


def main(argv):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--dem", default=None)
    ap.add_argument("--step", type=float, default=0.05)
    ap.add_argument("--distance", type=float, default=100000.0)
    args = ap.parse_args(argv)
    dem = Path(args.dem) if args.dem else default_dem()
    if dem is None or not dem.exists():
        print("bench_panorama: the Alps mosaic (../shared/data/real/N43E006_N43E007_mosaic.tif) "
              "is not here; give --dem PATH. Skipped.")
        return 0

    os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
    sys.path.append("/usr/share/qgis/python/plugins")
    from qgis.core import QgsApplication, QgsProcessingFeedback

    app = QgsApplication([], False)
    app.initQgis()
    from processing.core.Processing import Processing

    Processing.initialize()
    _import_checkout()
    from terrain_sketch.algorithms.panorama import PANORAMA_SHARES
    from terrain_sketch.provider import TerrainSketchProvider

    provider = TerrainSketchProvider()
    QgsApplication.processingRegistry().addProvider(provider)
    import processing

    class Quiet(QgsProcessingFeedback):
        def __init__(self):
            super().__init__()
            self.lines = []

        def pushInfo(self, text):  # noqa: N802
            self.lines.append(text)

    print(f"terrainsketch:panorama, {dem.name}, observer {CHEIRON}, 360 degrees at "
          f"{args.step:g} degrees out to {args.distance / 1000:g} km, both outputs to "
          f"GeoPackages; {os.cpu_count()} CPUs")
    header = ("run", "total") + STAGES + ("other", "cpu", "load before/after")
    print(" | ".join(f"{h:>12}" for h in header))
    results = []
    with tempfile.TemporaryDirectory() as out:
        for run in range(args.runs):
            params = {
                "INPUT": str(dem), "BAND": 1, "METRIC": 0, "Z_FACTOR": 1.0,
                "OBSERVER": CHEIRON, "OBSERVER_HEIGHT": 1.7, "SNAP_RADIUS": 0.0, "AZIMUTH": 0.0,
                "FIELD_OF_VIEW": 360.0, "ANGULAR_STEP": args.step, "MIN_DISTANCE": 0.0,
                "MAX_DISTANCE": args.distance, "REFRACTION": 0.13,
                "VERTICAL_EXAGGERATION": 1.5, "FOCAL_LENGTH": 0.0, "TOLERANCE_MODE": 0,
                "SIMPLIFY_METHOD": 0, "SIMPLIFY_TOLERANCE": 0.0, "SKYLINE": True,
                "DEPTH_CUEING": 1,
                "OUTPUT_STROKES": os.path.join(out, f"strokes{run}.gpkg"),
                "OUTPUT_LAYOUT": os.path.join(out, f"layout{run}.gpkg")}
            for key, share in zip(("POS_PARALLEL", "POS_ORTHOGONAL", "NEG_ORTHOGONAL",
                                   "NEG_PARALLEL"), PANORAMA_SHARES):
                params.update({"DRAW_" + key: True, "TOL_" + key: share,
                               "EXTEND_LEFT_" + key: 2, "EXTEND_RIGHT_" + key: 2})
            feedback = Quiet()
            before = load()
            cpu = time.process_time()
            wall = time.perf_counter()
            alg = QgsApplication.processingRegistry().createAlgorithmById(
                "terrainsketch:panorama")
            processing.run(alg, params, feedback=feedback)
            total = time.perf_counter() - wall
            cpu = time.process_time() - cpu
            after = load()
            times = {}
            for line in feedback.lines:
                if line.startswith("Stage times"):
                    for item in line.split(":", 1)[1].strip(" .").split(","):
                        name, value = item.strip().rsplit(" ", 1)
                        times[name] = float(value)
            other = total - sum(times.get(s, 0.0) for s in STAGES)
            row = [f"{run + 1}{' (cold)' if run == 0 else ''}", f"{total:.2f}"]
            row += [f"{times.get(s, float('nan')):.2f}" for s in STAGES]
            row += [f"{other:.2f}", f"{cpu:.2f}", f"{before:.2f}/{after:.2f}"]
            print(" | ".join(f"{c:>12}" for c in row))
            results.append({"run": run + 1, "total": total, "cpu": cpu, "other": other,
                            "load_before": before, "load_after": after, **times})
    warm = results[1:] or results
    best = min(warm, key=lambda r: r["total"])
    print(f"best {'warm ' if len(results) > 1 else ''}run: {best['total']:.2f} s end to end "
          f"(target 10 s)")
    print("json: " + json.dumps(results))
    app.exitQgis()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
