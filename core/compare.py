"""Comparing the three rating methods (thesis chapter 4, tables 4.2 and 4.4).

Each metric is sketched with the same sketching parameters at tolerances chosen so that every
method selects the same number of core cells of each type: that is what the share mode does.
With tolerances given as rating values, they are taken as values of a *reference* metric
(normally the effective area), and the counts they select there set the shares for the others.
"""
from dataclasses import dataclass, replace

import numpy as np

from . import corecells, sketch, views
from .errors import Cancelled

METRIC_NAMES = ("effective area", "perpendicular distance", "Douglas-Peucker")
TOTAL = "total"


@dataclass
class Comparison:
    results: dict  # metric -> core.sketch.SketchResult
    params: dict  # metric -> the core.sketch.SketchParams it was sketched with
    n_valid: int  # valid cells of the DEM


@dataclass
class MethodRow:
    metric: int
    stroke_type: str  # one of corecells.TYPES, or TOTAL
    tolerance: float  # NaN on the total row
    n_core: int
    core_share: float  # % of the valid cells
    n_strokes: int
    n_cells: int  # cells covered by the p-strokes
    cell_share: float  # % of the valid cells


def matched_shares(row_rating, col_rating, params):
    """The per-type shares (%) that the reference tolerances select, with the valid count."""
    orthogonal, parallel = views.orthogonal_and_parallel(row_rating, col_rating, params.view)
    n_valid = int(np.count_nonzero(np.isfinite(orthogonal)))
    tolerances = sketch.resolve_tolerances(orthogonal, parallel, params)
    shares = []
    for i, sign in enumerate(corecells.SIGNS):
        rating = parallel if corecells.USES_PARALLEL[i] else orthogonal
        n_core = int(np.count_nonzero(corecells.core_mask(rating, sign, tolerances[i])))
        shares.append(100.0 * n_core / n_valid if n_valid else 0.0)
    return tuple(shares), n_valid


def compare(grid, ratings, params, reference=0, progress=None):
    """Sketch with each metric's ratings at matched core-cell counts.

    ratings: {metric: (row_rating, col_rating)}; params: core.sketch.SketchParams (share mode,
    or value mode with tolerances of the ``reference`` metric).  Returns
    ({metric: SketchResult}, {metric: SketchParams used}).
    """
    if params.tolerance_mode == sketch.VALUE:
        if reference not in ratings:
            raise ValueError(f"the reference metric {reference} has no ratings")
        shares, _ = matched_shares(*ratings[reference], params)
        matched = replace(params, tolerance_mode=sketch.SHARE, tolerances=shares)
    else:
        matched = params
    results, used = {}, {}
    metrics = sorted(ratings)
    for n, metric in enumerate(metrics):
        # The reference keeps its own tolerances exactly; the others match its counts.
        own = params if (params.tolerance_mode == sketch.VALUE and metric == reference) \
            else matched

        def step(fraction, n=n):
            if progress is None:
                return True
            return progress((n + fraction) / len(metrics))

        results[metric] = sketch.sketch(grid, *ratings[metric], own, step)
        used[metric] = own
        if progress is not None and progress((n + 1) / len(metrics)) is False:
            raise Cancelled()
    return Comparison(results, used, int(np.count_nonzero(np.isfinite(grid.z))))


def table(comparison):
    """Rows of table 4.4 (and 4.2): per metric, each type then the total."""
    rows = []
    n_valid = comparison.n_valid
    for metric in sorted(comparison.results):
        result = comparison.results[metric]
        for s in result.stats:
            rows.append(MethodRow(metric, s.stroke_type, s.tolerance, s.n_core, s.core_share,
                                  s.n_strokes if s.drawn else 0,
                                  s.n_stroke_cells if s.drawn else 0,
                                  _share(s.n_stroke_cells if s.drawn else 0, n_valid)))
        n_core = sum(s.n_core for s in result.stats)
        n_strokes = sum(s.n_strokes for s in result.stats if s.drawn)
        n_cells = sum(s.n_stroke_cells for s in result.stats if s.drawn)
        rows.append(MethodRow(metric, TOTAL, float("nan"), n_core, _share(n_core, n_valid),
                              n_strokes, n_cells, _share(n_cells, n_valid)))
    return rows


def _share(count, n_valid):
    return 100.0 * count / n_valid if n_valid else 0.0

