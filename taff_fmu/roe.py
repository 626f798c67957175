"""Relative orbit elements (ROE) and their mapping to the Hill frame, Eqs. (1)-(4), (8), (23).

The ROE vector is ``(Da, a Dex, a Dey, a Dix, a Diy, a Du)`` in metres, leader minus chaser,
scaled by the chaser's semimajor axis a (Eq. 4).  Index constants name the components so no
code indexes the vector by a bare number.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

DA, DEX, DEY, DIX, DIY, DU = range(6)
ROE_NAMES = ("da", "dex", "dey", "dix", "diy", "du")


class KeplerianElements(NamedTuple):
    """Keplerian elements: a (m), e, i, raan, argp, mean anomaly (rad)."""

    a_m: float
    e: float
    i_rad: float
    raan_rad: float
    argp_rad: float
    mean_anomaly_rad: float


def wrap_angle_rad(x: float) -> float:
    """Angle wrapped to [-pi, pi)."""
    return (x + math.pi) % (2.0 * math.pi) - math.pi


def roe_from_elements(chaser: KeplerianElements, leader: KeplerianElements) -> np.ndarray:
    """Relative orbit elements from the Keplerian elements of chaser (1) and leader (2), Eq. (4) (m)."""
    a = chaser.a_m
    u1 = chaser.argp_rad + chaser.mean_anomaly_rad
    u2 = leader.argp_rad + leader.mean_anomaly_rad
    return np.array(
        [
            leader.a_m - chaser.a_m,
            a * (leader.e * math.cos(leader.argp_rad) - chaser.e * math.cos(chaser.argp_rad)),
            a * (leader.e * math.sin(leader.argp_rad) - chaser.e * math.sin(chaser.argp_rad)),
            a * (leader.i_rad - chaser.i_rad),
            a * wrap_angle_rad(leader.raan_rad - chaser.raan_rad) * math.sin(chaser.i_rad),
            a * wrap_angle_rad(u2 - u1),
        ]
    )


def chaser_elements_from_roe(leader: KeplerianElements, roe_m: np.ndarray) -> KeplerianElements:
    """Chaser elements that give the ROE ``roe_m`` with respect to ``leader``: Eq. (4) inverted.

    Eq. (4) scales by the chaser's a = a_leader - Da; its eccentricity vector and inclination
    follow by subtraction, the node from Dix_y / sin(i_chaser), the mean argument of latitude
    u_chaser = u_leader - Du/a with the chaser's argument of perigee from its eccentricity vector.
    """
    da, adex, adey, adix, adiy, adu = (float(x) for x in roe_m)
    a = leader.a_m - da
    ex = leader.e * math.cos(leader.argp_rad) - adex / a
    ey = leader.e * math.sin(leader.argp_rad) - adey / a
    e = math.hypot(ex, ey)
    argp = math.atan2(ey, ex) if e > 0.0 else leader.argp_rad  # circular chaser: u is what counts
    inc = leader.i_rad - adix / a
    raan = leader.raan_rad - adiy / (a * math.sin(inc))
    u = leader.argp_rad + leader.mean_anomaly_rad - adu / a
    return KeplerianElements(a, e, inc, raan % (2 * math.pi), argp % (2 * math.pi), (u - argp) % (2 * math.pi))


def hill_state_matrix(u_rad: float, i_rad: float, du_since_epoch_rad: float = 0.0) -> np.ndarray:
    """The 6x6 matrix of Eq. (8): (Dr_R, Dr_T, Dr_N, Dv_R/n, Dv_T/n, Dv_N/n) = M(u) Dalpha(t0).

    ``du_since_epoch_rad`` is u - u0, the argument of latitude travelled since the ROE epoch
    (the secular drift of Dr_T caused by Da); 0 maps the ROE of the current instant.
    """
    c, s = math.cos(u_rad), math.sin(u_rad)
    cot_i = math.cos(i_rad) / math.sin(i_rad)
    return np.array(
        [
            [1.0, -c, -s, 0.0, 0.0, 0.0],
            [-1.5 * du_since_epoch_rad, 2.0 * s, -2.0 * c, 0.0, cot_i, 1.0],
            [0.0, 0.0, 0.0, s, -c, 0.0],
            [0.0, s, -c, 0.0, 0.0, 0.0],
            [-1.5, 2.0 * c, 2.0 * s, 0.0, 0.0, 0.0],
            [0.0, 0.0, 0.0, c, s, 0.0],
        ]
    )


def roe_matrix(u_rad: float, i_rad: float, du_since_epoch_rad: float = 0.0) -> np.ndarray:
    """The 6x6 matrix of Eq. (23): Dalpha(t0) = M(u) (Dr_R, Dr_T, Dr_N, Dv_R/n, Dv_T/n, Dv_N/n).

    The exact inverse of Eq. (8) (its (u - u0) terms refer the ROE back to the epoch u0).
    """
    c, s = math.cos(u_rad), math.sin(u_rad)
    cot_i = math.cos(i_rad) / math.sin(i_rad)
    w = du_since_epoch_rad
    return np.array(
        [
            [4.0, 0.0, 0.0, 0.0, 2.0, 0.0],
            [3.0 * c, 0.0, 0.0, s, 2.0 * c, 0.0],
            [3.0 * s, 0.0, 0.0, -c, 2.0 * s, 0.0],
            [0.0, 0.0, s, 0.0, 0.0, c],
            [0.0, 0.0, -c, 0.0, 0.0, s],
            [6.0 * w, 1.0, c * cot_i, -2.0, 3.0 * w, -s * cot_i],
        ]
    )


def roe_from_hill_state(dr_rtn_m: np.ndarray, dv_rtn_m_s: np.ndarray, *, u_rad: float, i_rad: float, n_rad_s: float) -> np.ndarray:
    """ROE (m) from the relative position and velocity in the Hill frame, Eq. (23) at u = u0."""
    return roe_matrix(u_rad, i_rad) @ np.concatenate((dr_rtn_m, np.divide(dv_rtn_m_s, n_rad_s)))


def position_jacobian(u_rad: float, i_rad: float) -> np.ndarray:
    """The 3x6 observation matrix G = dh/dDalpha of Eq. (52)/(54): the position rows of Eq. (8) at u = u0
    (the same numbers as ``hill_state_matrix(u_rad, i_rad)[:3]``, without forming the velocity rows)."""
    c, s = math.cos(u_rad), math.sin(u_rad)
    cot_i = math.cos(i_rad) / math.sin(i_rad)
    return np.array(
        [
            [1.0, -c, -s, 0.0, 0.0, 0.0],
            [-0.0, 2.0 * s, -2.0 * c, 0.0, cot_i, 1.0],  # -1.5 (u - u0) at u = u0, signed zero as Eq. (8) forms it
            [0.0, 0.0, 0.0, s, -c, 0.0],
        ]
    )
