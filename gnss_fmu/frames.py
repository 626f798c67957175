"""Frame helpers of the gnss unit: Hill (RTN) frame from Earth-fixed states (Eqs. 5, 45).

``taff_fmu`` has no frame module yet; if one appears with the same function, this module
should defer to it (one place for each piece of math).
"""

from __future__ import annotations

import numpy as np

from taff_fmu.constants import OMEGA_EARTH_RAD_S

__all__ = ["inertial_velocity_in_ecef", "rtn_basis_ecef"]


def inertial_velocity_in_ecef(r_ecef_m: np.ndarray, v_ecef_m_s: np.ndarray) -> np.ndarray:
    """Inertial velocity mapped in the Earth-fixed axes, m/s (Eq. 45).

    ``v = v_EF + (0, 0, omega_E) x r_EF`` with ``omega_E`` = ``OMEGA_EARTH_RAD_S``
    (polar motion and the variation of the rotation rate are neglected).
    """
    r = np.asarray(r_ecef_m, dtype=float)
    v = np.asarray(v_ecef_m_s, dtype=float)
    return v + np.cross(np.array([0.0, 0.0, OMEGA_EARTH_RAD_S]), r)


def rtn_basis_ecef(r_ecef_m: np.ndarray, v_ecef_m_s: np.ndarray) -> np.ndarray:
    """Hill frame (e_R, e_T, e_N) of a satellite, as the columns of a 3x3 matrix in ECEF axes (Eq. 5).

    ``e_R = r/|r|``, ``e_N = r x v / |r x v|``, ``e_T = e_N x e_R`` with the inertial
    velocity ``v`` of Eq. (45), so that ``x_ecef = M @ x_rtn``.  Raises ``ValueError`` for a
    non-finite or degenerate state (zero position or position parallel to velocity).
    """
    r = np.asarray(r_ecef_m, dtype=float)
    v = inertial_velocity_in_ecef(r, v_ecef_m_s)
    h = np.cross(r, v)
    r_norm = np.linalg.norm(r)
    h_norm = np.linalg.norm(h)
    if not (np.isfinite(r_norm) and np.isfinite(h_norm)) or r_norm == 0.0 or h_norm == 0.0:
        raise ValueError("rtn_basis_ecef: degenerate or non-finite state")
    e_r = r / r_norm
    e_n = h / h_norm
    e_t = np.cross(e_n, e_r)
    return np.column_stack((e_r, e_t, e_n))
