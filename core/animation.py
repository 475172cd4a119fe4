"""The pure logic of ``terrainsketch:animate``: which frames, where each frame's drawing lies,
and one page frame for all of them, so the drawing does not jump between frames.

Turntable (oblique sketches around the terrain).  The azimuths are START, START + STEP, ... up
to and including END (``turntable_azimuths``); a negative STEP turns the other way.  Each view's
layout lies in its own frame (SPEC section 5 and ``core.azimuth``): X from the left edge of the
view grid, Y from the front profile and the view grid's z_min, so the layouts of two azimuths
differ in extent and in where the terrain lies.  Every frame therefore gets a *pivot*: where
the centre of the DEM, at the DEM's lowest elevation, is drawn in that frame
(``oblique_frame``).  The page shows, in every frame, the same rectangle relative to the pivot
(``common_frames``): wide enough either side of the pivot for the widest view (so the terrain
turns about the page's vertical centre line) and high enough above and below it for the
tallest, so the ground stays at one height on the page and nothing is cut off.

The extent of a view is that of its whole *terrain block*, every valid cell as the layout
would draw it (X from the first valid cell's left edge to the last one's right edge, Y from the
lowest to the highest drawn cell), not that of the strokes a tolerance happens to keep: it is
known before sketching (frames stream, one at a time), and strokes never leave it (they run
through cell centres and midpoints between cells).

Walk (panoramas along a path).  Stations every SPACING metres along a polyline from its start
(``walk_stations``), each facing along the path: the direction of the chord from SPACING / 2
behind the station to SPACING / 2 ahead of it (clamped to the path's ends), which follows bends
without the jitter of the single segment under the station.
"""
import math
from dataclasses import dataclass

import numpy as np

MAX_FRAMES = 10000
_STEP_SLACK = 1e-9  # steps: an END this close to a step is reached


def turntable_azimuths(start, end, step, max_frames=MAX_FRAMES):
    """[start, start + step, ...] up to and including ``end`` (degrees, as given: callers
    normalise for the view).  Raises ValueError with the reason for a step of 0, an ``end``
    that the step moves away from, or more than ``max_frames`` frames."""
    start, end, step = float(start), float(end), float(step)
    for name, value in (("START", start), ("END", end), ("STEP", step)):
        if not math.isfinite(value):
            raise ValueError(f"{name} must be a finite number of degrees, not {value!r}")
    if step == 0:
        raise ValueError("STEP must not be 0: give the degrees between frames (negative to "
                         "turn the other way)")
    turns = (end - start) / step
    if turns < -_STEP_SLACK:
        raise ValueError(
            f"END ({end:g}) is {'before' if step > 0 else 'after'} START ({start:g}) and STEP "
            f"({step:g}) moves away from it: swap them, or give STEP "
            f"{'a negative' if step > 0 else 'a positive'} value to turn the other way")
    count = int(math.floor(max(turns, 0.0) + _STEP_SLACK)) + 1
    if count > max_frames:
        raise ValueError(f"{count} frames (START {start:g} to END {end:g} by {step:g}) are "
                         f"more than {max_frames}: give a larger STEP")
    return [start + i * step for i in range(count)]


def repeats_first(azimuths):
    """True when the last azimuth shows the same view as the first (a full turn: the loop
    shows one view twice)."""
    if len(azimuths) < 2:
        return False
    difference = math.fmod(azimuths[-1] - azimuths[0], 360.0)
    return abs(difference) < 1e-9 or abs(abs(difference) - 360.0) < 1e-9


# ---------------------------------------------------------------------------- frames


@dataclass
class Frame:
    """Where one frame's drawing lies in its own layout coordinates."""
    pivot: tuple  # (X, Y): the point that stays in one place on the page
    extent: tuple  # (xmin, ymin, xmax, ymax) of the drawing (or of what may be drawn)


def oblique_frame(z_view, along, across, separation, vertical_exaggeration, height_scale,
                  origin, centre, z_reference):
    """The :class:`Frame` of a vertical-oblique layout (SPEC section 5) of the view grid
    ``z_view`` ([profile from the front, cell from the left], NaN at nodata).

    along, across: layout units per cell along and across the profiles; separation: the
    profile separation (0: a fifth of ``across``, as ``core.sketch``); origin: (X0, Y0);
    centre: (u, v), the DEM's centre in the view frame in cell units (u from the left edge, v
    from the front edge); z_reference: the elevation of the pivot (the DEM's lowest, so the
    pivot is fixed to the ground for every view)."""
    z_view = np.asarray(z_view, dtype=np.float64)
    valid = np.isfinite(z_view)
    if not valid.any():
        raise ValueError("the view grid has no valid cell")
    separation = separation if separation > 0 else across / 5.0
    z_min = float(np.nanmin(z_view))
    x0, y0 = origin
    scale = vertical_exaggeration * height_scale
    profiles = np.flatnonzero(valid.any(axis=1))
    cells = np.flatnonzero(valid.any(axis=0))
    # Per profile its lowest and highest valid elevation: the drawn Y's extremes.
    low = np.nanmin(np.where(valid, z_view, np.inf)[profiles], axis=1)
    high = np.nanmax(np.where(valid, z_view, -np.inf)[profiles], axis=1)
    base = y0 + (profiles + 0.5) * separation
    extent = (x0 + cells[0] * along, float(np.min(base + scale * (low - z_min))),
              x0 + (cells[-1] + 1) * along, float(np.max(base + scale * (high - z_min))))
    u, v = centre
    pivot = (x0 + u * along, y0 + v * separation + scale * (z_reference - z_min))
    return Frame(pivot=pivot, extent=extent)


