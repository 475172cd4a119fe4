"""Make the checkout importable as the package ``terrain_sketch`` whatever its folder is named.

QGIS loads the plugin as ``terrain_sketch`` and tests import it the same way, through a symlink
in build/pkg (git-ignored).
"""
import os
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
PKG_PARENT = REPO / "build" / "pkg"
SHARED_DATA = REPO.parent / "shared" / "data"


def _link_package():
    PKG_PARENT.mkdir(parents=True, exist_ok=True)
    link = PKG_PARENT / "terrain_sketch"
    if not link.is_symlink() or link.resolve() != REPO:
        if link.is_symlink() or link.exists():
            link.unlink()
        os.symlink(REPO, link, target_is_directory=True)
    if str(PKG_PARENT) not in sys.path:
        sys.path.insert(0, str(PKG_PARENT))


_link_package()


@pytest.fixture(scope="session")
def shared_data():
    """The folder ../shared/data, or skip: a user's fresh clone does not have it."""
    if not SHARED_DATA.is_dir():
        pytest.skip(f"shared test data not found at {SHARED_DATA}")
    return SHARED_DATA
