#!/usr/bin/python3
"""A PNG of an HTML page the plugin wrote (the tolerance guide's chart), for the gallery.

Usage: /usr/bin/python3 scripts/html_picture.py PAGE.html OUTPUT.png [WIDTH_PX]

Loads the page in QtWebKit (Debian's python3-qgis depends on python3-pyqt5.qtwebkit), headless,
waits for plotly to draw, and saves the whole page, WIDTH_PX wide (default 1000), as a PNG with
a palette (small enough for git).  Not part of the plugin: it makes a picture of
``make gallery``.
"""
import os
import sys

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")

from PyQt5.QtCore import QSize, Qt, QTimer, QUrl  # noqa: E402
from PyQt5.QtGui import QImage, QPainter  # noqa: E402
from PyQt5.QtWebKitWidgets import QWebPage  # noqa: E402
from PyQt5.QtWidgets import QApplication  # noqa: E402

DRAW_WAIT_MS = 3000  # plotly draws after the page has loaded


def main(html_path, png_path, width=1000):
    app = QApplication([])
    page = QWebPage()
    page.setViewportSize(QSize(width, 800))
    outcome = {}

    def shoot():
        frame = page.mainFrame()
        size = QSize(width, frame.contentsSize().height())
        page.setViewportSize(size)
        image = QImage(size, QImage.Format.Format_RGB32)
        image.fill(Qt.GlobalColor.white)
        painter = QPainter(image)
        frame.render(painter)
        painter.end()
        image = image.convertToFormat(QImage.Format.Format_Indexed8,
                                      Qt.ImageConversionFlag.ThresholdDither)
        outcome["saved"] = image.save(png_path)
        app.quit()

    def loaded(ok):
        if not ok:
            outcome["saved"] = False
            app.quit()
            return
        QTimer.singleShot(DRAW_WAIT_MS, shoot)

    page.loadFinished.connect(loaded)
    page.mainFrame().load(QUrl.fromLocalFile(os.path.abspath(html_path)))
    QTimer.singleShot(60000, app.quit)  # never hang
    app.exec_()
    if not outcome.get("saved"):
        sys.exit("could not render {0} to {1}".format(html_path, png_path))
    print(png_path)


if __name__ == "__main__":
    if len(sys.argv) not in (3, 4):
        sys.exit(__doc__)
    main(sys.argv[1], sys.argv[2], *(int(v) for v in sys.argv[3:4]))
