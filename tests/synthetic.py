"""Independent truth for the flight-core tests: Kepler elements to Cartesian, a J2 numerical
propagator (scipy DOP853) and ECI -> ECEF by a rotation about z.

Nothing here comes from ``taff_fmu`` except the constants, so the tests compare the flight
core's analytical model against an independent numerical computation.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_ivp

from taff_fmu.constants import GM_EARTH_M3_S2, J2, OMEGA_EARTH_RAD_S, R_EARTH_M


def solve_kepler(mean_anomaly_rad: float, e: float) -> float:
    """Eccentric anomaly from the mean anomaly (Newton iteration)."""
    ecc = mean_anomaly_rad if e < 0.8 else math.pi
    for _ in range(50):
        step = (ecc - e * math.sin(ecc) - mean_anomaly_rad) / (1.0 - e * math.cos(ecc))
        ecc -= step
        if abs(step) < 1e-15:
            break
    return ecc


def elements_to_state(a, e, i, raan, argp, mean_anomaly):
    """Cartesian inertial position (m) and velocity (m/s) from Keplerian elements (rad)."""
    ecc = solve_kepler(mean_anomaly, e)
    nu = 2.0 * math.atan2(math.sqrt(1 + e) * math.sin(ecc / 2), math.sqrt(1 - e) * math.cos(ecc / 2))
    p = a * (1 - e * e)
    r = p / (1 + e * math.cos(nu))
    r_pf = np.array([r * math.cos(nu), r * math.sin(nu), 0.0])
    v_pf = math.sqrt(GM_EARTH_M3_S2 / p) * np.array([-math.sin(nu), e + math.cos(nu), 0.0])
    cO, sO, ci, si, cw, sw = math.cos(raan), math.sin(raan), math.cos(i), math.sin(i), math.cos(argp), math.sin(argp)
    rot = np.array(
        [
            [cO * cw - sO * sw * ci, -cO * sw - sO * cw * ci, sO * si],
            [sO * cw + cO * sw * ci, -sO * sw + cO * cw * ci, -cO * si],
            [sw * si, cw * si, ci],
        ]
    )
    return rot @ r_pf, rot @ v_pf


def _accel(r, j2_on):
    rn = np.linalg.norm(r)
    acc = -GM_EARTH_M3_S2 * r / rn**3
    if j2_on:
        z2 = (r[2] / rn) ** 2
        k = 1.5 * J2 * GM_EARTH_M3_S2 * R_EARTH_M**2 / rn**5
        acc = acc + k * np.array([r[0] * (5 * z2 - 1), r[1] * (5 * z2 - 1), r[2] * (5 * z2 - 3)])
    return acc


def propagate(states0, times_s, *, j2_on=True, rtol=1e-11, atol=1e-6):
    """Propagate a list of (r, v) states over times_s; returns arrays [sat][k] of r and v (ECI)."""
    out = []
    for r0, v0 in states0:
        def rhs(_t, y):
            return np.concatenate((y[3:], _accel(y[:3], j2_on)))
        sol = solve_ivp(rhs, (times_s[0], times_s[-1]), np.concatenate((r0, v0)), method="DOP853", t_eval=times_s, rtol=rtol, atol=atol)
        out.append((sol.y[:3].T, sol.y[3:].T))
    return out


def cross3(a, b):
    """Cross product of two 3-vectors (np.cross's general machinery dominates the closed-loop tests' time)."""
    return np.array((a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]))


def eci_to_ecef(r_eci, v_eci, t_s):
    """ECI -> ECEF for a rotation about z at omega_E starting aligned at t = 0 (m, m/s)."""
    theta = OMEGA_EARTH_RAD_S * t_s
    c, s = math.cos(theta), math.sin(theta)
    rot = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
    r = rot @ r_eci
    v = rot @ v_eci - cross3((0.0, 0.0, OMEGA_EARTH_RAD_S), r)
    return r, v


def rtn_rows(r, v):
    """Hill frame rows (R, T, N) of an inertial state, written independently of taff_fmu.frames."""
    er = r / np.linalg.norm(r)
    en = cross3(r, v)
    en /= np.linalg.norm(en)
    return np.vstack((er, cross3(en, er), en))


LEADER_DEFAULT = dict(a=6892e3, e=0.001, i=math.radians(97.44), raan=math.radians(60.0), argp=math.radians(90.0), mean_anomaly=0.0)


def _accel_many(r, j2_on=True):
    """J2 acceleration of several satellites at once, r of shape (k, 3)."""
    rn = np.linalg.norm(r, axis=1)[:, None]
    acc = -GM_EARTH_M3_S2 * r / rn**3
    if j2_on:
        z2 = (r[:, 2:3] / rn) ** 2
        k = 1.5 * J2 * GM_EARTH_M3_S2 * R_EARTH_M**2 / rn**5
        acc = acc + k * r * np.hstack((5 * z2 - 1, 5 * z2 - 1, 5 * z2 - 3))
    return acc


class ImpulseQueue:
    """Impulsive maneuvers waiting for their epoch: (epoch s, satellite index, RTN dv m/s)."""

    def __init__(self):
        self.pending = []

    def impulse(self, epoch_s, sat, dv_rtn):
        self.pending.append((float(epoch_s), sat, np.asarray(dv_rtn, dtype=float)))
        self.pending.sort(key=lambda p: p[0])

    def due(self, t_end):
        """The impulses with epoch <= t_end, in order, removed from the queue."""
        while self.pending and self.pending[0][0] <= t_end:
            yield self.pending.pop(0)


class TwoSatelliteTruth(ImpulseQueue):
    """Leader (0) and chaser (1) under J2 by fixed-step RK4 (5 s), with impulsive chaser maneuvers.

    Accurate to well below a metre per day in the *relative* state (the integration errors of the
    two nearly identical orbits cancel), which is what the flight-core tests need.
    """

    def __init__(self, leader_r, leader_v, chaser_r, chaser_v, *, j2_on=True, substep_s=5.0, leader_along_track_accel_m_s2=0.0):
        super().__init__()
        self.leader_along_track_accel = leader_along_track_accel_m_s2  # e.g. differential drag
        self.r = np.array([leader_r, chaser_r], dtype=float)
        self.v = np.array([leader_v, chaser_v], dtype=float)
        self.t = 0.0
        self.j2_on = j2_on
        self.substep = substep_s

    def _rk4(self, h):
        def f(r, v):
            acc = _accel_many(r, self.j2_on)
            if self.leader_along_track_accel:
                acc[0] = acc[0] + self.leader_along_track_accel * v[0] / np.linalg.norm(v[0])
            return v, acc
        r, v = self.r, self.v
        k1r, k1v = f(r, v)
        k2r, k2v = f(r + 0.5 * h * k1r, v + 0.5 * h * k1v)
        k3r, k3v = f(r + 0.5 * h * k2r, v + 0.5 * h * k2v)
        k4r, k4v = f(r + h * k3r, v + h * k3v)
        self.r = r + h / 6 * (k1r + 2 * k2r + 2 * k3r + k4r)
        self.v = v + h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
        self.t += h

    def _advance(self, t_end):
        while self.t < t_end - 1e-9:
            self._rk4(min(self.substep, t_end - self.t))

    def step_to(self, t_end):
        for epoch, sat, dv in self.due(t_end):
            self._advance(max(epoch, self.t))
            self.v[sat] = self.v[sat] + rtn_rows(self.r[sat], self.v[sat]).T @ dv
        self._advance(t_end)

    def ecef(self, sat):
        return eci_to_ecef(self.r[sat], self.v[sat], self.t)


def state_to_elements(r, v):
    """Keplerian elements (a, e, i, raan, argp, mean anomaly; m, rad) of an inertial state (m, m/s)."""
    r, v = np.asarray(r, dtype=float), np.asarray(v, dtype=float)
    rn, v2 = np.linalg.norm(r), float(v @ v)
    h = np.cross(r, v)
    node = np.cross([0.0, 0.0, 1.0], h)
    e_vec = ((v2 - GM_EARTH_M3_S2 / rn) * r - float(r @ v) * v) / GM_EARTH_M3_S2
    e = float(np.linalg.norm(e_vec))
    a = 1.0 / (2.0 / rn - v2 / GM_EARTH_M3_S2)
    i = math.acos(h[2] / np.linalg.norm(h))
    raan = math.atan2(node[1], node[0]) % (2 * math.pi)
    # argument of latitude and of perigee measured in the orbit plane from the node
    n_hat = node / np.linalg.norm(node)
    m_hat = np.cross(h / np.linalg.norm(h), n_hat)
    u = math.atan2(float(r @ m_hat), float(r @ n_hat))
    argp = math.atan2(float(e_vec @ m_hat), float(e_vec @ n_hat))
    nu = u - argp
    ecc = 2.0 * math.atan2(math.sqrt(1 - e) * math.sin(nu / 2), math.sqrt(1 + e) * math.cos(nu / 2))
    return a, e, i, raan, argp % (2 * math.pi), (ecc - e * math.sin(ecc)) % (2 * math.pi)


def secular_j2_rates_rad_s(a, e, i):
    """First-order secular J2 rates of (raan, argp, mean anomaly) of mean elements (rad/s),
    the textbook expressions, written here independently of taff_fmu.dynamics."""
    n = math.sqrt(GM_EARTH_M3_S2 / a**3)
    k = 0.75 * n * J2 * (R_EARTH_M / (a * (1 - e * e))) ** 2
    c2 = math.cos(i) ** 2
    return -2.0 * k * math.cos(i), k * (5 * c2 - 1), n + k * math.sqrt(1 - e * e) * (3 * c2 - 1)


class SecularJ2Truth(ImpulseQueue):
    """Leader (0) and chaser (1) on Keplerian orbits whose node, perigee and mean anomaly turn at
    the secular J2 rates, with impulsive maneuvers (each resets the elements of that satellite).

    The elements are mean elements by construction, so the ROE of Eq. (4) computed from them
    (``roe_m``) are exactly the mean ROE the flight software's model describes: no J2
    short-periodic oscillation (~1-3 m in Da and Du of the Eq. (23) ROE of the osculating
    truth) hides a control error of a metre.  Same interface as TwoSatelliteTruth.
    """

    def __init__(self, leader_elements, chaser_elements):
        super().__init__()
        self.t = 0.0
        self.elements = [tuple(leader_elements), tuple(chaser_elements)]
        self.t_ref = [0.0, 0.0]

    def _elements_at(self, sat, t):
        a, e, i, raan, argp, m = self.elements[sat]
        raan_dot, argp_dot, m_dot = secular_j2_rates_rad_s(a, e, i)
        dt = t - self.t_ref[sat]
        return a, e, i, raan + raan_dot * dt, argp + argp_dot * dt, m + m_dot * dt

    def state(self, sat, t=None):
        """Inertial position (m) and velocity (m/s) of a satellite at t (default: now)."""
        return elements_to_state(*self._elements_at(sat, self.t if t is None else t))

    def step_to(self, t_end):
        for epoch, sat, dv in self.due(t_end):
            r, v = self.state(sat, epoch)
            self.elements[sat] = state_to_elements(r, v + rtn_rows(r, v).T @ dv)
            self.t_ref[sat] = epoch
        self.t = t_end

    def ecef(self, sat):
        return eci_to_ecef(*self.state(sat), self.t)

    def roe_m(self):
        """ROE of Eq. (4) from the mean elements now (m)."""
        from taff_fmu.roe import KeplerianElements, roe_from_elements

        leader, chaser = (KeplerianElements(*self._elements_at(k, self.t)) for k in (0, 1))
        return roe_from_elements(chaser, leader)


def secular_formation(roe0_m=(0.0, -150.0, -259.0, 0.0, 500.0, 65.0), mean_anomaly_rad=0.0, leader_e=None):
    """Leader on the paper's orbit (eccentricity ``leader_e`` if given) and a chaser at the given
    mean ROE (Eq. 4 inverted), as a SecularJ2Truth."""
    from taff_fmu.roe import KeplerianElements, chaser_elements_from_roe

    L = LEADER_DEFAULT
    e = L["e"] if leader_e is None else leader_e
    lk = KeplerianElements(L["a"], e, L["i"], L["raan"], L["argp"], mean_anomaly_rad)
    return SecularJ2Truth(lk, chaser_elements_from_roe(lk, np.asarray(roe0_m, dtype=float)))


TABLE2_GPS_SIGMA_RTN_M = np.array([13.3, 5.6, 5.1])
"""The paper's Table 2 'GPS navigation' 1-sigma of the relative position (R, T, N), m."""