def rotated_centre(to_dem, shape, dem_shape):
    """(u, v) of the DEM's centre in a rotated view grid (``core.azimuth.Rotation``): to_dem
    maps the rotated grid's (col, row from the back) to DEM (col, row); v counts from the
    front edge, so v = rows - row."""
    (a, b, c), (d, e, f) = to_dem
    n_rows, n_cols = dem_shape
    # Solve [b c; e f] (col, row) = (n_cols / 2 - a, n_rows / 2 - d).
    det = b * f - c * e
    x, y = n_cols / 2.0 - a, n_rows / 2.0 - d
    col = (f * x - c * y) / det
    row = (-e * x + b * y) / det
    return col, shape[0] - row


def common_frames(frames):
    """One rectangle (xmin, ymin, xmax, ymax) per frame, each in its frame's own layout
    coordinates, all of one size and all placed alike about their pivots: the union of the
    frames' extents relative to their pivots, made symmetric left and right of the pivot."""
    if not frames:
        return []
    pivots = np.array([f.pivot for f in frames], dtype=np.float64)
    extents = np.array([f.extent for f in frames], dtype=np.float64)
    half_width = float(max(np.max(pivots[:, 0] - extents[:, 0]),
                           np.max(extents[:, 2] - pivots[:, 0]), 0.0))
    below = float(np.max(pivots[:, 1] - extents[:, 1]))
    above = float(np.max(extents[:, 3] - pivots[:, 1]))
    if half_width <= 0 or above + below <= 0:
        raise ValueError("the frames have no extent")
    return [(px - half_width, py - below, px + half_width, py + above)
            for px, py in pivots.tolist()]


# ---------------------------------------------------------------------------- walk


@dataclass
class Station:
    distance: float  # along the path from its start, in the path's units
    position: tuple  # (x, y)
    behind: tuple  # the chord the station faces along: from here ...
    ahead: tuple  # ... to here

    def grid_bearing(self):
        """Degrees clockwise from the frame's north (+y), in [0, 360)."""
        dx, dy = self.ahead[0] - self.behind[0], self.ahead[1] - self.behind[1]
        bearing = math.degrees(math.atan2(dx, dy)) % 360.0
        return 0.0 if bearing == 360.0 else bearing


def path_length(xy):
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    return float(np.sum(np.hypot(*np.diff(xy, axis=0).T))) if len(xy) > 1 else 0.0


def point_at(xy, cumulative, distance):
    """The point ``distance`` along the polyline (cumulative: distances of its vertices)."""
    distance = min(max(distance, 0.0), float(cumulative[-1]))
    i = int(np.searchsorted(cumulative, distance, side="right")) - 1
    i = min(max(i, 0), len(xy) - 2)
    length = cumulative[i + 1] - cumulative[i]
    t = 0.0 if length == 0 else (distance - cumulative[i]) / length
    return (float(xy[i, 0] + t * (xy[i + 1, 0] - xy[i, 0])),
            float(xy[i, 1] + t * (xy[i + 1, 1] - xy[i, 1])))


def walk_stations(xy, spacing, max_frames=MAX_FRAMES):
    """Stations every ``spacing`` along the polyline ``xy`` ((N, 2), in units of ``spacing``)
    from its start: distances 0, spacing, 2 spacing, ... up to the length.  Raises
    ValueError for a spacing that is not positive, a path of no length, or too many frames."""
    spacing = float(spacing)
    if not (math.isfinite(spacing) and spacing > 0):
        raise ValueError(f"SPACING must be greater than 0, not {spacing!r}")
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    if len(xy) < 2 or not np.all(np.isfinite(xy)):
        raise ValueError("the path needs at least two points")
    cumulative = np.concatenate(([0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))))
    length = float(cumulative[-1])
    if not length > 0:
        raise ValueError("the path has no length (all its points are the same)")
    count = int(math.floor(length / spacing + _STEP_SLACK)) + 1
    if count > max_frames:
        raise ValueError(f"{count} stations along {length:g} every {spacing:g} are more than "
                         f"{max_frames}: give a larger SPACING")
    stations = []
    for j in range(count):
        s = min(j * spacing, length)
        behind = point_at(xy, cumulative, s - spacing / 2.0)
        ahead = point_at(xy, cumulative, s + spacing / 2.0)
        stations.append(Station(s, point_at(xy, cumulative, s), behind, ahead))
    return stations
