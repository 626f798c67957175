"""The truth side of a run's time series: what the master derives from the orbit unit's states.

Independent of the flight software: no ``taff_fmu`` import.  The conversions are the truth
side's own (this module's Eq. 8 and argument of latitude; the orbit unit's Eq. 4 and Hill frame,
:mod:`orbit_fmu.elements`; brahe's osculating elements; the mean elements of
:mod:`master.truth.mean_elements`), written in the paper's conventions so that they can be compared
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
  states (:mod:`master.truth.mean_elements`: Eckstein-Ustinov short-periodic terms removed, in the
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
import operator
from collections.abc import Mapping
from dataclasses import dataclass

import brahe
import numpy as np

from fmu_support.interface import ROE, RTN
from master.truth.mean_elements import mean_roe_from_ecef, mean_roe_of_state_pair, wrap_pi
from orbit_fmu.elements import cross3, hill_rows, norm, roe_from_elements

OMEGA_EARTH_RAD_S = brahe.OMEGA_EARTH
"""Earth's rotation rate of the truth model (brahe), rad/s."""


def inertial_velocity_ecef(r_ecef_m: np.ndarray, v_ecef_m_s: np.ndarray) -> np.ndarray:
    """v = v_EF + omega_E e_Z x r_EF, in the Earth-fixed axes (Eq. 45), m/s."""
    return np.array(_inertial_velocity(float(r_ecef_m[0]), float(r_ecef_m[1]), *map(float, v_ecef_m_s)))


def _inertial_velocity(x_m: float, y_m: float, vx_m_s: float, vy_m_s: float, vz_m_s: float) -> tuple[float, float, float]:
    """:func:`inertial_velocity_ecef` of the components (floats), m/s."""
    return vx_m_s + -OMEGA_EARTH_RAD_S * y_m, vy_m_s + OMEGA_EARTH_RAD_S * x_m, vz_m_s + 0.0


def argument_of_latitude_rad(r_m: np.ndarray, e_n: np.ndarray) -> float:
    """u = atan2(k . r, j . r) in [0, 2 pi), j = e_Z x e_N normalised (the node), k = e_N x j (Eqs. 47-48)."""
    n0, n1, n2 = map(float, e_n)
    j = np.array((-n1, n0, 0.0))
    j /= norm(j)
    k = np.array(cross3(n0, n1, n2, *j.tolist()))
    return math.atan2(float(k @ r_m), float(j @ r_m)) % (2.0 * math.pi)


def _position_rows(c: float, s: float, cot_i: float) -> list[list[float]]:
    """The relative-position rows of Eq. (8) at u = u0, with c, s = cos u, sin u and cot i."""
    return [
        [1.0, -c, -s, 0.0, 0.0, 0.0],
        [-0.0, 2.0 * s, -2.0 * c, 0.0, cot_i, 1.0],  # -3/2 (u - u0) at u = u0
        [0.0, 0.0, 0.0, s, -c, 0.0],
    ]


def hill_state_matrix(u_rad: float, i_rad: float) -> np.ndarray:
    """Eq. (8) at u = u0: (Dr_R, Dr_T, Dr_N, Dv_R/n, Dv_T/n, Dv_N/n) = M(u) (Da, aDex, aDey, aDix, aDiy, aDu)."""
    c, s = math.cos(u_rad), math.sin(u_rad)
    return np.array([
        *_position_rows(c, s, math.cos(i_rad) / math.sin(i_rad)),
        [0.0, s, -c, 0.0, 0.0, 0.0],
        [-1.5, 2.0 * c, 2.0 * s, 0.0, 0.0, 0.0],
        [0.0, 0.0, 0.0, c, s, 0.0],
    ])


def position_matrix(u_rad: float, i_rad: float) -> np.ndarray:
    """The first three rows of :func:`hill_state_matrix`: Dr_RTN = M_r(u) (Da, aDex, aDey, aDix, aDiy, aDu) (Eq. 8)."""
    return np.array(_position_rows(math.cos(u_rad), math.sin(u_rad), math.cos(i_rad) / math.sin(i_rad)))


