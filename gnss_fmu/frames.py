"""Frame helper of the gnss unit: Hill (RTN) frame of a satellite from its Earth-fixed state.

The sensor's own geometry, independent of the flight software's (tests/test_truth_side.py
cross-checks the two): Eq. (5) for the Hill frame, with the inertial velocity of Eq. (45)
mapped in the Earth-fixed axes, v = v_EF + omega_E e_Z x r_EF.
"""

from __future__ import annotations

import math

import numpy as np

from gnss_fmu.constants import OMEGA_EARTH_RAD_S

__all__ = ["OMEGA_EARTH_RAD_S", "rtn_basis_ecef"]


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    a0, a1, a2 = float(a[0]), float(a[1]), float(a[2])
    b0, b1, b2 = float(b[0]), float(b[1]), float(b[2])
    return np.array((a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0))


def rtn_basis_ecef(r_ecef_m: np.ndarray, v_ecef_m_s: np.ndarray) -> np.ndarray:
    """Hill frame (e_R, e_T, e_N) as the columns of a 3x3 matrix in ECEF axes (Eqs. 5, 45).

    ``x_ecef = M @ x_rtn``.  Raises ``ValueError`` for a non-finite or degenerate state
    (zero position, or position parallel to the inertial velocity).
    """
    r = np.asarray(r_ecef_m, dtype=float)
    v = np.asarray(v_ecef_m_s, dtype=float) + np.array((-OMEGA_EARTH_RAD_S * float(r[1]), OMEGA_EARTH_RAD_S * float(r[0]), 0.0))
    with np.errstate(invalid="ignore", divide="ignore"):
        e_r = r / math.sqrt(float(r @ r))
        h = _cross(r, v)
        e_n = h / math.sqrt(float(h @ h))
        m = np.array((e_r, _cross(e_n, e_r), e_n)).T
    if not np.all(np.isfinite(m)):
        raise ValueError("rtn_basis_ecef: degenerate or non-finite state")
    return m
