"""Frames and navigation-solution geometry of the flight core, Eqs. (5), (45)-(48).

Everything here works on the ECEF (ITRF) navigation solutions of the GNSS receivers, as the
flight software receives them, in metres and metres per second.  The Hill frame
(e_R, e_T, e_N) is the chaser's, Eq. (5); relative quantities are leader minus chaser.
"""

from __future__ import annotations

import math

import numpy as np

from .constants import GM_EARTH_M3_S2, OMEGA_EARTH_RAD_S

def _cross3(a0: float, a1: float, a2: float, b0: float, b1: float, b2: float) -> tuple[float, float, float]:
    """Cross product a x b of two 3-vectors given as plain floats."""
    return (a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0)


def _floats3(a: np.ndarray) -> list[float]:
    """The three components of a 3-vector (array, tuple or list) as plain floats."""
    return np.asarray(a, dtype=float).tolist()


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product of two 3-vectors (numpy.cross costs ~35 us a call, this ~2 us)."""
    return np.array(_cross3(*_floats3(a), *_floats3(b)))


def norm(a: np.ndarray) -> float:
    """Euclidean norm of a 3-vector."""
    return math.sqrt(float(a @ a))


def _cross_z(omega: float, r: np.ndarray) -> np.ndarray:
    """(0, 0, omega) x r."""
    return np.array((-omega * float(r[1]), omega * float(r[0]), 0.0))


def inertial_velocity_from_ecef(r_ecef_m: np.ndarray, v_ecef_m_s: np.ndarray) -> np.ndarray:
    """Inertial velocity mapped in the Earth-fixed frame, Eq. (45): v = v_EF + omega_E x r_EF (m/s)."""
    return v_ecef_m_s + _cross_z(OMEGA_EARTH_RAD_S, r_ecef_m)


def hill_frame(r_m: np.ndarray, v_m_s: np.ndarray) -> np.ndarray:
    """Hill frame of a satellite, Eq. (5), as a 3x3 matrix whose rows are e_R, e_T, e_N.

    ``r_m`` and ``v_m_s`` are the inertial position and velocity expressed in any one frame
    (GCRF, or ECEF with the inertial velocity of Eq. 45); the rows come out in that frame, so
    ``hill_frame(r, v) @ x`` gives the R/T/N components of a vector x of that frame.
    """
    r_norm = norm(r_m)
    rx, ry, rz = _floats3(r_m)
    e_r = (rx / r_norm, ry / r_norm, rz / r_norm)
    h = _cross3(rx, ry, rz, *_floats3(v_m_s))
    h_norm = norm(np.array(h))
    e_n = (h[0] / h_norm, h[1] / h_norm, h[2] / h_norm)
    return np.array((e_r, _cross3(*e_n, *e_r), e_n))


def semimajor_axis_m(r_m: np.ndarray, v_m_s: np.ndarray) -> float:
    """Osculating semimajor axis from the vis-viva equation, a = 1 / (2/r - v^2/mu) (m)."""
    return 1.0 / (2.0 / norm(r_m) - float(v_m_s @ v_m_s) / GM_EARTH_M3_S2)


SEMIMAJOR_AXIS_AVERAGING_S = 5700.0
"""Time constant of the orbit-averaged semimajor axis (about one orbit at 514 km), s."""


def orbit_averaged_semimajor_axis_m(a_mean_m: float, a_osculating_m: float, dt_s: float) -> float:
    """First-order low-pass of the osculating a over about an orbit (J2 makes it oscillate by ~10 km).

    Both the flight software and the testbed's truth use this average for n in Eqs. (9), (23),
    so that the two compute ROE with the same convention.  NaN ``a_mean_m`` starts the average.
    """
    if math.isnan(a_mean_m):
        return a_osculating_m
    return a_mean_m + (a_osculating_m - a_mean_m) * min(1.0, dt_s / SEMIMAJOR_AXIS_AVERAGING_S)


def mean_motion_rad_s(a_m: float) -> float:
    """Mean orbit motion n = sqrt(mu / a^3), Eq. (9) (rad/s)."""
    return math.sqrt(GM_EARTH_M3_S2 / a_m**3)


def inclination_rad(e_n: np.ndarray) -> float:
    """Inclination of the orbit whose normal is ``e_n`` (ECEF or GCRF: both share the z axis)."""
    return math.acos(max(-1.0, min(1.0, float(e_n[2]))))


def argument_of_latitude_rad(r_ecef_m: np.ndarray, e_n: np.ndarray) -> float:
    """Argument of latitude u = atan2(k . r_EF, j . r_EF), Eqs. (47)-(48), in [0, 2 pi).

    j points to the ascending node (e_Z x e_N normalised), k = e_N x j.  For the near-circular
    orbits of TAFF this is used as the mean argument of latitude of the chaser.
    """
    n0, n1, n2 = _floats3(e_n)
    j = np.array((-n1, n0, 0.0))  # e_Z x e_N
    j /= norm(j)
    k = np.array(_cross3(n0, n1, n2, *j.tolist()))
    return math.atan2(float(k @ r_ecef_m), float(j @ r_ecef_m)) % (2.0 * math.pi)


def relative_state_hill(
    *,
    chaser_r_ecef_m: np.ndarray,
    chaser_v_ecef_m_s: np.ndarray,
    leader_r_ecef_m: np.ndarray,
    leader_v_ecef_m_s: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Relative position and velocity of the leader in the chaser's Hill frame, Eqs. (45)-(46).

    Returns ``(dr_rtn_m, dv_rtn_m_s, hill_rows, n_rad_s)``: the relative position, the relative
    velocity with respect to the rotating Hill frame (Eq. 46, frame rate n e_N), the Hill
    frame rows in ECEF (Eq. 5) and the chaser's mean motion (Eq. 9, osculating a).
    """
    v_inertial = inertial_velocity_from_ecef(chaser_r_ecef_m, chaser_v_ecef_m_s)
    rows = hill_frame(chaser_r_ecef_m, v_inertial)
    n = mean_motion_rad_s(semimajor_axis_m(chaser_r_ecef_m, v_inertial))
    dr, dv = relative_state_in_hill_frame(
        rows, n_rad_s=n, chaser_r_ecef_m=chaser_r_ecef_m, chaser_v_ecef_m_s=chaser_v_ecef_m_s, leader_r_ecef_m=leader_r_ecef_m, leader_v_ecef_m_s=leader_v_ecef_m_s
    )
    return dr, dv, rows, n


