#!/usr/bin/env bash
# The screenshots of docs/desktop/: a real QGIS desktop under a virtual screen (xvfb), a fresh
# profile with only this plugin enabled, the demo's Jacksboro DEM, driven by
# scripts/desktop_screenshots.py (the sketch dialog at 900 px, a run from it, the print layout
# it adds, the sketch designer).  Fails when what it checks does not hold (see its report).
#
#   bash scripts/desktop_screenshots.sh [OUT]     (OUT: default docs/desktop)
set -euo pipefail
cd "$(dirname "$0")/.."
repo="$(pwd)"
out="${1:-$repo/docs/desktop}"
work="$repo/build/desktop"
profiles="$work/profiles"
rm -rf "$profiles"
mkdir -p "$profiles/profiles/default/QGIS" "$profiles/profiles/default/python/plugins" "$out"
ln -sfn "$repo" "$profiles/profiles/default/python/plugins/terrain_sketch"
printf '[PythonPlugins]\nterrain_sketch=true\n' > "$profiles/profiles/default/QGIS/QGIS3.ini"
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-$work/runtime}"
mkdir -p "$XDG_RUNTIME_DIR" && chmod 700 "$XDG_RUNTIME_DIR"
unset QT_QPA_PLATFORM  # a real (virtual) screen, not offscreen

/usr/bin/python3 scripts/make_sample_dem.py "$work/jacksboro_fault_dem.tif"
report="$work/screenshots.json"
rm -f "$report"
mkdir -p "$work/raw"
TS_SHOTS_RAW="$work/raw" TS_SHOTS_DEM="$work/jacksboro_fault_dem.tif" TS_SHOTS_OUT="$out" TS_SHOTS_REPORT="$report" \
    timeout 600 xvfb-run -a -s "-screen 0 1600x1000x24" \
    qgis --profiles-path "$profiles" --nologo --code "$repo/scripts/desktop_screenshots.py" \
    >"$work/qgis.log" 2>&1 || true
if [ ! -f "$report" ]; then
    echo "QGIS wrote no report; its log: $work/qgis.log" >&2
    tail -20 "$work/qgis.log" >&2
    exit 1
fi
/usr/bin/python3 - "$report" <<'PY'
import json, sys
report = json.load(open(sys.argv[1]))
for name, value in report["checks"].items():
    print(f"{name}: {value}")
for name, shot in report["shots"].items():
    print(f"{shot['path']}: {shot['size'][0]} x {shot['size'][1]}, {shot['bytes'] // 1000} kB")
for error in report["errors"]:
    print(error, file=sys.stderr)
sys.exit(0 if report["ok"] else "the desktop checks failed (above)")
PY
