"""Integration tests of fmus/gnss.fmu driven through fmpy with an analytic truth trajectory.

The truth: two Keplerian orbits (leader a = 6892 km, e = 0.001, i = 97.44 deg, omega = 90 deg,
the paper's Sec. III.B; chaser ~200 m away), rotated to ECEF about z at omega_E from
GMST = 0 at the epoch - a simple Earth rotation, enough for a sensor test.

Tolerances and their sources:
- Table 2 "GPS navigation" row (mean +- std of the relative-position error, chaser RTN):
  R 0.0 +- 13.3, T 0.1 +- 5.6, N 0.1 +- 5.1 m; means within 0.5 m, standard deviations
  within 10 %.  Over one day the sampling 1-sigma of the radial mean of this
  process (tau = 60 s, h = 10 s) is 13.3 * sqrt(10.9 / 8640) = 0.47 m, so a one-day check
  at 0.5 m would be a coin toss; the statistics test therefore runs 10 days (the paper's
  scenario length, 86400 samples): 1-sigma 0.16 m radial, 0.06 m along/cross track; the
  standard deviations' sampling 1-sigma is 0.6 %.
- correlation time 60 s (Sec. II.E, "typically 1 min"); its estimate from lags 1..6 over 10
  days scatters by about 1.5 s (1 sigma, Monte Carlo of an independent implementation), so
  10 % (6 s) is 4 sigma.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from taff_fmu.constants import GM_EARTH_M3_S2, OMEGA_EARTH_RAD_S

fmpy = pytest.importorskip("fmpy")
from fmpy import extract, read_model_description  # noqa: E402
from fmpy.fmi1 import FMICallException  # noqa: E402
from fmpy.fmi2 import FMU2Slave  # noqa: E402

pytestmark = pytest.mark.fmu

H_S = 10.0
TABLE2_GPS_MEAN_M = np.array([0.0, 0.1, 0.1])
TABLE2_GPS_STD_M = np.array([13.3, 5.6, 5.1])


# ----------------------------------------------------------------------------- truth
def kepler_eci(t_s, *, a_m, e, i_rad, raan_rad, argp_rad, m0_rad):
    """Keplerian position and velocity in an inertial frame, arrays (N, 3) in m and m/s."""
    n = math.sqrt(GM_EARTH_M3_S2 / a_m**3)
    m = m0_rad + n * np.asarray(t_s)
    ecc = m.copy()
    for _ in range(8):  # Newton on Kepler's equation, e = 0.001 converges in 3
        ecc -= (ecc - e * np.sin(ecc) - m) / (1.0 - e * np.cos(ecc))
    cos_e, sin_e = np.cos(ecc), np.sin(ecc)
    b = a_m * math.sqrt(1.0 - e * e)
    x_pf = np.stack((a_m * (cos_e - e), b * sin_e), axis=-1)
    edot = n / (1.0 - e * cos_e)
    v_pf = np.stack((-a_m * sin_e * edot, b * cos_e * edot), axis=-1)
    cw, sw, co, so, ci, si = (math.cos(argp_rad), math.sin(argp_rad), math.cos(raan_rad),
                              math.sin(raan_rad), math.cos(i_rad), math.sin(i_rad))
    p = np.array([co * cw - so * sw * ci, so * cw + co * sw * ci, sw * si])
    q = np.array([-co * sw - so * cw * ci, -so * sw + co * cw * ci, cw * si])
    return x_pf[:, :1] * p + x_pf[:, 1:] * q, v_pf[:, :1] * p + v_pf[:, 1:] * q


def eci_to_ecef(t_s, r_eci, v_eci):
    """Rotation about z by omega_E t (GMST 0 at t = 0); v_EF = R (v - w x r), inverse of Eq. 45."""
    th = OMEGA_EARTH_RAD_S * np.asarray(t_s)
    c, s = np.cos(th), np.sin(th)
    w_cross_r = np.stack((-OMEGA_EARTH_RAD_S * r_eci[:, 1], OMEGA_EARTH_RAD_S * r_eci[:, 0],
                          np.zeros(len(th))), axis=-1)
    def rot(x):
        return np.stack((c * x[:, 0] + s * x[:, 1], -s * x[:, 0] + c * x[:, 1], x[:, 2]), axis=-1)
    return rot(r_eci), rot(v_eci - w_cross_r)


def formation_truth(t_s, *, chaser_du_m=200.0, chaser_di_m=100.0):
    """ECEF truth of leader and chaser: the chaser trails by chaser_du_m and is tilted by chaser_di_m."""
    a = 6892e3
    leader = dict(a_m=a, e=0.001, i_rad=math.radians(97.44), raan_rad=math.radians(30.0),
                  argp_rad=math.radians(90.0), m0_rad=0.0)
    chaser = dict(leader, i_rad=leader["i_rad"] + chaser_di_m / a, m0_rad=-chaser_du_m / a)
    lr, lv = eci_to_ecef(t_s, *kepler_eci(t_s, **leader))
    cr, cv = eci_to_ecef(t_s, *kepler_eci(t_s, **chaser))
    return lr, lv, cr, cv


def rtn_matrices(r_ecef, v_ecef):
    """Rows e_R, e_T, e_N of each sample (N, 3, 3), from Eqs. 5 and 45 (independent of gnss_fmu.frames)."""
    w = np.array([0.0, 0.0, OMEGA_EARTH_RAD_S])
    v_in = v_ecef + np.cross(w, r_ecef)
    e_r = r_ecef / np.linalg.norm(r_ecef, axis=1, keepdims=True)
    e_n = np.cross(r_ecef, v_in)
    e_n /= np.linalg.norm(e_n, axis=1, keepdims=True)
    e_t = np.cross(e_n, e_r)
    return np.stack((e_r, e_t, e_n), axis=1)


# ----------------------------------------------------------------------------- FMU driver
@pytest.fixture(scope="module")
def gnss_fmu_path(built_fmu) -> Path:
    """fmus/gnss.fmu, rebuilt from the current sources when stale (tests/conftest.py)."""
    return built_fmu("gnss")


class GnssRun:
    """Drives one instance of gnss.fmu: truth in at t+h, outputs of the step out."""

    def __init__(self, fmu_path: Path, *, reals=None, integers=None, strings=None):
        self.md = read_model_description(str(fmu_path))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self._dir = extract(str(fmu_path))
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self._dir,
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName="gnss")
        self.fmu.instantiate()
        self._reals, self._integers, self._strings = reals or {}, integers or {}, strings or {}
        self.ins = [self.vr[f"{w}_{q}_ecef_{a}"] for w in ("leader", "chaser") for q in "rv" for a in "xyz"]
        self.outs = [self.vr[f"{w}_nav_{q}_ecef_{a}"] for w in ("leader", "chaser") for q in "rv" for a in "xyz"]
        self.outs.append(self.vr["isl_range"])
        self.flags = [self.vr["leader_nav_valid"], self.vr["chaser_nav_valid"]]

    def initialize(self, truth0):
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        for name, value in self._reals.items():
            self.fmu.setReal([self.vr[name]], [value])
        for name, value in self._integers.items():
            self.fmu.setInteger([self.vr[name]], [value])
        for name, value in self._strings.items():
            self.fmu.setString([self.vr[name]], [value])
        self.fmu.setReal(self.ins, list(truth0))
        self.fmu.exitInitializationMode()

    def run(self, truth: np.ndarray):
        """truth (N+1, 12) at t_k = k h; returns outputs (N, 13) and flags (N, 2) at t_1..t_N."""
        self.initialize(truth[0])
        n = len(truth) - 1
        y = np.empty((n, len(self.outs)))
        flags = np.empty((n, 2), dtype=bool)
        for k in range(n):
            self.fmu.setReal(self.ins, truth[k + 1].tolist())
            self.fmu.doStep(currentCommunicationPoint=k * H_S, communicationStepSize=H_S)
            y[k] = self.fmu.getReal(self.outs)
            flags[k] = self.fmu.getBoolean(self.flags)
        return y, flags

    def free(self):
        """fmi2FreeInstance without unloading the shared library: unloading a pythonfmu
        binary while its interpreter objects live on crashes the process at garbage collection
        (seen here with fmpy 0.3.32 / pythonfmu 0.7.0 after a few instances)."""
        self.fmu.fmi2FreeInstance(self.fmu.component)

    def close(self):
        try:
            self.fmu.terminate()
        finally:
            self.free()


def run_fmu(fmu_path, truth, **params):
    run = GnssRun(fmu_path, **params)
    try:
        return run.run(truth)
    finally:
        run.close()


def truth_matrix(n_steps, **kw):
    t = np.arange(n_steps + 1) * H_S
    lr, lv, cr, cv = formation_truth(t, **kw)
    return t, lr, lv, cr, cv, np.hstack((lr, lv, cr, cv))


# ----------------------------------------------------------------------------- tests
@pytest.fixture(scope="module")
def ten_days(gnss_fmu_path):
    """10 days of default-parameter output (86400 samples) and the truth at the same times."""
    n = 86400
    t, lr, lv, cr, cv, truth = truth_matrix(n)
    y, flags = run_fmu(gnss_fmu_path, truth, integers={"seed": 7})
    return dict(t=t[1:], lr=lr[1:], lv=lv[1:], cr=cr[1:], cv=cv[1:], y=y, flags=flags)


def relative_error_rtn(d):
    """(nav_leader - nav_chaser) - (true_leader - true_chaser), in the chaser's true RTN, m."""
    d_nav = d["y"][:, 0:3] - d["y"][:, 6:9]
    d_true = d["lr"] - d["cr"]
    m = rtn_matrices(d["cr"], d["cv"])
    return np.einsum("kij,kj->ki", m, d_nav - d_true)