_ECI_STATE = {who: operator.itemgetter(*(f"{who}_{q}_eci_{a}" for q in ("r", "v") for a in ("x", "y", "z"))) for who in ("leader", "chaser")}
"""A satellite's true GCRF state (m, m/s) out of a row, by satellite."""
_TRUE_ECEF_STATES = operator.itemgetter(*(f"{who}_{q}_ecef_{a}" for who in ("chaser", "leader") for q in ("r", "v") for a in ("x", "y", "z")))
"""The chaser's then the leader's true ECEF position and velocity (m, m/s) out of a row."""
_NAV_POSITIONS = operator.itemgetter(*(f"{who}_nav_r_ecef_{a}" for who in ("leader", "chaser") for a in ("x", "y", "z")))
"""The leader's then the chaser's navigation-solution position (m) out of a row."""
_ROE_ESTIMATE = operator.itemgetter(*(f"roe_est_{c}" for c in ROE))
INPUTS = (*(f"{who}_{q}_{f}_{a}" for who in ("leader", "chaser") for f in ("eci", "ecef") for q in ("r", "v") for a in ("x", "y", "z")),
          *(f"{who}_nav_r_ecef_{a}" for who in ("leader", "chaser") for a in ("x", "y", "z")), "leader_nav_valid", "chaser_nav_valid",
          *(f"roe_est_{c}" for c in ROE))
"""The units' outputs :meth:`TruthGeometry.derive` reads."""


def _koe(row: dict, who: str) -> np.ndarray:
    """brahe's osculating ``[a, e, i, raan, argp, M]`` of a satellite's true GCRF state."""
    return brahe.state_eci_to_koe(np.array(_ECI_STATE[who](row)), brahe.AngleFormat.RADIANS)


def osculating_elements(row: dict, who: str) -> np.ndarray:
    """Osculating ``[a, e, i, raan, argp, M]`` (m, rad) of a satellite's true GCRF state (brahe's conversion)."""
    return np.array([float(x) for x in _koe(row, who)])


_AXIS = {"r": "radial", "t": "along-track", "n": "cross-track"}
DERIVED = {
    **{f"roe_true_{c}": ("m", f"true {c} (Eq. 4 on the osculating elements of the true states)") for c in ROE},
    **{f"gps_err_{c}": ("m", f"relative position of the two navigation solutions minus the true one, chaser RTN {_AXIS[c]}") for c in RTN},
    **{f"filt_err_{c}": ("m", f"relative position of the estimated ROE (Eq. 8) minus the true one, {_AXIS[c]}") for c in RTN},
    **{f"ctrl_err_{c}": ("m", f"true relative position minus the nominal formation's (Eq. 8), {_AXIS[c]}") for c in RTN},
    "u_true": ("rad", "chaser's true argument of latitude"),
    **{f"roe_mean_true_{c}": ("m", f"true {c} (Eq. 4 on the first-order J2 mean elements of the true states, master/truth/mean_elements.py)") for c in ROE},
}
"""The columns of a time series the master derives from the truth: name -> (unit, meaning)."""
DERIVED_COLUMNS = tuple(DERIVED)


def _gps_error(rows: np.ndarray, baseline_ecef_m: tuple[float, float, float], dr_rtn_m: np.ndarray) -> list[float]:
    """The GPS relative position error in the chaser's RTN frame, m: the navigation baseline
    (leader - chaser, ECEF) rotated by the Hill axes ``rows``, less the true one ``dr_rtn_m``."""
    return (rows @ np.array(baseline_ecef_m, dtype=float) - dr_rtn_m).tolist()


