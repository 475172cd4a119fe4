"""The DEM drawn as profile lines in the sketch's vertical-oblique layout (thesis figures 3.1
and 3.8): every profile, or every n-th, with hidden lines removed as in the sketch.

This is what ridgeline ("joy plot") drawings show, so it is the baseline a sketch is compared
with.  The drawn heights follow SPEC section 5 exactly as ``core.sketch`` draws them, so a
profile drawing and a sketch with the same vertical exaggeration and separation lie on top of
each other.  Only the drawn profiles hide one another: with every n-th profile the ones left
out hide nothing, as on a drawing that never had them.
"""
from dataclasses import dataclass

import numpy as np

from . import layout, views
from .errors import Cancelled


@dataclass
class Drawing:
    """The vertical-oblique drawing of one view: drawn heights of every cell, [d, k]."""
    y: np.ndarray  # layout Y of every cell of the view grid (NaN at nodata)
    valid: np.ndarray
    separation: float  # layout units between neighbouring profiles
    z_min: float
    x0: float  # layout X of the viewer's left edge
    along: float  # layout units between cells along a profile


@dataclass
class ProfileLine:
    profile: int  # index from the front
    first_cell: int  # of its run of valid cells, from the viewer's left
    last_cell: int
    parts: list  # visible parts, each (N, 2) in layout coordinates


def drawing(grid, view, vertical_exaggeration=3.0, separation=0.0):
    """Drawn heights ``Y0 + (d + 0.5) * separation + VE * (z - z_min)`` of the view grid.

    separation 0 takes a fifth of the spacing between profiles, as the sketch does."""
    z_view = views.to_view(grid.z, view)
    valid = np.isfinite(z_view)
    rows = views.profiles_are_rows(view)
    along = grid.cell_width if rows else grid.cell_height
    across = grid.cell_height if rows else grid.cell_width
    separation = separation if separation > 0 else across / 5.0
    z_min = float(np.nanmin(grid.z)) if valid.any() else 0.0
    x0, y0 = grid.lower_left()
    y = (y0 + (np.arange(z_view.shape[0])[:, None] + 0.5) * separation
         + vertical_exaggeration * grid.height_scale * (z_view - z_min))
    return Drawing(y, valid, separation, z_min, x0, along)


def drawn_profiles(n_profiles, step=1):
    """Indices of the profiles drawn with every ``step``-th one: 0, step, 2 step, ..."""
    if int(step) != step or step < 1:
        raise ValueError(f"step must be a whole number of at least 1, got {step!r}")
    return np.arange(0, n_profiles, int(step))


def profile_lines(grid, view, step=1, vertical_exaggeration=3.0, separation=0.0,
                  progress=None):
    """Visible parts of every ``step``-th profile: (list of ProfileLine, Drawing).

    One ProfileLine per run of valid cells of a drawn profile, front to back, left to right;
    its parts run from the run's first to its last cell centre.  Hidden lines are computed
    against the drawn profiles only.  progress(fraction) returning False cancels.
    """
    def report(fraction):
        if progress is not None and progress(fraction) is False:
            raise Cancelled()

    drawn = drawing(grid, view, vertical_exaggeration, separation)
    chosen = drawn_profiles(drawn.y.shape[0], step)
    y = drawn.y[chosen]
    valid = drawn.valid[chosen]
    report(0.05)
    t0, t1 = layout.visible_intervals(
        y, valid, None if progress is None else (lambda f: progress(0.05 + 0.75 * f)))
    # Runs of valid cells of each drawn profile (a nodata gap splits a profile).
    padded = np.pad(valid, ((0, 0), (1, 1)))
    step_up = np.flatnonzero(np.diff(padded.astype(np.int8), axis=1).ravel() == 1)
    step_down = np.flatnonzero(np.diff(padded.astype(np.int8), axis=1).ravel() == -1)
    width = valid.shape[1] + 1
    row, first = np.divmod(step_up, width)
    last = step_down % width - 1
    points, offsets, owner = layout.visible_pieces_many(y, t0, t1, row, first + 0.5, last + 0.5)
    report(0.9)
    xy = np.column_stack((drawn.x0 + points[:, 0] * drawn.along, points[:, 1]))
    piece_first = np.searchsorted(owner, np.arange(row.size + 1))
    lines = []
    for j in range(row.size):
        parts = [xy[offsets[p]:offsets[p + 1]] for p in range(piece_first[j], piece_first[j + 1])]
        lines.append(ProfileLine(int(chosen[row[j]]), int(first[j]), int(last[j]), parts))
    report(1.0)
    return lines, drawn
