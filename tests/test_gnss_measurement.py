"""Fast pure-Python tests of the measurement-level receiver model (gnss_fmu.constellation,
ionosphere, point_solution, pseudorange, measurement_model, and GnssModel with model =
"measurement").

Where the expected values come from:
- the slot table: GPS SPS Performance Standard (2001), Table 3-1, turned into positions by
  tests/synthetic.py's independent Kepler-to-Cartesian conversion and a rotation by the
  table's Greenwich hour angle;
- DOP: the closed-form inverse of H^T H for one satellite at the zenith and three at the
  horizon 120 deg apart (derivation in the test);
- the obliquity of an exponential layer at the horizon: Chapman's grazing-incidence function
  x e^x K1(x), x = R / H (scipy's Bessel function, independent of the quadrature);
- L1 delay per TEC unit: 40.3 / f^2 = 0.1624 m (first-order ionospheric refraction);
- the least-squares solution: noise-free pseudoranges built here from the truth.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.special import kv

from gnss_fmu.config import GnssConfig, GnssConfigError
from gnss_fmu.constellation import (
    ARG_LAT_RATE_RAD_S, GPS_INCLINATION_RAD, GPS_SEMI_MAJOR_AXIS_M, REPEAT_PERIOD_S, SPS_GHA_RAD, SPS_SLOTS,
    BroadcastErrors, NominalConstellation,
)
from gnss_fmu.ionosphere import K_L1_M3, TECU, ObliquityTable, obliquity_factor
from gnss_fmu.measurement_config import MeasurementConfig, measurement_parameters
from gnss_fmu.measurement_model import MeasurementReceivers
from gnss_fmu.model import GnssModel, TruthEcef
from gnss_fmu.point_solution import dop_matrix, solve_position, solve_velocity
from gnss_fmu.pseudorange import EPHEMERIS_DECODE_S, SUBFRAME1_PERIOD_S, dll_noise_m
from synthetic import elements_to_state
from taff_fmu.constants import GM_EARTH_M3_S2
from test_gnss_model import circular_truth

pytestmark = pytest.mark.unit

H_S = 10.0
SPS_EPOCH = "1993-07-01T00:00:00Z"


# ----------------------------------------------------------------------------- constellation
def test_constellation_at_the_defined_epoch_is_the_published_slot_table():
    """Each slot's position = Kepler elements (a, e = 0, i = 55 deg, RAAN, u) rotated by the GHA."""
    r, v = NominalConstellation(SPS_EPOCH).states_ecef(0.0)
    c, s = math.cos(SPS_GHA_RAD), math.sin(SPS_GHA_RAD)
    to_ecef = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
    for k, (name, raan_deg, u_deg) in enumerate(SPS_SLOTS):
        r_eci, _ = elements_to_state(26_559.7e3, 0.0, math.radians(55.0), math.radians(raan_deg), 0.0, math.radians(u_deg))
        np.testing.assert_allclose(r[k], to_ecef @ r_eci, atol=1e-3, err_msg=name)  # 1 mm of 26 560 km
    assert len(SPS_SLOTS) == 24 and len({s[1] for s in SPS_SLOTS}) == 6, "six planes of four slots"


def test_velocity_is_the_time_derivative_of_the_position():
    c = NominalConstellation("2012-06-01T00:00:00Z")
    t, h = 12_345.0, 0.5
    (rm, _), (r0, v0), (rp, _) = c.states_ecef(t - h), c.states_ecef(t), c.states_ecef(t + h)
    # central difference: error a omega^3 h^2 / 6 ~ 3e-7 m/s at GPS rates
    np.testing.assert_allclose(v0, (rp - rm) / (2 * h), atol=1e-5)
    np.testing.assert_allclose(np.linalg.norm(r0, axis=1), GPS_SEMI_MAJOR_AXIS_M, rtol=1e-12)


def test_orbits_repeat_their_ground_track_every_sidereal_day():
    c = NominalConstellation("2012-06-01T00:00:00Z")
    r0, _ = c.states_ecef(0.0)
    r1, _ = c.states_ecef(REPEAT_PERIOD_S)
    np.testing.assert_allclose(r1, r0, atol=1e-4)
    # the repeat period is the node day: one sidereal day (86164.1 s) less ~9 s of J2 regression of
    # the node, the ~245 s per solar day by which the GPS geometry is known to come round earlier
    assert 86_150.0 < REPEAT_PERIOD_S < 86_160.0
    # and the argument of latitude moves at the Keplerian mean motion of a = 26 559.7 km to 1e-3
    n_kepler = math.sqrt(GM_EARTH_M3_S2 / GPS_SEMI_MAJOR_AXIS_M**3)
    assert abs(ARG_LAT_RATE_RAD_S / n_kepler - 1.0) < 1e-3