@dataclass
class TruthGeometry:
    """Truth-side quantities of one row against the nominal formation ``roe_nominal_m`` (m)."""

    roe_nominal_m: np.ndarray

    def derive(self, t_s: float, row: dict) -> list[float]:
        """The :data:`DERIVED_COLUMNS` of one row (the units' outputs by name).

        Each figure as Eqs. (4), (5), (8) and (45) define it (module docstring); the components go
        through floats where an operation is elementwise and through numpy where it is a dot or
        matrix product (numpy's BLAS rounds those otherwise than a float sum would).
        """
        state = _TRUE_ECEF_STATES(row)
        chaser, leader = state[:6], state[6:]
        xc, yc, zc, vxc, vyc, vzc = chaser
        r_c = np.array((xc, yc, zc), dtype=float)
        rows = hill_rows(r_c, np.array(_inertial_velocity(xc, yc, vxc, vyc, vzc)))
        dr = rows @ np.array((leader[0] - xc, leader[1] - yc, leader[2] - zc), dtype=float)
        e_n = rows[2].tolist()
        u = argument_of_latitude_rad(r_c, e_n)
        inc = math.acos(max(-1.0, min(1.0, e_n[2])))
        roe_true = roe_from_elements(_koe(row, "leader"), _koe(row, "chaser"))
        if row.get("leader_nav_valid") and row.get("chaser_nav_valid"):
            xl, yl, zl, xc_nav, yc_nav, zc_nav = _NAV_POSITIONS(row)
            baseline = (xl - xc_nav, yl - yc_nav, zl - zc_nav)
            if math.isfinite(baseline[0]) and math.isfinite(baseline[1]) and math.isfinite(baseline[2]):
                gps = _gps_error(rows, baseline, dr)
            else:  # a NaN or inf solution flagged valid (a fault): its NaN/inf error, without numpy's warning
                with np.errstate(invalid="ignore"):
                    gps = _gps_error(rows, baseline, dr)
        else:
            gps = [math.nan] * 3
        position = position_matrix(u, inc)  # (Eq. 8 @ x)[:3] = Eq. 8's first rows @ x, bit for bit (bench/profile-master.md)
        filt = position @ np.array(_ROE_ESTIMATE(row), dtype=float) - dr
        ctrl = dr - position @ self.roe_nominal_m
        roe_mean = mean_roe_of_state_pair(chaser, leader)
        return [*roe_true.tolist(), *gps, *filt.tolist(), *ctrl.tolist(), u, *roe_mean]

    def derive_rows(self, columns: Mapping[str, np.ndarray]) -> np.ndarray:
        """:meth:`derive` of many rows at once, in array arithmetic: ``columns`` by name (the units'
        outputs of :data:`INPUTS`, one array each), the result one row of :data:`DERIVED_COLUMNS` per row.

        The same equations in the same order of operations; the sums of the matrix products are
        numpy's elementwise ones where :meth:`derive`'s go through BLAS, so a value may differ from
        :meth:`derive`'s by an ulp or so (tests/test_truth_side.py holds them to tests/tolerances.py).
        """
        def vec(who: str, q: str, frame: str) -> np.ndarray:
            return np.column_stack([np.asarray(columns[f"{who}_{q}_{frame}_{a}"], dtype=float) for a in ("x", "y", "z")])

        r_c, v_c, r_l = vec("chaser", "r", "ecef"), vec("chaser", "v", "ecef"), vec("leader", "r", "ecef")
        v_l = vec("leader", "v", "ecef")
        n = len(r_c)
        with np.errstate(invalid="ignore", divide="ignore"):
            rows = hill_rows_of_arrays(r_c, inertial_velocities_ecef(r_c, v_c))
            dr = _apply(rows, r_l - r_c)
            e_n = rows[:, 2, :]
            u = arguments_of_latitude_rad(r_c, e_n)
            inc = np.arccos(np.clip(e_n[:, 2], -1.0, 1.0))
            koe = {who: brahe.state_eci_to_koe(np.column_stack((vec(who, "r", "eci"), vec(who, "v", "eci"))), brahe.AngleFormat.RADIANS)
                   for who in ("leader", "chaser")}
            roe_true = roes_from_elements(np.asarray(koe["leader"], dtype=float).reshape(n, 6),
                                          np.asarray(koe["chaser"], dtype=float).reshape(n, 6))
            valid = (np.asarray(columns["leader_nav_valid"]) != 0) & (np.asarray(columns["chaser_nav_valid"]) != 0)
            baseline = np.column_stack([np.asarray(columns[f"leader_nav_r_ecef_{a}"], dtype=float)
                                        - np.asarray(columns[f"chaser_nav_r_ecef_{a}"], dtype=float) for a in ("x", "y", "z")])
            gps = np.where(valid[:, None], _apply(rows, baseline) - dr, np.nan)
            position = position_matrices(u, inc)
            filt = _apply(position, np.column_stack([np.asarray(columns[f"roe_est_{c}"], dtype=float) for c in ROE])) - dr
            ctrl = dr - _apply(position, np.broadcast_to(self.roe_nominal_m, (n, 6)))
            roe_mean = mean_roe_from_ecef(chaser_r_ecef_m=r_c, chaser_v_ecef_m_s=v_c, leader_r_ecef_m=r_l, leader_v_ecef_m_s=v_l)
        return np.column_stack((roe_true, gps, filt, ctrl, u, np.asarray(roe_mean).reshape(n, 6)))


