"""The truth's mean elements (master/truth/mean_elements.py) on J2-only propagations of tests/synthetic.

Expected values: the first-order J2 short-periodic terms are those of the Eckstein-Ustinov
theory (module docstring); what the first-order theory leaves is second order in J2,
gamma^2 a with gamma = J2 (R_E / a)^2 = 9.27e-4 here, i.e. ~6 m in the elements of one
satellite, and gamma times the ~1 m first-order differential terms for a 300 m formation.
"""

import math

import brahe
import numpy as np
import pytest

import synthetic
import tolerances as tol
from synthetic import LEADER_DEFAULT, elements_to_state, propagate
from master.truth import mean_elements as te
from taff_fmu.constants import J2, R_EARTH_M
from taff_fmu.roe import KeplerianElements, chaser_elements_from_roe

pytestmark = pytest.mark.unit

L = LEADER_DEFAULT
GAMMA = J2 * (R_EARTH_M / L["a"]) ** 2
S2 = math.sin(L["i"]) ** 2
ORBIT_S = 2 * math.pi * math.sqrt(L["a"] ** 3 / te.GM_EARTH_M3_S2)
T = np.arange(0.0, 3 * ORBIT_S, 20.0)
NOMINAL_ROE_M = (0.0, -150.0, -259.0, 0.0, 500.0, 65.0)


def _harmonics(x, u, t, kmax=4):
    """Least-squares amplitudes of cos/sin(k u), k = 1..kmax, beside a quadratic trend (secular drift)."""
    cols = [np.ones_like(t), t, t * t] + [f(k * u) for k in range(1, kmax + 1) for f in (np.cos, np.sin)]
    coef, *_ = np.linalg.lstsq(np.stack(cols, 1), x, rcond=None)
    return coef[3:].reshape(kmax, 2)  # rows k, columns (cos, sin)


def _detrended_std(x, t):
    A = np.stack([np.ones_like(t), t, t * t], 1)
    return float(np.std(x - A @ np.linalg.lstsq(A, x, rcond=None)[0]))


def _formation(roe_m=NOMINAL_ROE_M, *, leader_e=L["e"]):
    """Osculating and mean ROE of a J2-only formation over three orbits (chaser built by Eq. 4 inverted)."""
    lk = KeplerianElements(L["a"], leader_e, L["i"], L["raan"], L["argp"], 0.0)
    ck = chaser_elements_from_roe(lk, np.asarray(roe_m, dtype=float))
    (rl, vl), (rc, vc) = propagate([elements_to_state(*lk), elements_to_state(*ck)], T)
    ol, oc = te.nonsingular_elements(rl, vl), te.nonsingular_elements(rc, vc)
    osc = te.roe_from_nonsingular(oc, ol)
    mean = te.roe_from_nonsingular(te.mean_elements(oc, j2=synthetic.J2), te.mean_elements(ol, j2=synthetic.J2))
    return osc, mean


def test_nonsingular_elements_match_brahe_osculating_elements():
    """The conversion against brahe's state -> Keplerian elements (same two-body definitions)."""
    k = (6892e3, 0.001, math.radians(97.44), math.radians(159.6), math.radians(90.0), 0.7)
    r, v = elements_to_state(*k)
    a, e, i, raan, argp, m = brahe.state_eci_to_koe(np.concatenate((r, v)), brahe.AngleFormat.RADIANS)
    got = te.nonsingular_elements(r, v)
    np.testing.assert_allclose(got[te.A], a, rtol=1e-12)
    np.testing.assert_allclose(got[[te.EX, te.EY]], [e * math.cos(argp), e * math.sin(argp)], atol=1e-12)
    np.testing.assert_allclose(got[[te.I, te.RAAN]], [i, raan], atol=1e-12)
    assert abs(te.wrap_pi(got[te.U] - (argp + m))) < 1e-9  # e = 0.001: 1e-12 in e costs 1e-9 rad in argp
    # one state (float arithmetic) and a batch of states (numpy's) give the same numbers, to rounding
    _assert_nonsingular_close(te.nonsingular_elements(np.stack([r, r]), np.stack([v, v]))[1], got)


