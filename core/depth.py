"""Depth in a view (beyond the thesis, its sections 2.4.2.8, 3.3.1.5 and 5.4): depth cueing and
depth-dependent detail.

The *depth* of profile d is 0 at the front profile and 1 at the back one, linear in the profile
index between: ``depth(d) = (d - d_front) / (d_back - d_front)``, where d_front and d_back are the
nearest and farthest profiles holding a valid cell (so the empty corners of a rotated grid do not
count; profiles outside that range are clipped to 0 and 1; a single profile has depth 0).  The
profiles are equally spaced, so this is also the ground distance from the front, as a share of
the DEM's depth.

Depth-dependent detail (the mip-map idea of section 3.3.1.5): each type's tolerance rises with
depth, ``tol(d) = tol * (1 + strength * depth(d))``: the front keeps the tolerance the type was
given (or that its share selects over the whole DEM), the back profile ``1 + strength`` times it,
so distant profiles keep only their main features.  strength 0 is the thesis's constant tolerance.
"""
import numpy as np


def profile_depth(valid_view):
    """Depth of every profile of a view grid's valid mask ([d, k], d = 0 at the front)."""
    valid_view = np.asarray(valid_view, dtype=bool)
    n_prof = valid_view.shape[0]
    holding = np.flatnonzero(valid_view.any(axis=1))
    if holding.size < 2:
        return np.zeros(n_prof)
    front, back = int(holding[0]), int(holding[-1])
    return np.clip((np.arange(n_prof) - front) / float(back - front), 0.0, 1.0)


def raised_tolerance(tolerance, depth, strength):
    """tol(d) = tol * (1 + strength * depth(d)), one value per profile."""
    strength = float(strength)
    if not (np.isfinite(strength) and strength >= 0):
        raise ValueError(f"depth-dependent detail strength must be 0 or more, not {strength!r}")
    return float(tolerance) * (1.0 + strength * np.asarray(depth, dtype=np.float64))


def core_mask(rating, sign, tolerance, depth, strength):
    """Core cells of one type with its tolerance raised with depth (NaN: never core)."""
    limit = raised_tolerance(tolerance, depth, strength)[:, None]
    with np.errstate(invalid="ignore"):
        return sign * rating > limit
