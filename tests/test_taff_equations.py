"""Each equation of the flight core against an independent computation or the paper's worked examples."""

import math

import numpy as np
import pytest
import tolerances as tol

from synthetic import LEADER_DEFAULT, elements_to_state, eci_to_ecef, propagate
from taff_fmu import control, dynamics, guidance, roe, safety
from taff_fmu.constants import GM_EARTH_M3_S2, J2, R_EARTH_M
from taff_fmu.frames import argument_of_latitude_rad, hill_frame, inclination_rad, inertial_velocity_from_ecef, relative_state_hill
from taff_fmu.roe import DA, DEX, DEY, DIX, DIY, DU, KeplerianElements

pytestmark = pytest.mark.unit

RNG = np.random.default_rng(20121)

# The paper's worked examples (Sec. II.D-E): a = 6878 km (500 km), i = 98 deg, T = 5 orbits.
A_EXAMPLE_M = 6878e3
I_EXAMPLE = math.radians(98.0)
N_EXAMPLE = math.sqrt(GM_EARTH_M3_S2 / A_EXAMPLE_M**3)


def leader_elements():
    L = LEADER_DEFAULT
    return KeplerianElements(L["a"], L["e"], L["i"], L["raan"], L["argp"], L["mean_anomaly"])


@pytest.mark.parametrize("w", [0.0, 1.3, -7.0])
def test_eq23_inverts_eq8(w):
    for _ in range(20):
        u, i = RNG.uniform(0, 2 * math.pi), RNG.uniform(0.3, 2.8)
        product = roe.roe_matrix(u, i, w) @ roe.hill_state_matrix(u, i, w)
        np.testing.assert_allclose(product, np.eye(6), atol=1e-12)


def test_eq4_from_elements_matches_eq23_from_cartesian_states():
    """Close formation: Eq. (4) on Keplerian elements vs Eq. (23) on the Cartesian relative state.

    The two agree to first order in the ROE; the neglected terms are of order e |Dalpha|
    (e = 0.001: 0.6 m for the ~600 m formation) and |Dalpha|^2 / a (0.05 m), so 2 m bounds them.
    """
    lk = leader_elements()
    for _ in range(10):
        roe_true = np.array([RNG.uniform(-20, 20), *RNG.uniform(-300, 300, 2), *RNG.uniform(-500, 500, 2), RNG.uniform(-300, 300)])
        lk = lk._replace(mean_anomaly_rad=RNG.uniform(0, 2 * math.pi))
        ck = roe.chaser_elements_from_roe(lk, roe_true)
        np.testing.assert_allclose(roe.roe_from_elements(ck, lk), roe_true, atol=1e-6)  # the inversion of Eq. (4)
        rl, vl = elements_to_state(*lk)
        rc, vc = elements_to_state(*ck)
        rl_ef, vl_ef = eci_to_ecef(rl, vl, 1234.0)
        rc_ef, vc_ef = eci_to_ecef(rc, vc, 1234.0)
        dr, dv, rows, n = relative_state_hill(chaser_r_ecef_m=rc_ef, chaser_v_ecef_m_s=vc_ef, leader_r_ecef_m=rl_ef, leader_v_ecef_m_s=vl_ef)
        e_n = rows[2]
        u = argument_of_latitude_rad(rc_ef, e_n)
        inc = inclination_rad(e_n)
        estimate = roe.roe_from_hill_state(dr, dv, u_rad=u, i_rad=inc, n_rad_s=n)
        np.testing.assert_allclose(estimate, roe_true, atol=2.0)


def test_eq45_inertial_velocity_and_eq47_latitude():
    lk = leader_elements()._replace(mean_anomaly_rad=0.7)
    r, v = elements_to_state(*lk)
    r_ef, v_ef = eci_to_ecef(r, v, 5000.0)
    v_inertial_ef = inertial_velocity_from_ecef(r_ef, v_ef)
    assert np.linalg.norm(v_inertial_ef) == pytest.approx(np.linalg.norm(v), rel=1e-12)
    e_n = hill_frame(r_ef, v_inertial_ef)[2]
    assert inclination_rad(e_n) == pytest.approx(lk.i_rad, abs=1e-12)
    # true argument of latitude of a near-circular orbit: argp + true anomaly
    e, M = lk.e, lk.mean_anomaly_rad
    nu = M + 2 * e * math.sin(M) + 1.25 * e * e * math.sin(2 * M)
    assert argument_of_latitude_rad(r_ef, e_n) == pytest.approx((lk.argp_rad + nu) % (2 * math.pi), abs=1e-8)


