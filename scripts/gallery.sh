#!/usr/bin/env bash
# make gallery: the gallery's pictures (docs/gallery.md), made by the plugin itself from the
# demo's sample DEM (matplotlib's Jacksboro fault DEM): sketches from the south and the west,
# the profile-line baseline, the tolerance guide's chart, a turntable GIF, and summits and
# contours placed into sketches.  Work files go under build/gallery/, the pictures into
# docs/gallery/.  Every step is a qgis_process call docs/gallery.md shows.
set -euo pipefail
cd "$(dirname "$0")/.."
repo="$(pwd)"
work="$repo/build/gallery"
pictures="$repo/docs/gallery"
mkdir -p "$work/plugins" "$work/qgis-profile" "$pictures"
ln -sfn "$repo" "$work/plugins/terrain_sketch"

export QT_QPA_PLATFORM=offscreen
export QGIS_PLUGINPATH="$work/plugins"
export QGIS_CUSTOM_CONFIG_PATH="$work/qgis-profile"
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-$work/runtime}"
mkdir -p "$XDG_RUNTIME_DIR" && chmod 700 "$XDG_RUNTIME_DIR"
if ! qgis_process.bin plugins 2>/dev/null | grep -q '^\* terrain_sketch$'; then
    qgis_process.bin plugins enable terrain_sketch >/dev/null
fi

# run NAME ALGORITHM ARGS...: qgis_process's chatter goes to NAME.log, shown on failure.
run() {
    local name=$1
    shift
    echo "  $1 -> $name"
    if ! qgis_process.bin run "$@" >"$work/$name.log" 2>&1; then
        cat "$work/$name.log" >&2
        exit 1
    fi
}

dem="$work/jacksboro.tif"
/usr/bin/python3 scripts/make_sample_dem.py "$dem" >/dev/null
run ratings terrainsketch:ratecells --INPUT="$dem" --BAND=1 --METRIC=0 --Z_FACTOR=1 \
    --OUTPUT="$work/ratings.tif"

# The sketch with the thesis's defaults (table 4.3 extensions, table 4.2 shares).
defaults=(--BAND=1 --METRIC=0 --Z_FACTOR=1 --RATING="$work/ratings.tif" --TOLERANCE_MODE=0
    --DRAW_POS_PARALLEL=1 --TOL_POS_PARALLEL=2.5
    --EXTEND_LEFT_POS_PARALLEL=2 --EXTEND_RIGHT_POS_PARALLEL=2
    --DRAW_POS_ORTHOGONAL=1 --TOL_POS_ORTHOGONAL=0.9
    --EXTEND_LEFT_POS_ORTHOGONAL=0 --EXTEND_RIGHT_POS_ORTHOGONAL=1
    --DRAW_NEG_ORTHOGONAL=1 --TOL_NEG_ORTHOGONAL=1.0
    --EXTEND_LEFT_NEG_ORTHOGONAL=1 --EXTEND_RIGHT_NEG_ORTHOGONAL=0
    --DRAW_NEG_PARALLEL=1 --TOL_NEG_PARALLEL=1.3
    --EXTEND_LEFT_NEG_PARALLEL=2 --EXTEND_RIGHT_NEG_PARALLEL=2
    --SIMPLIFY_METHOD=0 --SIMPLIFY_TOLERANCE=0 --VERTICAL_EXAGGERATION=3
    --PROFILE_SEPARATION=0 --HORIZON=1)
# A wide page for a wide drawing: 240 x 90 mm at 150 dpi (1417 x 531 pixels).
page=(--WIDTH=240 --HEIGHT=90 --MARGIN=4 --DPI=150)

run sketch_south terrainsketch:sketch --INPUT="$dem" --VIEW=0 "${defaults[@]}" \
    --OUTPUT_STROKES="$work/south_strokes.gpkg" --OUTPUT_LAYOUT="$work/south_layout.gpkg"
run export_south terrainsketch:exportlayout --LAYOUT="$work/south_layout.gpkg" "${page[@]}" \
    --OUTPUT_PNG="$pictures/sketch_south.png"

run sketch_west terrainsketch:sketch --INPUT="$dem" --VIEW=1 "${defaults[@]}" \
    --OUTPUT_STROKES="$work/west_strokes.gpkg" --OUTPUT_LAYOUT="$work/west_layout.gpkg"
run export_west terrainsketch:exportlayout --LAYOUT="$work/west_layout.gpkg" "${page[@]}" \
    --OUTPUT_PNG="$pictures/sketch_west.png"