def test_orbit_frames_are_radial_along_and_cross_track():
    c = NominalConstellation("2012-06-01T00:00:00Z")
    r, v, frames = c.geometry(5000.0)
    for k in range(24):
        np.testing.assert_allclose(frames[k] @ frames[k].T, np.eye(3), atol=1e-12)
        np.testing.assert_allclose(frames[k, 0], r[k] / np.linalg.norm(r[k]), atol=1e-12)
        # the cross-track axis is inclined 55 deg to the Earth's axis
        assert math.isclose(frames[k, 2, 2], math.cos(GPS_INCLINATION_RAD), abs_tol=1e-12)


def test_broadcast_errors_have_their_sigmas_and_correlation_time():
    rng = np.random.default_rng(3)
    n_sats, steps, tau = 24, 4000, 600.0
    be = BroadcastErrors(n_sats, sigma_m=(0.4, 1.5, 0.8, 0.8), tau_s=tau)
    be.start(rng.standard_normal((n_sats, 4)))
    xs = []
    for _ in range(steps):
        be.advance(H_S, rng.standard_normal((n_sats, 4)))
        xs.append(np.hstack((be.orbit_rtn_m, be.clock_m[:, None])))
    xs = np.array(xs)  # (steps, sats, 4)
    # 96 000 samples per component with a 60-step correlation: sampling 1-sigma of the std ~3 %
    np.testing.assert_allclose(xs.std(axis=(0, 1)), [0.4, 1.5, 0.8, 0.8], rtol=0.12)
    lag = int(tau / H_S)
    rho = np.mean(xs[lag:] * xs[:-lag], axis=(0, 1)) / xs.var(axis=(0, 1))
    np.testing.assert_allclose(rho, math.exp(-1.0), atol=0.12)  # ~3.5 % sampling 1-sigma


# ----------------------------------------------------------------------------- ionosphere
def test_l1_delay_per_tec_unit():
    assert math.isclose(K_L1_M3 * TECU, 0.1624, abs_tol=5e-5)


def test_obliquity_is_one_at_the_zenith_and_chapman_at_the_horizon():
    r_rx = 6892e3
    for h in (200e3, 1000e3):
        m0, m90 = obliquity_factor([0.0, math.pi / 2], r_rx_m=r_rx, scale_height_m=h, r_top_m=1e9)
        x = r_rx / h
        chapman = x * math.exp(x) * kv(1, x)  # exact grazing Chapman function (integral to infinity)
        assert math.isclose(m90, 1.0, abs_tol=1e-4)
        assert math.isclose(m0, chapman, rel_tol=1e-4), (h, m0, chapman)


def test_obliquity_is_the_slab_secant_shortened_by_the_curvature():
    """Above a flat Earth the slant path through a layer is 1 / sin E times the vertical; the
    curvature only shortens it, by about (H / R) cot^2 E to first order."""
    r_rx, h = 6892e3, 200e3
    e = np.radians([30.0, 45.0, 60.0, 75.0, 90.0])
    m = obliquity_factor(e, r_rx_m=r_rx, scale_height_m=h)
    secant = 1.0 / np.sin(e)
    assert np.all(np.diff(m) < 0.0)
    assert np.all(m <= secant * (1.0 + 1e-5))
    assert np.all(m >= secant * (1.0 - 2.0 * (h / r_rx) / np.tan(e) ** 2))


def test_obliquity_table_interpolates_the_quadrature():
    table = ObliquityTable(r_rx_m=6892e3, topside_scale_height_m=200e3, plasmasphere_scale_height_m=4000e3,
                           plasmasphere_fraction=0.3)
    e = np.radians([5.25, 17.75, 44.1])
    direct = (0.7 * obliquity_factor(e, r_rx_m=6892e3, scale_height_m=200e3)
              + 0.3 * obliquity_factor(e, r_rx_m=6892e3, scale_height_m=4000e3))
    np.testing.assert_allclose(table(e), direct, rtol=3e-4)


