"""Where the observer's default measurement noise comes from: the receivers' error model.

Standard library only (the FMU interface takes its defaults from here).
"""

from __future__ import annotations

import math

from .constants import STEP_S

TABLE2_GPS_SIGMA_RTN_M = (13.3, 5.6, 5.1)
"""The paper's Table 2 'GPS navigation' 1-sigma of the relative position, R/T/N (m)."""
RECEIVER_CORRELATION_TIME_S = 60.0
"""Correlation time of the receivers' navigation errors (their own filter, Sec. II.E) (s)."""
RECEIVER_WHITE_FRACTION = 0.1
"""Share of the receivers' error variance that is white (docs/gnss.md) (1)."""


def equivalent_white_sigma_m(sigma_m: float, *, correlation_time_s: float, step_s: float, white_fraction: float) -> float:
    """1-sigma of white noise carrying the same low-frequency power as a receiver error (m).

    The receivers' solutions are themselves filtered (Sec. II.E: ~1 min), so their errors are a
    first-order Gauss-Markov process of correlation time tau plus a white part.  Sampled every h,
    the Gauss-Markov part has lag-one correlation rho = exp(-h/tau) and a low-frequency power
    (1 + rho)/(1 - rho) times that of white noise of the same variance; the EKF, which averages
    over about an orbit, must see that equivalent variance or it trusts a minute of correlated
    error as if it were six independent samples (measured: Da errors of 10 m after a ground
    maneuver with the plain sigma, 2.4 m with this one; docs/validation.md).

    >>> round(equivalent_white_sigma_m(1.0, correlation_time_s=60.0, step_s=10.0, white_fraction=0.1), 3)
    3.305
    """
    rho = math.exp(-step_s / correlation_time_s)
    factor = (1.0 - white_fraction) * (1.0 + rho) / (1.0 - rho) + white_fraction
    return sigma_m * math.sqrt(factor)


MEASUREMENT_SIGMA_RTN_M = tuple(
    round(equivalent_white_sigma_m(s, correlation_time_s=RECEIVER_CORRELATION_TIME_S, step_s=STEP_S, white_fraction=RECEIVER_WHITE_FRACTION), 2)
    for s in TABLE2_GPS_SIGMA_RTN_M
)
"""sigma of Eq. (53) for the R, T, N relative-position components (m): Table 2's GPS row made
equivalent-white for a 60 s correlation time (x 3.30: 43.96, 18.51, 16.86 m)."""
