"""Fast pure-Python tests of the gnss unit's model code (no FMI): error terms, configuration,
receiver pair, ISL, outages, and the slave class used directly in Python.

Expected values come from the definitions (first-order Gauss-Markov autocorrelation
exp(-dt/tau), stationary variance sigma^2; Var(e_L - e_C) = 2 s^2 (1 - rho)), from Table 2 of
the paper ("GPS navigation"), or from the configured parameters; statistical tolerances
are stated with their sampling 1-sigma.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from gnss_fmu.config import GnssConfig, GnssConfigError, Window, parse_windows
from gnss_fmu.error_models import ConstantBias, GaussMarkov1, WhiteNoise
from gnss_fmu.frames import rtn_basis_ecef
from gnss_fmu.isl import IslLink, separation_m
from gnss_fmu.model import GnssModel, TruthEcef
from taff_fmu.constants import GM_EARTH_M3_S2, OMEGA_EARTH_RAD_S

pytestmark = pytest.mark.unit

H_S = 10.0
A_M = 6892e3


def circular_truth(t_s: float, *, along_m: float = 200.0, cross_m: float = 100.0) -> TruthEcef:
    """Leader on a circular polar-ish orbit, chaser along_m behind and cross_m across; ECEF."""
    n = math.sqrt(GM_EARTH_M3_S2 / A_M**3)
    i = math.radians(97.44)

    def eci(u, di):
        r = A_M * np.array([math.cos(u), math.sin(u) * math.cos(i + di), math.sin(u) * math.sin(i + di)])
        v = A_M * n * np.array([-math.sin(u), math.cos(u) * math.cos(i + di), math.cos(u) * math.sin(i + di)])
        return r, v

    def ecef(r, v):
        th = OMEGA_EARTH_RAD_S * t_s
        c, s = math.cos(th), math.sin(th)
        rot = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
        return rot @ r, rot @ (v - np.cross([0.0, 0.0, OMEGA_EARTH_RAD_S], r))

    lr, lv = ecef(*eci(n * t_s, 0.0))
    cr, cv = ecef(*eci(n * t_s - along_m / A_M, cross_m / A_M))
    return TruthEcef(lr, lv, cr, cv)


def run_model(config: GnssConfig, n_steps: int, **truth_kw):
    model = GnssModel(config)
    return [model.update(k * H_S, circular_truth(k * H_S, **truth_kw)) for k in range(n_steps)]


# ----------------------------------------------------------------------------- error terms
def test_gauss_markov_stationary_variance_and_exact_autocorrelation():
    # 20000 independent processes side by side (one per component): sampling 1-sigma of a
    # variance ratio sqrt(2/20000) = 1 %, of a correlation (1 - rho^2)/sqrt(20000) < 0.7 %.
    m = 20000
    rng = np.random.default_rng(11)
    gm = GaussMarkov1(np.full(m, 3.0), tau_s=60.0)
    x0 = gm.start(rng.standard_normal(m))
    x1 = gm.advance(7.0, rng.standard_normal(m))     # uneven steps: the update is exact for any dt
    x2 = gm.advance(25.0, rng.standard_normal(m))
    for x in (x0, x1, x2):
        assert abs(x.var() / 9.0 - 1.0) < 0.05
    assert abs(np.corrcoef(x0, x1)[0, 1] - math.exp(-7.0 / 60.0)) < 0.03
    assert abs(np.corrcoef(x1, x2)[0, 1] - math.exp(-25.0 / 60.0)) < 0.03
    assert abs(np.corrcoef(x0, x2)[0, 1] - math.exp(-32.0 / 60.0)) < 0.03


def test_gauss_markov_update_formula():
    gm = GaussMarkov1([2.0, 1.0], tau_s=60.0)
    gm.start(np.array([1.0, -1.0]))
    x = gm.advance(10.0, np.array([0.5, 0.0]))
    phi = math.exp(-10.0 / 60.0)
    np.testing.assert_allclose(x, [phi * 2.0 + math.sqrt(1 - phi**2) * 2.0 * 0.5, -phi], rtol=1e-15)


def test_white_noise_is_uncorrelated_and_bias_draws_nothing():
    m = 20000
    rng = np.random.default_rng(12)
    wn = WhiteNoise(np.full(m, 2.0))
    a = wn.start(rng.standard_normal(m))
    b = wn.advance(10.0, rng.standard_normal(m))
    assert abs(np.corrcoef(a, b)[0, 1]) < 0.03   # 4 sigma of 1/sqrt(m)
    assert abs(a.var() / 4.0 - 1.0) < 0.05
    bias = ConstantBias([0.0, 0.1, 0.1])
    assert bias.n_draws == 0
    np.testing.assert_array_equal(bias.advance(10.0, np.empty(0)), [0.0, 0.1, 0.1])


@pytest.mark.parametrize("bad", [dict(sigma=[-1.0], tau_s=60.0), dict(sigma=[1.0], tau_s=0.0),
                                 dict(sigma=[np.nan], tau_s=60.0)])
def test_gauss_markov_rejects_bad_parameters(bad):
    with pytest.raises(ValueError):
        GaussMarkov1(bad["sigma"], tau_s=bad["tau_s"])


# ----------------------------------------------------------------------------- configuration
def test_parse_windows():
    assert parse_windows("", "isl_outages") == ()
    assert parse_windows(" 100-200 , 3600-3660.5 ", "isl_outages") == (Window(100.0, 200.0), Window(3600.0, 3660.5))
    w = Window(100.0, 200.0)
    assert w.contains(100.0) and w.contains(199.999) and not w.contains(200.0) and not w.contains(99.9)


@pytest.mark.parametrize("text", ["100-50", "100", "abc-200", "-5-10", "100-200,", "10-inf", "1-2-3"])
def test_parse_windows_errors_name_the_parameter(text):
    with pytest.raises(GnssConfigError, match="chaser_rx_outages"):
        parse_windows(text, "chaser_rx_outages")


@pytest.mark.parametrize("field, value", [
    ("gm_tau", 0.0), ("white_fraction", 1.5), ("rx_correlation", 1.0), ("rx_correlation", -0.1),
    ("isl_max_range", -1.0), ("pos_sigma_rel_rtn_t", -1.0), ("vel_sigma_rtn_n", -0.01),
    ("pos_bias_rel_rtn_r", math.nan), ("seed", -1), ("isl_outages", "5-1"), ("leader_outlier_windows", "x"),
])
def test_config_errors_name_the_field(field, value):
    with pytest.raises(GnssConfigError, match=field):
        GnssConfig(**{field: value})


def test_config_defaults_are_table2_and_sec_ii_e():
    c = GnssConfig()
    assert (c.pos_sigma_rel_rtn_r, c.pos_sigma_rel_rtn_t, c.pos_sigma_rel_rtn_n) == (13.3, 5.6, 5.1)
    assert c.pos_bias_rel_rtn == (0.0, 0.1, 0.1)
    assert c.gm_tau == 60.0 and c.isl_max_range == 4000.0
    # per-receiver sigma with rho: s = sigma_rel / sqrt(2 (1 - rho))
    np.testing.assert_allclose(GnssConfig(rx_correlation=0.6).pos_sigma_rx_rtn,
                               np.array([13.3, 5.6, 5.1]) / math.sqrt(0.8), rtol=1e-15)


# ----------------------------------------------------------------------------- frames, ISL
def test_rtn_basis_is_eq5_with_eq45_velocity():
    tr = circular_truth(1234.0)
    m = rtn_basis_ecef(tr.chaser_r_ecef_m, tr.chaser_v_ecef_m_s)
    np.testing.assert_allclose(m.T @ m, np.eye(3), atol=1e-15)
    v_in = tr.chaser_v_ecef_m_s + np.cross([0.0, 0.0, OMEGA_EARTH_RAD_S], tr.chaser_r_ecef_m)
    np.testing.assert_allclose(m[:, 0], tr.chaser_r_ecef_m / np.linalg.norm(tr.chaser_r_ecef_m), atol=1e-15)
    h = np.cross(tr.chaser_r_ecef_m, v_in)
    np.testing.assert_allclose(m[:, 2], h / np.linalg.norm(h), atol=1e-15)
    with pytest.raises(ValueError):
        rtn_basis_ecef(np.zeros(3), np.zeros(3))


def test_isl_range_gate_and_outages():
    link = IslLink(max_range_m=4000.0, outages=(Window(50.0, 60.0),))
    assert link.is_up(0.0, 4000.0) and not link.is_up(0.0, 4000.001)
    assert not link.is_up(55.0, 100.0) and link.is_up(60.0, 100.0)
    assert not link.is_up(0.0, float("nan"))
    assert math.isnan(separation_m(np.array([np.nan, 0, 0]), np.zeros(3)))
    assert separation_m(np.array([3.0, 4.0, 0.0]), np.zeros(3)) == 5.0


# ----------------------------------------------------------------------------- the model
def test_errors_are_applied_in_each_satellites_rtn_frame():
    model = GnssModel(GnssConfig(seed=4))
    tr = circular_truth(500.0)
    out = model.update(500.0, tr)
    for r, v, nav_r, nav_v, ep, ev in (
            (tr.leader_r_ecef_m, tr.leader_v_ecef_m_s, out.leader_nav_r_ecef_m, out.leader_nav_v_ecef_m_s,
             out.leader_err_pos_rtn_m, out.leader_err_vel_rtn_m_s),
            (tr.chaser_r_ecef_m, tr.chaser_v_ecef_m_s, out.chaser_nav_r_ecef_m, out.chaser_nav_v_ecef_m_s,
             out.chaser_err_pos_rtn_m, out.chaser_err_vel_rtn_m_s)):
        m = rtn_basis_ecef(r, v)
        np.testing.assert_allclose(m.T @ (nav_r - r), ep, atol=1e-7)
        np.testing.assert_allclose(m.T @ (nav_v - v), ev, atol=1e-10)


@pytest.mark.closedloop
@pytest.mark.parametrize("rho", [0.0, 0.6])
def test_one_day_relative_error_std_and_inter_receiver_correlation(rho):
    # Each receiver's sigma is sigma_rel / sqrt(2 (1 - rho)); the difference keeps Table 2's
    # standard deviations.  Over one day the sampling 1-sigma of a std is ~2 % (radial) and of
    # the receivers' correlation <= 0.025, so the tolerances (10 %, 0.1) are >= 4 sigma.
    outs = run_model(GnssConfig(seed=21, rx_correlation=rho), 8640)
    e_l = np.array([o.leader_err_pos_rtn_m for o in outs])
    e_c = np.array([o.chaser_err_pos_rtn_m for o in outs])
    rel = e_l - e_c
    np.testing.assert_array_less(np.abs(rel.std(axis=0) / [13.3, 5.6, 5.1] - 1.0), 0.10)
    s_rx = np.array([13.3, 5.6, 5.1]) / math.sqrt(2.0 * (1.0 - rho))
    np.testing.assert_array_less(np.abs(e_c.std(axis=0) / s_rx - 1.0), 0.10)
    for axis in range(3):
        assert abs(np.corrcoef(e_l[:, axis], e_c[:, axis])[0, 1] - rho) < 0.1
    # velocity errors: 0.01 m/s per axis for each receiver (same 2 % sampling)
    v_c = np.array([o.chaser_err_vel_rtn_m_s for o in outs])
    np.testing.assert_array_less(np.abs(v_c.std(axis=0) / 0.01 - 1.0), 0.10)


def test_same_seed_same_bits():
    a = run_model(GnssConfig(seed=5), 50)
    b = run_model(GnssConfig(seed=5), 50)
    c = run_model(GnssConfig(seed=6), 50)
    stack = lambda outs: np.array([np.r_[o.leader_nav_r_ecef_m, o.chaser_nav_v_ecef_m_s] for o in outs])
    assert stack(a).tobytes() == stack(b).tobytes()
    assert not np.array_equal(stack(a), stack(c))


def test_missing_solutions_are_nan_and_invalid():
    cfg = GnssConfig(seed=3, leader_rx_outages="20-30", chaser_rx_outages="40-50", isl_outages="60-70")
    outs = run_model(cfg, 9)
    for k, o in enumerate(outs):
        t = k * H_S
        leader_ok = not (20 <= t < 30 or 60 <= t < 70)
        chaser_ok = not (40 <= t < 50)
        assert o.leader_nav_valid is leader_ok and o.chaser_nav_valid is chaser_ok
        assert np.isnan(o.leader_nav_r_ecef_m).all() != leader_ok
        assert np.isnan(o.leader_nav_v_ecef_m_s).all() != leader_ok
        assert np.isnan(o.chaser_nav_r_ecef_m).all() != chaser_ok
        assert np.isnan(o.chaser_nav_v_ecef_m_s).all() != chaser_ok
        assert math.isfinite(o.isl_range_m)


def test_out_of_range_and_non_finite_truth():
    out = GnssModel(GnssConfig()).update(0.0, circular_truth(0.0, along_m=4500.0, cross_m=0.0))
    assert out.chaser_nav_valid and not out.leader_nav_valid and np.isnan(out.leader_nav_r_ecef_m).all()
    assert abs(out.isl_range_m - 4500.0) < 1.0
    tr = circular_truth(0.0)
    bad = TruthEcef(tr.leader_r_ecef_m, tr.leader_v_ecef_m_s, np.full(3, np.nan), tr.chaser_v_ecef_m_s)
    out = GnssModel(GnssConfig()).update(0.0, bad)
    assert not out.chaser_nav_valid and np.isnan(out.chaser_nav_r_ecef_m).all()
    assert not out.leader_nav_valid and math.isnan(out.isl_range_m), "no range, no link"


def test_outlier_jump_in_rtn_within_its_window():
    jump = dict(leader_outlier_rtn_r=100.0, leader_outlier_rtn_t=0.0, leader_outlier_rtn_n=0.0)
    base = run_model(GnssConfig(seed=8), 6)
    hit = run_model(GnssConfig(seed=8, leader_outlier_windows="20-40", **jump), 6)
    for k, (o0, o1) in enumerate(zip(base, hit)):
        expected = [100.0, 0.0, 0.0] if 20 <= k * H_S < 40 else [0.0, 0.0, 0.0]
        np.testing.assert_allclose(o1.leader_err_pos_rtn_m - o0.leader_err_pos_rtn_m, expected, atol=1e-12)
        np.testing.assert_array_equal(o1.chaser_nav_r_ecef_m, o0.chaser_nav_r_ecef_m)  # same code and seed: the chaser's bits


def test_time_rules():
    model = GnssModel(GnssConfig(seed=2))
    a = model.update(10.0, circular_truth(10.0))
    b = model.update(10.0, circular_truth(10.0))     # same instant again: same errors
    np.testing.assert_array_equal(a.chaser_err_pos_rtn_m, b.chaser_err_pos_rtn_m)
    with pytest.raises(ValueError, match="backwards"):
        model.update(5.0, circular_truth(5.0))


# ----------------------------------------------------------------------------- the slave in plain Python
def _slave(**params):
    from gnss_fmu.gnss_slave import Gnss
    s = Gnss(instance_name="test")
    for name, value in params.items():
        setattr(s, name, value)
    return s


def _set_truth(slave, tr: TruthEcef):
    for who in ("leader", "chaser"):
        for q in ("r", "v"):
            vec = getattr(tr, f"{who}_{q}_ecef_m" if q == "r" else f"{who}_v_ecef_m_s")
            for a, x in zip("xyz", vec):
                setattr(slave, f"{who}_{q}_ecef_{a}", float(x))


def test_slave_step_produces_solution_at_end_of_step():
    s = _slave(seed=3)
    s.setup_experiment(0.0)
    _set_truth(s, circular_truth(0.0))
    s.exit_initialization_mode()
    assert s.init_error == "" and s.leader_nav_valid and s.chaser_nav_valid
    _set_truth(s, circular_truth(10.0))
    assert s.do_step(0.0, 10.0) is True
    # same computation through the model: start at t = 0, advance to t = 10
    model = GnssModel(GnssConfig(seed=3))
    model.update(0.0, circular_truth(0.0))
    out = model.update(10.0, circular_truth(10.0))
    assert [s.chaser_nav_r_ecef_x, s.chaser_nav_r_ecef_y, s.chaser_nav_r_ecef_z] == out.chaser_nav_r_ecef_m.tolist()
    assert s.isl_range == out.isl_range_m
    assert s.do_step(-10.0, 10.0) is False, "time going backwards: failure, not an exception"


def test_slave_bad_parameter_is_reported_not_raised():
    s = _slave(chaser_rx_outages="9-3")
    s.setup_experiment(0.0)
    s.exit_initialization_mode()
    assert "chaser_rx_outages" in s.init_error
    assert s.do_step(0.0, 10.0) is False
    assert not s.chaser_nav_valid and math.isnan(s.chaser_nav_r_ecef_x)


def test_slave_metadata_covers_every_variable():
    s = _slave()
    from gnss_fmu.gnss_slave import Gnss
    from pythonfmu.variables import Real
    reals = {v.name for v in s.vars.values() if isinstance(v, Real)}
    assert reals == set(Gnss.INTERFACE.units())
    assert set(Gnss.INTERFACE.units().values()) <= {"m", "m/s", "s", "1", "deg", "Hz", "1/m2"}
    outputs = {v.name for v in s.vars.values() if v.causality.name == "output"}
    inputs = {v.name for v in s.vars.values() if v.causality.name == "input"}
    assert outputs == set(Gnss.INTERFACE.dependencies())
    for name, deps in Gnss.INTERFACE.dependencies().items():
        assert set(deps) <= inputs, name
        who = name.split("_")[0]
        if name in ("isl_range", "shared_sats"):  # both satellites' positions
            assert {f"{w}_r_ecef_{a}" for w in ("leader", "chaser") for a in "xyz"} <= set(deps), name
        else:
            assert {f"{who}_r_ecef_{a}" for a in "xyz"} <= set(deps), name


def test_relative_bias_is_carried_by_the_leader():
    # Table 2's small means (0.0, 0.1, 0.1) m are below what 10 days of samples can resolve at
    # the 0.5 m criterion, so check the mechanism exactly: same seed, bias on/off.
    zero = dict(pos_bias_rel_rtn_r=0.0, pos_bias_rel_rtn_t=0.0, pos_bias_rel_rtn_n=0.0)
    a = run_model(GnssConfig(seed=13, **zero), 5)
    b = run_model(GnssConfig(seed=13), 5)
    for o0, o1 in zip(a, b):
        np.testing.assert_allclose(o1.leader_err_pos_rtn_m - o0.leader_err_pos_rtn_m, [0.0, 0.1, 0.1], atol=1e-12)
        np.testing.assert_array_equal(o1.chaser_err_pos_rtn_m, o0.chaser_err_pos_rtn_m)  # same code and seed: the chaser's bits


@pytest.mark.parametrize("rho", [0.0, 0.3, 0.9])
def test_block_draws_are_the_step_by_step_draws_bit_for_bit(rho):
    """The receiver pair's noise read in blocks (BLOCK_DRAWS) equals drawing n numbers of each stream at
    every call and combining them in Python floats, w = sqrt(rho) c + sqrt(1 - rho) u, whatever the
    sequence of n (blocks crossed, a request larger than a block)."""
    from gnss_fmu.receiver import BLOCK_DRAWS, CorrelatedPairNormals

    seed = 42
    streams = [np.random.Generator(np.random.PCG64(s)) for s in np.random.SeedSequence(seed).spawn(3)]
    a, b = float(np.sqrt(rho)), float(np.sqrt(1.0 - rho))
    pair = CorrelatedPairNormals(seed, rho)
    sizes = [12] * (3 * BLOCK_DRAWS // 12 + 5) + [1, 7, BLOCK_DRAWS + 3, 12, 5]
    for n in sizes:
        c, u_l, u_c = (g.standard_normal(n).tolist() for g in streams)
        expected = ([a * x + b * y for x, y in zip(c, u_l)], [a * x + b * y for x, y in zip(c, u_c)])
        assert pair.draw_floats(n) == expected
