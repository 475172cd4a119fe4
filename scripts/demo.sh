#!/usr/bin/env bash
# make demo: sketch matplotlib's Jacksboro fault sample DEM headless with qgis_process, from the
# south and from the west, and render each layout to a PNG with QGIS's own map renderer; then
# place the DEM's summits and contours into both sketches.
# Everything it writes goes under build/demo/.
set -euo pipefail
cd "$(dirname "$0")/.."
repo="$(pwd)"
out="$repo/build/demo"
mkdir -p "$out/plugins" "$out/qgis-profile"

# QGIS must see the checkout as a plugin folder named terrain_sketch.
ln -sfn "$repo" "$out/plugins/terrain_sketch"

/usr/bin/python3 scripts/make_sample_dem.py "$out/jacksboro_fault_dem.tif"

# Headless: no display, a profile of our own, our plugin folder.  qgis_process.bin, not the
# Debian wrapper (it passes --noversioncheck, which QGIS 3.22 rejects).
export QT_QPA_PLATFORM=offscreen
export QGIS_PLUGINPATH="$out/plugins"
export QGIS_CUSTOM_CONFIG_PATH="$out/qgis-profile"
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-$out/runtime}"
mkdir -p "$XDG_RUNTIME_DIR" && chmod 700 "$XDG_RUNTIME_DIR"

# (enabling twice fails with "already enabled": ask only when the profile lacks it)
if ! qgis_process.bin plugins 2>/dev/null | grep -q '^\* terrain_sketch$'; then
    qgis_process.bin plugins enable terrain_sketch >/dev/null
fi
# run_logged LOG ALGORITHM ARGS...: qgis_process's chatter goes to LOG, shown only on failure.
run_logged() {
    local log=$1
    shift
    if ! qgis_process.bin run "$@" >"$log" 2>&1; then
        cat "$log" >&2
        echo "qgis_process run $1 failed (log: $log)" >&2
        exit 1
    fi
}

echo "Rating every cell once (terrainsketch:ratecells, effective area) ..."
run_logged "$out/jacksboro_ratings.log" terrainsketch:ratecells \
    --INPUT="$out/jacksboro_fault_dem.tif" --BAND=1 --METRIC=0 --Z_FACTOR=1 \
    --OUTPUT="$out/jacksboro_ratings.tif"

/usr/bin/python3 scripts/preview_ratings.py "$out/jacksboro_ratings.tif" "$out/jacksboro_ratings.png"

# Every parameter of terrainsketch:sketch (QGIS 3.22's qgis_process wants them all), at the
# algorithm's defaults: the thesis's table 4.2 shares of core cells and table 4.3 extensions,
# vertical exaggeration 3, automatic profile separation (a fifth of the spacing).
sketch() {
    local view=$1 name=$2
    echo "Sketching from the $name (terrainsketch:sketch, reusing the ratings) ..."
    run_logged "$out/jacksboro_${name}.log" terrainsketch:sketch \
        --INPUT="$out/jacksboro_fault_dem.tif" --BAND=1 --METRIC=0 --Z_FACTOR=1 \
        --RATING="$out/jacksboro_ratings.tif" --VIEW="$view" --TOLERANCE_MODE=0 \
        --DRAW_POS_PARALLEL=1 --TOL_POS_PARALLEL=2.5 \
        --EXTEND_LEFT_POS_PARALLEL=2 --EXTEND_RIGHT_POS_PARALLEL=2 \
        --DRAW_POS_ORTHOGONAL=1 --TOL_POS_ORTHOGONAL=0.9 \
        --EXTEND_LEFT_POS_ORTHOGONAL=0 --EXTEND_RIGHT_POS_ORTHOGONAL=1 \
        --DRAW_NEG_ORTHOGONAL=1 --TOL_NEG_ORTHOGONAL=1.0 \
        --EXTEND_LEFT_NEG_ORTHOGONAL=1 --EXTEND_RIGHT_NEG_ORTHOGONAL=0 \
        --DRAW_NEG_PARALLEL=1 --TOL_NEG_PARALLEL=1.3 \
        --EXTEND_LEFT_NEG_PARALLEL=2 --EXTEND_RIGHT_NEG_PARALLEL=2 \
        --SIMPLIFY_METHOD=0 --SIMPLIFY_TOLERANCE=0 --VERTICAL_EXAGGERATION=3 \
        --PROFILE_SEPARATION=0 --HORIZON=1 \
        --OUTPUT_STROKES="$out/jacksboro_${name}_strokes.gpkg" \
        --OUTPUT_LAYOUT="$out/jacksboro_${name}_layout.gpkg"
    # the log's summary: the layout's CRS and, per stroke type, tolerance, core cells, strokes
    # (progress dots share lines with the messages: strip them)
    grep -E "layout is drawn in|profile separation|p-strokes over" "$out/jacksboro_${name}.log" \
        | sed -E 's/^[0-9.]*//; s/^/    /'
    /usr/bin/python3 scripts/render_layout.py "$out/jacksboro_${name}_layout.gpkg" \
        "$out/jacksboro_${name}.png" 2000 | sed 's/^/    /'
}
sketch 0 south
sketch 1 west