# The baseline: every 4th profile from the south, the sketch's layout and hidden lines.
run profiles_south terrainsketch:profiles --INPUT="$dem" --BAND=1 --Z_FACTOR=1 --VIEW=0 \
    --EVERY_NTH=4 --VERTICAL_EXAGGERATION=3 --PROFILE_SEPARATION=0 \
    --OUTPUT="$work/south_profiles.gpkg"
run export_profiles terrainsketch:exportlayout --LAYOUT="$work/south_profiles.gpkg" \
    "${page[@]}" --OUTPUT_PNG="$pictures/profiles_south.png"

# The tolerance guide (its HTML chart and its table), and a picture of that page.
run guide terrainsketch:toleranceguide --INPUT="$dem" --BAND=1 --METRIC=0 --Z_FACTOR=1 \
    --RATING="$work/ratings.tif" --VIEW=0 --SHARES="0.5,0.9,1,1.3,2.5,5" \
    --OUTPUT_HTML="$work/tolerance_guide.html" --OUTPUT_TABLE="$work/tolerance_guide.csv"
/usr/bin/python3 scripts/html_picture.py "$work/tolerance_guide.html" \
    "$pictures/tolerance_guide.png" 1000

# Your map in the sketch (docs/placement.md): the DEM's summits (at least 150 m prominent) and
# its 200 m contours (gdal_contour), placed into the sketch from the south and from azimuth
# 225, the summits labelled with their elevation (hidden ones dropped), the contours' hidden
# parts kept and drawn dashed.
rm -f "$work/contours.gpkg"
gdal_contour -q -i 200 -a elev "$dem" "$work/contours.gpkg"
run summits terrainsketch:summits --INPUT="$dem" --BAND=1 --Z_FACTOR=1 --MIN_PROMINENCE=150 \
    --OUTPUT="$work/summits.gpkg"
run sketch_az225 terrainsketch:sketch --INPUT="$dem" --VIEW=4 --AZIMUTH=225 "${defaults[@]}" \
    --OUTPUT_STROKES="$work/az225_strokes.gpkg" --OUTPUT_LAYOUT="$work/az225_layout.gpkg"
for view in south az225; do
    run "place_summits_$view" terrainsketch:placelayer --SKETCH="$work/${view}_layout.gpkg" \
        --INPUT="$work/summits.gpkg" --DEM= --ELEVATION=0 --HEIGHT_OFFSET=0 --HIDDEN=0 \
        --LABEL_FIELD=elevation --OUTPUT="$work/${view}_summits.gpkg"
    run "place_contours_$view" terrainsketch:placelayer --SKETCH="$work/${view}_layout.gpkg" \
        --INPUT="$work/contours.gpkg" --DEM= --ELEVATION=0 --HEIGHT_OFFSET=0 --HIDDEN=1 \
        --LABEL_FIELD= --OUTPUT="$work/${view}_contours.gpkg"
    run "export_placed_$view" terrainsketch:exportlayout --LAYOUT="$work/${view}_layout.gpkg" \
        --LAYERS_ABOVE="$work/${view}_summits.gpkg" --LAYERS_ABOVE="$work/${view}_contours.gpkg" \
        --WIDTH=240 --HEIGHT=100 --MARGIN=4 --DPI=150 --OUTPUT_PNG="$pictures/placed_$view.png"
done
# In colour, but few colours: an 8-bit palette without dithering keeps them small too.
/usr/bin/python3 - "$pictures"/placed_south.png "$pictures"/placed_az225.png <<'PY'
import sys
from qgis.PyQt.QtCore import Qt
from qgis.PyQt.QtGui import QImage
flags = Qt.ImageConversionFlag.ThresholdDither | Qt.ImageConversionFlag.AvoidDither
for path in sys.argv[1:]:
    assert QImage(path).convertToFormat(QImage.Format.Format_Indexed8, flags).save(path), path
PY

