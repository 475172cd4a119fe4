"""Speed of terrainsketch:animate: a 36-frame turntable of the demo DEM, end to end.

The demo's DEM (matplotlib's Jacksboro fault sample, 403 x 344 cells, geographic, written by
scripts/make_sample_dem.py) turned through 36 azimuths (180 to 530 by 10 degrees) on the
algorithm's default page (160 x 90 mm at 150 dpi, 944 x 531 pixels), with the GIF and, when
ffmpeg is installed, the MP4: one processing.run, as a user runs it.  Then where the time went,
measured in the same run by timing the steps the algorithm calls (wrapped for this run):

  rating     the rotated grids' ratings (32 of the 36 frames; the four sides use the DEM's own
             rating, made once)
  hidden     hidden-line removal (core.layout.visible_intervals)
  sketch     the rest of the sketch: core cells, p-strokes, layout geometry
  layers     building each frame's memory layer (features and geometries)
  render     drawing and writing each PNG through exportlayout's print layout
  gif, mp4   encoding

Then, in the same run, the way round animate: terrainsketch:sketch (VIEW 4, AZIMUTH) and
terrainsketch:exportlayout per frame, for the first --compare frames (default 6), timed per
frame against animate's per-frame time.

Target (issue 16): 36 frames within 60 s on the development machine.  Absolute times depend on
the machine and its load; the shares and the ratio much less.

Usage: bench_animate.py [--frames N] [--compare N] [--keep DIR]
"""
import argparse
import functools
import importlib.util
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
TARGET_SECONDS = 60.0


def _import_checkout():
    """The checkout as the package terrain_sketch, whatever its folder is named."""
    if "terrain_sketch" not in sys.modules:
        spec = importlib.util.spec_from_file_location(
            "terrain_sketch", REPO / "__init__.py", submodule_search_locations=[str(REPO)])
        package = importlib.util.module_from_spec(spec)
        sys.modules["terrain_sketch"] = package
        spec.loader.exec_module(package)


