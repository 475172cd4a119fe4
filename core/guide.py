"""The tolerance guide: how many core cells each tolerance selects (thesis section 3.3.3,
figure 3.16), per stroke type, so a cartographer can pick tolerances by eye.

For a type with sign s, the *rating magnitude* of a cell is s times the rating the type uses
(orthogonal or parallel in the chosen view).  Cells of magnitude 0 or more are the type's
candidates (the thesis counts zeros on both sides); a tolerance t selects the cells of
magnitude > t.  The share table uses ``corecells.tolerance_for_share``, the very function
the sketch's share mode uses, so its tolerances are the ones the sketch would take.
"""
from dataclasses import dataclass

import numpy as np

from . import corecells, views


@dataclass
class TypeDistribution:
    stroke_type: str
    n_valid: int  # valid cells of the DEM
    magnitudes: np.ndarray  # candidates' magnitudes (>= 0), largest first


@dataclass
class ShareRow:
    stroke_type: str
    share: float  # asked for, % of the valid cells
    tolerance: float
    n_core: int
    core_share: float  # selected, % of the valid cells


def type_ratings(row_rating, col_rating, view):
    """The view grid of the rating each type uses, in corecells.TYPES order."""
    orthogonal, parallel = views.orthogonal_and_parallel(row_rating, col_rating, view)
    return [parallel if uses else orthogonal for uses in corecells.USES_PARALLEL]


def distributions(row_rating, col_rating, view):
    """Per type, the sorted magnitudes of its candidate cells."""
    out = []
    for name, sign, rating in zip(corecells.TYPES, corecells.SIGNS,
                                  type_ratings(row_rating, col_rating, view)):
        valid = np.isfinite(rating)
        magnitude = sign * rating[valid]
        magnitude = np.sort(magnitude[magnitude >= 0])[::-1]
        out.append(TypeDistribution(name, int(np.count_nonzero(valid)), magnitude))
    return out


def share_table(row_rating, col_rating, view, shares):
    """For each type and each share (per cent), the share mode's tolerance and what it selects."""
    rows = []
    for name, sign, rating in zip(corecells.TYPES, corecells.SIGNS,
                                  type_ratings(row_rating, col_rating, view)):
        n_valid = int(np.count_nonzero(np.isfinite(rating)))
        for share in shares:
            tolerance = corecells.tolerance_for_share(rating, sign, float(share))
            n_core = int(np.count_nonzero(corecells.core_mask(rating, sign, tolerance)))
            rows.append(ShareRow(name, float(share), tolerance, n_core,
                                 100.0 * n_core / n_valid if n_valid else 0.0))
    return rows


def curve(distribution, max_points=1500):
    """Points (tolerance, % of valid cells selected) of the guide's curve, for a chart.

    Tolerance t = the r-th largest magnitude selects fewer than r cells (those strictly above
    it); the curve plots, at each sampled magnitude, the share of cells strictly above it.
    Ranks are sampled more densely among the largest magnitudes, where tolerances are chosen.
    Zero magnitudes are left out (a log axis cannot show them).
    """
    m = distribution.magnitudes
    m = m[m > 0]
    if m.size == 0 or distribution.n_valid == 0:
        return np.zeros(0), np.zeros(0)
    ranks = np.unique(np.concatenate((
        np.geomspace(1, m.size, num=max_points // 2).astype(np.int64),
        np.linspace(1, m.size, num=max_points // 2).astype(np.int64)))) - 1
    values = m[ranks]
    # Cells strictly above each sampled value: the first index of that value in m (descending).
    above = m.size - np.searchsorted(m[::-1], values, side="right")
    return values, 100.0 * above / distribution.n_valid


def parse_shares(text):
    """'0.5, 1, 2.5' -> [0.5, 1.0, 2.5]; ValueError with the offending item."""
    shares = []
    for item in str(text).replace(";", ",").split(","):
        item = item.strip()
        if not item:
            continue
        try:
            value = float(item)
        except ValueError:
            raise ValueError(f"'{item}' is not a number") from None
        if not 0.0 <= value <= 100.0:
            raise ValueError(f"{item} is not a share between 0 and 100 %")
        shares.append(value)
    if not shares:
        raise ValueError("no shares given")
    return sorted(set(shares))