def test_eq14_eq17_worked_example_de_turns_in_about_100_days():
    """Sec. II.C: 500 km, 98 deg, De makes a complete revolution in about 100 days (104 by Eq. 17)."""
    rate = dynamics.eccentricity_phase_rate_rad_s(n_rad_s=N_EXAMPLE, a_m=A_EXAMPLE_M, i_rad=I_EXAMPLE)
    days = 2 * math.pi / abs(rate) / 86400
    assert 95 < days < 110
    assert days == pytest.approx(104.0, abs=1.0)


def test_eq15_against_classical_secular_rates():
    """Eq. (15) against the textbook secular J2 rates written from scratch (Vallado, Eqs. 9-41)."""
    a, e, i = 6892e3, 0.001, math.radians(97.44)
    n = math.sqrt(GM_EARTH_M3_S2 / a**3)
    p = a * (1 - e * e)
    k = 0.75 * n * J2 * (R_EARTH_M / p) ** 2
    raan_dot = -2 * k * math.cos(i)
    argp_dot = k * (4 - 5 * math.sin(i) ** 2)
    m_dot_extra = k * math.sqrt(1 - e * e) * (2 - 3 * math.sin(i) ** 2)
    rates = dynamics.j2_secular_rates_rad_s(n_rad_s=n, a_m=a, e=e, i_rad=i)
    assert rates["raan"] == pytest.approx(raan_dot, rel=1e-12)
    assert rates["argp"] == pytest.approx(argp_dot, rel=1e-12)
    assert rates["u"] == pytest.approx(argp_dot + m_dot_extra, rel=1e-12)


def test_eq16_is_the_derivative_of_eq15_for_two_close_orbits():
    """Eq. (16) against Eq. (15) applied to leader and chaser elements and differenced (Eq. 4)."""
    a, i = 6892e3, math.radians(97.44)
    n = math.sqrt(GM_EARTH_M3_S2 / a**3)
    dix_rad = 1e-5
    roe_vec = np.array([0.0, -150.0, -259.0, a * dix_rad, 500.0, 65.0])
    e_c = 0.001
    rates_c = dynamics.j2_secular_rates_rad_s(n_rad_s=n, a_m=a, e=e_c, i_rad=i)
    rates_l = dynamics.j2_secular_rates_rad_s(n_rad_s=n, a_m=a, e=e_c, i_rad=i + dix_rad)
    rate = dynamics.roe_rate(roe_vec, n_rad_s=n, a_m=a, i_rad=i)
    # Diy = (Omega_2 - Omega_1) sin i: its rate is a sin i (raan_dot_2 - raan_dot_1)
    assert rate[DIY] == pytest.approx(a * math.sin(i) * (rates_l["raan"] - rates_c["raan"]), rel=1e-3)
    # Du: a (u_dot_2 - u_dot_1), with sqrt(1 - e^2) ~ 1 as the paper does
    assert rate[DU] == pytest.approx(a * (rates_l["u"] - rates_c["u"]), rel=1e-3)
    # De rotates at the argp rate (Eq. 17)
    phi_dot = rates_c["argp"]
    assert rate[DEX] == pytest.approx(-phi_dot * roe_vec[DEY], rel=1e-2)
    assert rate[DEY] == pytest.approx(phi_dot * roe_vec[DEX], rel=1e-2)


def test_eq50_stm_matches_the_linear_dynamics_of_eq16():
    """Phi(dt) of Eq. (50) against a fine Euler integration of Eq. (16) over one 10 s step."""
    a, i = 6892e3, math.radians(97.44)
    n = math.sqrt(GM_EARTH_M3_S2 / a**3)
    x0 = np.array([3.0, -150.0, -259.0, 40.0, 500.0, 65.0])
    x = x0.copy()
    steps = 10000
    for _ in range(steps):
        x = x + dynamics.roe_rate(x, n_rad_s=n, a_m=a, i_rad=i) * (10.0 / steps)
    stm = dynamics.state_transition_matrix(dt_s=10.0, n_rad_s=n, a_m=a, i_rad=i)
    np.testing.assert_allclose(stm @ x0, x, atol=1e-7)


