#!/usr/bin/env bash
# make demo: rate matplotlib's Jacksboro fault sample DEM headless with qgis_process.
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

qgis_process.bin plugins enable terrain_sketch >/dev/null
echo "Rating every cell (terrainsketch:ratecells, effective area) ..."
qgis_process.bin run terrainsketch:ratecells \
    --INPUT="$out/jacksboro_fault_dem.tif" --BAND=1 --METRIC=0 --Z_FACTOR=1 \
    --OUTPUT="$out/jacksboro_ratings.tif"

/usr/bin/python3 scripts/preview_ratings.py "$out/jacksboro_ratings.tif" "$out/jacksboro_ratings.png"

cat <<EOF

Demo outputs, in $out:
  jacksboro_fault_dem.tif   the sample DEM (EPSG:4326, 3 arc-seconds)
  jacksboro_ratings.tif     its ratings: band 1 row rating, band 2 column rating (m^2)
  jacksboro_ratings.png     a picture of both bands: the most convex cells black, the most concave grey
Open the .tif files in QGIS, or: gdalinfo -stats "$out/jacksboro_ratings.tif"
EOF
