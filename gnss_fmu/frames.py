"""Frame helper of the gnss unit: Hill (RTN) frame of a satellite from its Earth-fixed state.

The math lives in one place, the flight core's ``taff_fmu.frames`` (Eq. 5 for the Hill frame,
Eq. 45 for the inertial velocity from ECEF); this module only adapts it to the receiver's use
(columns instead of rows, and a ``ValueError`` instead of NaN for a degenerate state).
"""

from __future__ import annotations

import numpy as np

from taff_fmu.frames import hill_frame, inertial_velocity_from_ecef

__all__ = ["rtn_basis_ecef"]


def rtn_basis_ecef(r_ecef_m: np.ndarray, v_ecef_m_s: np.ndarray) -> np.ndarray:
    """Hill frame (e_R, e_T, e_N) as the columns of a 3x3 matrix in ECEF axes (Eqs. 5, 45).

    ``x_ecef = M @ x_rtn``.  Raises ``ValueError`` for a non-finite or degenerate state
    (zero position, or position parallel to the inertial velocity).
    """
    r = np.asarray(r_ecef_m, dtype=float)
    v = np.asarray(v_ecef_m_s, dtype=float)
    with np.errstate(invalid="ignore", divide="ignore"):
        m = hill_frame(r, inertial_velocity_from_ecef(r, v)).T
    if not np.all(np.isfinite(m)):
        raise ValueError("rtn_basis_ecef: degenerate or non-finite state")
    return m
