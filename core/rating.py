"""Rating every cell of every profile (SPEC section 1).  API placeholder, implementation follows."""
AREA, DISTANCE, DOUGLAS_PEUCKER = 0, 1, 2


def rate_profiles(z, valid=None, metric=AREA, spacing=1.0, z_factor=1.0, progress=None):
    """Rate every cell of each row of ``z`` (shape (P, n)).

    valid: bool mask of the same shape (None: all finite cells); invalid cells split a row
    into separate profiles.  spacing: metres between neighbouring cells, a scalar or one value
    per row.  Returns float64 ratings of the same shape, NaN where invalid, 0 at profile ends.
    progress(fraction) is called now and then; returning False raises errors.Cancelled.
    """
    raise NotImplementedError


def rate_dem(dem, valid=None, metric=AREA, row_spacing=1.0, col_spacing=1.0, z_factor=1.0,
             progress=None):
    """Row and column ratings of a DEM (rows west to east, columns north to south).

    row_spacing: scalar or one value per row (geographic DEMs); col_spacing: scalar.
    Returns (row_rating, col_rating), each float64 of the DEM's shape, NaN where invalid.
    """
    raise NotImplementedError
