"""The README's gallery: every picture it shows is in docs/, a real PNG, small enough for git."""
import re

from conftest import REPO


def test_readme_pictures_exist_and_are_small(qgis_app):
    from qgis.PyQt.QtGui import QImage

    text = (REPO / "README.md").read_text(encoding="utf-8")
    pictures = re.findall(r"!\[[^\]]*\]\((docs/[^)]+\.png)\)", text)
    gallery = [p for p in pictures if p.startswith("docs/gallery/")]
    assert len(gallery) >= 4, gallery
    for picture in pictures:
        path = REPO / picture
        assert path.is_file(), picture
        assert path.stat().st_size < 300 * 1024, picture
        image = QImage(str(path))
        assert not image.isNull() and image.width() >= 600, picture
    # every picture in docs/gallery/ is shown, and the commands that made it are there
    assert sorted(p.name for p in (REPO / "docs" / "gallery").glob("*.png")) == sorted(
        p.split("/")[-1] for p in gallery)
    for algorithm in ("sketch", "profiles", "toleranceguide", "exportlayout"):
        assert f"qgis_process run terrainsketch:{algorithm}" in text
