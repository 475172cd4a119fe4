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
    flat = np.asarray(rating, dtype=np.float64).ravel()
    n_valid = int(np.count_nonzero(np.isfinite(flat)))
    with np.errstate(invalid="ignore"):  # NaN compares False: valid cells only
        # sign * flat, without a temporary the size of the grid (sign is +1 or -1)
        magnitude = flat[flat > 0] if sign > 0 else -flat[flat < 0]
    target = int(round(share / 100.0 * n_valid))
    if magnitude.size == 0 or target <= 0:
        return float(magnitude.max()) if magnitude.size else 0.0
    if target >= magnitude.size:
        return 0.0
    return _share_boundary(magnitude, target, _prefilter_floor(magnitude, target))


def _prefilter_floor(magnitude, target):
    """A value at or below the (target+1)-th largest magnitude, guessed from a sample so that
    few magnitudes lie at or above it (a panorama has millions of ratings, and a share picks a
    few per cent); None when the share is too large for that to pay, or the guess misses."""
    if magnitude.size < PREFILTER_FROM or 8 * (target + 1) > magnitude.size:
        return None
    step = magnitude.size // PREFILTER_SAMPLE
    sample = magnitude[::step]
    # About twice the wanted number of values lie above the guess: a miss is rare.
    k = min(sample.size - 1, int(2.0 * (target + 1) * sample.size / magnitude.size) + 32)
    guess = float(np.partition(sample, sample.size - 1 - k)[sample.size - 1 - k])
    return guess if np.count_nonzero(magnitude >= guess) >= target + 1 else None


PREFILTER_FROM = 1 << 17    # magnitudes (below: one partition of them all is quick)
PREFILTER_SAMPLE = 1 << 16  # magnitudes in the sample the guess comes from


def _share_boundary(magnitude, target, floor=None):
    """The tolerance nearest to selecting ``target`` of the positive ``magnitude`` values.

    floor: None, or a value with at least target + 1 magnitudes at or above it: only those are
    partitioned (the result is the same: everything the rule looks at lies there, but for the
    largest value below the boundary, found separately when none lies there)."""
    top = magnitude if floor is None else magnitude[magnitude >= floor]
    # The (target+1)-th largest value: everything above it is selected, at most target cells.
    at = top.size - target - 1
    upper = float(np.partition(top, at)[at])
    n_upper = int(np.count_nonzero(top > upper))
    below = top[top < upper]
    if below.size or floor is None:
        lower = float(below.max()) if below.size else 0.0
        n_lower = int(np.count_nonzero(top > lower))
    else:  # every value kept is the boundary's: the next one down lies below the floor
        rest = magnitude[magnitude < floor]
        lower = float(rest.max()) if rest.size else 0.0
        n_lower = top.size
    return upper if target - n_upper <= n_lower - target else lower


def core_mask(rating, sign, tolerance):
    """Cells whose rating is beyond the tolerance on the type's side (NaN: never)."""
    with np.errstate(invalid="ignore"):
        # sign * rating > tolerance, without the product's temporary (sign is +1 or -1)
        return rating > tolerance if sign > 0 else rating < -tolerance