def _apply(matrices: np.ndarray, vectors: np.ndarray) -> np.ndarray:
    """Row k of the result: matrices[k] @ vectors[k], summed left to right (m)."""
    out = matrices[:, :, 0] * vectors[:, None, 0]
    for j in range(1, matrices.shape[2]):
        out = out + matrices[:, :, j] * vectors[:, None, j]
    return out


def inertial_velocities_ecef(r_ecef_m: np.ndarray, v_ecef_m_s: np.ndarray) -> np.ndarray:
    """:func:`inertial_velocity_ecef` of rows of positions and velocities (n x 3), m/s."""
    return np.column_stack(_inertial_velocity(r_ecef_m[:, 0], r_ecef_m[:, 1], *v_ecef_m_s.T))


def _cross_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b row by row (n x 3): :func:`orbit_fmu.elements.cross3` on the columns."""
    return np.column_stack(cross3(*a.T, *b.T))


def _norm_rows(a: np.ndarray) -> np.ndarray:
    return np.sqrt(a[:, 0] * a[:, 0] + a[:, 1] * a[:, 1] + a[:, 2] * a[:, 2])


def hill_rows_of_arrays(r_m: np.ndarray, v_m_s: np.ndarray) -> np.ndarray:
    """:func:`orbit_fmu.elements.hill_rows` of rows of positions and velocities (n x 3): n x 3 x 3 (Eq. 5)."""
    h = _cross_rows(r_m, v_m_s)
    e_r = r_m / _norm_rows(r_m)[:, None]
    e_n = h / _norm_rows(h)[:, None]
    return np.stack((e_r, _cross_rows(e_n, e_r), e_n), axis=1)


def arguments_of_latitude_rad(r_m: np.ndarray, e_n: np.ndarray) -> np.ndarray:
    """:func:`argument_of_latitude_rad` of rows of positions and orbit normals (n x 3), rad in [0, 2 pi)."""
    j = np.column_stack((-e_n[:, 1], e_n[:, 0], np.zeros(len(e_n))))
    j = j / _norm_rows(j)[:, None]
    k = _cross_rows(e_n, j)
    dot = lambda a, b: a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1] + a[:, 2] * b[:, 2]  # noqa: E731
    return np.arctan2(dot(k, r_m), dot(j, r_m)) % (2.0 * math.pi)


def roes_from_elements(leader: np.ndarray, chaser: np.ndarray) -> np.ndarray:
    """:func:`orbit_fmu.elements.roe_from_elements` of rows of ``[a, e, i, raan, argp, M]`` (n x 6): Eq. (4), m."""
    a_l, e_l, i_l, raan_l, w_l, m_l = leader.T
    a_c, e_c, i_c, raan_c, w_c, m_c = chaser.T
    return np.column_stack((a_l - a_c, a_c * (e_l * np.cos(w_l) - e_c * np.cos(w_c)), a_c * (e_l * np.sin(w_l) - e_c * np.sin(w_c)),
                            a_c * (i_l - i_c), a_c * wrap_pi(raan_l - raan_c) * np.sin(i_c), a_c * wrap_pi((w_l + m_l) - (w_c + m_c))))


def position_matrices(u_rad: np.ndarray, i_rad: np.ndarray) -> np.ndarray:
    """:func:`position_matrix` of arrays of u and i: n x 3 x 6 (Eq. 8 at u = u0)."""
    c, s, cot_i = np.cos(u_rad), np.sin(u_rad), np.cos(i_rad) / np.sin(i_rad)
    zero, one = np.zeros_like(c), np.ones_like(c)
    return np.stack((np.stack((one, -c, -s, zero, zero, zero), axis=1),
                     np.stack((-zero, 2.0 * s, -2.0 * c, zero, cot_i, one), axis=1),
                     np.stack((zero, zero, zero, s, -c, zero), axis=1)), axis=1)


__all__ = ["DERIVED", "DERIVED_COLUMNS", "TruthGeometry", "argument_of_latitude_rad", "hill_rows", "hill_state_matrix",
           "inertial_velocity_ecef", "osculating_elements", "position_matrix"]