# The panorama from the DEM's highest point (terrainsketch:panorama): all round, out to the
# DEM's farthest corner, every parameter at its default.
observer="$(/usr/bin/python3 scripts/highest_point.py "$out/jacksboro_fault_dem.tif")"
echo "Panorama from the highest point, $observer (terrainsketch:panorama) ..."
panorama_defaults=(--BAND=1 --METRIC=0 --Z_FACTOR=1 --OBSERVER_HEIGHT=1.7 --SNAP_RADIUS=0
    --AZIMUTH=0 --FIELD_OF_VIEW=360 --ANGULAR_STEP=0.05 --MIN_DISTANCE=0 --MAX_DISTANCE=0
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
run_logged "$out/jacksboro_panorama.log" terrainsketch:panorama \
    --INPUT="$out/jacksboro_fault_dem.tif" --OBSERVER="$observer" "${panorama_defaults[@]}" \
    --OUTPUT_STROKES="$out/jacksboro_panorama_strokes.gpkg" \
    --OUTPUT_LAYOUT="$out/jacksboro_panorama_layout.gpkg"
grep -E "Observer at|Layout in|Stage times" "$out/jacksboro_panorama.log" \
    | sed -E 's/^[0-9.]*//; s/^/    /'
/usr/bin/python3 scripts/render_layout.py "$out/jacksboro_panorama_layout.gpkg" \
    "$out/jacksboro_panorama.png" 4000 | sed 's/^/    /'
# Your map in the sketch (docs/placement.md): the DEM's summits and its 200 m contours placed
# into both sketches, hidden parts cut by the terrain in front (the contours' kept, dashed),
# the summits labelled with their elevation, and each drawn above its sketch to a PNG.
echo "Placing summits and contours into both sketches (terrainsketch:summits, placelayer) ..."
rm -f "$out/jacksboro_contours.gpkg"
gdal_contour -q -i 200 -a elev "$out/jacksboro_fault_dem.tif" "$out/jacksboro_contours.gpkg"
run_logged "$out/jacksboro_summits.log" terrainsketch:summits \
    --INPUT="$out/jacksboro_fault_dem.tif" --BAND=1 --Z_FACTOR=1 --MIN_PROMINENCE=150 \
    --OUTPUT="$out/jacksboro_summits.gpkg"
grep -E "Summits at least" "$out/jacksboro_summits.log" | sed -E 's/^[0-9.]*//; s/^/    /'
for name in south west; do
    run_logged "$out/jacksboro_${name}_place_summits.log" terrainsketch:placelayer \
        --SKETCH="$out/jacksboro_${name}_layout.gpkg" --INPUT="$out/jacksboro_summits.gpkg" \
        --DEM= --ELEVATION=0 --HEIGHT_OFFSET=0 --HIDDEN=0 --LABEL_FIELD=elevation \
        --OUTPUT="$out/jacksboro_${name}_summits.gpkg"
    run_logged "$out/jacksboro_${name}_place_contours.log" terrainsketch:placelayer \
        --SKETCH="$out/jacksboro_${name}_layout.gpkg" --INPUT="$out/jacksboro_contours.gpkg" \
        --DEM= --ELEVATION=0 --HEIGHT_OFFSET=0 --HIDDEN=1 --LABEL_FIELD= \
        --OUTPUT="$out/jacksboro_${name}_contours.gpkg"
    grep -hE "Points placed|Features written" "$out/jacksboro_${name}_place_summits.log" \
        "$out/jacksboro_${name}_place_contours.log" | sed -E 's/^[0-9.]*//; s/^/    '"$name"': /'
    run_logged "$out/jacksboro_${name}_placed_export.log" terrainsketch:exportlayout \
        --LAYOUT="$out/jacksboro_${name}_layout.gpkg" \
        --LAYERS_ABOVE="$out/jacksboro_${name}_summits.gpkg" \
        --LAYERS_ABOVE="$out/jacksboro_${name}_contours.gpkg" \
        --WIDTH=297 --HEIGHT=150 --MARGIN=6 --DPI=200 --OUTPUT_PNG="$out/jacksboro_${name}_placed.png"
done

cat <<EOF

Demo outputs, in $out:
  jacksboro_fault_dem.tif            the sample DEM (EPSG:4326, 3 arc-seconds)
  jacksboro_ratings.tif              its ratings: band 1 row rating, band 2 column rating (m^2)
  jacksboro_ratings.png              both bands: the most convex cells black, the most concave grey
  jacksboro_south_strokes.gpkg       the p-strokes seen from the south, on the map (EPSG:4326, z)
  jacksboro_south_layout.gpkg        the sketch seen from the south, hidden lines removed (UTM)
  jacksboro_south.png                that layout drawn by QGIS with its saved style
  jacksboro_west_strokes.gpkg, jacksboro_west_layout.gpkg, jacksboro_west.png   the same from the west
  jacksboro_panorama_strokes.gpkg    the panorama from the highest point: its strokes on the ground
  jacksboro_panorama_layout.gpkg     the panorama drawn all round, skyline on top (UTM, with its view record)
  jacksboro_panorama.png             that layout drawn by QGIS with its saved style
  jacksboro_summits.gpkg             its summits at least 150 m prominent (elevation, prominence, rank)
  jacksboro_contours.gpkg            its 200 m contours (gdal_contour)
  jacksboro_south_summits.gpkg, jacksboro_south_contours.gpkg   both placed into the south sketch
  jacksboro_south_placed.png         the south sketch with its placed summits and contours
  jacksboro_west_summits.gpkg, jacksboro_west_contours.gpkg, jacksboro_west_placed.png   the same from the west
  jacksboro_*.log                    what qgis_process reported (statistics per stroke type)
Open the .gpkg files in QGIS: they come styled with the thesis's symbols, by stroke_type.
EOF

# Print-ready export (terrainsketch:exportlayout): the south sketch on an A4 page as SVG,
# every stroke a vector path.
echo "Exporting the south sketch for print (terrainsketch:exportlayout) ..."
qgis_process.bin run terrainsketch:exportlayout \
    --LAYOUT="$out/jacksboro_south_layout.gpkg" --WIDTH=297 --HEIGHT=210 --MARGIN=10 \
    --DPI=300 --OUTPUT_SVG="$out/jacksboro_south.svg" >"$out/jacksboro_export.log" 2>&1 \
    || { cat "$out/jacksboro_export.log"; exit 1; }
echo "  jacksboro_south.svg                the south sketch as a print-ready SVG (A4, vector strokes)"