def test_mean_elements_solve_the_transformation():
    """mean + d(mean) = osculating after the fixed-point iterations: each contracts the error by
    about gamma (1e-3), so three leave (9.4 km) x 1e-9 ~ 1e-5 m in a (bound 1e-4 m)."""
    r, v = elements_to_state(L["a"], L["e"], L["i"], L["raan"], L["argp"], 1.0)
    osc = te.nonsingular_elements(r, v)
    mean = te.mean_elements(osc)
    back = mean + te.j2_short_period_corrections(mean)
    assert abs(back[te.A] - osc[te.A]) < 1e-4
    np.testing.assert_allclose(te.wrap_pi(back[1:] - osc[1:]), 0.0, atol=1e-4 / L["a"])


def test_mean_elements_of_one_satellite_lose_the_orbit_frequency_oscillation():
    """J2-only orbit of the leader: the osculating a oscillates by (3/2) gamma a sin^2 i at 2u
    (9.4 km, the leading Eckstein-Ustinov term); the mean elements keep only second-order terms.
    In a, the 2u residual is predicted: first-order terms integrated over the mean rate of u,
    not n (a factor n / u_dot - 1 = -(3/2) gamma (4 cos^2 i - 1) on the 9.4 km), plus the
    second-order J2 term (3/4) a gamma^2 sin^2 i 7 (2 - 3 sin^2 i) of the theory: -16.8 m."""
    r, v = elements_to_state(L["a"], L["e"], L["i"], L["raan"], L["argp"], 0.0)
    (rr, vv), = propagate([(r, v)], T)
    osc = te.nonsingular_elements(rr, vv)
    mean = te.mean_elements(osc, j2=synthetic.J2)
    u = np.unwrap(mean[:, te.U])
    first = 1.5 * GAMMA * L["a"] * S2
    h_osc = _harmonics(osc[:, te.A], u, T)
    assert h_osc[1, 0] == pytest.approx(first, rel=0.005)
    predicted = first * (-1.5 * GAMMA * (4 * (1 - S2) - 1)) + 0.75 * L["a"] * GAMMA**2 * S2 * 7 * (2 - 3 * S2)
    h_mean = _harmonics(mean[:, te.A], u, T)
    assert h_mean[1, 0] == pytest.approx(predicted, abs=1.0)
    # every other residual harmonic, of every element (in metres: times a), is second order:
    # below 2 gamma^2 a = 12 m, against km-level osculating ones
    bound = 2 * GAMMA**2 * L["a"]
    rest = np.delete(h_mean.ravel(), 2)  # all but the predicted cos 2u of a
    assert np.max(np.abs(rest)) < bound
    for k in (te.EX, te.EY, te.I, te.RAAN, te.U):
        x_osc, x_mean = (np.unwrap(x) if k in (te.RAAN, te.U) else x for x in (osc[:, k], mean[:, k]))
        amp_osc = np.max(np.abs(_harmonics(x_osc, u, T))) * L["a"]
        amp_mean = np.max(np.abs(_harmonics(x_mean, u, T))) * L["a"]
        assert amp_mean < bound and amp_mean < amp_osc / 100, (te.ELEMENT_NAMES[k], amp_osc, amp_mean)


