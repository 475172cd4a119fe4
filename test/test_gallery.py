"""The gallery page (docs/gallery.md) and the README: every picture they show is in docs/, a
real PNG, small enough for git; every gallery picture is shown with the commands that made it."""
import re

from conftest import REPO


def _pictures(page):
    """Pictures a Markdown page shows, as paths relative to the repository."""
    text = page.read_text(encoding="utf-8")
    folder = page.parent.relative_to(REPO)
    return text, [(folder / p).as_posix() for p in re.findall(r"!\[[^\]]*\]\(([^)]+\.png)\)", text)]


def _check(pictures):
    from qgis.PyQt.QtGui import QImage

    for picture in pictures:
        path = REPO / picture
        assert path.is_file(), picture
        assert path.stat().st_size < 300 * 1024, picture
        image = QImage(str(path))
        assert not image.isNull() and image.width() >= 600, picture


def test_gallery_pictures_exist_and_are_small(qgis_app):
    text, pictures = _pictures(REPO / "docs" / "gallery.md")
    gallery = [p for p in pictures if p.startswith("docs/gallery/")]
    assert len(gallery) >= 4, gallery
    _check(pictures)
    # every picture in docs/gallery/ is shown, and the commands that made it are there
    assert sorted(p.name for p in (REPO / "docs" / "gallery").glob("*.png")) == sorted(
        p.split("/")[-1] for p in gallery)
    for algorithm in ("sketch", "profiles", "toleranceguide", "exportlayout"):
        assert f"qgis_process run terrainsketch:{algorithm}" in text


def test_readme_pictures_exist_and_are_small(qgis_app):
    _, pictures = _pictures(REPO / "README.md")
    assert pictures
    _check(pictures)


def test_readme_is_a_front_door():
    """At most 12,000 characters, and every page it links exists."""
    text = (REPO / "README.md").read_text(encoding="utf-8")
    assert len(text) <= 12000, len(text)
    for link in re.findall(r"\]\((docs/[^)#]+)", text):
        assert (REPO / link).is_file(), link