def test_relative_position_error_matches_table2(ten_days):
    assert ten_days["flags"].all(), "200 m apart, no outage: every solution valid"
    err = relative_error_rtn(ten_days)
    mean, std = err.mean(axis=0), err.std(axis=0)
    print(f"relative-position error RTN over 10 days: mean {mean.round(3)} m, std {std.round(3)} m")
    np.testing.assert_array_less(np.abs(mean - TABLE2_GPS_MEAN_M), 0.5)
    np.testing.assert_array_less(np.abs(std / TABLE2_GPS_STD_M - 1.0), 0.10)


def test_relative_error_correlation_time_is_one_minute(ten_days):
    err = relative_error_rtn(ten_days)
    lags = np.arange(1, 7)
    for axis, name in enumerate("RTN"):
        x = err[:, axis] - err[:, axis].mean()
        rho = np.array([x[:-k] @ x[k:] for k in lags]) / (x @ x)
        slope, _ = np.polyfit(lags * H_S, np.log(rho), 1)
        tau_s = -1.0 / slope
        print(f"{name}: correlation time {tau_s:.1f} s, rho(10 s) = {rho[0]:.3f}")
        assert abs(tau_s - 60.0) < 6.0
        # lag-1 autocorrelation (1 - white_fraction) exp(-h/tau) = 0.9 * 0.8465 = 0.762
        assert abs(rho[0] - 0.9 * math.exp(-H_S / 60.0)) < 0.03