def test_mean_roe_of_the_formation_lose_the_orbit_frequency_oscillation():
    """Default formation (Da, aDe, aDi, aDu) = (0, [-150, -259], [0, 500], 65) m under J2 alone.

    Osculating: the differential first-order terms make Da oscillate by about 1 m (std) -- the
    (3/2) gamma a e-terms times |a De| / a = 4.3e-5, mostly at 3u -- and a Dex, a Dey, a Diy, a Du
    by 0.5-0.8 m.  Mean: what is left is (i) the second-order differential terms, gamma times the
    first-order ones with the factors of up to ~30 the e-terms' coefficients carry, ~1 cm in Da,
    and (ii) the first-order terms in e^2 the theory drops, gamma a e |De| x O(10) ~ 0.5 cm at
    e = 0.001: at most 3 % of the osculating oscillation of the same component, 3 cm in all."""
    osc, mean = _formation()
    osc_std = np.array([_detrended_std(osc[:, k], T) for k in range(6)])
    mean_std = np.array([_detrended_std(mean[:, k], T) for k in range(6)])
    assert 0.8 < osc_std[0] < 1.3  # Da: 1.06 m from the first-order terms
    assert np.all(osc_std[[1, 2, 4, 5]] > 0.4)
    assert np.all(mean_std < 0.03), mean_std
    big = osc_std > 0.1
    assert np.all(mean_std[big] < 0.03 * osc_std[big]), mean_std / osc_std


def test_mean_roe_residual_is_second_order_in_j2(monkeypatch):
    """With J2 ten times smaller in the propagation and the theory, the mean ROE's residual shrinks
    a hundredfold (second order; bound 50) where a wrong first-order term would shrink tenfold.
    Leader on a circular orbit, so that the e^2 terms (first order in J2) are out of the way:
    the chaser's e is then |De| = 4.3e-5."""
    _, mean = _formation(leader_e=0.0)
    monkeypatch.setattr(synthetic, "J2", J2 / 10)
    _, mean_small = _formation(leader_e=0.0)
    for k in (0, 1, 2, 5):
        assert _detrended_std(mean_small[:, k], T) < _detrended_std(mean[:, k], T) / 50


def test_centred_orbit_average_of_the_osculating_roe_is_the_mean_roe():
    """Over a maneuver-free span, the centred one-orbit average of the osculating ROE removes the
    same zero-mean periodic terms as the transformation: no offset between the two (< 2 mm: both
    are first-order mean ROE, the centring leaves a linear drift untouched), and a difference
    within the mean ROE's second-order residual (3 % of the osculating oscillation, 3 cm)."""
    osc, mean = _formation()
    avg = te.centred_orbit_average(T, osc, period_s=ORBIT_S)
    ok = np.isfinite(avg[:, 0])
    assert ok.sum() > T.size / 4
    diff = avg[ok] - mean[ok]
    osc_std = np.array([_detrended_std(osc[:, k], T) for k in range(6)])
    assert np.all(np.abs(diff.mean(axis=0)) < 0.002), diff.mean(axis=0)
    rms = np.sqrt(np.mean(diff**2, axis=0))
    assert np.all(rms < np.maximum(0.03 * osc_std, 0.002)) and np.all(rms < 0.03), rms


def test_centred_orbit_average_removes_a_harmonic_and_keeps_a_line():
    """The box filter on a 10 s grid with a period that is no multiple of the step."""
    t = np.arange(0.0, 30000.0, 10.0)
    period = 5677.3
    x = 2.0 + 1e-4 * t + 3.0 * np.cos(2 * math.pi * 3 * t / period + 0.4)
    avg = te.centred_orbit_average(t, x, period_s=period)
    ok = np.isfinite(avg)
    np.testing.assert_allclose(avg[ok], (2.0 + 1e-4 * t)[ok], atol=3.0 * (2 * math.pi * 3 * 10 / period) ** 2)
    assert not ok[:200].all() and not ok[-200:].all()


def _random_state_pairs(n: int, seed: int = 3):
    """ECEF-like states of 6600-7400 km, near-circular to mildly eccentric, and a partner 10 m to 3 km away."""
    rng = np.random.default_rng(seed)
    r = rng.normal(size=(n, 3))
    r *= rng.uniform(6.6e6, 7.4e6, (n, 1)) / np.linalg.norm(r, axis=1, keepdims=True)
    v = np.cross(rng.normal(size=(n, 3)), r)
    v *= rng.uniform(7.0e3, 8.0e3, (n, 1)) / np.linalg.norm(v, axis=1, keepdims=True)
    v += rng.normal(scale=30.0, size=(n, 3))
    scale = rng.choice([10.0, 300.0, 3000.0], size=(n, 1))
    return r, v, r + rng.normal(size=(n, 3)) * scale, v + rng.normal(size=(n, 3)) * scale * 1e-3