def test_eq19_worked_example_5m_da_gives_47m_after_one_orbit():
    """Sec. II.E: 5 m of Da error at 500 km gives 47 m of Du error after one orbit."""
    du = dynamics.du_drift_from_da_m(da_m=5.0, n_rad_s=N_EXAMPLE, dt_s=2 * math.pi / N_EXAMPLE)
    assert abs(du) == pytest.approx(47.1, abs=0.1)


def test_eq24_against_eq23_and_against_a_two_body_propagation():
    """Eq. (24) equals Eq. (23) with dr = 0, dv = -dv_chaser; and matches the ROE change of a real impulse."""
    a, i = 6892e3, math.radians(97.44)
    n = math.sqrt(GM_EARTH_M3_S2 / a**3)
    for _ in range(5):
        u = RNG.uniform(0, 2 * math.pi)
        dv = RNG.normal(0, 0.01, 3)
        direct = dynamics.roe_change_from_maneuver(dv, u_rad=u, i_rad=i, n_rad_s=n, dt_since_maneuver_s=0.0)
        via_23 = roe.roe_from_hill_state(np.zeros(3), -dv, u_rad=u, i_rad=i, n_rad_s=n)
        np.testing.assert_allclose(direct, via_23, atol=1e-12)
    # a real impulse: chaser and leader coincide, chaser burns; two-body propagation for 2000 s
    lk = leader_elements()._replace(e=0.0001, mean_anomaly_rad=0.3)
    r, v = elements_to_state(*lk)
    dv_rtn = np.array([0.002, 0.01, -0.005])
    rows = np.array(hill_frame(r, v))
    times = np.array([0.0, 2000.0])
    (rl, vl), (rc, vc) = propagate([(r, v), (r, v + rows.T @ dv_rtn)], times, j2_on=False)
    dr, dvr, rows_c, n_c = relative_state_hill(chaser_r_ecef_m=rc[-1], chaser_v_ecef_m_s=vc[-1] - np.cross([0, 0, 7.292115146706979e-5], rc[-1]), leader_r_ecef_m=rl[-1], leader_v_ecef_m_s=vl[-1] - np.cross([0, 0, 7.292115146706979e-5], rl[-1]))
    u_now = argument_of_latitude_rad(rc[-1], rows_c[2])
    measured = roe.roe_from_hill_state(dr, dvr, u_rad=u_now, i_rad=lk.i_rad, n_rad_s=n_c)
    u_m = argument_of_latitude_rad(r, rows[2])
    predicted = dynamics.roe_change_from_maneuver(dv_rtn, u_rad=u_m, i_rad=lk.i_rad, n_rad_s=n_c, dt_since_maneuver_s=2000.0)
    # first order in dv: |dv|/n ~ 10 m, second-order terms ~ (10 m)^2 / a: a few centimetres
    np.testing.assert_allclose(measured, predicted, atol=0.05)


def test_eq25_single_cross_track_maneuver_reaches_target_di():
    a, i = 6892e3, math.radians(97.44)
    n = math.sqrt(GM_EARTH_M3_S2 / a**3)
    target = np.array([12.0, -7.0])
    plan = control.out_of_plane_maneuver(target, n)
    change = dynamics.roe_change_from_maneuver(plan.dv_rtn_m_s, u_rad=plan.u_rad, i_rad=i, n_rad_s=n, dt_since_maneuver_s=0.0)
    np.testing.assert_allclose(change[[DIX, DIY]], target, atol=1e-9)
    np.testing.assert_allclose(change[[DA, DEX, DEY]], 0.0, atol=1e-12)


