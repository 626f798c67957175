"""A mean-element truth for closed-loop tests of the guidance: secular J2 only, impulses exact.

Each satellite's Keplerian elements drift at the classical secular J2 rates (node, perigee,
mean anomaly; Vallado's Eqs. 9-41, written here from scratch); its position and velocity are
those elements' two-body state.  An impulse is added to the Cartesian velocity and the
elements are recomputed from the new state.  There is no short-periodic J2 motion, so the ROE of
the elements (Eq. 4) are the mean ROE the guidance is designed on: a closed loop on this truth
shows what the guidance law itself does to a Du to the decimetre, where the osculating ROE of the
numerical J2 truth of ``synthetic.py`` oscillate by +-3 m at the orbit frequency.

Same interface as ``synthetic.TwoSatelliteTruth`` (leader 0, chaser 1): ``step_to``,
``impulse``, ``ecef``; ``roe`` gives the truth for ``synthetic.run_flight(..., roe_of=...)``.
"""

from __future__ import annotations

import math

import numpy as np

from synthetic import LEADER_DEFAULT, elements_to_state, eci_to_ecef, rtn_rows
from taff_fmu.constants import GM_EARTH_M3_S2, J2, R_EARTH_M
from taff_fmu.roe import KeplerianElements, chaser_elements_from_roe, roe_from_elements

TWO_PI = 2.0 * math.pi


def state_to_elements(r: np.ndarray, v: np.ndarray) -> tuple[float, float, float, float, float, float]:
    """Keplerian elements (a, e, i, raan, argp, mean anomaly; m, rad) of an inertial two-body state."""
    mu = GM_EARTH_M3_S2
    rn = float(np.linalg.norm(r))
    h = np.cross(r, v)
    hn = float(np.linalg.norm(h))
    node = np.cross([0.0, 0.0, 1.0], h)
    e_vec = ((v @ v - mu / rn) * r - (r @ v) * v) / mu
    e = float(np.linalg.norm(e_vec))
    a = 1.0 / (2.0 / rn - (v @ v) / mu)
    i = math.acos(h[2] / hn)
    raan = math.atan2(node[1], node[0])
    node_hat = node / np.linalg.norm(node)
    m_hat = np.cross(h / hn, node_hat)  # in the orbit plane, 90 deg ahead of the node
    argp = math.atan2(e_vec @ m_hat, e_vec @ node_hat)
    u = math.atan2(r @ m_hat, r @ node_hat)  # true argument of latitude
    nu = u - argp
    ecc_anomaly = 2.0 * math.atan2(math.sqrt(1.0 - e) * math.sin(nu / 2.0), math.sqrt(1.0 + e) * math.cos(nu / 2.0))
    mean_anomaly = ecc_anomaly - e * math.sin(ecc_anomaly)
    return a, e, i, raan % TWO_PI, argp % TWO_PI, mean_anomaly % TWO_PI


def secular_j2_rates_rad_s(a: float, e: float, i: float) -> tuple[float, float, float]:
    """Secular rates of the node, the argument of perigee and the mean anomaly under J2 (rad/s)."""
    n = math.sqrt(GM_EARTH_M3_S2 / a**3)
    k = 0.75 * n * J2 * (R_EARTH_M / (a * (1.0 - e * e))) ** 2
    return -2.0 * k * math.cos(i), k * (4.0 - 5.0 * math.sin(i) ** 2), n + k * math.sqrt(1.0 - e * e) * (2.0 - 3.0 * math.sin(i) ** 2)


class SecularJ2Truth:
    """Leader (0) and chaser (1) on mean elements drifting at the secular J2 rates; impulsive chaser maneuvers."""

    def __init__(self, leader: KeplerianElements, chaser: KeplerianElements):
        self.t = 0.0
        self._ref = [(0.0, tuple(leader)), (0.0, tuple(chaser))]  # (epoch, elements at that epoch) per satellite
        self.pending: list[tuple[float, int, np.ndarray]] = []

    def elements(self, sat: int, t_s: float) -> KeplerianElements:
        t0, (a, e, i, raan, argp, m) = self._ref[sat]
        raan_dot, argp_dot, m_dot = secular_j2_rates_rad_s(a, e, i)
        dt = t_s - t0
        return KeplerianElements(a, e, i, (raan + raan_dot * dt) % TWO_PI, (argp + argp_dot * dt) % TWO_PI, (m + m_dot * dt) % TWO_PI)

    def _state(self, sat: int, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        return elements_to_state(*self.elements(sat, t_s))

    def impulse(self, epoch_s: float, sat: int, dv_rtn) -> None:
        self.pending.append((float(epoch_s), sat, np.asarray(dv_rtn, dtype=float)))
        self.pending.sort(key=lambda p: p[0])

    def step_to(self, t_end: float) -> None:
        while self.pending and self.pending[0][0] <= t_end:
            epoch, sat, dv = self.pending.pop(0)
            r, v = self._state(sat, epoch)
            v = v + rtn_rows(r, v).T @ dv
            self._ref[sat] = (epoch, state_to_elements(r, v))
        self.t = t_end

    def ecef(self, sat: int) -> tuple[np.ndarray, np.ndarray]:
        return eci_to_ecef(*self._state(sat, self.t), self.t)

    def roe(self) -> np.ndarray:
        """The mean ROE of the truth, Eq. (4) on the two satellites' elements (m)."""
        return roe_from_elements(self.elements(1, self.t), self.elements(0, self.t))


def secular_formation(roe0_m=(0.0, -150.0, -259.0, 0.0, 500.0, 65.0), mean_anomaly_rad=0.0) -> SecularJ2Truth:
    """The leader of ``synthetic.LEADER_DEFAULT`` and a chaser at the given mean ROE (Eq. 4 inverted)."""
    L = LEADER_DEFAULT
    leader = KeplerianElements(L["a"], L["e"], L["i"], L["raan"], L["argp"], mean_anomaly_rad)
    return SecularJ2Truth(leader, chaser_elements_from_roe(leader, np.asarray(roe0_m, dtype=float)))
