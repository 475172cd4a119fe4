"""scripts/render_layout.py, the demo's renderer: a styled layout becomes a sketch on white.

Runs without ../shared (a synthetic DEM), so a fresh clone checks what `make demo` relies on.
"""
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parent.parent
SCRIPT = REPO / "scripts" / "render_layout.py"
QGIS_PYTHON = "/usr/bin/python3"  # as make demo runs it (Debian's Python, the one with QGIS)


def hills(rows, cols):
    y, x = np.mgrid[0:rows, 0:cols]
    return np.round(400 + 120 * np.sin(x / 5.0) * np.cos(y / 7.0) + 60 * np.sin((x + 2 * y) / 9.0)
                    ).astype(np.int16)


def grey_levels(png):
    from qgis.PyQt.QtGui import QImage

    image = QImage(str(png))
    assert not image.isNull(), png
    image = image.convertToFormat(QImage.Format.Format_Grayscale8)
    width, height = image.width(), image.height()
    data = np.frombuffer(bytes(image.constBits().asstring(image.sizeInBytes())), np.uint8)
    return data.reshape(height, image.bytesPerLine())[:, :width]


@pytest.fixture()
def layout_file(terrain_sketch_provider, write_dem, tmp_path):
    import processing

    dem = write_dem(tmp_path / "dem.tif", hills(60, 80), (500000, 30, 0, 4000000, 0, -30), 32611)
    layout = tmp_path / "layout.gpkg"
    processing.run("terrainsketch:sketch", {
        "INPUT": dem, "BAND": 1, "VIEW": 0, "OUTPUT_STROKES": str(tmp_path / "strokes.gpkg"),
        "OUTPUT_LAYOUT": str(layout)})
    return layout


def test_renders_the_saved_style_on_white(layout_file, tmp_path):
    png = tmp_path / "sketch.png"
    env = dict(os.environ, QT_QPA_PLATFORM="offscreen")
    done = subprocess.run([QGIS_PYTHON, str(SCRIPT), str(layout_file), str(png), "600"],
                          env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "no saved sketch style" not in done.stderr
    grey = grey_levels(png)
    assert grey.shape[1] == 600 and 50 < grey.shape[0] < 600
    # white paper, black strokes, and the grey of the dotted -orthogonal strokes
    assert np.mean(grey == 255) > 0.6
    assert 0.002 < np.mean(grey < 60) < 0.3
    assert np.any((grey > 100) & (grey < 170))
    # the margin: nothing drawn in the outer 1 % of the picture
    edge = max(1, grey.shape[1] // 100)
    assert np.all(grey[:, :edge] == 255) and np.all(grey[:, -edge:] == 255)


def test_refuses_what_is_not_a_layer(tmp_path):
    bogus = tmp_path / "nothing.gpkg"
    bogus.write_text("not a geopackage")
    done = subprocess.run([QGIS_PYTHON, str(SCRIPT), str(bogus), str(tmp_path / "x.png")],
                          env=dict(os.environ, QT_QPA_PLATFORM="offscreen"),
                          capture_output=True, text=True, timeout=300)
    assert done.returncode != 0 and "cannot open" in done.stderr
    assert not (tmp_path / "x.png").exists()
