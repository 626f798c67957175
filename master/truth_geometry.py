"""The truth side of a run's time series: what the master derives from the orbit unit's states.

Independent of the flight software: no ``taff_fmu`` import.  The conversions are the truth
side's own (this module's Eq. 8 and argument of latitude; the orbit unit's Eq. 4 and Hill frame,
:mod:`orbit_fmu.elements`; brahe's osculating elements; the mean elements of
:mod:`master.truth_elements`), written in the paper's conventions so that they can be compared
with the flight software's estimate; tests/test_truth_side.py cross-checks them against the
flight software's, so a convention error in either shows.  Per row:

- ``roe_true_*``: Eq. (4) applied to the osculating Keplerian elements of the two true GCRF
  states (brahe's conversion), i.e. the ROE by their definition (m).  Eq. (23) on the true
  Cartesian relative state was tried first and is the worse reference: over the 10-day N = 3
  run it sits 1.6 m from the filter's Da on average and carries orbit-periodic terms of ~1 m
  (the Hill frame of an eccentric, J2-perturbed chaser rotates at |r x v| / r^2, not n), see
  docs/validation.md.  Under J2 these osculating ROE oscillate at the orbit frequency by about
  1 m themselves;
- ``roe_mean_true_*``: Eq. (4) applied to the first-order J2 mean elements of the two true
  states (:mod:`master.truth_elements`: Eckstein-Ustinov short-periodic terms removed, in the
  true-of-date frame of the ECEF axes), the reference of the Table 1 error budget (m);
- ``gps_err_{r,t,n}``: relative position of the two navigation solutions minus the true one,
  in the chaser's true Hill frame (Eqs. 5, 45) (m);
- ``filt_err_{r,t,n}``: relative position of the estimated ROE (Eq. 8) minus the true one (m);
- ``ctrl_err_{r,t,n}``: true relative position minus the ideal elliptic motion of the nominal
  ROE (Eq. 8 at u = u0: positions do not depend on n) at the chaser's true argument of
  latitude (Eqs. 47-48) and inclination (m).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import brahe
import numpy as np

from master.truth_elements import mean_roe_from_ecef
from orbit_fmu.elements import cross, hill_rows, norm, roe_from_elements

ROE_NAMES = ("da", "dex", "dey", "dix", "diy", "du")
OMEGA_EARTH_RAD_S = brahe.OMEGA_EARTH
"""Earth's rotation rate of the truth model (brahe), rad/s."""


def inertial_velocity_ecef(r_ecef_m: np.ndarray, v_ecef_m_s: np.ndarray) -> np.ndarray:
    """v = v_EF + omega_E e_Z x r_EF, in the Earth-fixed axes (Eq. 45), m/s."""
    return v_ecef_m_s + np.array((-OMEGA_EARTH_RAD_S * float(r_ecef_m[1]), OMEGA_EARTH_RAD_S * float(r_ecef_m[0]), 0.0))


def argument_of_latitude_rad(r_m: np.ndarray, e_n: np.ndarray) -> float:
    """u = atan2(k . r, j . r) in [0, 2 pi), j = e_Z x e_N normalised (the node), k = e_N x j (Eqs. 47-48)."""
    j = np.array((-float(e_n[1]), float(e_n[0]), 0.0))
    j /= norm(j)
    k = cross(e_n, j)
    return math.atan2(float(k @ r_m), float(j @ r_m)) % (2.0 * math.pi)


def hill_state_matrix(u_rad: float, i_rad: float) -> np.ndarray:
    """Eq. (8) at u = u0: (Dr_R, Dr_T, Dr_N, Dv_R/n, Dv_T/n, Dv_N/n) = M(u) (Da, aDex, aDey, aDix, aDiy, aDu)."""
    c, s = math.cos(u_rad), math.sin(u_rad)
    cot_i = math.cos(i_rad) / math.sin(i_rad)
    return np.array([
        [1.0, -c, -s, 0.0, 0.0, 0.0],
        [-0.0, 2.0 * s, -2.0 * c, 0.0, cot_i, 1.0],  # -3/2 (u - u0) at u = u0
        [0.0, 0.0, 0.0, s, -c, 0.0],
        [0.0, s, -c, 0.0, 0.0, 0.0],
        [-1.5, 2.0 * c, 2.0 * s, 0.0, 0.0, 0.0],
        [0.0, 0.0, 0.0, c, s, 0.0],
    ])