# ----------------------------------------------------------------------------- point solution
def test_dop_of_one_zenith_and_three_horizon_satellites():
    """H^T H = diag(1.5, 1.5) (+) [[1, -1], [-1, 4]] for sin E = 0: Q_xx = Q_yy = 2/3, Q_zz = 4/3,
    Q_tt = 1/3, so PDOP = sqrt(8/3), VDOP = 2/sqrt(3), TDOP = 1/sqrt(3)."""
    az = np.radians([0.0, 120.0, 240.0])
    los = np.vstack(([0.0, 0.0, 1.0], np.column_stack((np.cos(az), np.sin(az), np.zeros(3)))))
    q = dop_matrix(los)
    np.testing.assert_allclose(np.diag(q), [2 / 3, 2 / 3, 4 / 3, 1 / 3], atol=1e-12)
    assert math.isclose(math.sqrt(np.trace(q[:3, :3])), math.sqrt(8 / 3), rel_tol=1e-12)


def _visible_geometry(t_s=3600.0):
    tr = circular_truth(t_s)
    c = NominalConstellation("2012-06-01T00:00:00Z")
    sat_r, sat_v = c.states_ecef(t_s)
    r, v = tr.chaser_r_ecef_m, tr.chaser_v_ecef_m_s
    d = sat_r - r
    up = (d @ (r / np.linalg.norm(r))) / np.linalg.norm(d, axis=1)
    vis = up > math.sin(math.radians(5.0))
    return r, v, sat_r[vis], sat_v[vis]


def test_least_squares_recovers_a_known_position_to_a_millimetre():
    r, v, sat_r, sat_v = _visible_geometry()
    assert len(sat_r) >= 5
    clock_m, drift_m_s = 12_345.678, -3.21
    d = sat_r - r
    rho = np.linalg.norm(d, axis=1) + clock_m
    e = d / np.linalg.norm(d, axis=1)[:, None]
    rhodot = np.einsum("ij,ij->i", e, sat_v - v) + drift_m_s
    sol = solve_position(sat_r, rho)  # from the Earth's centre
    assert sol.converged
    assert np.linalg.norm(sol.r_ecef_m - r) < 1e-3
    assert abs(sol.clock_m - clock_m) < 1e-3
    v_sol, drift = solve_velocity(sat_v, rhodot, sol)
    assert np.linalg.norm(v_sol - v) < 1e-6 and abs(drift - drift_m_s) < 1e-6


def test_least_squares_needs_four_satellites():
    r, v, sat_r, sat_v = _visible_geometry()
    with pytest.raises(ValueError, match="at least 4"):
        solve_position(sat_r[:3], np.linalg.norm(sat_r[:3] - r, axis=1))


# ----------------------------------------------------------------------------- receivers
def test_dll_noise_scales_with_bandwidth_and_spacing():
    """sigma = lambda_c sqrt(B d / (2 C/N0) [1 + 2 / ((2 - d) T C/N0)]): ~1.17 m at 45 dB-Hz, B = 1 Hz,
    d = 1 chip, T = 20 ms (293.05 m x sqrt(1.581e-5 x 1.00316)); sqrt(B) and sqrt(d) at high C/N0."""
    base = dict(bandwidth_hz=1.0, spacing_chips=1.0, integration_s=0.02)
    assert math.isclose(float(dll_noise_m(45.0, **base)), 1.1672, rel_tol=1e-3)
    assert math.isclose(float(dll_noise_m(60.0, **{**base, "bandwidth_hz": 4.0}) / dll_noise_m(60.0, **base)), 2.0, rel_tol=1e-3)
    assert math.isclose(float(dll_noise_m(60.0, **{**base, "spacing_chips": 0.25}) / dll_noise_m(60.0, **base)), 0.5, rel_tol=1e-2)


def _run_pair(config: MeasurementConfig, n_steps: int, *, seed: int = 1, **truth_kw):
    m = MeasurementReceivers(config, seed=seed)
    out = []
    for k in range(n_steps):
        tr = circular_truth(k * H_S, **truth_kw)
        out.append(m.update(k * H_S, {"leader": (tr.leader_r_ecef_m, tr.leader_v_ecef_m_s),
                                       "chaser": (tr.chaser_r_ecef_m, tr.chaser_v_ecef_m_s)}))
    return out