@pytest.mark.parametrize("dde,dda", [((3.0, -4.0), 2.0), ((-1.0, -0.5), -0.7), ((0.2, 5.0), 0.0)])
def test_eq29_eq30_maneuver_pair_reaches_targeted_da_and_de(dde, dda):
    """The pair of along-track maneuvers achieves dDa and dDe in the linear model (Eq. 24)."""
    a, i = 6892e3, math.radians(97.44)
    n = math.sqrt(GM_EARTH_M3_S2 / a**3)
    first, second = control.in_plane_maneuver_pair(np.array(dde), dda, n)
    assert second.u_rad == pytest.approx((first.u_rad + math.pi) % (2 * math.pi))
    total = sum(
        dynamics.roe_change_from_maneuver(m.dv_rtn_m_s, u_rad=m.u_rad, i_rad=i, n_rad_s=n, dt_since_maneuver_s=0.0) for m in (first, second)
    )
    assert total[DA] == pytest.approx(dda, abs=1e-9)
    np.testing.assert_allclose(total[[DEX, DEY]], dde, atol=1e-9)
    # the fixed-location form gives the same pair
    dv1, dv2, c = control.along_track_pair_at_latitude(ade_correction_m=np.array(dde), da_correction_m=dda, u1_rad=first.u_rad, n_rad_s=n)
    assert dv1 == pytest.approx(first.dv_rtn_m_s[1]) and dv2 == pytest.approx(second.dv_rtn_m_s[1])
    assert c == pytest.approx(np.linalg.norm(dde))


def test_eq43_target_da_brings_du_to_its_target_after_one_period():
    """Keplerian linear model: the pair (Eq. 29) with Da^t of Eq. (43) ends the period at Du^t (Eq. 39)."""
    a = 6892e3
    n = math.sqrt(GM_EARTH_M3_S2 / a**3)
    for n_orbits in (3, 15):
        da0, du0, de_size, du_target = 1.3, 70.0, 4.0, 61.0
        da_t = guidance.target_da_m(adu_target_m=du_target, adu_now_m=du0, da_now_m=da0, ade_correction_norm_m=de_size, n_orbits=n_orbits)
        dv1 = -0.25 * n * (de_size + da_t - da0)
        da1 = da0 - 2.0 / n * dv1  # Eq. (24)
        half = math.pi / n
        period = guidance.control_period_s(n_orbits, n)
        du_end = du0 + dynamics.du_drift_from_da_m(da_m=da1, n_rad_s=n, dt_s=half) + dynamics.du_drift_from_da_m(da_m=da_t, n_rad_s=n, dt_s=period - half)
        assert du_end == pytest.approx(du_target, abs=1e-9)


def test_eq44_second_maneuver_compensates_the_first_ones_execution_error():
    a = 6892e3
    n = math.sqrt(GM_EARTH_M3_S2 / a**3)
    da0, da_target, de_size = 0.5, -0.8, 3.0
    dv1_planned = -0.25 * n * (de_size + da_target - da0)
    da1 = da0 - 2.0 / n * dv1_planned * 1.05  # 5 % overperformance
    dv2 = control.second_maneuver_dv_t(da_target_m=da_target, da_now_m=da1, n_rad_s=n)
    assert da1 - 2.0 / n * dv2 == pytest.approx(da_target, abs=1e-12)
    # without an error Eq. (44) gives Eq. (29)'s second maneuver
    da1_nominal = da0 - 2.0 / n * dv1_planned
    assert control.second_maneuver_dv_t(da_target_m=da_target, da_now_m=da1_nominal, n_rad_s=n) == pytest.approx(0.25 * n * (de_size - (da_target - da0)))


def test_worked_example_du_excursion_14m_and_j2_drift_5_8m():
    """Sec. II.D: 500 km, 98 deg, Di = 0.001 deg, a de = 300 m, T = 5 orbits: 14 m and 5.8 m."""
    period = guidance.control_period_s(5, N_EXAMPLE)
    dphi = guidance.eccentricity_phase_drift_rad(n_rad_s=N_EXAMPLE, a_m=A_EXAMPLE_M, i_rad=I_EXAMPLE, period_s=period)
    du_dv = guidance.du_excursion_maneuver_pair_m(ade_nominal_m=np.array([300.0, 0.0]), phase_drift_rad=dphi)
    assert abs(du_dv) == pytest.approx(14.0, abs=0.1)
    adix = A_EXAMPLE_M * math.radians(0.001)
    du_j2 = guidance.du_drift_j2_m(adix_m=adix, n_rad_s=N_EXAMPLE, a_m=A_EXAMPLE_M, i_rad=I_EXAMPLE, period_s=period)
    assert abs(du_j2) == pytest.approx(5.8, abs=0.05)