def osculating_elements(row: dict, who: str) -> np.ndarray:
    """Osculating ``[a, e, i, raan, argp, M]`` (m, rad) of a satellite's true GCRF state (brahe's conversion)."""
    state = np.array([row[f"{who}_{q}_eci_{a}"] for q in ("r", "v") for a in ("x", "y", "z")])
    return np.array([float(x) for x in brahe.state_eci_to_koe(state, brahe.AngleFormat.RADIANS)])


def _vec(row: dict, prefix: str) -> np.ndarray:
    return np.array([row[f"{prefix}_x"], row[f"{prefix}_y"], row[f"{prefix}_z"]], dtype=float)


_AXIS = {"r": "radial", "t": "along-track", "n": "cross-track"}
RTN = ("r", "t", "n")
DERIVED = {
    **{f"roe_true_{c}": ("m", f"true {c} (Eq. 4 on the osculating elements of the true states)") for c in ROE_NAMES},
    **{f"gps_err_{c}": ("m", f"relative position of the two navigation solutions minus the true one, chaser RTN {_AXIS[c]}") for c in RTN},
    **{f"filt_err_{c}": ("m", f"relative position of the estimated ROE (Eq. 8) minus the true one, {_AXIS[c]}") for c in RTN},
    **{f"ctrl_err_{c}": ("m", f"true relative position minus the nominal formation's (Eq. 8), {_AXIS[c]}") for c in RTN},
    "u_true": ("rad", "chaser's true argument of latitude"),
    **{f"roe_mean_true_{c}": ("m", f"true {c} (Eq. 4 on the first-order J2 mean elements of the true states, master/truth_elements.py)") for c in ROE_NAMES},
}
"""The columns of a time series the master derives from the truth: name -> (unit, meaning)."""
DERIVED_COLUMNS = tuple(DERIVED)


@dataclass
class TruthGeometry:
    """Truth-side quantities of one row against the nominal formation ``roe_nominal_m`` (m)."""

    roe_nominal_m: np.ndarray

    def derive(self, t_s: float, row: dict) -> list[float]:
        """The :data:`DERIVED_COLUMNS` of one row (the units' outputs by name)."""
        r_c, v_c = _vec(row, "chaser_r_ecef"), _vec(row, "chaser_v_ecef")
        r_l, v_l = _vec(row, "leader_r_ecef"), _vec(row, "leader_v_ecef")
        v_inertial = inertial_velocity_ecef(r_c, v_c)
        rows = hill_rows(r_c, v_inertial)
        dr = rows @ (r_l - r_c)
        u = argument_of_latitude_rad(r_c, rows[2])
        inc = math.acos(max(-1.0, min(1.0, float(rows[2][2]))))
        roe_true = roe_from_elements(osculating_elements(row, "leader"), osculating_elements(row, "chaser"))
        if row.get("leader_nav_valid") and row.get("chaser_nav_valid"):
            gps = rows @ (_vec(row, "leader_nav_r_ecef") - _vec(row, "chaser_nav_r_ecef")) - dr
        else:
            gps = np.full(3, math.nan)
        est = np.array([row[f"roe_est_{c}"] for c in ROE_NAMES], dtype=float)
        filt = hill_state_matrix(u, inc)[:3] @ est - dr
        nominal = hill_state_matrix(u, inc) @ self.roe_nominal_m
        ctrl = dr - nominal[:3]
        roe_mean = mean_roe_from_ecef(chaser_r_ecef_m=r_c, chaser_v_ecef_m_s=v_c, leader_r_ecef_m=r_l, leader_v_ecef_m_s=v_l)
        return [*roe_true.tolist(), *gps.tolist(), *filt.tolist(), *ctrl.tolist(), u, *roe_mean.tolist()]


__all__ = ["DERIVED", "DERIVED_COLUMNS", "TruthGeometry", "argument_of_latitude_rad", "hill_rows", "hill_state_matrix",
           "inertial_velocity_ecef", "osculating_elements"]
