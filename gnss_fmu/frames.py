"""Frame helpers of the gnss unit: Hill (RTN) frame from Earth-fixed states (Eqs. 5, 45).

``taff_fmu`` has no frame module yet; if one appears with the same function, this module
should defer to it (one place for each piece of math).
"""

from __future__ import annotations

import math

import numpy as np

from taff_fmu.constants import OMEGA_EARTH_RAD_S

__all__ = ["inertial_velocity_in_ecef", "rtn_basis_ecef"]


def _cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b for 3-vectors (np.cross costs ~40 us a call, this ~2 us)."""
    return np.array((a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]))


def inertial_velocity_in_ecef(r_ecef_m: np.ndarray, v_ecef_m_s: np.ndarray) -> np.ndarray:
    """Inertial velocity mapped in the Earth-fixed axes, m/s (Eq. 45).

    ``v = v_EF + (0, 0, omega_E) x r_EF`` with ``omega_E`` = ``OMEGA_EARTH_RAD_S``
    (polar motion and the variation of the rotation rate are neglected).
    """
    r = np.asarray(r_ecef_m, dtype=float)
    v = np.asarray(v_ecef_m_s, dtype=float)
    # (0, 0, w) x r = (-w r_y, w r_x, 0)
    return v + np.array((-OMEGA_EARTH_RAD_S * r[1], OMEGA_EARTH_RAD_S * r[0], 0.0))


def rtn_basis_ecef(r_ecef_m: np.ndarray, v_ecef_m_s: np.ndarray) -> np.ndarray:
    """Hill frame (e_R, e_T, e_N) of a satellite, as the columns of a 3x3 matrix in ECEF axes (Eq. 5).

    ``e_R = r/|r|``, ``e_N = r x v / |r x v|``, ``e_T = e_N x e_R`` with the inertial
    velocity ``v`` of Eq. (45), so that ``x_ecef = M @ x_rtn``.  Raises ``ValueError`` for a
    non-finite or degenerate state (zero position or position parallel to velocity).
    """
    r = np.asarray(r_ecef_m, dtype=float)
    v = inertial_velocity_in_ecef(r, v_ecef_m_s)
    h = _cross3(r, v)
    r_norm = math.sqrt(float(r @ r))
    h_norm = math.sqrt(float(h @ h))
    if not (math.isfinite(r_norm) and math.isfinite(h_norm)) or r_norm == 0.0 or h_norm == 0.0:
        raise ValueError("rtn_basis_ecef: degenerate or non-finite state")
    e_r = r / r_norm
    e_n = h / h_norm
    e_t = _cross3(e_n, e_r)
    return np.column_stack((e_r, e_t, e_n))