@pytest.mark.closedloop
def test_channels_limit_the_satellites_and_rising_ones_wait_for_their_ephemeris():
    cfg = MeasurementConfig(channels=6)
    m = MeasurementReceivers(cfg, seed=4)
    rx = m.receivers["chaser"]
    first_visible: dict[int, float] = {}
    waits = []
    for k in range(1500):
        t = k * H_S
        tr = circular_truth(t)
        fix = m.update(t, {"leader": (tr.leader_r_ecef_m, tr.leader_v_ecef_m_s),
                           "chaser": (tr.chaser_r_ecef_m, tr.chaser_v_ecef_m_s)}).chaser
        assert fix.n_used <= 6
        assigned = rx.channels.assigned
        for s in np.flatnonzero(assigned & ~fix.used):
            first_visible.setdefault(s, t)
        for s in list(first_visible):
            if fix.used[s]:
                waits.append(t - first_visible.pop(s))
            elif not assigned[s]:
                first_visible.pop(s)
    waits = np.array(waits)
    assert waits.size > 10
    # usable between one step after assignment + 18 s decoding and 18 + 30 + 30 s (+ one 10 s step)
    assert waits.min() >= EPHEMERIS_DECODE_S - H_S
    assert waits.max() <= EPHEMERIS_DECODE_S + SUBFRAME1_PERIOD_S + cfg.acq_time_max + H_S


def test_fewer_than_four_satellites_give_nan_and_invalid():
    # a 50 deg mask leaves 0-3 satellites in view most of the time
    model = GnssModel(GnssConfig(model="measurement", measurement=MeasurementConfig(mask_deg=50.0)))
    seen_few = False
    for k in range(400):
        o = model.update(k * H_S, circular_truth(k * H_S))
        if o.chaser_sats_used < 4:
            seen_few = True
            assert not o.chaser_nav_valid and np.all(np.isnan(o.chaser_nav_r_ecef_m)) and np.all(np.isnan(o.chaser_nav_v_ecef_m_s))
            assert math.isnan(o.chaser_pdop) and o.shared_sats == 0
    assert seen_few


def test_pdop_above_the_limit_gives_invalid():
    model = GnssModel(GnssConfig(model="measurement", measurement=MeasurementConfig(pdop_max=1.0)))
    for k in range(20):
        o = model.update(k * H_S, circular_truth(k * H_S))
        assert o.chaser_sats_used >= 4 and o.chaser_pdop > 1.0  # a hemisphere of satellites never reaches 1
        assert not o.chaser_nav_valid and np.all(np.isnan(o.chaser_nav_r_ecef_m))


@pytest.mark.closedloop
def test_common_errors_cancel_when_both_receivers_use_the_same_satellites():
    """Receiver noise and multipath (nearly) off: what is left of each receiver's error is the
    ionosphere and the broadcast orbit and clock, the same for both -- so on epochs where both
    use the same satellites the relative error is far below either receiver's own error."""
    cfg = MeasurementConfig(dll_bandwidth=0.01, cn0_zenith_dbhz=60.0, mp_sigma_floor=0.0, mp_sigma_low=0.0,
                            range_rate_sigma=0.0)  # code noise ~2 cm at the zenith
    rel_err, leader_err = [], []
    for k, f in enumerate(_run_pair(cfg, 720)):
        tr = circular_truth(k * H_S)
        if f.leader.valid and f.chaser.valid and np.array_equal(f.leader.used, f.chaser.used):
            rel_err.append((f.leader.r_ecef_m - f.chaser.r_ecef_m) - (tr.leader_r_ecef_m - tr.chaser_r_ecef_m))
            leader_err.append(f.leader.r_ecef_m - tr.leader_r_ecef_m)
    assert len(rel_err) > 500
    rms = lambda x: float(np.sqrt(np.mean(np.square(x))))  # noqa: E731
    assert rms(rel_err) < 0.1 * rms(leader_err), (rms(rel_err), rms(leader_err))


def test_same_seed_same_bits_other_seed_other_bits():
    def run(seed):
        model = GnssModel(GnssConfig(seed=seed, model="measurement"))
        return np.array([np.concatenate((o.leader_nav_r_ecef_m, o.chaser_nav_r_ecef_m, o.chaser_nav_v_ecef_m_s,
                                         [o.shared_sats, o.leader_pdop]))
                         for o in (model.update(k * H_S, circular_truth(k * H_S)) for k in range(60))])
    a, b, c = run(5), run(5), run(6)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a[:, :3], c[:, :3])