def test_velocity_error_meets_one_centimetre_per_second(ten_days):
    for who, cols, r, v in (("leader", slice(3, 6), ten_days["lr"], ten_days["lv"]),
                            ("chaser", slice(9, 12), ten_days["cr"], ten_days["cv"])):
        err = np.einsum("kij,kj->ki", rtn_matrices(r, v), ten_days["y"][:, cols] - v)
        std = err.std(axis=0)
        print(f"{who} velocity error std RTN {std} m/s")
        np.testing.assert_array_less(np.abs(std / 0.01 - 1.0), 0.10)
        np.testing.assert_array_less(np.abs(err.mean(axis=0)), 0.001)


def test_isl_range_output_is_true_separation(ten_days):
    sep = np.linalg.norm(ten_days["lr"] - ten_days["cr"], axis=1)
    np.testing.assert_allclose(ten_days["y"][:, 12], sep, rtol=0, atol=1e-6)


def test_isl_cuts_leader_beyond_range(gnss_fmu_path):
    # chaser trailing by 3.0 .. 5.0 km: the along-track separation crosses 4 km halfway
    n = 200
    t = np.arange(n + 1) * H_S
    rows = []
    for k, tk in enumerate(t):
        lr, lv, cr, cv = formation_truth(np.array([tk]), chaser_du_m=3000.0 + 10.0 * k, chaser_di_m=0.0)
        rows.append(np.hstack((lr, lv, cr, cv))[0])
    truth = np.array(rows)
    y, flags = run_fmu(gnss_fmu_path, truth, integers={"seed": 3})
    sep = y[:, 12]
    beyond = sep > 4000.0
    assert beyond.any() and (~beyond).any()
    np.testing.assert_array_equal(flags[:, 0], ~beyond)
    assert flags[:, 1].all(), "the chaser's own receiver is unaffected by the ISL"
    assert np.isnan(y[beyond, 0:6]).all()
    assert np.isfinite(y[~beyond, 0:6]).all()
    # a narrower link cuts earlier: isl_max_range is honoured
    y2, flags2 = run_fmu(gnss_fmu_path, truth, integers={"seed": 3}, reals={"isl_max_range": 3500.0})
    np.testing.assert_array_equal(flags2[:, 0], sep <= 3500.0)