def relative_state_in_hill_frame(
    hill_rows: np.ndarray,
    *,
    n_rad_s: float,
    chaser_r_ecef_m: np.ndarray,
    chaser_v_ecef_m_s: np.ndarray,
    leader_r_ecef_m: np.ndarray,
    leader_v_ecef_m_s: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Eqs. (45)-(46) in a Hill frame already at hand (rows of Eq. 5 in ECEF, frame rate ``n_rad_s`` e_N):
    ``(dr_rtn_m, dv_rtn_m_s)`` as :func:`relative_state_hill` returns them."""
    dr_ef = leader_r_ecef_m - chaser_r_ecef_m
    dx, dy, dz = dr_ef.tolist()
    (lx, ly, lz), (cx, cy, cz) = _floats3(leader_v_ecef_m_s), _floats3(chaser_v_ecef_m_s)
    w = OMEGA_EARTH_RAD_S
    rate_x, rate_y, rate_z = _cross3(*_floats3(hill_rows[2]), dx, dy, dz)  # e_N x dr, the Hill frame's rotation / n
    # dv_EF + (0, 0, omega_E) x dr_EF - n e_N x dr_EF, component by component
    dv = np.array(((lx - cx) + -w * dy - n_rad_s * rate_x, (ly - cy) + w * dx - n_rad_s * rate_y, (lz - cz) + 0.0 - n_rad_s * rate_z))
    return hill_rows @ dr_ef, hill_rows @ dv