def _assert_nonsingular_close(a, b) -> None:
    """Non-singular elements (a m, ex, ey, i, Omega, u rad) of two codes: equal to rounding (tests/tolerances.py)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    np.testing.assert_allclose(a[..., te.A], b[..., te.A], rtol=0, atol=tol.ORBIT_RADIUS_M)
    np.testing.assert_allclose(a[..., [te.EX, te.EY]], b[..., [te.EX, te.EY]], rtol=0, atol=tol.ECCENTRICITY)
    tol.assert_angles_close(a[..., [te.I, te.RAAN, te.U]], b[..., [te.I, te.RAAN, te.U]])


def _assert_j2_corrections_close(a, b) -> None:
    """J2 short-period corrections: the a term (<= 1e4 m) within 1e-11 m (~5 ulp), the others (<= 1e-3) within 1e-16."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    np.testing.assert_allclose(a[..., te.A], b[..., te.A], rtol=0, atol=tol.FORMATION_M)
    np.testing.assert_allclose(a[..., te.EX:], b[..., te.EX:], rtol=0, atol=tol.ECCENTRICITY)


def test_one_state_in_floats_agrees_with_the_array_path():
    """One state goes through float arithmetic (math's sqrt, sin, cos; numpy's arctan2), a batch
    through numpy's array functions.  The two round differently (numpy's SIMD sin and cos against
    the C library's, ``x ** 2`` as x * x against pow()), so they agree to rounding: a few ulp of
    each element (tests/tolerances.py), far below any convention error."""
    rc, vc, rl, vl = _random_state_pairs(500)
    osc = te.nonsingular_elements(rc, vc)
    scalar = dict(j2=te.J2_EARTH, r_earth_m=te.R_EARTH_M)
    for k in range(len(rc)):
        one = te.nonsingular_elements(rc[k], vc[k])
        _assert_nonsingular_close(one, osc[k])
        _assert_j2_corrections_close(te.j2_short_period_corrections(one), te._j2_corrections_array(one, **scalar))
        _assert_nonsingular_close(te.mean_elements(one), te._mean_array(one, iterations=te.MEAN_ELEMENT_ITERATIONS, **scalar))
        pair = te.mean_roe_of_state_pair((*rc[k], *vc[k]), (*rl[k], *vl[k]))
        np.testing.assert_allclose(pair, te._mean_roe_array(rc[k], vc[k], rl[k], vl[k]), rtol=0, atol=tol.ROE_FROM_ELEMENTS_M)
        # the same function under its other name: the same bits
        np.testing.assert_array_equal(te.mean_roe_from_ecef(chaser_r_ecef_m=rc[k], chaser_v_ecef_m_s=vc[k], leader_r_ecef_m=rl[k],
                                                            leader_v_ecef_m_s=vl[k]), pair)


def test_a_state_floats_refuse_goes_through_numpy():
    """Zero and non-finite states, a hyperbolic one: float arithmetic would raise (x / 0, sqrt(-1),
    sin(inf)); one state then gets numpy's nan and inf, the array path's numbers, and no exception."""
    odd = [(np.zeros(3), np.zeros(3)), (np.array([7e6, 0.0, 0.0]), np.array([0.0, 2e4, 0.0])),
           (np.full(3, np.nan), np.ones(3)), (np.array([np.inf, 1.0, 1.0]), np.ones(3))]
    with np.errstate(all="ignore"):
        for r, v in odd:
            # nan where one is nan, the same infinities (assert_array_equal takes nan as equal to nan);
            # the finite numbers of the hyperbolic state are the array path's own (the float path refused it)
            one = te.mean_roe_of_state_pair((*r, *v), (*(r + 1.0), *v))
            np.testing.assert_array_equal(one, te._mean_roe_array(r, v, r + 1.0, v))
            np.testing.assert_array_equal(te.nonsingular_elements(r, v), te.nonsingular_elements(r[None], v[None])[0])
