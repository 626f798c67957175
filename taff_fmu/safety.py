"""Passive-safety monitor: minimum separation perpendicular to the flight direction, Eq. (56)."""

from __future__ import annotations

import math

import numpy as np

from .roe import DEX, DEY, DIX, DIY


def min_rn_separation_m(roe_m: np.ndarray) -> float:
    """Minimum separation in the (e_R, e_N) plane over an orbit, Eq. (56) (m).

    dr_RN_min = sqrt(2) |aDe . aDi| / (ade^2 + adi^2 + |aDe + aDi| |aDe - aDi|)^(1/2),
    derived from Eq. (8) with Da = 0.  Parallel e/i vectors of equal size d give d,
    perpendicular ones give 0.  Returns 0 when both vectors vanish.
    """
    roe = np.asarray(roe_m, dtype=float).tolist()
    ex, ey, ix, iy = roe[DEX], roe[DEY], roe[DIX], roe[DIY]
    denominator = ex * ex + ey * ey + ix * ix + iy * iy + math.hypot(ex + ix, ey + iy) * math.hypot(ex - ix, ey - iy)
    if not denominator > 0.0:
        return 0.0
    return math.sqrt(2.0) * abs(ex * ix + ey * iy) / math.sqrt(denominator)


def maneuver_worsens_safety(roe_before_m: np.ndarray, roe_after_m: np.ndarray) -> bool:
    """True when a maneuver would reduce the minimum R/N separation (used to inhibit it under alarm)."""
    return min_rn_separation_m(roe_after_m) < min_rn_separation_m(roe_before_m)
