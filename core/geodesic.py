"""Geodesics on the WGS 84 ellipsoid, vectorised (Vincenty 1975), for the panorama's ground frame.

The azimuthal equidistant projection centred on a point P maps a point Q to
(r sin theta, r cos theta), r the length of the geodesic P-Q and theta its azimuth at P: so going
from the projection to the ellipsoid is the *direct* geodesic problem, and back the *inverse*
one.  Vincenty's iterations are accurate to well under a millimetre; the direct one always
converges, the inverse one converges except for nearly antipodal points (thousands of
kilometres beyond any panorama), where it stops after ``MAX_ITERATIONS`` and returns its last
iterate.

Angles in degrees (azimuths clockwise from north), distances in metres.  Pure NumPy.
"""
import numpy as np

from .spacing import WGS84_A, WGS84_F

WGS84_B = WGS84_A * (1.0 - WGS84_F)
MAX_ITERATIONS = 200
_TOLERANCE = 1e-13  # radians of sigma or lambda: about 1e-6 m


def _series(u2):
    a = 1.0 + u2 / 16384.0 * (4096.0 + u2 * (-768.0 + u2 * (320.0 - 175.0 * u2)))
    b = u2 / 1024.0 * (256.0 + u2 * (-128.0 + u2 * (74.0 - 47.0 * u2)))
    return a, b


def _delta_sigma(b, sin_s, cos_s, cos_2sm):
    return b * sin_s * (cos_2sm + b / 4.0 * (
        cos_s * (-1.0 + 2.0 * cos_2sm ** 2)
        - b / 6.0 * cos_2sm * (-3.0 + 4.0 * sin_s ** 2) * (-3.0 + 4.0 * cos_2sm ** 2)))


def direct(lon0, lat0, azimuth, distance):
    """The end (lon, lat) of the geodesic of ``distance`` metres leaving (lon0, lat0) at
    ``azimuth``, and the geodesic's azimuth there (its forward direction).  Arrays broadcast.
    """
    f = WGS84_F
    lat0 = np.radians(np.asarray(lat0, dtype=np.float64))
    alpha1 = np.radians(np.asarray(azimuth, dtype=np.float64))
    s = np.asarray(distance, dtype=np.float64)
    sin_a1, cos_a1 = np.sin(alpha1), np.cos(alpha1)
    tan_u1 = (1.0 - f) * np.tan(lat0)
    cos_u1 = 1.0 / np.sqrt(1.0 + tan_u1 * tan_u1)
    sin_u1 = tan_u1 * cos_u1
    sigma1 = np.arctan2(tan_u1, cos_a1)
    sin_alpha = cos_u1 * sin_a1
    cos2_alpha = 1.0 - sin_alpha * sin_alpha
    u2 = cos2_alpha * (WGS84_A ** 2 - WGS84_B ** 2) / WGS84_B ** 2
    big_a, big_b = _series(u2)
    first = s / (WGS84_B * big_a)
    sigma = np.broadcast_to(first, np.broadcast(first, sigma1).shape).copy()
    for _ in range(MAX_ITERATIONS):
        cos_2sm = np.cos(2.0 * sigma1 + sigma)
        sin_s, cos_s = np.sin(sigma), np.cos(sigma)
        new = first + _delta_sigma(big_b, sin_s, cos_s, cos_2sm)
        done = np.all(np.abs(new - sigma) < _TOLERANCE)
        sigma = new
        if done:
            break
    cos_2sm = np.cos(2.0 * sigma1 + sigma)
    sin_s, cos_s = np.sin(sigma), np.cos(sigma)
    tmp = sin_u1 * sin_s - cos_u1 * cos_s * cos_a1
    lat = np.arctan2(sin_u1 * cos_s + cos_u1 * sin_s * cos_a1,
                     (1.0 - f) * np.sqrt(sin_alpha * sin_alpha + tmp * tmp))
    lam = np.arctan2(sin_s * sin_a1, cos_u1 * cos_s - sin_u1 * sin_s * cos_a1)
    c = f / 16.0 * cos2_alpha * (4.0 + f * (4.0 - 3.0 * cos2_alpha))
    big_l = lam - (1.0 - c) * f * sin_alpha * (
        sigma + c * sin_s * (cos_2sm + c * cos_s * (-1.0 + 2.0 * cos_2sm ** 2)))
    alpha2 = np.arctan2(sin_alpha, -tmp)
    lon = np.asarray(lon0, dtype=np.float64) + np.degrees(big_l)
    return lon, np.degrees(lat), np.degrees(alpha2)


