"""Relative orbit elements (paper Eq. 4) and the Hill frame (Eq. 5), in the orbit unit's arrays.

Thin adapters: the conversions themselves are the flight core's (``taff_fmu.roe``,
``taff_fmu.frames``), so truth and flight software share one definition.

Conventions (paper Sec. II.A, Eq. 4): ROE are *leader minus chaser*,
scaled by the *chaser's* semimajor axis; u = omega + M is the mean argument of
latitude. Element vectors are ``[a (m), e, i, raan, argp, M]`` with angles in
radians here (brahe's Keplerian order).
"""

from __future__ import annotations

import numpy as np

from taff_fmu.frames import hill_frame
from taff_fmu.roe import KeplerianElements
from taff_fmu.roe import chaser_elements_from_roe as _chaser_elements_from_roe
from taff_fmu.roe import roe_from_elements as _roe_from_elements


def roe_from_elements(leader: np.ndarray, chaser: np.ndarray) -> np.ndarray:
    """Eq. (4): ROE (Da, aDex, aDey, aDix, aDiy, aDu), m, of leader w.r.t. chaser.

    ``leader`` and ``chaser`` are ``[a, e, i, raan, argp, M]`` (m, 1, rad...).
    """
    return _roe_from_elements(KeplerianElements(*(float(v) for v in chaser)), KeplerianElements(*(float(v) for v in leader)))


def chaser_elements_from_roe(leader: np.ndarray, roe: np.ndarray) -> np.ndarray:
    """Invert Eq. (4): the chaser's ``[a, e, i, raan, argp, M]`` from the leader's and the ROE (m)."""
    return np.array(_chaser_elements_from_roe(KeplerianElements(*(float(v) for v in leader)), np.asarray(roe, dtype=float)))


def rtn_basis(state_eci: np.ndarray) -> np.ndarray:
    """Eq. (5): 3x3 matrix whose *columns* are e_R, e_T, e_N of a GCRF state (m, m/s).

    ``rtn_basis(x) @ v_rtn`` maps an RTN vector to GCRF; its transpose maps back.
    """
    return hill_frame(np.asarray(state_eci[:3], dtype=float), np.asarray(state_eci[3:6], dtype=float)).T