def test_eq36_drag_drift_against_a_numerical_integration():
    """a dDu_d = -3/4 n (dDa/dt) T^2: integrate Da and Du under a constant along-track acceleration."""
    a = 6878e3
    n = math.sqrt(GM_EARTH_M3_S2 / a**3)
    f_t = -0.5 * 0.1195e-12 * 7500.0**2 * 0.02 * 0.0056  # leader minus chaser, rho v^2 dB / 2
    da_rate = 2.0 * f_t / n
    period = guidance.control_period_s(5, n)
    da = du = 0.0
    steps = 20000
    h = period / steps
    for _ in range(steps):
        du += -1.5 * n * (da + 0.5 * da_rate * h) * h
        da += da_rate * h
    assert guidance.du_drift_differential_drag_m(da_rate_m_s=da_rate, n_rad_s=n, period_s=period) == pytest.approx(du, rel=1e-6)
    # the paper's numbers: 3/4 rho v^2 dB T^2 = 0.45 m (the text's 24 cm does not follow from its Eq. 36)
    assert du == pytest.approx(0.75 * 0.1195e-12 * 7500.0**2 * 0.02 * 0.0056 * period**2, rel=1e-6)
    assert du == pytest.approx(0.45, abs=0.01)


def test_eq22_guidance_window_edges():
    a, i = 6892e3, math.radians(97.44)
    n = math.sqrt(GM_EARTH_M3_S2 / a**3)
    nominal = np.array([0.0, -150.0, -259.0, 20.0, 500.0, 65.0])
    g = guidance.plan_cycle(roe_nominal_m=nominal, n_orbits=3, n_rad_s=n, a_m=a, i_rad=i)
    dphi = guidance.eccentricity_phase_drift_rad(n_rad_s=n, a_m=a, i_rad=i, period_s=g.period_s)
    # drifting De^man by Eq. (17) over T ends at R(+dphi/2) De^n: the window is centred
    drifted = guidance.rotation_2d(dphi) @ g.ade_desired_m
    np.testing.assert_allclose(drifted, guidance.rotation_2d(0.5 * dphi) @ nominal[[DEX, DEY]], atol=1e-9)
    assert np.linalg.norm(g.ade_desired_m) == pytest.approx(np.linalg.norm(nominal[[DEX, DEY]]))
    di_t = guidance.inclination_drift_m(adix_m=20.0, n_rad_s=n, a_m=a, i_rad=i, period_s=g.period_s)
    np.testing.assert_allclose(g.adi_desired_m, [20.0, 500.0 - di_t / 2], atol=1e-12)
    # Du^t = Du^n - dDu_T / 2 (Eq. 38) with dDu_T the stationary excursion of the pair, (1 - 1/(2N))
    # times Eq. (34); the J2 drift goes into Eq. (43).  (The pair and Du-law work changed this from the paper's
    # dDu_T = dDu_dv + dDu_J2 of Eq. 37, still selectable: tests/test_taff_du_window.py.)
    du_dv = guidance.du_excursion_maneuver_pair_m(ade_nominal_m=nominal[[DEX, DEY]], phase_drift_rad=dphi)
    du_j2 = guidance.du_drift_j2_m(adix_m=20.0, n_rad_s=n, a_m=a, i_rad=i, period_s=g.period_s)
    assert g.adu_target_m == pytest.approx(65.0 - 0.5 * (1.0 - 1.0 / 6.0) * du_dv)
    assert g.du_drift_other_m == pytest.approx(du_j2, abs=tol.GUIDANCE_M)  # the code's du_j2 * (T / T)


def test_eq56_min_separation_limits_and_brute_force():
    d = 300.0
    assert safety.min_rn_separation_m(np.array([0, d, 0, d, 0, 0.0])) == pytest.approx(d)
    assert safety.min_rn_separation_m(np.array([0, d, 0, 0, d, 0.0])) == pytest.approx(0.0, abs=1e-9)
    for _ in range(20):
        x = np.array([0.0, *RNG.uniform(-400, 400, 4), 0.0])
        u = np.linspace(0, 2 * math.pi, 200001)
        r = x[0] - x[DEX] * np.cos(u) - x[DEY] * np.sin(u)  # Eq. (8), Da = 0
        nn = x[DIX] * np.sin(u) - x[DIY] * np.cos(u)
        brute = np.sqrt(np.min(r * r + nn * nn))
        assert safety.min_rn_separation_m(x) == pytest.approx(brute, abs=1e-3)
    # the paper's TanDEM-X formation
    nominal = np.array([0.0, -150.0, -259.0, 0.0, 500.0, 65.0])
    assert 200.0 < safety.min_rn_separation_m(nominal) < 300.0
