"""EKF observer (Eqs. 51-55): convergence on synthetic measurements with the paper's noise,
maneuvers through Eq. (24), gating, covariance health."""

import math

import numpy as np
import pytest

from synthetic import TABLE2_GPS_SIGMA_RTN_M, default_formation, run_flight
from taff_fmu.flight import AprioriManeuver, Flag, TaffFlightSoftware
from taff_fmu.observer import ObserverConfig, RelativeNavigationFilter
from taff_fmu.roe import DA

pytestmark = pytest.mark.unit

ORBIT_S = 5690.0  # 514 km
ORBIT_STEPS = int(ORBIT_S // 10)


def group_errors(records):
    """Errors of Da, a|De|, a|Di|, aDu (vector ones as norms of the component errors) (m)."""
    e = np.array([o.roe_est_m - x for _, o, x in records])
    return np.column_stack((e[:, 0], np.hypot(e[:, 1], e[:, 2]), np.hypot(e[:, 3], e[:, 4]), e[:, 5]))


J2_TRUTH_BOUNDS_M = (3.0, 3.0, 3.0, 4.0)
"""RMS bounds of Da, a|De|, a|Di|, aDu errors against the Eq. (23) truth under J2 (see below)."""


@pytest.mark.closedloop
@pytest.mark.parametrize("j2_on,bounds_m", [(False, (1.0, 1.5, 1.0, 2.0)), (True, J2_TRUTH_BOUNDS_M)])
def test_converges_within_one_orbit_with_table2_noise(j2_on, bounds_m):
    """White relative-position noise of Table 2 (13.3/5.6/5.1 m); start 10 m / 50 m off nominal.

    Bounds on the RMS error over the second orbit: without J2 the truth of Eq. (23) differs from
    the filter's linear model by terms of order e |Dalpha| (~0.6 m); with J2 the osculating
    differential short-periodic terms (~J2 |Dalpha| ~ 1-2 m) add to it.
    """
    truth = default_formation(roe0_m=(10.0, -140.0, -250.0, 5.0, 490.0, 40.0), mean_anomaly_rad=0.4)
    truth.j2_on = j2_on
    fsw = TaffFlightSoftware()
    records = run_flight(fsw, truth, steps=2 * ORBIT_STEPS, rng=np.random.default_rng(7))
    t_converged = next(t for t, o, _ in records if o.filter_converged)
    assert t_converged < ORBIT_S
    assert all(o.filter_converged for _, o, _ in records[ORBIT_STEPS:])
    rms = np.sqrt(np.mean(group_errors(records[ORBIT_STEPS:]) ** 2, axis=0))
    assert np.all(rms < np.array(bounds_m)), rms


@pytest.mark.closedloop
def test_covariance_stays_positive_definite_over_a_day():
    """A day of closed loop (8640 updates): at every sampled epoch the covariance S S^T is positive
    definite (Cholesky succeeds) and its diagonal matches the reported sigmas."""
    truth = default_formation(mean_anomaly_rad=1.0)
    fsw = TaffFlightSoftware()
    rng = np.random.default_rng(3)
    for start in range(1, 8641, 60):
        _, o, _ = run_flight(fsw, truth, steps=60, rng=rng, start_step=start)[-1]
        p = fsw.filter.p_m2
        np.linalg.cholesky(p)
        np.testing.assert_allclose(np.sqrt(np.diagonal(p)), o.roe_sigma_m, rtol=1e-12)


def hostile_sequence(filt, rng, *, epochs, references):
    """Drive ``filt`` and P-form reference updates through the same hostile sequence.

    Gaps of 10 s or 5.8 h, a-priori maneuvers of up to 9 m/s (the largest the flight software
    accepts) with 2 % execution error, 1 km innovations, and whatever sigma and process noise the
    filter's config has.  ``references`` maps a name to a scalar P-form update
    ``(P, K, g, pg, sigma2) -> P``; each reference covariance is propagated with the same Phi, Q and
    maneuver covariance.  Yields after every epoch with the reference covariances.
    """
    from taff_fmu.dynamics import state_transition_matrix
    from taff_fmu.observer import KnownManeuver
    from taff_fmu.roe import position_jacobian

    cfg = filt.config
    refs = {name: filt.p_m2.copy() for name in references}
    t = filt.t_s
    for _ in range(epochs):
        dt = 21000.0 if rng.random() < 0.05 else 10.0
        stm = state_transition_matrix(dt_s=dt, n_rad_s=filt.n_rad_s, a_m=filt.a_m, i_rad=filt.i_rad)
        q = np.diag(np.asarray(cfg.process_noise_m2_s) * dt)
        refs = {name: stm @ p @ stm.T + q for name, p in refs.items()}
        if rng.random() < 0.05:
            m = KnownManeuver(t + dt - 1.0, tuple(rng.uniform(-9.0, 9.0, 3)), bool(rng.random() < 0.5), 0.02, 0.0)
            filt.add_maneuver(m)
            b = filt.maneuver_map(epoch_s=m.epoch_s, t_eval_s=t + dt, by_leader=m.by_leader)
            dv = np.asarray(m.dv_rtn_m_s)
            cov = (0.02 * np.linalg.norm(dv)) ** 2 * np.outer(dv, dv) / (dv @ dv)
            refs = {name: p + b @ cov @ b.T for name, p in refs.items()}
        t += dt
        filt.time_update(t)
        for g, sigma in zip(position_jacobian(filt.u_rad, filt.i_rad), cfg.measurement_sigma_rtn_m):
            for name, update in references.items():
                p = refs[name]
                pg = p @ g
                p = update(p, pg / (g @ pg + sigma**2), g, pg, sigma**2)
                refs[name] = 0.5 * (p + p.T)  # what the former symmetrize did before its fallback
        filt.measurement_update(rng.normal(0.0, 1e3, 3), u_rad=filt.u_rad, i_rad=filt.i_rad)
        yield refs


P_FORM_UPDATES = {
    "conventional": lambda p, k, g, pg, s2: p - np.outer(k, pg),
    "Joseph": lambda p, k, g, pg, s2: (np.eye(6) - np.outer(k, g)) @ p @ (np.eye(6) - np.outer(k, g)).T + s2 * np.outer(k, k),
}


def test_covariance_root_stays_full_rank_under_hostile_updates_where_p_form_updates_fail():
    """Hostile but accepted configuration: 10 um measurement sigma, no process noise, 10 km a-priori
    sigma; 300 epochs of hostile_sequence.  The filter's square root stays finite and of full rank
    (smallest singular value 4e-10 of the largest, where double precision resolves 1e-16: P
    positive definite), every variance positive.  The same sequence drives the conventional
    P - K g^T P and the Joseph form (each followed by symmetrisation, as before the pair and Du-law work) to
    indefinite covariances: measured at 139 and 85 of the 300 epochs."""
    cfg = ObserverConfig(measurement_sigma_rtn_m=(1e-5,) * 3, process_noise_m2_s=(0.0,) * 6, initial_sigma_m=(1e4,) * 6, gate_sigma=1e9)
    filt = RelativeNavigationFilter(cfg)
    filt.initialize(t_s=0.0, dr_rtn_m=np.zeros(3), dv_rtn_m_s=np.zeros(3), u_rad=0.0, i_rad=1.7, n_rad_s=0.0011, a_m=6.89e6)
    lost = dict.fromkeys(P_FORM_UPDATES, 0)
    for refs in hostile_sequence(filt, np.random.default_rng(0), epochs=300, references=P_FORM_UPDATES):
        s = filt.sqrt_p_m
        assert np.all(np.isfinite(s))
        singular = np.linalg.svd(s, compute_uv=False)
        assert singular.min() > 1e-14 * singular.max()
        assert np.all(filt.sigma_m() > 0.0)
        for name, p in refs.items():
            lost[name] += np.linalg.eigvalsh(p).min() <= 0.0
    assert lost["conventional"] > 30 and lost["Joseph"] > 30, lost


def test_square_root_update_equals_eq53_in_benign_conditions():
    """The Potter update and the time update through root_of_sum give the covariance and state of the
    conventional P-form Kalman filter (Eqs. 51, 53) to rounding, on the paper's noise and tuning."""
    filt = RelativeNavigationFilter(ObserverConfig())
    filt.initialize(t_s=0.0, dr_rtn_m=np.zeros(3), dv_rtn_m_s=np.zeros(3), u_rad=0.0, i_rad=1.7, n_rad_s=0.0011, a_m=6.89e6)
    x_ref, p_ref = filt.x_m.copy(), filt.p_m2.copy()
    rng = np.random.default_rng(4)
    from taff_fmu.dynamics import state_transition_matrix
    from taff_fmu.roe import position_jacobian

    for _ in range(50):
        stm = state_transition_matrix(dt_s=10.0, n_rad_s=filt.n_rad_s, a_m=filt.a_m, i_rad=filt.i_rad)
        x_ref = stm @ x_ref
        p_ref = stm @ p_ref @ stm.T + np.diag(np.asarray(filt.config.process_noise_m2_s) * 10.0)
        filt.time_update(filt.t_s + 10.0)
        z = rng.normal(0.0, 20.0, 3)
        for k, (g, sigma) in enumerate(zip(position_jacobian(filt.u_rad, filt.i_rad), filt.config.measurement_sigma_rtn_m)):
            pg = p_ref @ g
            gain = pg / (g @ pg + sigma**2)
            x_ref = x_ref + gain * (z[k] - g @ x_ref)
            p_ref = p_ref - np.outer(gain, pg)
        assert filt.measurement_update(z, u_rad=filt.u_rad, i_rad=filt.i_rad) == (3, 0)
        np.testing.assert_allclose(filt.x_m, x_ref, rtol=0, atol=1e-9)
        np.testing.assert_allclose(filt.p_m2, p_ref, rtol=1e-9, atol=1e-9)


def test_root_of_sum_is_a_root_of_the_sum_and_survives_a_singular_one():
    from taff_fmu.observer import root_of_sum

    rng = np.random.default_rng(5)
    r, o = rng.normal(size=(6, 6)), rng.normal(size=(6, 3))
    s = root_of_sum(r, o)
    np.testing.assert_allclose(s @ s.T, r @ r.T + o @ o.T, rtol=1e-12, atol=1e-12)
    assert np.allclose(s, np.tril(s))
    d = rng.uniform(0.0, 2.0, 6)  # the diagonal form of the time update
    s = root_of_sum(r, d)
    np.testing.assert_allclose(s @ s.T, r @ r.T + np.diag(d), rtol=1e-12, atol=1e-12)
    # two components with neither prior uncertainty nor noise: Cholesky fails, the QR root does not
    r[4:, :] = 0.0
    with pytest.raises(np.linalg.LinAlgError):
        np.linalg.cholesky(r @ r.T)
    for other in (np.zeros((6, 6)), np.zeros(6)):
        s = root_of_sum(r, other)
        np.testing.assert_allclose(s @ s.T, r @ r.T, rtol=1e-12, atol=1e-12)


@pytest.mark.closedloop
def test_a_priori_ground_maneuvers_of_both_satellites_are_applied_by_eq24():
    """The scenario's absolute maneuver: 5 cm/s along-track on both, the chaser's 2 % larger, both
    announced as 5 cm/s.  The 2 % (1.8 m of Da) is the only surprise: no rejection, and the filter
    has it within one orbit.  Without the a-priori information the chaser's 90 m would be rejected.
    """
    truth = default_formation(mean_anomaly_rad=2.0)
    fsw = TaffFlightSoftware()
    rng = np.random.default_rng(11)
    run_flight(fsw, truth, steps=ORBIT_STEPS, rng=rng)
    epoch = 10.0 * ORBIT_STEPS + 305.0
    truth.impulse(epoch, 0, (0.0, 0.05, 0.0))
    truth.impulse(epoch, 1, (0.0, 0.051, 0.0))
    announced = (
        AprioriManeuver(by_leader=True, count=1, epoch_s=epoch, dv_rtn_m_s=(0.0, 0.05, 0.0)),
        AprioriManeuver(by_leader=False, count=1, epoch_s=epoch, dv_rtn_m_s=(0.0, 0.05, 0.0)),
    )
    records = run_flight(fsw, truth, steps=ORBIT_STEPS, rng=rng, start_step=ORBIT_STEPS + 1, apriori=announced)
    assert not any(o.flags & Flag.MEASUREMENT_REJECTED for _, o, _ in records)
    # the execution uncertainty (2 % of each) inflates P: unconverged for a while, converged again within the orbit
    converged = [o.filter_converged for _, o, _ in records]
    assert not all(converged) and all(converged[-ORBIT_STEPS // 4 :])
    true_jump = records[30][2][DA] - records[29][2][DA]  # across the epoch 5995 s
    assert true_jump == pytest.approx(-2.0 * 0.001 / (2 * math.pi / ORBIT_S), rel=0.05)  # -(2/n) 1 mm/s = -1.8 m
    rms = np.sqrt(np.mean(group_errors(records[-ORBIT_STEPS // 2 :]) ** 2, axis=0))
    assert np.all(rms < np.array(J2_TRUTH_BOUNDS_M)), rms


@pytest.mark.closedloop
def test_unannounced_maneuver_is_rejected_by_the_gate_then_the_filter_recovers():
    """A 10 cm/s radial impulse of the leader nobody announced: 90 m of a De and 180 m of a Du at once
    (Eq. 24; radial, so no Da and a bounded formation).  The gate rejects the measurements, the
    estimate is no longer 'converged', the filter re-initialises and reconverges."""
    truth = default_formation(mean_anomaly_rad=2.5)
    fsw = TaffFlightSoftware()
    rng = np.random.default_rng(12)
    run_flight(fsw, truth, steps=ORBIT_STEPS, rng=rng)
    truth.impulse(10.0 * ORBIT_STEPS + 5.0, 0, (0.1, 0.0, 0.0))
    records = run_flight(fsw, truth, steps=3 * ORBIT_STEPS, rng=rng, start_step=ORBIT_STEPS + 1)
    assert any(o.flags & Flag.MEASUREMENT_REJECTED for _, o, _ in records)
    t_reinit = next(t for t, o, _ in records if o.flags & Flag.FILTER_REINITIALIZED)
    assert t_reinit < 10.0 * ORBIT_STEPS + ORBIT_S / 2
    # the raw solutions of a real jump agree with each other: taken once the confirmation run
    # (reinit_confirmation_epochs, counted from the first rejection) is complete (measured: 1330 s)
    t_first_rejection = next(t for t, o, _ in records if o.flags & Flag.MEASUREMENT_REJECTED)
    confirmation_s = 10.0 * ObserverConfig().reinit_confirmation_epochs
    assert confirmation_s <= t_reinit - t_first_rejection + 10.0 <= confirmation_s + 300.0
    after = [(t, o, x) for t, o, x in records if t > t_reinit + ORBIT_S]
    assert all(o.filter_converged for _, o, _ in after)
    rms = np.sqrt(np.mean(group_errors(after) ** 2, axis=0))
    assert np.all(rms < np.array(J2_TRUTH_BOUNDS_M)), rms


@pytest.mark.closedloop
@pytest.mark.parametrize("axis,size_m", [("R", 500.0), ("T", 500.0), ("N", 200.0), ("ECEF", 500.0)])
def test_a_persistently_biased_solution_does_not_become_the_state(axis, size_m):
    """One orbit of the leader's position biased (in the chaser's Hill frame, or fixed in ECEF) from a
    converged state: the measurements are rejected, and after 30 epochs the filter would have
    re-initialised from the biased pair before the pair and Du-law work.  Now the raw solutions must agree with
    each other over reinit_confirmation_epochs (20 min); a bias is not a relative orbit (its Eq. 23
    signature turns at the orbit rate), so they never do: no re-initialisation, the propagated
    state is kept (errors of a few metres, the osculating truth's own; bound 25 m, twenty times
    below the bias's), REINIT_UNCONFIRMED at every epoch from the 30th rejection, and the filter
    converged again as soon as the bias ends.  tests/reinit_bias.py measures more sizes (docs/taff.md)."""
    from reinit_bias import biased_leader_run

    outcome = biased_leader_run(axis, size_m)
    assert outcome.reinit_times_s == ()
    assert outcome.unconfirmed_epochs >= ORBIT_STEPS - ObserverConfig().max_rejected_epochs - 10
    assert np.all(outcome.max_error_m < 25.0), outcome.max_error_m
    assert outcome.converged_again_s <= 60.0


def test_gating_rejects_a_one_kilometre_outlier():
    filt = RelativeNavigationFilter(ObserverConfig())
    x0 = np.array([0.0, -150.0, -259.0, 0.0, 500.0, 65.0])
    filt.initialize(t_s=0.0, dr_rtn_m=np.zeros(3), dv_rtn_m_s=np.zeros(3), u_rad=0.0, i_rad=1.7, n_rad_s=0.0011, a_m=6.89e6)
    filt.x_m = x0.copy()
    filt.sqrt_p_m = np.diag([1.0, 1.0, 1.0, 1.0, 1.0, 2.0])
    h = filt.x_m.copy()
    from taff_fmu.roe import position_jacobian

    z = position_jacobian(0.0, 1.7) @ h + np.array([1000.0, 0.0, 0.0])
    accepted, rejected = filt.measurement_update(z, u_rad=0.0, i_rad=1.7)
    assert rejected == 1 and accepted == 2
    np.testing.assert_allclose(filt.x_m, x0, atol=1e-9)


def test_observer_config_rejects_bad_values_with_the_field_name():
    with pytest.raises(ValueError, match="measurement_sigma_rtn_m"):
        ObserverConfig(measurement_sigma_rtn_m=(0.0, 1.0, 1.0))
    with pytest.raises(ValueError, match="process_noise_m2_s"):
        ObserverConfig(process_noise_m2_s=(math.nan,) * 6)


def test_filter_sigma_is_table2_made_equivalent_white():
    """Eq. (53)'s sigma: Table 2's GPS row scaled for the receivers' 60 s correlation.

    Independent check: the variance of the mean of n samples of a Gauss-Markov sequence
    (rho = exp(-10/60)) plus 10 % white equals that of n white samples of the equivalent sigma,
    for n large (here computed by the exact double sum)."""
    from taff_fmu.tuning import equivalent_white_sigma_m

    rho, n = math.exp(-10.0 / 60.0), 4000
    k = np.arange(-(n - 1), n)
    var_mean = (0.9 * np.sum((n - np.abs(k)) * rho ** np.abs(k)) + 0.1 * n) / n**2
    factor = equivalent_white_sigma_m(1.0, correlation_time_s=60.0, step_s=10.0, white_fraction=0.1) ** 2
    assert factor / n == pytest.approx(var_mean, rel=0.01)
    expected = tuple(round(s * math.sqrt(factor), 2) for s in TABLE2_GPS_SIGMA_RTN_M)
    assert ObserverConfig().measurement_sigma_rtn_m == expected


def _random_root_and_state(rng, scale_m):
    a = rng.normal(0.0, scale_m, (6, 6))
    return np.linalg.cholesky(a @ a.T + np.eye(6)), rng.normal(0.0, 300.0, 6)


def test_joint_update_is_the_three_sequential_potter_updates():
    """joint_square_root_update gives the state and the very root of three Potter updates in
    sequence, to rounding, over 300 random roots (0.1 m to 1 km), geometries and sigmas."""
    from taff_fmu.observer import joint_square_root_update
    from taff_fmu.roe import position_jacobian

    rng = np.random.default_rng(7)
    for _ in range(300):
        root, x = _random_root_and_state(rng, rng.uniform(0.1, 1000.0))
        g = position_jacobian(rng.uniform(0.0, 2.0 * math.pi), rng.uniform(1.5, 1.8))
        z = list(g @ x + rng.normal(0.0, 20.0, 3))
        sigma = tuple(rng.uniform(1.0, 50.0, 3))
        filt = RelativeNavigationFilter(ObserverConfig(measurement_sigma_rtn_m=sigma, gate_sigma=1e9))
        filt.sqrt_p_m, filt.x_m = root, x.copy()
        assert filt._sequential_update(g, z) == (3, 0)
        x_joint, root_joint = joint_square_root_update(root, x, g, z, sigma, 1e9)
        np.testing.assert_allclose(x_joint, filt.x_m, rtol=0, atol=1e-12 * np.abs(x).max())
        np.testing.assert_allclose(root_joint, filt.sqrt_p_m, rtol=0, atol=1e-12 * np.abs(root).max())


def test_a_rejected_component_is_left_to_the_sequential_updates():
    """A component outside the gate: the joint update declines, and the sequential updates accept
    the others on the state each leaves, as Eq. (53) one component at a time."""
    from taff_fmu.observer import joint_square_root_update
    from taff_fmu.roe import position_jacobian

    rng = np.random.default_rng(8)
    root, x = _random_root_and_state(rng, 5.0)
    g = position_jacobian(0.4, 1.7)
    for k in range(3):
        z = g @ x
        z[k] += 1e4
        sigma = ObserverConfig().measurement_sigma_rtn_m
        assert joint_square_root_update(root, x, g, list(z), sigma, 3.0) is None
        filt, reference = (RelativeNavigationFilter(ObserverConfig(gate_sigma=3.0)) for _ in range(2))
        for f in (filt, reference):
            f.sqrt_p_m, f.x_m = root, x.copy()
        assert filt.measurement_update(z, u_rad=0.4, i_rad=1.7) == (2, 1)
        assert reference._sequential_update(g, list(z)) == (2, 1)
        np.testing.assert_array_equal(filt.x_m, reference.x_m)
        np.testing.assert_array_equal(filt.sqrt_p_m, reference.sqrt_p_m)


def test_a_pivot_rounding_left_below_sigma_is_left_to_the_sequential_updates():
    """Near-degenerate geometry: a 1e6 m root that makes the first two measured directions almost
    parallel, and 1e-5 m sigma.  The joint pivot of the second component is then rounding noise of
    about 1e-4 m^2 against its 1e-10 m^2 floor: where it falls below, the joint update declines and
    measurement_update makes the sequential updates (alpha >= sigma^2 whatever the rounding), bit for
    bit; either way the state and root stay finite."""
    import taff_fmu.observer as observer
    from taff_fmu.roe import position_jacobian

    rng = np.random.default_rng(9)
    g = position_jacobian(0.0, 1.7)
    cfg = ObserverConfig(measurement_sigma_rtn_m=(1e-5,) * 3, gate_sigma=1e9)
    declined = 0
    for _ in range(40):
        v = (g[0] - g[1]) / np.linalg.norm(g[0] - g[1])
        root = rng.uniform(0.5e6, 2e6) * (np.eye(6) - np.outer(v, v)) + 1e-9 * np.outer(v, v)
        x = rng.normal(0.0, 100.0, 6)
        z = g @ x + rng.normal(0.0, 1.0, 3)
        filt, reference = (RelativeNavigationFilter(cfg) for _ in range(2))
        for f in (filt, reference):
            f.sqrt_p_m, f.x_m = root, x.copy()
        assert filt.measurement_update(z, u_rad=0.0, i_rad=1.7) == (3, 0)
        assert np.all(np.isfinite(filt.sqrt_p_m)) and np.all(np.isfinite(filt.x_m))
        if observer.joint_square_root_update(root, x, g, list(z), cfg.measurement_sigma_rtn_m, 1e9) is None:
            declined += 1
            assert reference._sequential_update(g, list(z)) == (3, 0)
            np.testing.assert_array_equal(filt.x_m, reference.x_m)
            np.testing.assert_array_equal(filt.sqrt_p_m, reference.sqrt_p_m)
    assert 5 <= declined <= 35, declined
