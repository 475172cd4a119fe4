#!/usr/bin/env bash
# The pictures of docs/sketch.md (issue 6) (docs/*.png): sketches of the Jacksboro fault sample DEM that
# `make demo` builds, made headless with qgis_process and drawn by QGIS's own renderer with the
# style each output carries.  Run `make demo` first.  Work files go to build/pictures/.
set -euo pipefail
cd "$(dirname "$0")/.."
repo="$(pwd)"
demo="$repo/build/demo"
out="$repo/build/pictures"
dem="$demo/jacksboro_fault_dem.tif"
[ -f "$dem" ] || { echo "no $dem: run 'make demo' first" >&2; exit 1; }
mkdir -p "$out" "$repo/docs"

export QT_QPA_PLATFORM=offscreen
export QGIS_PLUGINPATH="$demo/plugins"
export QGIS_CUSTOM_CONFIG_PATH="$demo/qgis-profile"
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-$demo/runtime}"

# Every parameter given (QGIS 3.22's qgis_process wants them): thesis table 4.3 with the table
# 4.2 shares, vertical exaggeration 3, automatic separation; then the picture's own options.
sketch() {
    local name="$1"; shift
    qgis_process.bin run terrainsketch:sketch \
        --INPUT="$dem" --BAND=1 --METRIC=0 --Z_FACTOR=1 --TOLERANCE_MODE=0 \
        --DRAW_POS_PARALLEL=true --TOL_POS_PARALLEL=2.5 \
        --EXTEND_LEFT_POS_PARALLEL=2 --EXTEND_RIGHT_POS_PARALLEL=2 \
        --DRAW_POS_ORTHOGONAL=true --TOL_POS_ORTHOGONAL=0.9 \
        --EXTEND_LEFT_POS_ORTHOGONAL=0 --EXTEND_RIGHT_POS_ORTHOGONAL=1 \
        --DRAW_NEG_ORTHOGONAL=true --TOL_NEG_ORTHOGONAL=1.0 \
        --EXTEND_LEFT_NEG_ORTHOGONAL=1 --EXTEND_RIGHT_NEG_ORTHOGONAL=0 \
        --DRAW_NEG_PARALLEL=true --TOL_NEG_PARALLEL=1.3 \
        --EXTEND_LEFT_NEG_PARALLEL=2 --EXTEND_RIGHT_NEG_PARALLEL=2 \
        --SIMPLIFY_METHOD=0 --SIMPLIFY_TOLERANCE=0 --VERTICAL_EXAGGERATION=3 \
        --PROFILE_SEPARATION=0 --HORIZON=true \
        "$@" \
        --OUTPUT_STROKES="$out/${name}_strokes.gpkg" --OUTPUT_LAYOUT="$out/${name}_layout.gpkg" \
        >"$out/${name}.log" 2>&1 || { cat "$out/${name}.log" >&2; exit 1; }
    /usr/bin/python3 scripts/render_layout.py "$out/${name}_layout.gpkg" "$repo/docs/${name}.png" \
        1600
}

# A corner view: from the south-west.
sketch corner_view_225 --VIEW=4 --AZIMUTH=225
# Depth cueing (lighter and thinner with distance) and depth-dependent detail, from the south.
sketch depth_cueing --VIEW=0 --DEPTH_CUEING=1 --DEPTH_DETAIL=1.5
# The appendix C.3 symbol for -parallel strokes: rows of short vertical ticks.
sketch ticks --VIEW=0 --NEG_PARALLEL_SYMBOL=1
ls -l docs/*.png
