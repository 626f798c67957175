"""Relative orbit elements (paper Eq. 4) and the Hill frame (Eq. 5).

Conventions (paper Sec. II.A, READING-NOTES.md): ROE are *leader minus chaser*,
scaled by the *chaser's* semimajor axis; u = omega + M is the mean argument of
latitude. Element vectors are ``[a (m), e, i, raan, argp, M]`` with angles in
radians here (brahe's Keplerian order).
"""

from __future__ import annotations

import math

import numpy as np


def roe_from_elements(leader: np.ndarray, chaser: np.ndarray) -> np.ndarray:
    """Eq. (4): ROE (Da, aDex, aDey, aDix, aDiy, aDu), m, of leader w.r.t. chaser.

    ``leader`` and ``chaser`` are ``[a, e, i, raan, argp, M]`` (m, 1, rad...).
    Angle differences are wrapped to (-pi, pi].
    """
    a_l, e_l, i_l, raan_l, w_l, m_l = (float(v) for v in leader)
    a_c, e_c, i_c, raan_c, w_c, m_c = (float(v) for v in chaser)

    def wrap(x: float) -> float:
        return math.atan2(math.sin(x), math.cos(x))

    return np.array([
        a_l - a_c,
        a_c * (e_l * math.cos(w_l) - e_c * math.cos(w_c)),
        a_c * (e_l * math.sin(w_l) - e_c * math.sin(w_c)),
        a_c * (i_l - i_c),
        a_c * wrap(raan_l - raan_c) * math.sin(i_c),
        a_c * wrap((w_l + m_l) - (w_c + m_c)),
    ])


def chaser_elements_from_roe(leader: np.ndarray, roe: np.ndarray) -> np.ndarray:
    """Invert Eq. (4): the chaser's elements from the leader's and the ROE (m).

    a_c = a_l - Da; e_c (cos, sin) w_c = e_l (cos, sin) w_l - (aDex, aDey)/a_c;
    i_c = i_l - aDix/a_c; raan_c = raan_l - aDiy/(a_c sin i_c); u_c = u_l - aDu/a_c,
    M_c = u_c - w_c. Exact inverse of :func:`roe_from_elements` (the only implicit
    step, sin i_c in the Diy row, uses the already-known i_c).
    """
    a_l, e_l, i_l, raan_l, w_l, m_l = (float(v) for v in leader)
    da, dex, dey, dix, diy, du = (float(v) for v in roe)
    a_c = a_l - da
    ex_c = e_l * math.cos(w_l) - dex / a_c
    ey_c = e_l * math.sin(w_l) - dey / a_c
    e_c = math.hypot(ex_c, ey_c)
    # For a circular chaser the perigee is undefined; keep the leader's (u is what counts).
    w_c = math.atan2(ey_c, ex_c) if e_c > 0.0 else w_l
    i_c = i_l - dix / a_c
    raan_c = raan_l - diy / (a_c * math.sin(i_c))
    u_c = (w_l + m_l) - du / a_c
    m_c = u_c - w_c
    return np.array([a_c, e_c, i_c, raan_c % (2 * math.pi), w_c % (2 * math.pi), m_c % (2 * math.pi)])


def rtn_basis(state_eci: np.ndarray) -> np.ndarray:
    """Eq. (5): 3x3 matrix whose *columns* are e_R, e_T, e_N of a GCRF state (m, m/s).

    ``rtn_basis(x) @ v_rtn`` maps an RTN vector to GCRF; its transpose maps back.
    """
    r = np.asarray(state_eci[:3], dtype=float)
    v = np.asarray(state_eci[3:6], dtype=float)
    e_r = r / np.linalg.norm(r)
    h = np.cross(r, v)
    e_n = h / np.linalg.norm(h)
    e_t = np.cross(e_n, e_r)
    return np.column_stack((e_r, e_t, e_n))