def inverse(lon0, lat0, lon, lat):
    """(distance, azimuth at the start) of the geodesic from (lon0, lat0) to (lon, lat).

    The azimuth is in [0, 360); a point on the start itself gets distance 0 and azimuth 0.
    """
    f = WGS84_F
    lat0 = np.radians(np.asarray(lat0, dtype=np.float64))
    lat = np.radians(np.asarray(lat, dtype=np.float64))
    big_l = np.radians(np.asarray(lon, dtype=np.float64) - np.asarray(lon0, dtype=np.float64))
    big_l = (big_l + np.pi) % (2.0 * np.pi) - np.pi
    u1 = np.arctan((1.0 - f) * np.tan(lat0))
    u2 = np.arctan((1.0 - f) * np.tan(lat))
    sin_u1, cos_u1 = np.sin(u1), np.cos(u1)
    sin_u2, cos_u2 = np.sin(u2), np.cos(u2)
    shape = np.broadcast(big_l, u1, u2).shape
    lam = np.broadcast_to(big_l, shape).copy()
    for _ in range(MAX_ITERATIONS):
        sin_lam, cos_lam = np.sin(lam), np.cos(lam)
        sin_s = np.hypot(cos_u2 * sin_lam, cos_u1 * sin_u2 - sin_u1 * cos_u2 * cos_lam)
        cos_s = sin_u1 * sin_u2 + cos_u1 * cos_u2 * cos_lam
        sigma = np.arctan2(sin_s, cos_s)
        with np.errstate(invalid="ignore", divide="ignore"):
            sin_alpha = np.where(sin_s > 0, cos_u1 * cos_u2 * sin_lam / sin_s, 0.0)
            cos2_alpha = 1.0 - sin_alpha * sin_alpha
            cos_2sm = np.where(cos2_alpha > 0, cos_s - 2.0 * sin_u1 * sin_u2 / cos2_alpha, 0.0)
        c = f / 16.0 * cos2_alpha * (4.0 + f * (4.0 - 3.0 * cos2_alpha))
        new = big_l + (1.0 - c) * f * sin_alpha * (
            sigma + c * sin_s * (cos_2sm + c * cos_s * (-1.0 + 2.0 * cos_2sm ** 2)))
        done = np.all(np.abs(new - lam) < _TOLERANCE)
        lam = new
        if done:
            break
    sin_lam, cos_lam = np.sin(lam), np.cos(lam)
    sin_s = np.hypot(cos_u2 * sin_lam, cos_u1 * sin_u2 - sin_u1 * cos_u2 * cos_lam)
    cos_s = sin_u1 * sin_u2 + cos_u1 * cos_u2 * cos_lam
    sigma = np.arctan2(sin_s, cos_s)
    with np.errstate(invalid="ignore", divide="ignore"):
        sin_alpha = np.where(sin_s > 0, cos_u1 * cos_u2 * sin_lam / sin_s, 0.0)
        cos2_alpha = 1.0 - sin_alpha * sin_alpha
        cos_2sm = np.where(cos2_alpha > 0, cos_s - 2.0 * sin_u1 * sin_u2 / cos2_alpha, 0.0)
    u_sq = cos2_alpha * (WGS84_A ** 2 - WGS84_B ** 2) / WGS84_B ** 2
    big_a, big_b = _series(u_sq)
    distance = WGS84_B * big_a * (sigma - _delta_sigma(big_b, sin_s, cos_s, cos_2sm))
    azimuth = np.degrees(np.arctan2(cos_u2 * sin_lam,
                                    cos_u1 * sin_u2 - sin_u1 * cos_u2 * cos_lam)) % 360.0
    azimuth = np.where(distance > 0, azimuth, 0.0)
    return distance, azimuth