def _timed(owner, name, bucket, totals, exclusive_of=()):
    """Wrap owner.name so that its time adds to totals[bucket] (minus what the buckets in
    exclusive_of took inside it)."""
    original = getattr(owner, name)

    @functools.wraps(original)
    def wrapper(*args, **kwargs):
        inner = {key: totals[key] for key in exclusive_of}
        start = time.perf_counter()
        try:
            return original(*args, **kwargs)
        finally:
            spent = time.perf_counter() - start
            spent -= sum(totals[key] - inner[key] for key in exclusive_of)
            totals[bucket] += spent

    setattr(owner, name, wrapper)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--frames", type=int, default=36)
    parser.add_argument("--compare", type=int, default=6,
                        help="frames made the way round (sketch + exportlayout), 0: none")
    parser.add_argument("--keep", help="write the outputs into this folder and keep them")
    args = parser.parse_args()

    os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
    _import_checkout()
    from qgis.core import QgsApplication

    app = QgsApplication([], False)
    app.initQgis()
    sys.path.append("/usr/share/qgis/python/plugins")
    from processing.core.Processing import Processing

    Processing.initialize()
    import processing

    from terrain_sketch.algorithms import frames
    from terrain_sketch.core import azimuth, layout, rating
    from terrain_sketch.core import sketch as core_sketch
    from terrain_sketch.provider import TerrainSketchProvider

    provider = TerrainSketchProvider()
    QgsApplication.processingRegistry().addProvider(provider)

    totals = defaultdict(float)
    _timed(rating, "rate_dem", "rating", totals)
    _timed(layout, "visible_intervals", "hidden", totals)
    _timed(core_sketch, "sketch", "sketch", totals, exclusive_of=("hidden",))
    _timed(frames, "add_strokes", "layers", totals)
    _timed(frames.PageWriter, "write", "render", totals)
    _timed(frames, "write_gif", "gif", totals)
    _timed(frames, "write_mp4", "mp4", totals)

    work = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="bench-animate-"))
    work.mkdir(parents=True, exist_ok=True)
    dem = work / "jacksboro.tif"
    subprocess.run([sys.executable, str(REPO / "scripts" / "make_sample_dem.py"), str(dem)],
                   check=True, stdout=subprocess.DEVNULL)
    for name in ("frames", "turntable.gif", "turntable.mp4"):
        target = work / name
        if target.is_dir():
            shutil.rmtree(target)
        elif target.exists():
            target.unlink()
    azimuth.CACHE.clear()  # every rotated grid rated in this run, as in a fresh session
    ffmpeg = shutil.which("ffmpeg")
    parameters = {"INPUT": str(dem), "BAND": 1, "METRIC": 0, "Z_FACTOR": 1.0, "KIND": 0,
                  "START": 180.0, "END": 180.0 + 10.0 * (args.frames - 1), "STEP": 10.0,
                  "WIDTH": 160.0, "HEIGHT": 90.0, "DPI": 150,
                  "OUTPUT_FOLDER": str(work / "frames"),
                  "OUTPUT_GIF": str(work / "turntable.gif"),
                  "OUTPUT_MP4": str(work / "turntable.mp4") if ffmpeg else None}
    start = time.perf_counter()
    result = processing.run("terrainsketch:animate", parameters)
    total = time.perf_counter() - start

    count = result["FRAME_COUNT"]
    print(f"terrainsketch:animate, turntable of the demo DEM (403 x 344 cells): {count} frames, "
          f"944 x 531 pixels, GIF{' and MP4' if ffmpeg else ' (no ffmpeg: no MP4)'}")
    met = total <= TARGET_SECONDS * count / 36
    print(f"  end to end      {total:7.2f} s   ({total / count:.2f} s a frame; target "
          f"{TARGET_SECONDS:.0f} s for 36: {'met' if met else 'MISSED'})")
    accounted = 0.0
    for bucket in ("rating", "hidden", "sketch", "layers", "render", "gif", "mp4"):
        seconds = totals[bucket]
        accounted += seconds
        print(f"  {bucket:<14}  {seconds:7.2f} s   {100 * seconds / total:5.1f} %")
    print(f"  {'other':<14}  {total - accounted:7.2f} s   "
          f"{100 * (total - accounted) / total:5.1f} %   (reading the DEM, resampling, "
          "frame extents, moving files)")
    sizes = {"GIF": result["OUTPUT_GIF"], "MP4": result.get("OUTPUT_MP4")}
    for what, path in sizes.items():
        if path and os.path.isfile(path):
            print(f"  {what} size        {os.path.getsize(path) / 1e6:7.2f} MB")
    if args.compare > 0:
        azimuth.CACHE.clear()
        start = time.perf_counter()
        for i in range(args.compare):
            value = 180.0 + 10.0 * i
            layout_path = str(work / f"compare_{i}_layout.gpkg")
            processing.run("terrainsketch:sketch", {
                "INPUT": str(dem), "BAND": 1, "VIEW": 4 if value % 90 else 0, "AZIMUTH": value,
                "OUTPUT_STROKES": str(work / f"compare_{i}_strokes.gpkg"),
                "OUTPUT_LAYOUT": layout_path})
            processing.run("terrainsketch:exportlayout", {
                "LAYOUT": layout_path, "WIDTH": 160.0, "HEIGHT": 90.0, "MARGIN": 4.0,
                "DPI": 150, "OUTPUT_PNG": str(work / f"compare_{i}.png")})
        each = (time.perf_counter() - start) / args.compare
        print(f"  sketch + exportlayout per frame (first {args.compare} azimuths): {each:.2f} s a "
              f"frame, {each / (total / count):.1f} x animate's (which also writes the GIF and "
              "MP4)")
    if not args.keep:
        shutil.rmtree(work, ignore_errors=True)
    QgsApplication.processingRegistry().removeProvider(provider)


if __name__ == "__main__":
    main()
