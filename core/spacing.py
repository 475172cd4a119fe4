"""Horizontal spacing of DEM cells in metres (SPEC section 1).

Pure NumPy, no QGIS: the Processing algorithms decide which case applies and call these.

Geographic DEMs use the WGS 84 ellipsoid whatever their datum (the differences are far below
what a sketch can show):

* east-west, per row: the parallel through the row's centre is a circle of radius N(phi) cos(phi),
  N the prime-vertical radius of curvature, so neighbouring cells are N(phi) cos(phi) dlambda apart;
* north-south, one value for the DEM: the meridional radius of curvature M at the DEM's central
  latitude times dphi.
"""
import math

import numpy as np

WGS84_A = 6378137.0  # semi-major axis, metres
WGS84_F = 1.0 / 298.257223563  # flattening
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)  # first eccentricity squared


def prime_vertical_radius(lat_deg):
    """N(phi) = a / sqrt(1 - e^2 sin^2 phi), metres (scalar or array)."""
    s = np.sin(np.radians(lat_deg))
    return WGS84_A / np.sqrt(1.0 - WGS84_E2 * s * s)


def meridional_radius(lat_deg):
    """M(phi) = a (1 - e^2) / (1 - e^2 sin^2 phi)^(3/2), metres (scalar or array)."""
    s = np.sin(np.radians(lat_deg))
    return WGS84_A * (1.0 - WGS84_E2) / (1.0 - WGS84_E2 * s * s) ** 1.5


def geographic_spacing(y_max, x_res_deg, y_res_deg, height):
    """Spacing in metres of a north-up geographic grid.

    y_max: latitude of the grid's northern edge; x_res_deg, y_res_deg: cell size in degrees
    (positive); height: number of rows (row 0 is the northernmost).
    Returns (row_spacing, col_spacing): a float64 array with one east-west spacing per row,
    taken at the row's centre latitude, and one north-south spacing (a float) at the grid's
    central latitude.
    """
    lat_rows = y_max - (np.arange(height, dtype=np.float64) + 0.5) * y_res_deg
    row_spacing = (prime_vertical_radius(lat_rows) * np.cos(np.radians(lat_rows))
                   * math.radians(x_res_deg))
    lat_centre = y_max - 0.5 * height * y_res_deg
    col_spacing = float(meridional_radius(lat_centre) * math.radians(y_res_deg))
    return np.asarray(row_spacing, dtype=np.float64), col_spacing