def test_outages_and_outliers_act_on_the_measured_solutions_too():
    base = dict(model="measurement", seed=2)
    plain = GnssModel(GnssConfig(**base))
    faulty = GnssModel(GnssConfig(**base, chaser_rx_outages="100-200", leader_outlier_windows="300-400",
                                  leader_outlier_rtn_r=500.0))
    for k in range(50):
        t = k * H_S
        tr = circular_truth(t)
        a, b = plain.update(t, tr), faulty.update(t, tr)
        if 100 <= t < 200:
            assert not b.chaser_nav_valid and b.chaser_sats_used == 0 and math.isnan(b.chaser_nav_r_ecef_m[0])
        else:  # the same code and seed: outside its window a fault leaves every bit
            np.testing.assert_array_equal(a.chaser_nav_r_ecef_m, b.chaser_nav_r_ecef_m)
        if 300 <= t < 400:
            np.testing.assert_allclose(b.leader_err_pos_rtn_m - a.leader_err_pos_rtn_m, [500.0, 0.0, 0.0], atol=1e-6)
        else:
            np.testing.assert_array_equal(a.leader_nav_r_ecef_m, b.leader_nav_r_ecef_m)


def test_measurement_outputs_through_the_model():
    model = GnssModel(GnssConfig(model="measurement"))
    for k in range(30):
        o = model.update(k * H_S, circular_truth(k * H_S))
        assert o.leader_nav_valid and o.chaser_nav_valid
        assert 4 <= o.leader_sats_used <= 8 and 4 <= o.chaser_sats_used <= 8
        assert o.shared_sats <= min(o.leader_sats_used, o.chaser_sats_used)
        assert 1.0 < o.leader_pdop < 6.0
        # a single-frequency fix: metres, not kilometres
        assert np.linalg.norm(o.chaser_err_pos_rtn_m) < 100.0 and np.linalg.norm(o.chaser_err_vel_rtn_m_s) < 1.0
    stat = GnssModel(GnssConfig()).update(0.0, circular_truth(0.0))
    assert stat.leader_sats_used == 0 and math.isnan(stat.leader_pdop) and stat.fixes is None


def test_time_rules_and_non_finite_truth():
    model = GnssModel(GnssConfig(model="measurement"))
    a = model.update(0.0, circular_truth(0.0))
    again = model.update(0.0, circular_truth(0.0))
    np.testing.assert_array_equal(a.chaser_nav_r_ecef_m, again.chaser_nav_r_ecef_m)  # same instant: same fix
    with pytest.raises(ValueError, match="backwards"):
        model.update(-10.0, circular_truth(-10.0))
    tr = circular_truth(10.0)
    bad = TruthEcef(tr.leader_r_ecef_m, tr.leader_v_ecef_m_s, np.full(3, np.nan), tr.chaser_v_ecef_m_s)
    o = model.update(10.0, bad)
    assert not o.chaser_nav_valid and o.chaser_sats_used == 0 and o.fixes.chaser is None
    # the leader's receiver still fixes (its solution is then cut by the ISL gate, whose range is NaN)
    assert o.fixes.leader.valid and o.leader_sats_used >= 4 and not o.leader_nav_valid


# ----------------------------------------------------------------------------- configuration
@pytest.mark.parametrize("field,value", [("channels", 3), ("mask_deg", 90.0), ("selection", "nearest"),
                                         ("epoch_utc", "yesterday"), ("dll_spacing_chips", 2.0), ("code_tau", -1.0)])
def test_measurement_config_errors_name_the_field(field, value):
    with pytest.raises(GnssConfigError, match=field):
        MeasurementConfig(**{field: value})


def test_unknown_model_is_refused():
    with pytest.raises(GnssConfigError, match="model"):
        GnssConfig(model="magic")


def test_every_parameter_has_a_unit_a_range_and_a_meaning():
    for p in measurement_parameters():
        assert p.description, p.name
        if p.type == "Real":
            lo, hi = p.range.lo, p.range.hi
            assert p.unit and math.isfinite(lo) and math.isfinite(hi) and lo <= p.default <= hi, p.name