def test_outages_give_nan_and_invalid_never_stale(gnss_fmu_path):
    n = 360
    _, _, _, _, _, truth = truth_matrix(n)
    strings = {"isl_outages": "1000-1100", "leader_rx_outages": "2000-2050",
               "chaser_rx_outages": "3000-3010, 3300-3400"}
    y, flags = run_fmu(gnss_fmu_path, truth, integers={"seed": 5}, strings=strings)
    t = (np.arange(n) + 1) * H_S  # solution times of the outputs

    def inside(windows):
        return np.any([(t >= a) & (t < b) for a, b in windows], axis=0)

    leader_gap = inside([(1000, 1100), (2000, 2050)])
    chaser_gap = inside([(3000, 3010), (3300, 3400)])
    assert leader_gap.sum() == 15 and chaser_gap.sum() == 11
    np.testing.assert_array_equal(flags[:, 0], ~leader_gap)
    np.testing.assert_array_equal(flags[:, 1], ~chaser_gap)
    assert np.isnan(y[leader_gap, 0:6]).all() and np.isfinite(y[~leader_gap, 0:6]).all()
    assert np.isnan(y[chaser_gap, 6:12]).all() and np.isfinite(y[~chaser_gap, 6:12]).all()
    # outside the gaps the values are those of the run without outages, bit for bit: the same code and
    # seed on one machine, and an outage draws nothing from the streams
    y0, _ = run_fmu(gnss_fmu_path, truth, integers={"seed": 5})
    np.testing.assert_array_equal(y[~leader_gap, 0:6], y0[~leader_gap, 0:6])
    np.testing.assert_array_equal(y[~chaser_gap, 6:12], y0[~chaser_gap, 6:12])


def test_outlier_jump_in_its_window_only(gnss_fmu_path):
    n = 100
    _, lr, lv, cr, cv, truth = truth_matrix(n)
    jump = {"chaser_outlier_rtn_r": 0.0, "chaser_outlier_rtn_t": 50.0, "chaser_outlier_rtn_n": -30.0}
    y0, _ = run_fmu(gnss_fmu_path, truth, integers={"seed": 9})
    y1, f1 = run_fmu(gnss_fmu_path, truth, integers={"seed": 9}, reals=jump,
                     strings={"chaser_outlier_windows": "200-300"})
    assert f1.all(), "an outlier is a valid-looking solution"
    t = (np.arange(n) + 1) * H_S
    inside = (t >= 200) & (t < 300)
    m = rtn_matrices(cr[1:], cv[1:])
    d_rtn = np.einsum("kij,kj->ki", m, y1[:, 6:9] - y0[:, 6:9])
    np.testing.assert_allclose(d_rtn[inside], np.tile([0.0, 50.0, -30.0], (inside.sum(), 1)), atol=1e-6)
    # the same code and seed: outside its window the outlier leaves every bit (it draws no random number)
    np.testing.assert_array_equal(y1[~inside], y0[~inside])
    np.testing.assert_array_equal(y1[:, 0:6], y0[:, 0:6])  # the leader is untouched


def test_same_seed_same_bits_other_seed_other_bits(gnss_fmu_path):
    n = 500
    _, _, _, _, _, truth = truth_matrix(n)
    a, _ = run_fmu(gnss_fmu_path, truth, integers={"seed": 42})
    b, _ = run_fmu(gnss_fmu_path, truth, integers={"seed": 42})
    c, _ = run_fmu(gnss_fmu_path, truth, integers={"seed": 43})
    assert a.tobytes() == b.tobytes()
    assert not np.array_equal(a[:, :12], c[:, :12])


def test_bad_window_parameter_makes_every_step_fail(gnss_fmu_path):
    # pythonfmu cannot fail exitInitializationMode without corrupting the host process (see
    # gnss_slave's docstring): the error is logged there and every doStep returns Discard.
    _, _, _, _, _, truth = truth_matrix(2)
    run = GnssRun(gnss_fmu_path, strings={"isl_outages": "100-50"})
    try:
        run.initialize(truth[0])
        assert run.fmu.getBoolean(run.flags) == [False, False]
        assert np.isnan(run.fmu.getReal(run.outs[:12])).all()
        run.fmu.setReal(run.ins, truth[1].tolist())
        with pytest.raises(FMICallException, match="fmi2DoStep"):
            run.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=H_S)
    finally:
        run.free()


