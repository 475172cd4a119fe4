"""A deliberately simple reference implementation of SPEC section 1 (rating every cell).

Written straight from the SPEC text, independently of core/rating.py, so the two can be compared
cell by cell.  Plain Python loops and lists, one profile at a time; slow, but easy to check by eye.

    rate_profile(z, metric, spacing, z_factor)   one profile (floats, None/NaN = nodata)
    rate_profiles_reference(z2d, valid, ...)     each row of a 2-D array (rate_profiles' API)
    rate_dem_reference(dem, valid, ...)          (row_rating, col_rating)

SPEC section 1, as read here:

* Nodata cells split a profile into runs of valid cells; each run is rated on its own; nodata
  cells get NaN.  A run's two end points get 0 (so a run of one or two cells is all zeros).
* Areas are computed on cell indices and raw elevations:
  ``A = 0.5 * ((z_b - z_a) * (c - a) - (z_c - z_a) * (b - a))`` for interior point b with current
  neighbours a < b < c (x_i = i).  A > 0: b above the chord (crest).
* AREA: eliminate, one at a time, the interior point of smallest |A| (strictly smaller wins, so
  the lowest index is taken on ties); recompute the areas of its two neighbours; stop at two
  points.  The running *bound* is the magnitude of the previous rating in this run (0 before the
  first) and never falls.  A point of non-zero area is rated ``sign(A) * max(|A|, bound)``; a
  point whose area is 0 when it goes is rated 0 while the bound is 0 (the collinear points of
  flats and straight slopes, which go first) and otherwise, a "late zero" whose area became 0
  after neighbours went, ``sign(latest non-zero A of that point) * bound``.  Zero areas are exact
  zeros (no epsilon).  Finally every rating is multiplied by spacing * z_factor.
* DISTANCE: the same elimination, but the ordering key is the perpendicular distance in metres
  ``2 |A_m| / |c - a|`` with A_m = A * spacing * z_factor and |c - a| the metric chord length
  (so the scales enter before the ordering); same sign, bound and late-zero rule.  The ordering
  compares exact squared distances (fractions of the float inputs), so exact ties stay ties.
* DOUGLAS_PEUCKER: split [a, c] at the interior point of largest |A| (first index on ties); its
  rating is ``sign(A) * min(offset, |rating of the point that split the enclosing section|)`` with
  offset = 2 |A_m| / |c - a| in metres; the whole profile's parent magnitude is infinite.  It
  has no running bound, so late zeros do not arise (a section whose largest offset is 0 is
  straight and its points stay 0).
"""
import math
from fractions import Fraction

AREA, DISTANCE, DOUGLAS_PEUCKER = 0, 1, 2


def _is_nodata(v):
    return v is None or (isinstance(v, float) and math.isnan(v)) or v != v


def _sign(v):
    if v > 0:
        return 1.0
    if v < 0:
        return -1.0
    return 0.0


def _area(z, a, b, c):
    """The SPEC's effective area on cell indices and raw elevations (run-local indices)."""
    return 0.5 * ((z[b] - z[a]) * (c - a) - (z[c] - z[a]) * (b - a))


def _offset(z, a, c, area_idx, spacing, z_factor):
    """Perpendicular distance in metres of the point with index-area ``area_idx`` from line a-c."""
    area_m = abs(area_idx) * spacing * z_factor
    chord = math.sqrt(((c - a) * spacing) ** 2 + ((z[c] - z[a]) * z_factor) ** 2)
    return 2.0 * area_m / chord


def _rate_run_visvalingam(z, metric, spacing, z_factor):
    n = len(z)
    ratings = [0.0] * n
    alive = list(range(n))          # the current profile, as run-local indices, in order
    bound = 0.0                     # magnitude of the previous rating; never falls

    exact_z = [Fraction(v) for v in z]
    exact_scale = Fraction(spacing) * Fraction(z_factor)

    def key_and_area(k):
        """(ordering key, magnitude, signed area on indices) of the point alive[k]."""
        a, b, c = alive[k - 1], alive[k], alive[k + 1]
        area = _area(z, a, b, c)
        if metric == AREA:
            return abs(area), abs(area), area
        # Order by the exact squared distance, so that distances which are equal in exact
        # arithmetic tie (lowest index first) instead of being ordered by rounding noise
        # (z factor 0.3048 on integer feet makes many such ties).
        za, zb, zc = exact_z[a], exact_z[b], exact_z[c]
        twice_area = (zb - za) * (c - a) - (zc - za) * (b - a)
        chord2 = (Fraction(spacing) * (c - a)) ** 2 + (Fraction(z_factor) * (zc - za)) ** 2
        return (twice_area * exact_scale) ** 2 / chord2, \
            _offset(z, a, c, area, spacing, z_factor), area

    keys = [None] * n               # keys[k], mags[k], areas[k] belong to alive[k]
    mags = [None] * n
    areas = [None] * n
    last_sign = [0.0] * n           # sign of each point's latest non-zero area (late zeros)

    def update(k):
        keys[k], mags[k], areas[k] = key_and_area(k)
        if areas[k] != 0:
            last_sign[alive[k]] = _sign(areas[k])

    for k in range(1, n - 1):
        update(k)

    while len(alive) > 2:
        best = 1
        for k in range(2, len(alive) - 1):
            if keys[k] < keys[best]:        # strict: the lowest index wins a tie
                best = k
        area = areas[best]
        if area != 0:
            rating = _sign(area) * max(mags[best], bound)
        elif bound == 0:
            rating = 0.0                    # a collinear point before any other went
        else:
            rating = last_sign[alive[best]] * bound   # a late zero
        ratings[alive[best]] = rating
        assert abs(rating) >= bound
        bound = abs(rating)
        del alive[best]
        del keys[best]
        del mags[best]
        del areas[best]
        for k in (best - 1, best):          # the two neighbours, now at these positions
            if 0 < k < len(alive) - 1:
                update(k)

    if metric == AREA:
        ratings = [r * spacing * z_factor for r in ratings]
    return ratings


