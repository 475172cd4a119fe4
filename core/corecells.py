"""Core cells and their tolerances (SPEC section 3).

A cell is a core cell of a positive type when its rating exceeds the type's tolerance, of a
negative type when its rating is below minus the tolerance.  Tolerances come either as a rating
value or as a share of the DEM's valid cells, which carries over between DEMs of different
scale and relief (thesis chapter 5).
"""
import numpy as np

# The four stroke types in the thesis's order of importance: (name, parameter key, uses the
# parallel rating, sign).
TYPES = ("+parallel", "+orthogonal", "-orthogonal", "-parallel")
TYPE_KEYS = ("POS_PARALLEL", "POS_ORTHOGONAL", "NEG_ORTHOGONAL", "NEG_PARALLEL")
USES_PARALLEL = (True, False, False, True)
SIGNS = (1, 1, -1, -1)

SHARE, VALUE = 0, 1
# Thesis table 4.2: shares of the Port Talbot DEM's cells selected by the table 4.3 tolerances.
THESIS_SHARES = (2.5, 0.9, 1.0, 1.3)
# Thesis table 4.3 tolerances for the effective-area metric, square metres.
THESIS_AREA_TOLERANCES = (1000.0, 4000.0, 4000.0, 4000.0)


def tolerance_for_share(rating, sign, share):
    """The tolerance that makes ``share`` per cent of the valid cells core cells of the type.

    ``rating`` holds NaN where the DEM has nodata.  With ties at the boundary no tolerance
    gives the share exactly; the count nearest to it is chosen (ties: the smaller count).
    """
    if not 0.0 <= share <= 100.0:
        raise ValueError(f"share must be between 0 and 100 %, got {share!r}")
    valid = np.isfinite(rating)
    n_valid = int(np.count_nonzero(valid))
    magnitude = sign * rating[valid]
    magnitude = magnitude[magnitude > 0]
    target = int(round(share / 100.0 * n_valid))
    if magnitude.size == 0 or target <= 0:
        return float(magnitude.max()) if magnitude.size else 0.0
    if target >= magnitude.size:
        return 0.0
    # The (target+1)-th largest value: everything above it is selected, at most target cells.
    upper = float(np.partition(magnitude, magnitude.size - target - 1)[magnitude.size - target - 1])
    n_upper = int(np.count_nonzero(magnitude > upper))
    below = magnitude[magnitude < upper]
    lower = float(below.max()) if below.size else 0.0
    n_lower = int(np.count_nonzero(magnitude > lower))
    return upper if target - n_upper <= n_lower - target else lower


def core_mask(rating, sign, tolerance):
    """Cells whose rating is beyond the tolerance on the type's side (NaN: never)."""
    with np.errstate(invalid="ignore"):
        return sign * rating > tolerance