def test_model_description_declares_units_and_structure(gnss_fmu_path):
    from gnss_fmu.gnss_slave import Gnss
    md = read_model_description(str(gnss_fmu_path))
    names = {v.name: v for v in md.modelVariables}
    reals = [n for n, v in names.items() if v.type == "Real"]
    assert set(reals) == set(Gnss.INTERFACE.units())
    outputs = {v.name for v in md.modelVariables if v.causality == "output"}
    assert outputs == set(Gnss.INTERFACE.dependencies())
    inputs = {v.name for v in md.modelVariables if v.causality == "input"}
    for deps in Gnss.INTERFACE.dependencies().values():
        assert set(deps) <= inputs


# ----------------------------------------------------------------------------- measurement model
MEASUREMENT_COUNTS = ("leader_sats_used", "chaser_sats_used", "shared_sats")


def run_measurement_fmu(fmu_path, truth, *, seed, strings=None):
    """The FMU with model = "measurement": (nav outputs, flags, satellite counts (N, 3), PDOPs (N, 2))."""
    run = GnssRun(fmu_path, integers={"seed": seed}, strings={"model": "measurement", **(strings or {})})
    counts = [run.vr[n] for n in MEASUREMENT_COUNTS]
    pdops = [run.vr["leader_pdop"], run.vr["chaser_pdop"]]
    try:
        run.initialize(truth[0])
        n = len(truth) - 1
        y, flags = np.empty((n, len(run.outs))), np.empty((n, 2), dtype=bool)
        c, p = np.empty((n, 3), dtype=int), np.empty((n, 2))
        for k in range(n):
            run.fmu.setReal(run.ins, truth[k + 1].tolist())
            run.fmu.doStep(currentCommunicationPoint=k * H_S, communicationStepSize=H_S)
            y[k], flags[k] = run.fmu.getReal(run.outs), run.fmu.getBoolean(run.flags)
            c[k], p[k] = run.fmu.getInteger(counts), run.fmu.getReal(pdops)
        return y, flags, c, p
    finally:
        run.close()


@pytest.fixture(scope="module")
def one_day_measured(gnss_fmu_path):
    n = 8640
    t, lr, lv, cr, cv, truth = truth_matrix(n)
    y, flags, counts, pdop = run_measurement_fmu(gnss_fmu_path, truth, seed=7)
    return dict(t=t[1:], lr=lr[1:], lv=lv[1:], cr=cr[1:], cv=cv[1:], y=y, flags=flags, counts=counts, pdop=pdop)


def test_measurement_model_relative_error_is_at_table2_level(one_day_measured):
    """Default measurement model over one day of the Keplerian formation: the relative error's
    standard deviation within 15 % of Table 2 (the issue's target; its 10-day figure is in
    docs/gnss.md). One day of this process (1-minute correlation) has ~700 independent samples:
    the standard deviation's sampling 1-sigma is ~3 %."""
    d = one_day_measured
    ok = d["flags"].all(axis=1)
    assert ok.mean() > 0.99, "valid except for the rare PDOP above the limit"
    err = relative_error_rtn({k: v[ok] for k, v in d.items()})
    std = err.std(axis=0)
    print(f"measurement model, relative-position error RTN over 1 day: mean {err.mean(axis=0).round(3)}, std {std.round(3)} m")
    np.testing.assert_array_less(np.abs(std / TABLE2_GPS_STD_M - 1.0), 0.15)
    # radial worst: the zenith antenna sees one hemisphere (VDOP > HDOP), as in Table 2
    assert std[0] > 2.0 * std[1] and std[0] > 2.0 * std[2]


def test_measurement_outputs_count_the_satellites(one_day_measured):
    d = one_day_measured
    lead, chase, shared = d["counts"].T
    assert lead.max() <= 8 and chase.max() <= 8, "eight channels"
    assert np.all(shared <= np.minimum(lead, chase))
    ok = d["flags"].all(axis=1)
    assert lead[ok].min() >= 4 and np.all(np.isfinite(d["pdop"][ok])) and np.all(d["pdop"][ok] <= 6.0)
    assert np.any(shared[ok] < np.maximum(lead[ok], chase[ok])), "the receivers do not always share their sets"


def test_measurement_model_same_seed_same_bits(gnss_fmu_path):
    _, _, _, _, _, truth = truth_matrix(200)
    a = run_measurement_fmu(gnss_fmu_path, truth, seed=11)
    b = run_measurement_fmu(gnss_fmu_path, truth, seed=11)
    for x, y in zip(a, b):
        assert x.tobytes() == y.tobytes()
