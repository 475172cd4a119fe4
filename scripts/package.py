#!/usr/bin/env python3
"""make package: the plugin zip that QGIS's "Install from ZIP" and the plugin repository take.

Writes DIST/terrain_sketch-VERSION.zip holding one folder, terrain_sketch/, with only what the
plugin needs at run time: its Python modules, icons, metadata and licence.  Tests, benchmarks,
scripts, docs, the Makefile, CI files, dotfiles and caches stay out.  Fails (exit 1) when
metadata.txt lacks a field the plugin repository checks.  Needs only the Python standard
library.
"""
import argparse
import configparser
import sys
import zipfile
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
PACKAGE = "terrain_sketch"
TOP_FILES = ("__init__.py", "plugin.py", "provider.py", "metadata.txt", "LICENSE")
# Folders of the plugin and the kinds of file they hold at run time.
FOLDERS = {"algorithms": (".py",), "core": (".py",), "gui": (".py",),
           "icons": (".svg", ".png"), "i18n": (".qm",)}
# What the QGIS plugin repository checks in metadata.txt (required, then recommended).
REQUIRED = ("name", "qgisMinimumVersion", "description", "about", "version", "author",
            "email", "repository")
RECOMMENDED = ("tracker", "homepage", "license", "icon", "tags", "changelog")
FIXED_TIME = (2024, 1, 1, 0, 0, 0)  # the same bytes for the same files, whenever built


def read_metadata():
    parser = configparser.ConfigParser(interpolation=None)
    parser.optionxform = str  # keys are case-sensitive (qgisMinimumVersion)
    parser.read(REPO / "metadata.txt", encoding="utf-8")
    return parser["general"]


def check_metadata(metadata):
    missing = [key for key in REQUIRED + RECOMMENDED if not metadata.get(key, "").strip()]
    if missing:
        raise SystemExit("metadata.txt lacks: " + ", ".join(missing))
    if not (REPO / metadata["icon"]).is_file():
        raise SystemExit("metadata.txt names the icon {0}, which does not exist".format(
            metadata["icon"]))


def plugin_files():
    """Paths (relative to the repository) of the files the zip holds, sorted."""
    files = [Path(name) for name in TOP_FILES]
    for folder, suffixes in FOLDERS.items():
        root = REPO / folder
        if not root.is_dir():
            continue
        for path in sorted(root.rglob("*")):
            relative = path.relative_to(REPO)
            if (path.is_file() and path.suffix in suffixes
                    and "__pycache__" not in relative.parts
                    and not any(part.startswith(".") for part in relative.parts)):
                files.append(relative)
    for path in files:
        if not (REPO / path).is_file():
            raise SystemExit("missing plugin file: {0}".format(path))
    return sorted(files)


def build(dist):
    metadata = read_metadata()
    check_metadata(metadata)
    version = metadata["version"].strip()
    dist.mkdir(parents=True, exist_ok=True)
    target = dist / "{0}-{1}.zip".format(PACKAGE, version)
    partial = target.with_name(target.name + ".part")
    with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as archive:
        for path in plugin_files():
            info = zipfile.ZipInfo("{0}/{1}".format(PACKAGE, path.as_posix()), FIXED_TIME)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            archive.writestr(info, (REPO / path).read_bytes())
    partial.replace(target)
    return target


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dist", default=str(REPO / "dist"),
                        help="folder to write the zip to (default: dist/)")
    args = parser.parse_args(argv)
    target = build(Path(args.dist))
    with zipfile.ZipFile(target) as archive:
        count = len(archive.namelist())
    print("{0}: {1} files, {2} bytes".format(target, count, target.stat().st_size))
    return 0


if __name__ == "__main__":
    sys.exit(main())