def default_formation(roe0_m=(0.0, -150.0, -259.0, 0.0, 500.0, 65.0), mean_anomaly_rad=0.0):
    """Leader on the paper's orbit and a chaser at the given ROE (Eq. 4 inverted), as a TwoSatelliteTruth."""
    from taff_fmu.roe import KeplerianElements, chaser_elements_from_roe

    L = LEADER_DEFAULT
    lk = KeplerianElements(L["a"], L["e"], L["i"], L["raan"], L["argp"], mean_anomaly_rad)
    ck = chaser_elements_from_roe(lk, np.asarray(roe0_m, dtype=float))
    lr, lv = elements_to_state(*lk)
    cr, cv = elements_to_state(*ck)
    return TwoSatelliteTruth(lr, lv, cr, cv)


def true_roe(truth):
    """ROE of the truth: by Eq. (23) from the exact relative state (the flight core's own convention),
    or, for a SecularJ2Truth, by Eq. (4) from its mean elements."""
    if isinstance(truth, SecularJ2Truth):
        return truth.roe_m()
    from taff_fmu.frames import argument_of_latitude_rad, inclination_rad, relative_state_hill
    from taff_fmu.roe import roe_from_hill_state

    (rl, vl), (rc, vc) = truth.ecef(0), truth.ecef(1)
    dr, dv, rows, n = relative_state_hill(chaser_r_ecef_m=rc, chaser_v_ecef_m_s=vc, leader_r_ecef_m=rl, leader_v_ecef_m_s=vl)
    return roe_from_hill_state(dr, dv, u_rad=argument_of_latitude_rad(rc, rows[2]), i_rad=inclination_rad(rows[2]), n_rad_s=n)