def _rate_run_douglas_peucker(z, spacing, z_factor):
    n = len(z)
    ratings = [0.0] * n
    sections = [(0, n - 1, math.inf)]       # (a, c, rating magnitude of the splitting point)
    while sections:
        a, c, parent = sections.pop()
        if c - a < 2:
            continue
        best, best_area = None, None
        for b in range(a + 1, c):
            area = _area(z, a, b, c)
            if best is None or abs(area) > abs(best_area):   # strict: first index wins a tie
                best, best_area = b, area
        magnitude = min(_offset(z, a, c, best_area, spacing, z_factor), parent)
        ratings[best] = _sign(best_area) * magnitude
        sections.append((a, best, magnitude))
        sections.append((best, c, magnitude))
    return ratings


def _rate_run(z, metric, spacing, z_factor):
    if len(z) < 3:
        return [0.0] * len(z)
    if metric == DOUGLAS_PEUCKER:
        return _rate_run_douglas_peucker(z, spacing, z_factor)
    if metric in (AREA, DISTANCE):
        return _rate_run_visvalingam(z, metric, spacing, z_factor)
    raise ValueError(f"unknown metric {metric!r}")


def rate_profile(z, metric=AREA, spacing=1.0, z_factor=1.0, valid=None):
    """Ratings of one profile: a list of floats, NaN where ``z`` is None/NaN (or ``valid``
    False)."""
    z = list(z)
    n = len(z)
    ok = [not _is_nodata(v) for v in z]
    if valid is not None:
        ok = [bool(o) and bool(v) for o, v in zip(ok, valid)]
    out = [math.nan] * n
    i = 0
    while i < n:
        if not ok[i]:
            i += 1
            continue
        j = i
        while j < n and ok[j]:
            j += 1
        run = [float(v) for v in z[i:j]]
        out[i:j] = _rate_run(run, metric, float(spacing), float(z_factor))
        i = j
    return out


def rate_profiles_reference(z, valid=None, metric=AREA, spacing=1.0, z_factor=1.0):
    """Like rating.rate_profiles: each row of the 2-D ``z``; spacing a scalar or one per row."""
    import numpy as np

    z = np.asarray(z, dtype=float)
    rows = z.shape[0]
    spacings = np.broadcast_to(np.asarray(spacing, dtype=float), (rows,))
    out = np.full(z.shape, np.nan)
    for r in range(rows):
        row_valid = None if valid is None else list(np.asarray(valid)[r])
        out[r] = rate_profile(list(z[r]), metric, float(spacings[r]), z_factor, row_valid)
    return out


def rate_dem_reference(dem, valid=None, metric=AREA, row_spacing=1.0, col_spacing=1.0,
                       z_factor=1.0):
    """(row_rating, col_rating) of a DEM, looping over rows (west to east) then columns
    (north to south).  row_spacing: scalar or one value per row; col_spacing: scalar."""
    import numpy as np

    dem = np.asarray(dem, dtype=float)
    rows, cols = dem.shape
    mask = None if valid is None else np.asarray(valid, dtype=bool)
    row_spacings = np.broadcast_to(np.asarray(row_spacing, dtype=float), (rows,))
    row_rating = np.full(dem.shape, np.nan)
    col_rating = np.full(dem.shape, np.nan)
    for r in range(rows):
        row_rating[r] = rate_profile(list(dem[r]), metric, float(row_spacings[r]), z_factor,
                                     None if mask is None else list(mask[r]))
    for c in range(cols):
        col_rating[:, c] = rate_profile(list(dem[:, c]), metric, float(col_spacing), z_factor,
                                        None if mask is None else list(mask[:, c]))
    return row_rating, col_rating