# The panorama from the highest point (terrainsketch:panorama, its defaults): all round on a
# long page, and the view north (120 degrees) on the gallery's page.
observer="$(/usr/bin/python3 scripts/highest_point.py "$dem")"
panorama=(--INPUT="$dem" --OBSERVER="$observer" --BAND=1 --METRIC=0 --Z_FACTOR=1
    --OBSERVER_HEIGHT=1.7 --SNAP_RADIUS=0 --ANGULAR_STEP=0.05 --MIN_DISTANCE=0 --MAX_DISTANCE=0
    --REFRACTION=0.13 --VERTICAL_EXAGGERATION=1.5 --FOCAL_LENGTH=0 --TOLERANCE_MODE=0
    --DRAW_POS_PARALLEL=1 --TOL_POS_PARALLEL=2.5
    --EXTEND_LEFT_POS_PARALLEL=2 --EXTEND_RIGHT_POS_PARALLEL=2
    --DRAW_POS_ORTHOGONAL=1 --TOL_POS_ORTHOGONAL=0.5
    --EXTEND_LEFT_POS_ORTHOGONAL=2 --EXTEND_RIGHT_POS_ORTHOGONAL=2
    --DRAW_NEG_ORTHOGONAL=1 --TOL_NEG_ORTHOGONAL=0.5
    --EXTEND_LEFT_NEG_ORTHOGONAL=2 --EXTEND_RIGHT_NEG_ORTHOGONAL=2
    --DRAW_NEG_PARALLEL=1 --TOL_NEG_PARALLEL=1.3
    --EXTEND_LEFT_NEG_PARALLEL=2 --EXTEND_RIGHT_NEG_PARALLEL=2
    --SIMPLIFY_METHOD=0 --SIMPLIFY_TOLERANCE=0 --SKYLINE=1 --DEPTH_CUEING=1)
run panorama terrainsketch:panorama "${panorama[@]}" --AZIMUTH=0 --FIELD_OF_VIEW=360 \
    --OUTPUT_STROKES="$work/panorama_strokes.gpkg" --OUTPUT_LAYOUT="$work/panorama_layout.gpkg"
run export_panorama terrainsketch:exportlayout --LAYOUT="$work/panorama_layout.gpkg" \
    --WIDTH=480 --HEIGHT=45 --MARGIN=2 --DPI=150 --OUTPUT_PNG="$pictures/panorama.png"
run panorama_north terrainsketch:panorama "${panorama[@]}" --AZIMUTH=0 --FIELD_OF_VIEW=120 \
    --OUTPUT_STROKES="$work/panorama_north_strokes.gpkg" \
    --OUTPUT_LAYOUT="$work/panorama_north_layout.gpkg"
run export_panorama_north terrainsketch:exportlayout \
    --LAYOUT="$work/panorama_north_layout.gpkg" "${page[@]}" \
    --OUTPUT_PNG="$pictures/panorama_north.png"
# The view north with the summits placed and labelled (the summits found above; hidden ones
# dropped), over the panorama.
run place_summits_panorama terrainsketch:placelayer --SKETCH="$work/panorama_north_layout.gpkg" \
    --INPUT="$work/summits.gpkg" --DEM= --ELEVATION=0 --HEIGHT_OFFSET=0 --HIDDEN=0 \
    --LABEL_FIELD=elevation --OUTPUT="$work/panorama_north_summits.gpkg"
run export_panorama_labelled terrainsketch:exportlayout \
    --LAYOUT="$work/panorama_north_layout.gpkg" \
    --LAYERS_ABOVE="$work/panorama_north_summits.gpkg" "${page[@]}" \
    --OUTPUT_PNG="$pictures/panorama_labelled.png"
/usr/bin/python3 - "$pictures"/panorama_labelled.png <<'PY'
import sys
from qgis.PyQt.QtCore import Qt
from qgis.PyQt.QtGui import QImage
flags = Qt.ImageConversionFlag.ThresholdDither | Qt.ImageConversionFlag.AvoidDither
for path in sys.argv[1:]:
    assert QImage(path).convertToFormat(QImage.Format.Format_Indexed8, flags).save(path), path
PY
# A turntable: 36 sketches from azimuth 180 (the south) round to 530 (one step short of a full
# turn, so the loop is seamless), 16 greys, 120 ms a frame (about 700 KB).
run turntable terrainsketch:animate --INPUT="$dem" --BAND=1 --METRIC=0 --Z_FACTOR=1 \
    --RATING="$work/ratings.tif" --KIND=0 --START=180 --END=530 --STEP=10 \
    --WIDTH=180 --HEIGHT=42 --MARGIN=2 --DPI=110 --FRAME_DURATION=120 \
    --OUTPUT_FOLDER="$work/turntable_frames" --OUTPUT_GIF="$pictures/turntable.gif"

# The drawings are black and grey on white: 8-bit grey PNGs keep them under 300 KB for git.
/usr/bin/python3 - "$pictures"/sketch_south.png "$pictures"/sketch_west.png \
    "$pictures"/profiles_south.png "$pictures"/panorama.png \
    "$pictures"/panorama_north.png <<'PY'
import sys
from qgis.PyQt.QtGui import QImage
for path in sys.argv[1:]:
    assert QImage(path).convertToFormat(QImage.Format.Format_Grayscale8).save(path), path
PY
ls -l "$pictures"