def run_flight(fsw, truth, *, steps, rng, sigma_rtn_m=TABLE2_GPS_SIGMA_RTN_M, tc=None, corrupt=None, execute=True, start_step=1, apriori=()):
    """Close the loop between the flight software and the truth for ``steps`` 10 s updates.

    White noise of ``sigma_rtn_m`` (chaser RTN) is put on the leader's solution, so the relative
    position has that noise.  ``corrupt(k, chaser, leader) -> (chaser, leader)`` may replace the
    solutions.  Commands are executed as impulses on the chaser when ``execute``.
    Returns a list of (t, output copy, true ROE), the true ROE from ``true_roe(truth)``.
    """
    from taff_fmu.flight import NavSolution

    records = []
    for k in range(start_step, start_step + steps):
        t = 10.0 * k
        truth.step_to(t)
        (rl, vl), (rc, vc) = truth.ecef(0), truth.ecef(1)
        rows = rtn_rows(rc, vc + cross3((0.0, 0.0, OMEGA_EARTH_RAD_S), rc))
        noise = rows.T @ (rng.standard_normal(3) * sigma_rtn_m)
        chaser = NavSolution(tuple(rc), tuple(vc), True)
        leader = NavSolution(tuple(rl + noise), tuple(vl), True)
        if corrupt is not None:
            chaser, leader = corrupt(k, chaser, leader)
        out = fsw.step(t, chaser=chaser, leader=leader, tc=tc, apriori=apriori)
        if out.new_command is not None and execute:
            truth.impulse(out.new_command.epoch_s, 1, out.new_command.dv_rtn_m_s)
        records.append((t, fsw.snapshot(), true_roe(truth)))
    return records
