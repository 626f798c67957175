"""Frames and navigation-solution geometry of the flight core, Eqs. (5), (45)-(48).

Everything here works on the ECEF (ITRF) navigation solutions of the GNSS receivers, as the
flight software receives them, in metres and metres per second.  The Hill frame
(e_R, e_T, e_N) is the chaser's, Eq. (5); relative quantities are leader minus chaser.

Vectors are three plain floats (a tuple; any 3-sequence is accepted) and come out as tuples:
on 3-vectors Python's float arithmetic costs a fraction of numpy's call overhead.  Sums of
products round once per operation here, where numpy's BLAS fuses multiply-adds: the last bits
differ from an array formulation, within the numerical-equivalence rule (docs/design.md).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from .constants import GM_EARTH_M3_S2, OMEGA_EARTH_RAD_S

Vector3 = tuple[float, float, float]
"""A 3-vector as plain floats."""
Rows3 = tuple[Vector3, Vector3, Vector3]
"""A 3x3 matrix as its three rows."""


def cross(a: Sequence[float], b: Sequence[float]) -> Vector3:
    """Cross product a x b of two 3-vectors."""
    a0, a1, a2 = a
    b0, b1, b2 = b
    return (a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0)


def dot(a: Sequence[float], b: Sequence[float]) -> float:
    """Scalar product of two 3-vectors."""
    a0, a1, a2 = a
    b0, b1, b2 = b
    return a0 * b0 + a1 * b1 + a2 * b2


def norm(a: Sequence[float]) -> float:
    """Euclidean norm of a 3-vector."""
    return math.sqrt(dot(a, a))


def rows_times(rows: Rows3, x: Sequence[float]) -> Vector3:
    """The matrix of ``rows`` times the 3-vector x."""
    return (dot(rows[0], x), dot(rows[1], x), dot(rows[2], x))


def inertial_velocity_from_ecef(r_ecef_m: Sequence[float], v_ecef_m_s: Sequence[float]) -> Vector3:
    """Inertial velocity mapped in the Earth-fixed frame, Eq. (45): v = v_EF + omega_E x r_EF (m/s)."""
    rx, ry, _ = r_ecef_m
    vx, vy, vz = v_ecef_m_s
    return (vx - OMEGA_EARTH_RAD_S * ry, vy + OMEGA_EARTH_RAD_S * rx, vz)


def hill_frame(r_m: Sequence[float], v_m_s: Sequence[float]) -> Rows3:
    """Hill frame of a satellite, Eq. (5), as the rows e_R, e_T, e_N.

    ``r_m`` and ``v_m_s`` are the inertial position and velocity expressed in any one frame
    (GCRF, or ECEF with the inertial velocity of Eq. 45); the rows come out in that frame, so
    ``rows_times(hill_frame(r, v), x)`` gives the R/T/N components of a vector x of that frame.
    """
    r_norm = norm(r_m)
    rx, ry, rz = r_m
    e_r = (rx / r_norm, ry / r_norm, rz / r_norm)
    h = cross(r_m, v_m_s)
    h_norm = norm(h)
    e_n = (h[0] / h_norm, h[1] / h_norm, h[2] / h_norm)
    return (e_r, cross(e_n, e_r), e_n)


def semimajor_axis_m(r_m: Sequence[float], v_m_s: Sequence[float]) -> float:
    """Osculating semimajor axis from the vis-viva equation, a = 1 / (2/r - v^2/mu) (m)."""
    return 1.0 / (2.0 / norm(r_m) - dot(v_m_s, v_m_s) / GM_EARTH_M3_S2)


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


def inclination_rad(e_n: Sequence[float]) -> float:
    """Inclination of the orbit whose normal is ``e_n`` (ECEF or GCRF: both share the z axis)."""
    return math.acos(max(-1.0, min(1.0, float(e_n[2]))))


def argument_of_latitude_rad(r_ecef_m: Sequence[float], e_n: Sequence[float]) -> float:
    """Argument of latitude u = atan2(k . r_EF, j . r_EF), Eqs. (47)-(48), in [0, 2 pi).

    j points to the ascending node (e_Z x e_N normalised), k = e_N x j.  For the near-circular
    orbits of TAFF this is used as the mean argument of latitude of the chaser.
    """
    n0, n1, _ = e_n
    j_norm = math.sqrt(n1 * n1 + n0 * n0)
    j = (-n1 / j_norm, n0 / j_norm, 0.0)  # e_Z x e_N, normalised
    k = cross(e_n, j)
    return math.atan2(dot(k, r_ecef_m), dot(j, r_ecef_m)) % (2.0 * math.pi)


def relative_state_hill(
    *,
    chaser_r_ecef_m: Sequence[float],
    chaser_v_ecef_m_s: Sequence[float],
    leader_r_ecef_m: Sequence[float],
    leader_v_ecef_m_s: Sequence[float],
) -> tuple[Vector3, Vector3, Rows3, float]:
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
    hill_rows: Rows3,
    *,
    n_rad_s: float,
    chaser_r_ecef_m: Sequence[float],
    chaser_v_ecef_m_s: Sequence[float],
    leader_r_ecef_m: Sequence[float],
    leader_v_ecef_m_s: Sequence[float],
) -> tuple[Vector3, Vector3]:
    """Eqs. (45)-(46) in a Hill frame already at hand (rows of Eq. 5 in ECEF, frame rate ``n_rad_s`` e_N):
    ``(dr_rtn_m, dv_rtn_m_s)`` as :func:`relative_state_hill` returns them."""
    (lx, ly, lz), (cx, cy, cz) = leader_r_ecef_m, chaser_r_ecef_m
    dr_ef = (lx - cx, ly - cy, lz - cz)
    dx, dy, _ = dr_ef
    (ux, uy, uz), (wx, wy, wz) = leader_v_ecef_m_s, chaser_v_ecef_m_s
    w = OMEGA_EARTH_RAD_S
    rate_x, rate_y, rate_z = cross(hill_rows[2], dr_ef)  # e_N x dr, the Hill frame's rotation / n
    # dv_EF + (0, 0, omega_E) x dr_EF - n e_N x dr_EF, component by component
    dv = ((ux - wx) - w * dy - n_rad_s * rate_x, (uy - wy) + w * dx - n_rad_s * rate_y, (uz - wz) - n_rad_s * rate_z)
    return rows_times(hill_rows, dr_ef), rows_times(hill_rows, dv)
