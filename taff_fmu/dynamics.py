"""J2-perturbed relative motion model of the flight core, Eqs. (12)-(17), (19), (24), (49)-(50).

The model is the paper's linear one: Keplerian drift of Du caused by Da (Eq. 13), secular J2
rotation of De (Eq. 17), linear drift of Diy and of Du caused by Dix (Eq. 16), and the
Gauss variational equations for an impulsive maneuver (Eq. 24).  ROE in metres, ordered as in
:mod:`taff_fmu.roe`; time in seconds; angles in radians.
"""

from __future__ import annotations

import math

import numpy as np

from .constants import J2, R_EARTH_M
from .roe import DA, DEX, DEY, DIX, DIY, DU


def j2_gamma(a_m: float, e: float = 0.0) -> float:
    """gamma = J2/2 (R_E / (a (1 - e^2)))^2, Eq. (14) (dimensionless)."""
    return 0.5 * J2 * (R_EARTH_M / (a_m * (1.0 - e * e))) ** 2


def j2_secular_rates_rad_s(*, n_rad_s: float, a_m: float, e: float, i_rad: float) -> dict[str, float]:
    """Secular J2 rates of argp, RAAN and u = argp + M, Eq. (15) (a, e, i have none) (rad/s)."""
    g = j2_gamma(a_m, e)
    c2 = math.cos(i_rad) ** 2
    return {
        "argp": 1.5 * n_rad_s * g * (5.0 * c2 - 1.0),
        "raan": -3.0 * n_rad_s * g * math.cos(i_rad),
        "u": 1.5 * n_rad_s * g * ((5.0 * c2 - 1.0) + math.sqrt(1.0 - e * e) * (3.0 * c2 - 1.0)),
    }


def eccentricity_phase_rate_rad_s(*, n_rad_s: float, a_m: float, i_rad: float) -> float:
    """Rotation rate of the relative eccentricity vector, phi_dot = 3/2 n gamma (5 cos^2 i - 1), Eq. (17)."""
    return 1.5 * n_rad_s * j2_gamma(a_m) * (5.0 * math.cos(i_rad) ** 2 - 1.0)


def roe_rate(roe_m: np.ndarray, *, n_rad_s: float, a_m: float, i_rad: float) -> np.ndarray:
    """Time derivative of the ROE under J2 and Keplerian drift, Eq. (16) (m/s)."""
    g = j2_gamma(a_m)
    phi_dot = eccentricity_phase_rate_rad_s(n_rad_s=n_rad_s, a_m=a_m, i_rad=i_rad)
    rate = np.zeros(6)
    rate[DEX] = -phi_dot * roe_m[DEY]
    rate[DEY] = phi_dot * roe_m[DEX]
    rate[DIY] = 3.0 * n_rad_s * g * math.sin(i_rad) ** 2 * roe_m[DIX]
    rate[DU] = -12.0 * n_rad_s * g * math.sin(2.0 * i_rad) * roe_m[DIX] - 1.5 * n_rad_s * roe_m[DA]
    return rate


def du_drift_from_da_m(*, da_m: float, n_rad_s: float, dt_s: float) -> float:
    """Variation of a Du caused by Da over dt, Eq. (19): a dDu = -3/2 n dt Da (m)."""
    return -1.5 * n_rad_s * dt_s * da_m


_IDENTITY_6 = np.eye(6)
"""The 6x6 identity, formed once: copying it costs a tenth of ``np.eye(6)``."""


def state_transition_matrix(*, dt_s: float, n_rad_s: float, a_m: float, i_rad: float) -> np.ndarray:
    """State transition matrix Phi(t, t0) of the ROE, Eqs. (49)-(50), with u - u0 = n (t - t0)."""
    g = j2_gamma(a_m)
    phi_dt = eccentricity_phase_rate_rad_s(n_rad_s=n_rad_s, a_m=a_m, i_rad=i_rad) * dt_s
    du = n_rad_s * dt_s
    stm = _IDENTITY_6.copy()
    stm[DEX, DEY] = -phi_dt
    stm[DEY, DEX] = phi_dt
    stm[DIY, DIX] = 3.0 * g * math.sin(i_rad) ** 2 * du
    stm[DU, DA] = -1.5 * du
    stm[DU, DIX] = -12.0 * g * math.sin(2.0 * i_rad) * du
    return stm


def maneuver_matrix(*, u_rad: float, i_rad: float, n_rad_s: float, dt_since_maneuver_s: float) -> np.ndarray:
    """The 6x3 matrix M of Eq. (24): dDalpha = -(1/n) M dv_RTN for a chaser maneuver at u.

    Returns -(1/n) M (m per m/s), evaluated ``dt_since_maneuver_s`` = t - t_M after the burn
    (the Du row carries the drift caused by the change of Da).  A leader maneuver changes the
    ROE by the opposite amount (ROE are leader minus chaser).
    """
    c, s = math.cos(u_rad), math.sin(u_rad)
    cot_i = math.cos(i_rad) / math.sin(i_rad)
    m = np.array(
        [
            [0.0, 2.0, 0.0],
            [s, 2.0 * c, 0.0],
            [-c, 2.0 * s, 0.0],
            [0.0, 0.0, c],
            [0.0, 0.0, s],
            [-2.0, -3.0 * n_rad_s * dt_since_maneuver_s, -s * cot_i],
        ]
    )
    return -m / n_rad_s


def roe_change_from_maneuver(
    dv_rtn_m_s: np.ndarray, *, u_rad: float, i_rad: float, n_rad_s: float, dt_since_maneuver_s: float, by_leader: bool = False
) -> np.ndarray:
    """ROE change (m) caused by an impulsive maneuver dv (m/s, RTN of the satellite that burns), Eq. (24)."""
    change = maneuver_matrix(u_rad=u_rad, i_rad=i_rad, n_rad_s=n_rad_s, dt_since_maneuver_s=dt_since_maneuver_s) @ dv_rtn_m_s
    return -change if by_leader else change