# ----------------------------------------------------------------------------- scenario
def test_scenario_chooses_the_model_and_passes_the_epoch(tmp_path):
    from master.experiment.plan import RunPlan
    from master.experiment.scenario import ScenarioError, load_scenario

    s = load_scenario("tandemx_n3_gnss_measurement")
    g = RunPlan.from_scenario(s).start_values["gnss"]
    assert g["model"] == "measurement" and g["epoch_utc"] == s.orbit["epoch_utc"]
    assert "model" not in RunPlan.from_scenario(load_scenario("tandemx_n3")).start_values["gnss"], "statistical stays the default"
    bad = tmp_path / "bad.toml"
    bad.write_text('[scenario]\nname = "x"\ndays = 1.0\n[gnss]\nmodel = "physics"\n')
    with pytest.raises(ScenarioError, match=r"\[gnss\] model: 'physics' not allowed.*'statistical', 'measurement'"):
        load_scenario(bad)
    bad.write_text('[scenario]\nname = "x"\ndays = 1.0\n[gnss]\nchannels = 2\n')
    with pytest.raises(ScenarioError, match=r"\[gnss\] channels: 2 out of range"):
        load_scenario(bad)


@pytest.mark.closedloop
def test_closed_loop_through_the_master_with_the_measurement_model(tmp_path, built_fmu):
    """The scenario reaches the FMU (model, epoch), the new outputs are recorded, TAFF gets fixes."""
    from master.experiment.connections import UNIT_ORDER
    from master.engine.cosim import run_scenario
    from master.fmutools.build import project_fmus
    from master.results.timeseries import read_time_series
    from master.experiment.scenario import load_scenario

    for name in UNIT_ORDER:
        built_fmu(name)
    result = run_scenario(load_scenario("tandemx_n3_gnss_measurement").with_days(0.05), tmp_path, quiet=True,
                          checkpoints=False, fmu_paths=project_fmus())
    assert result.status == "completed"
    s = read_time_series(tmp_path)
    for who in ("leader", "chaser"):
        assert np.all((s[f"{who}_sats_used"] >= 4) & (s[f"{who}_sats_used"] <= 8))
        # valid exactly when the geometry passes the PDOP limit (6); it does almost always
        np.testing.assert_array_equal(s[f"{who}_nav_valid"] == 1.0, s[f"{who}_pdop"] <= 6.0)
        assert np.mean(s[f"{who}_nav_valid"]) > 0.95 and np.all(s[f"{who}_pdop"] > 1.0)
    assert np.all(s["shared_sats"] <= np.minimum(s["leader_sats_used"], s["chaser_sats_used"]))
    # GPS relative errors of a single-frequency pair: metres to tens of metres, never kilometres
    both = (s["leader_nav_valid"] == 1.0) & (s["chaser_nav_valid"] == 1.0)
    gps = np.column_stack([s[f"gps_err_{c}"] for c in "rtn"])[both]
    assert np.all(np.isfinite(gps)) and np.abs(gps).max() < 200.0 and gps[:, 0].std() > 3.0


def test_fmu_state_round_trip_of_the_measurement_model_is_bit_for_bit():
    """The FMU-state rule for the new model: get state, step, set state, step again -> the same bits
    (channels, noise processes, guesses and generators are all in the state gnss_fmu/state.py declares)."""
    from gnss_fmu.gnss_slave import Gnss

    slave = Gnss(instance_name="test")
    slave.model = "measurement"

    def set_truth(t):
        tr = circular_truth(t)
        for who in ("leader", "chaser"):
            for q, vec in (("r", getattr(tr, f"{who}_r_ecef_m")), ("v", getattr(tr, f"{who}_v_ecef_m_s"))):
                for a, x in zip("xyz", vec):
                    setattr(slave, f"{who}_{q}_ecef_{a}", float(x))

    def outputs():
        return [slave.leader_nav_r_ecef_x, slave.chaser_nav_r_ecef_y, slave.chaser_nav_v_ecef_z,
                slave.leader_sats_used, slave.shared_sats, slave.chaser_pdop]

    slave.setup_experiment(0.0)
    set_truth(0.0)
    slave.exit_initialization_mode()
    assert slave.init_error == ""
    for k in range(30):
        set_truth((k + 1) * H_S)
        assert slave.do_step(k * H_S, H_S)
    state = slave._fmu_state_from_bytes(slave._fmu_state_to_bytes(slave._get_fmu_state()))

    def run_on():
        rows = []
        for k in range(30, 90):  # long enough for satellites to rise and set
            set_truth((k + 1) * H_S)
            assert slave.do_step(k * H_S, H_S)
            rows.append(outputs())
        return rows

    first = run_on()
    slave._set_fmu_state(state)
    assert run_on() == first
