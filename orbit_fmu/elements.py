"""Relative orbit elements (paper Eq. 4) and the Hill frame (Eq. 5), on the truth side.

The orbit unit's own conversions, independent of the flight software (a convention error in
one would otherwise hide in the other; tests/test_truth_side.py cross-checks the two).

Conventions (paper Sec. II.A, Eq. 4): ROE are *leader minus chaser*, scaled by the *chaser's*
semimajor axis; u = omega + M is the mean argument of latitude.  Element vectors are
``[a (m), e, i, raan, argp, M]`` with angles in radians (brahe's Keplerian order).
"""

from __future__ import annotations

import math

import numpy as np

TWO_PI = 2.0 * math.pi


def _wrap_pi(x: float) -> float:
    """Angle wrapped to [-pi, pi)."""
    return (x + math.pi) % TWO_PI - math.pi


def roe_from_elements(leader: np.ndarray, chaser: np.ndarray) -> np.ndarray:
    """Eq. (4): ROE (Da, aDex, aDey, aDix, aDiy, aDu), m, of leader w.r.t. chaser.

    ``leader`` and ``chaser`` are ``[a, e, i, raan, argp, M]`` (m, 1, rad...).
    """
    a_l, e_l, i_l, raan_l, w_l, m_l = map(float, leader)
    a_c, e_c, i_c, raan_c, w_c, m_c = map(float, chaser)
    return np.array([
        a_l - a_c,
        a_c * (e_l * math.cos(w_l) - e_c * math.cos(w_c)),
        a_c * (e_l * math.sin(w_l) - e_c * math.sin(w_c)),
        a_c * (i_l - i_c),
        a_c * _wrap_pi(raan_l - raan_c) * math.sin(i_c),
        a_c * _wrap_pi((w_l + m_l) - (w_c + m_c)),
    ])


def chaser_elements_from_roe(leader: np.ndarray, roe: np.ndarray) -> np.ndarray:
    """Invert Eq. (4): the chaser's ``[a, e, i, raan, argp, M]`` from the leader's and the ROE (m).

    The chaser's a = a_leader - Da scales the others: its eccentricity vector and inclination
    by subtraction, the node from aDiy / (a sin i_chaser), the mean argument of latitude
    u_chaser = u_leader - aDu / a, the argument of perigee from the eccentricity vector (the
    leader's when the chaser's orbit is circular: only u counts then).
    """
    a_l, e_l, i_l, raan_l, w_l, m_l = (float(x) for x in leader)
    da, adex, adey, adix, adiy, adu = (float(x) for x in roe)
    a = a_l - da
    ex = e_l * math.cos(w_l) - adex / a
    ey = e_l * math.sin(w_l) - adey / a
    e = math.hypot(ex, ey)
    w = math.atan2(ey, ex) if e > 0.0 else w_l
    inc = i_l - adix / a
    raan = raan_l - adiy / (a * math.sin(inc))
    u = w_l + m_l - adu / a
    return np.array([a, e, inc, raan % TWO_PI, w % TWO_PI, (u - w) % TWO_PI])


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product of two 3-vectors (in plain floats: numpy.cross costs ~35 us a call)."""
    return np.array(cross3(float(a[0]), float(a[1]), float(a[2]), float(b[0]), float(b[1]), float(b[2])))


def cross3(a0: float, a1: float, a2: float, b0: float, b1: float, b2: float) -> tuple[float, float, float]:
    """a x b of two 3-vectors given by their components (floats)."""
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


def norm(a: np.ndarray) -> float:
    """Euclidean norm of a 3-vector."""
    return math.sqrt(float(a @ a))


def rtn_basis(state_eci: np.ndarray) -> np.ndarray:
    """Eq. (5): 3x3 matrix whose *columns* are e_R, e_T, e_N of a GCRF state (m, m/s).

    e_R = r / |r|, e_N = (r x v) / |r x v|, e_T = e_N x e_R.  ``rtn_basis(x) @ v_rtn`` maps an
    RTN vector to GCRF; its transpose maps back.
    """
    r = np.asarray(state_eci[:3], dtype=float)
    v = np.asarray(state_eci[3:6], dtype=float)
    return hill_rows(r, v).T


def hill_rows(r_m: np.ndarray, v_m_s: np.ndarray) -> np.ndarray:
    """Eq. (5): the rows e_R, e_T, e_N of the Hill frame of inertial position and velocity, in
    their axes (GCRF, or the Earth-fixed axes with the inertial velocity of Eq. 45).

    e_R = r / |r|, e_N = h / |h| with h = r x v, e_T = e_N x e_R: the norms are numpy's dot
    products (its BLAS rounds them otherwise than a float sum), the rest float arithmetic.
    """
    r = np.asarray(r_m, dtype=float)
    x, y, z = r.tolist()
    hx, hy, hz = cross3(x, y, z, *np.asarray(v_m_s, dtype=float).tolist())
    h = np.array((hx, hy, hz))
    r_norm, h_norm = norm(r), norm(h)
    if r_norm and h_norm:
        e_r = (x / r_norm, y / r_norm, z / r_norm)
        e_n = (hx / h_norm, hy / h_norm, hz / h_norm)
    else:  # a zero vector: numpy's inf and nan, where a float division would raise
        e_r, e_n = (r / r_norm).tolist(), (h / h_norm).tolist()
    return np.array((e_r, cross3(*e_n, *e_r), e_n))
