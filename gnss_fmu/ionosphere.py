"""Single-frequency (L1) ionospheric group delay for a receiver in low Earth orbit.

A receiver at 514 km is above the F2 peak: only the topside ionosphere and the plasmasphere
lie between it and the GPS satellites.  The electron density above the receiver is modelled
as two exponential layers starting at the receiver's radius R_r,

    n_e(h) = VTEC [ (1 - f_p) exp(-h / H_top) / H_top + f_p exp(-h / H_ps) / H_ps ],   h = r - R_r,

(topside O+ with scale height H_top, plasmasphere H+ with H_ps, a share f_p of the vertical
content) so that the vertical total electron content above the receiver is VTEC.  The slant
content along a line of sight at elevation E is the line integral of n_e up to the GPS orbit,
computed by quadrature (:func:`obliquity_factor`) once per receiver radius (to 1 km),
tabulated every 0.5 deg and interpolated, so the delay is

    I(E) = K_L1 VTEC(t, r) M(E),   K_L1 = 40.3 / f_L1^2 (m per electron/m^2), M(90 deg) = 1.

The vertical content varies with the Sun (:class:`VtecModel`): VTEC = V_night + (V_day -
V_night) max(0, cos chi), chi the solar zenith angle at the receiver (the dayside content of
the topside grows with solar illumination; the satellite's dawn-dusk orbit keeps chi near 90
deg except over the summer pole).  The receiver applies no ionospheric correction (the
broadcast Klobuchar model describes the whole ionosphere seen from the ground and would
over-correct a receiver above the peak), so the whole delay is a pseudorange error.  The
delay at one instant is the same for both receivers of the formation to < 1e-3 (200 m apart,
lines of sight parallel to 1e-5 rad): it cancels in the relative navigation exactly when both
use the same satellites.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from gnss_fmu.constellation import GPS_SEMI_MAJOR_AXIS_M, parse_epoch_utc

__all__ = ["L1_HZ", "K_L1_M3", "TECU", "obliquity_factor", "OBLIQUITY_GRID_RAD", "ObliquityTable", "sun_direction_ecef", "VtecModel"]

L1_HZ = 1575.42e6
"""GPS L1 carrier frequency, Hz (IS-GPS-200)."""

K_L1_M3 = 40.3 / L1_HZ**2
"""First-order group delay per unit of total electron content at L1, m per (electrons/m^2): 0.1624 m per TECU."""

TECU = 1.0e16
"""One TEC unit, electrons/m^2."""


def _slant_integral(elev_rad: np.ndarray, *, r_rx_m: float, scale_height_m: float, r_top_m: float) -> np.ndarray:
    """int_0^L exp(-(|r(s)| - R_r) / H) ds / H along rays from R_r at elevations ``elev_rad`` up to radius r_top."""
    sin_e = np.sin(np.asarray(elev_rad, dtype=float))[:, None]
    # path length to the top radius along each ray
    length = -r_rx_m * sin_e + np.sqrt((r_rx_m * sin_e) ** 2 + r_top_m**2 - r_rx_m**2)
    # quadrature nodes dense near the receiver, where the density is highest
    x = np.concatenate(([0.0], np.geomspace(1e-7, 1.0, 3000)))[None, :]
    s = x * length
    h = np.sqrt(r_rx_m**2 + s**2 + 2.0 * r_rx_m * s * sin_e) - r_rx_m
    f = np.exp(-h / scale_height_m)
    return np.sum(0.5 * (f[:, 1:] + f[:, :-1]) * np.diff(s, axis=1), axis=1) / scale_height_m


def obliquity_factor(elev_rad, *, r_rx_m: float, scale_height_m: float,
                     r_top_m: float = GPS_SEMI_MAJOR_AXIS_M) -> np.ndarray:
    """Slant / vertical electron content of an exponential layer starting at the receiver.

    ``M(E) = int exp(-h(s)/H) ds / int_0^(r_top - R_r) exp(-h/H) dh`` along the straight line
    from radius ``r_rx_m`` at elevation E to the radius ``r_top_m`` (the GPS orbit).  M = 1 at
    the zenith; at the horizon it tends to the Chapman grazing function sqrt(pi R_r / (2 H))
    for H << R_r.
    """
    e = np.atleast_1d(np.asarray(elev_rad, dtype=float))
    slant = _slant_integral(e, r_rx_m=r_rx_m, scale_height_m=scale_height_m, r_top_m=r_top_m)
    vertical = -math.expm1(-(r_top_m - r_rx_m) / scale_height_m)
    return slant / vertical


OBLIQUITY_GRID_RAD = np.radians(np.linspace(0.0, 90.0, 181))
"""Elevation grid of the tabulated obliquity (0.5 deg; linear interpolation within 3e-4 of M)."""


@lru_cache(maxsize=16)
def _obliquity_on_grid(r_rx_km: int, scale_height_m: float) -> np.ndarray:
    values = obliquity_factor(OBLIQUITY_GRID_RAD, r_rx_m=1e3 * r_rx_km, scale_height_m=scale_height_m)
    values.setflags(write=False)
    return values


class ObliquityTable:
    """M(E) of the two-layer profile on :data:`OBLIQUITY_GRID_RAD`, for a receiver radius rounded to 1 km
    (M changes by < 1e-4 per km of radius)."""

    def __init__(self, *, r_rx_m: float, topside_scale_height_m: float, plasmasphere_scale_height_m: float,
                 plasmasphere_fraction: float):
        self.r_rx_km = int(round(r_rx_m / 1e3))
        m_top = _obliquity_on_grid(self.r_rx_km, float(topside_scale_height_m))
        m_ps = _obliquity_on_grid(self.r_rx_km, float(plasmasphere_scale_height_m))
        self.values = (1.0 - plasmasphere_fraction) * m_top + plasmasphere_fraction * m_ps

    def __call__(self, elev_rad: np.ndarray) -> np.ndarray:
        """M at the elevations ``elev_rad`` (clipped to [0, 90] deg)."""
        return np.interp(elev_rad, OBLIQUITY_GRID_RAD, self.values)


_J2000_UTC = parse_epoch_utc("2000-01-01T12:00:00Z")


def sun_direction_ecef(days_since_j2000: float) -> np.ndarray:
    """Unit vector to the Sun in the Earth-fixed frame (low-precision solar coordinates, ~0.01 deg,
    and the Greenwich mean sidereal time; Astronomical Almanac, Sec. C "low precision formulas")."""
    d = days_since_j2000
    g = math.radians(357.529 + 0.98560028 * d)
    q = 280.459 + 0.98564736 * d
    lon = math.radians(q + 1.915 * math.sin(g) + 0.020 * math.sin(2.0 * g))
    eps = math.radians(23.439 - 0.00000036 * d)
    s_eci = np.array((math.cos(lon), math.cos(eps) * math.sin(lon), math.sin(eps) * math.sin(lon)))
    gmst = math.radians(280.46061837 + 360.98564736629 * d)
    c, s = math.cos(gmst), math.sin(gmst)
    return np.array((c * s_eci[0] + s * s_eci[1], -s * s_eci[0] + c * s_eci[1], s_eci[2]))


class VtecModel:
    """Vertical electron content above the receiver, electrons/m^2: day / night by the solar zenith angle."""

    def __init__(self, epoch_utc: str, *, vtec_day: float, vtec_night: float):
        self._day0 = (parse_epoch_utc(epoch_utc) - _J2000_UTC).total_seconds() / 86400.0
        self._day = float(vtec_day)
        self._night = float(vtec_night)

    def __call__(self, t_s: float, r_ecef_m: np.ndarray) -> float:
        sun = sun_direction_ecef(self._day0 + t_s / 86400.0)
        cos_chi = float(sun @ r_ecef_m) / math.sqrt(float(r_ecef_m @ r_ecef_m))
        return self._night + (self._day - self._night) * max(0.0, cos_chi)
