"""Frame helper of the gnss unit: Hill (RTN) frame of a satellite from its Earth-fixed state.

The sensor's own geometry, independent of the flight software's (tests/test_truth_side.py
cross-checks the two): Eq. (5) for the Hill frame, with the inertial velocity of Eq. (45)
mapped in the Earth-fixed axes, v = v_EF + omega_E e_Z x r_EF.
"""

from __future__ import annotations

import math

import numpy as np

from gnss_fmu.constants import OMEGA_EARTH_RAD_S

__all__ = ["OMEGA_EARTH_RAD_S", "norm_m", "rtn_axes_ecef", "rtn_basis_ecef"]


def _cross(a, b) -> tuple[float, float, float]:
    a0, a1, a2 = a
    b0, b1, b2 = b
    return (a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0)


def norm_m(x) -> float:
    """|x| of a 3-vector: sqrt of numpy's dot (BLAS, fused multiply-adds: its rounding is the reference,
    which a plain-float sum of squares does not reproduce bit for bit)."""
    a = np.asarray(x, dtype=float)
    return math.sqrt(float(a.dot(a)))


def rtn_axes_ecef(r_ecef_m, v_ecef_m_s) -> tuple[tuple[float, float, float], ...]:
    """Hill-frame unit vectors (e_R, e_T, e_N) in ECEF axes as plain floats (Eqs. 5, 45).

    Raises ``ValueError`` for a non-finite or degenerate state (zero position, or position
    parallel to the inertial velocity).
    """
    r0, r1, r2 = map(float, r_ecef_m)
    v0, v1, v2 = map(float, v_ecef_m_s)
    if not all(map(math.isfinite, (r0, r1, r2, v0, v1, v2))):
        raise ValueError("rtn_basis_ecef: degenerate or non-finite state")
    r = (r0, r1, r2)
    v = (v0 + -OMEGA_EARTH_RAD_S * r1, v1 + OMEGA_EARTH_RAD_S * r0, v2 + 0.0)
    h = _cross(r, v)
    x = np.array((r, h))
    (rr, _), (_, hh) = x.dot(x.T).tolist()  # both dot products in one BLAS call (gemm): the same bits as norm_m's
    n_r, n_h = math.sqrt(rr), math.sqrt(hh)
    if not (n_r > 0.0 and n_h > 0.0):
        raise ValueError("rtn_basis_ecef: degenerate or non-finite state")
    e_r = (r0 / n_r, r1 / n_r, r2 / n_r)
    e_n = (h[0] / n_h, h[1] / n_h, h[2] / n_h)
    axes = (e_r, _cross(e_n, e_r), e_n)
    if not all(map(math.isfinite, (*e_r, *e_n, *axes[1]))):
        raise ValueError("rtn_basis_ecef: degenerate or non-finite state")
    return axes


def rtn_basis_ecef(r_ecef_m: np.ndarray, v_ecef_m_s: np.ndarray) -> np.ndarray:
    """Hill frame (e_R, e_T, e_N) as the columns of a 3x3 matrix in ECEF axes (Eqs. 5, 45).

    ``x_ecef = M @ x_rtn``.  Raises ``ValueError`` for a non-finite or degenerate state
    (zero position, or position parallel to the inertial velocity).
    """
    return np.array(rtn_axes_ecef(r_ecef_m, v_ecef_m_s)).T
