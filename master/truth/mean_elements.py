"""Truth-side orbital elements: nonsingular elements, their first-order J2 mean, the mean ROE.

The testbed's reference for the observer (Table 1).  Independent of the flight software (no
``taff_fmu`` import): the orbit unit's true states, constants from brahe (the truth model's
own).  Every function works on one state or on arrays of states (leading axes): one state in
float arithmetic (the time series computes one pair per step), arrays in numpy: the same
formulas, the same numbers to rounding (bench/profile-master.md).

Elements are the nonsingular set of near-circular orbits, in this order (SI units, rad):
``(a, ex, ey, i, raan, u)`` with ex = e cos(argp), ey = e sin(argp) and u = argp + M the *mean*
argument of latitude, the angles of Eq. (4) of D'Amico, Ardaens, Montenbruck, "Spaceborne
Autonomous Relative Control System for Dual Satellite Formations", JGCD, 2009.

Mean elements are the osculating ones less the first-order J2 short-periodic terms of the
Eckstein-Ustinov theory in these elements: M. C. Eckstein, H. Hechler, "A reliable derivation
of the perturbations due to any zonal and tesseral harmonics of the geopotential for
nearly-circular satellite orbits", ESRO SR-13, 1970; the first-order terms as printed in
S. Spiridonova, M. Kirschner, U. Hugentobler, "Precise mean orbital elements determination for
LEO monitoring and maintenance", 24th ISSFD, 2014 (their Eckstein-Ustinov section, without its
second-order a term and its lambda* factor).  Each term was re-derived here (docs/validation.md,
"The mean ROE truth"): zero-mean integral over u of the Gauss variational equations with the J2
acceleration, to first order in J2 and in e, plus the -3/2 n da/a term of u; the derivation and
the printed first-order terms agree term by term.
Neglected: J2^2 terms (relative 1e-6: tens of metres in the a of one satellite; for a 300 m
formation about 1 cm in Da) and terms in e^2 (about 0.5 cm in Da at e = 0.001); measured in
tests/test_truth_elements.py.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple

import brahe
import numpy as np

GM_EARTH_M3_S2 = brahe.GM_EARTH
"""Earth's gravitational parameter of the truth model (brahe), m^3/s^2."""
R_EARTH_M = brahe.R_EARTH
"""Earth's equatorial radius of the truth model (brahe), m."""
J2_EARTH = brahe.J2_EARTH
"""Earth's J2 as shipped by brahe (EGM2008's C20 gives J2 1e-5 larger in relative terms: no effect here)."""
OMEGA_EARTH_RAD_S = brahe.OMEGA_EARTH
"""Earth's rotation rate (brahe), rad/s."""

A, EX, EY, I, RAAN, U = range(6)
ELEMENT_NAMES = ("a", "ex", "ey", "i", "raan", "u")
TWO_PI = 2.0 * math.pi


class ElementaryFunctions(NamedTuple):
    """The functions the element formulas call: on floats for one state, on numpy arrays for many."""

    sqrt: Callable
    sin: Callable
    cos: Callable
    atan2: Callable
    atan2_two: Callable
    """(atan2(y1, x1), atan2(y2, x2)): two independent angles in one call."""


def _numpy_atan2_of_floats(y: float, x: float) -> float:
    """numpy's arctan2 of two floats, as a float.

    Not ``math.atan2``: on CPUs with AVX-512 numpy's arctan2 is its own SIMD implementation, which
    rounds otherwise than the C library's in a few per cent of cases.  ``math.sqrt`` is correctly
    rounded as numpy's is; ``math.sin`` / ``math.cos`` are the C library's, which numpy's SIMD
    versions may round otherwise; tests/test_truth_elements.py checks that both paths agree to a few ulp.
    """
    return float(np.arctan2(y, x))


def _numpy_atan2_of_two_floats(y1: float, x1: float, y2: float, x2: float) -> list[float]:
    """numpy's arctan2 of two pairs of floats in one call (each element as numpy gives it alone:
    its SIMD lanes are independent, checked in tests/test_truth_elements.py)."""
    return np.arctan2((y1, y2), (x1, x2)).tolist()


def _numpy_atan2_of_two_arrays(y1, x1, y2, x2) -> tuple:
    return np.arctan2(y1, x1), np.arctan2(y2, x2)


FLOAT_FUNCTIONS = ElementaryFunctions(math.sqrt, math.sin, math.cos, _numpy_atan2_of_floats, _numpy_atan2_of_two_floats)
ARRAY_FUNCTIONS = ElementaryFunctions(np.sqrt, np.sin, np.cos, np.arctan2, _numpy_atan2_of_two_arrays)
FLOAT_REFUSALS = (ArithmeticError, ValueError)
"""What plain-float arithmetic raises where numpy returns inf or nan (x / 0, sqrt(-1), sin(inf),
overflow): one state then goes through the array path, as it did before the float path existed."""


def _last_axis(components) -> np.ndarray:
    """Components (scalars or equal-shape arrays) stacked along a new last axis."""
    out = np.array(components, dtype=float)
    return out if out.ndim == 1 else np.moveaxis(out, 0, -1)


def _components(x) -> np.ndarray:
    """The components along the last axis, for unpacking: numpy scalars for one state (0-d arrays
    would cost ten times as much per operation), arrays for many."""
    x = np.asarray(x, dtype=float)
    return x if x.ndim == 1 else np.moveaxis(x, -1, 0)


def _one_state(*xs) -> bool:
    """Whether every argument is one vector (the float path) rather than an array of them."""
    return all(np.ndim(x) == 1 for x in xs)


def wrap_pi(x):
    """Angle(s) wrapped to [-pi, pi)."""
    return (x + np.pi) % (2.0 * np.pi) - np.pi


def inertial_state_from_ecef(r_ecef_m, v_ecef_m_s, *, omega_rad_s: float = OMEGA_EARTH_RAD_S):
    """Position and inertial velocity in the frame of the ECEF axes frozen at the epoch (m, m/s).

    v = v_EF + omega_E e_Z x r_EF (the paper's Eq. 45).  Its equator is the true equator of date,
    the one J2 acts about (the GCRF's is 0.07 deg off in 2012), and it is the frame of the flight
    software's arguments of latitude (Eqs. 47-48).  The node is counted from Greenwich: the
    same offset for both satellites, so no ROE changes.
    """
    r = np.asarray(r_ecef_m, dtype=float)
    v = np.array(v_ecef_m_s, dtype=float)
    v[..., 0] -= omega_rad_s * r[..., 1]
    v[..., 1] += omega_rad_s * r[..., 0]
    return r, v


def nonsingular_elements(r_m, v_m_s, *, mu: float = GM_EARTH_M3_S2) -> np.ndarray:
    """Osculating (a, ex, ey, i, raan, u) of inertial states (m, m/s), shape (..., 6).

    Two-body relations (Vallado, Fundamentals of Astrodynamics and Applications, algorithm RV2COE):
    vis-viva a; angular momentum h = r x v for i and raan; eccentricity vector
    e = ((v^2 - mu/r) r - (r.v) v) / mu resolved on the node line (ex) and 90 deg ahead of it in
    the orbit plane (ey); the true argument of latitude on the same axes; u = argp + M with M
    from the eccentric anomaly (Kepler's equation).  Valid for 0 <= e < 1 and 0 < i < pi.
    Written component by component: one state costs float arithmetic, many cost array operations.
    """
    if _one_state(r_m, v_m_s):
        try:
            return np.array(_nonsingular(*map(float, r_m), *map(float, v_m_s), mu=mu, f=FLOAT_FUNCTIONS))
        except FLOAT_REFUSALS:
            pass
    return _last_axis(_nonsingular(*_components(r_m), *_components(v_m_s), mu=mu, f=ARRAY_FUNCTIONS))


def _nonsingular(x, y, z, vx, vy, vz, *, mu: float, f: ElementaryFunctions) -> tuple:
    """:func:`nonsingular_elements` of the components of a state (floats, or arrays of them)."""
    sqrt, sin, cos, atan2, atan2_two = f
    rn = sqrt(x * x + y * y + z * z)
    v2 = vx * vx + vy * vy + vz * vz
    rv = x * vx + y * vy + z * vz
    a = 1.0 / (2.0 / rn - v2 / mu)
    hx, hy, hz = y * vz - z * vy, z * vx - x * vz, x * vy - y * vx
    hn = sqrt(hx * hx + hy * hy + hz * hz)
    inc, raan = atan2_two(sqrt(hx * hx + hy * hy), hz, hx, -hy)
    nx, ny = cos(raan), sin(raan)  # node line
    mx, my, mz = -hz * ny / hn, hz * nx / hn, (hx * ny - hy * nx) / hn  # (h / |h|) x node: 90 deg ahead
    c1, c2 = (v2 - mu / rn) / mu, rv / mu
    r_node, r_ahead = x * nx + y * ny, x * mx + y * my + z * mz
    ex = c1 * r_node - c2 * (vx * nx + vy * ny)
    ey = c1 * r_ahead - c2 * (vx * mx + vy * my + vz * mz)
    theta, argp = atan2_two(r_ahead, r_node, ey, ex)  # the true argument of latitude, the argument of perigee
    e = sqrt(ex * ex + ey * ey)
    half_nu = 0.5 * (theta - argp)
    ecc_anomaly = 2.0 * atan2(sqrt(1.0 - e) * sin(half_nu), sqrt(1.0 + e) * cos(half_nu))
    u = argp + ecc_anomaly - e * sin(ecc_anomaly)
    return a, ex, ey, inc, raan % TWO_PI, u % TWO_PI


def j2_short_period_corrections(elements, *, j2: float = J2_EARTH, r_earth_m: float = R_EARTH_M) -> np.ndarray:
    """First-order J2 short-periodic terms (da, dex, dey, di, draan, du) of (a, ex, ey, i, raan, u).

    Eckstein-Ustinov theory in nonsingular elements (module docstring for the sources), with
    gamma = J2 (R_E / a)^2, s = sin i, c = cos i: osculating = mean + these terms, each to first
    order in J2 and e.  Evaluated here at the elements given (osculating or mean: the difference
    is second order).
    """
    if _one_state(elements):
        try:
            return np.array(_j2_terms(*map(float, elements), j2=j2, r_earth_m=r_earth_m, f=FLOAT_FUNCTIONS))
        except FLOAT_REFUSALS:
            pass
    return _j2_corrections_array(elements, j2=j2, r_earth_m=r_earth_m)


def _j2_corrections_array(elements, *, j2: float, r_earth_m: float) -> np.ndarray:
    return _last_axis(_j2_terms(*_components(elements), j2=j2, r_earth_m=r_earth_m, f=ARRAY_FUNCTIONS))


def _j2_terms(a, ex, ey, inc, raan, u, *, j2: float, r_earth_m: float, f: ElementaryFunctions) -> tuple:
    """:func:`j2_short_period_corrections` of the components of the elements (floats, or arrays of them)."""
    sin, cos = f.sin, f.cos
    g = j2 * (r_earth_m / a) ** 2
    sin_i, c = sin(inc), cos(inc)
    s2 = sin_i ** 2
    sc = sin_i * c
    c1, s1 = cos(u), sin(u)
    c2, s2u = c1 * c1 - s1 * s1, 2.0 * s1 * c1  # multiple angles by the addition theorems
    c3, s3 = c2 * c1 - s2u * s1, s2u * c1 + c2 * s1
    c4, s4 = c2 * c2 - s2u * s2u, 2.0 * s2u * c2
    e_c3, e_s3 = ex * c3 + ey * s3, ex * s3 - ey * c3
    k = 1.5 * g
    da = k * a * (s2 * c2 + (2 - 3.5 * s2) * ex * c1 + (2 - 2.5 * s2) * ey * s1 + 3.5 * s2 * e_c3)
    dex = k * ((1 - 1.25 * s2) * c1 + 7 / 12 * s2 * c3 + 0.5 * (3 - 5 * s2) * ex * c2 + (2 - 1.5 * s2) * ey * s2u
               + 17 / 8 * s2 * (ex * c4 + ey * s4))
    dey = k * ((1 - 1.75 * s2) * s1 + 7 / 12 * s2 * s3 + (1 - 3 * s2) * ex * s2u + (2 * s2 - 1.5) * ey * c2
               + 17 / 8 * s2 * (ex * s4 - ey * c4))
    di = 0.75 * g * sc * (c2 - ex * c1 + ey * s1 + 7 / 3 * e_c3)
    draan = -k * c * (-0.5 * s2u + 3.5 * ex * s1 - 2.5 * ey * c1 - 7 / 6 * e_s3)
    du = k * ((1.25 * s2 - 0.5) * s2u + (7 - 77 / 8 * s2) * ex * s1 + (55 / 8 * s2 - 6) * ey * c1
              + (77 / 24 * s2 - 7 / 6) * e_s3)
    return da, dex, dey, di, draan, du


MEAN_ELEMENT_ITERATIONS = 3
"""Fixed-point iterations of mean_elements: each one gains a factor ~J2 (1e-3); 3 reach 1e-9 of a."""


def mean_elements(osculating, *, iterations: int = MEAN_ELEMENT_ITERATIONS, j2: float = J2_EARTH, r_earth_m: float = R_EARTH_M) -> np.ndarray:
    """First-order J2 mean elements: solve osculating = mean + d(mean) by fixed-point iteration.

    ``d`` is :func:`j2_short_period_corrections`; iterating (rather than subtracting d(osculating)
    once) removes the first-order error of evaluating the terms at the osculating elements.
    Angles returned in [0, 2 pi).
    """
    if _one_state(osculating):
        try:
            return np.array(_mean_floats(tuple(map(float, osculating)), iterations=iterations, j2=j2, r_earth_m=r_earth_m))
        except FLOAT_REFUSALS:
            pass
    return _mean_array(osculating, iterations=iterations, j2=j2, r_earth_m=r_earth_m)


def _mean_floats(osc: tuple, *, iterations: int, j2: float, r_earth_m: float) -> list:
    """:func:`mean_elements` of one state's elements, in floats."""
    a, ex, ey, inc, raan, u = osc
    mean = osc
    for _ in range(iterations):
        da, dex, dey, di, draan, du = _j2_terms(*mean, j2=j2, r_earth_m=r_earth_m, f=FLOAT_FUNCTIONS)
        mean = (a - da, ex - dex, ey - dey, inc - di, raan - draan, u - du)
    return [*mean[:RAAN], mean[RAAN] % TWO_PI, mean[U] % TWO_PI]


def _mean_array(osculating, *, iterations: int, j2: float, r_earth_m: float) -> np.ndarray:
    """:func:`mean_elements` in numpy (arrays of states; one state when floats refuse)."""
    osc = np.asarray(osculating, dtype=float)
    mean = osc.copy()
    for _ in range(iterations):
        mean = osc - _j2_corrections_array(mean, j2=j2, r_earth_m=r_earth_m)
    mean[..., RAAN:] %= TWO_PI
    return mean


def roe_from_nonsingular(chaser, leader) -> np.ndarray:
    """ROE (Da, a Dex, a Dey, a Dix, a Diy, a Du) in metres, leader minus chaser, Eq. (4) of the paper.

    Scaled by the chaser's a, with Diy = Draan sin(i_chaser) and Du the difference of the mean
    arguments of latitude, as the flight software defines them.  Applied to mean elements this
    gives the mean ROE.
    """
    if _one_state(chaser, leader):
        return np.array(_roe_terms(*map(float, chaser), *map(float, leader), sin=math.sin))
    return _last_axis(_roe_terms(*_components(chaser), *_components(leader), sin=np.sin))


def _roe_terms(a1, ex1, ey1, i1, raan1, u1, a2, ex2, ey2, i2, raan2, u2, *, sin: Callable) -> tuple:
    """:func:`roe_from_nonsingular` of the chaser's (1) and the leader's (2) elements (floats, or arrays of them)."""
    return (
        a2 - a1,
        a1 * (ex2 - ex1),
        a1 * (ey2 - ey1),
        a1 * (i2 - i1),
        a1 * wrap_pi(raan2 - raan1) * sin(i1),
        a1 * wrap_pi(u2 - u1),
    )


def mean_roe_from_ecef(*, chaser_r_ecef_m, chaser_v_ecef_m_s, leader_r_ecef_m, leader_v_ecef_m_s) -> np.ndarray:
    """Mean ROE (m) of two true ECEF states: Eq. (4) on the first-order J2 mean elements.

    One pair of states (3-vectors) in float arithmetic (:func:`mean_roe_of_state_pair`), arrays of
    pairs in numpy: the same numbers to rounding (a few ulp; other bits on machines whose numpy
    SIMD sine differs from the C library's).
    """
    if _one_state(chaser_r_ecef_m, chaser_v_ecef_m_s, leader_r_ecef_m, leader_v_ecef_m_s):
        return np.array(mean_roe_of_state_pair((*map(float, chaser_r_ecef_m), *map(float, chaser_v_ecef_m_s)),
                                               (*map(float, leader_r_ecef_m), *map(float, leader_v_ecef_m_s))))
    return _mean_roe_array(chaser_r_ecef_m, chaser_v_ecef_m_s, leader_r_ecef_m, leader_v_ecef_m_s)


def mean_roe_of_state_pair(chaser_ecef: tuple[float, ...], leader_ecef: tuple[float, ...]) -> list[float]:
    """:func:`mean_roe_from_ecef` of one pair of ECEF states given as floats (x, y, z, vx, vy, vz) (m, m/s).

    The time series' ``roe_mean_true_*`` at every step: float arithmetic, about ten times faster than
    numpy scalars (bench/profile-master.md); numpy's where floats refuse (:data:`FLOAT_REFUSALS`).
    """
    try:
        chaser = _mean_floats(_nonsingular_of_ecef(*chaser_ecef), iterations=MEAN_ELEMENT_ITERATIONS, j2=J2_EARTH, r_earth_m=R_EARTH_M)
        leader = _mean_floats(_nonsingular_of_ecef(*leader_ecef), iterations=MEAN_ELEMENT_ITERATIONS, j2=J2_EARTH, r_earth_m=R_EARTH_M)
        return list(_roe_terms(*chaser, *leader, sin=math.sin))
    except FLOAT_REFUSALS:
        return _mean_roe_array(chaser_ecef[:3], chaser_ecef[3:], leader_ecef[:3], leader_ecef[3:]).tolist()


def _nonsingular_of_ecef(x, y, z, vx, vy, vz) -> tuple:
    """Osculating nonsingular elements of one ECEF state in floats (:func:`inertial_state_from_ecef`, then :func:`nonsingular_elements`)."""
    return _nonsingular(x, y, z, vx - OMEGA_EARTH_RAD_S * y, vy + OMEGA_EARTH_RAD_S * x, vz, mu=GM_EARTH_M3_S2, f=FLOAT_FUNCTIONS)


def _mean_roe_array(chaser_r_ecef_m, chaser_v_ecef_m_s, leader_r_ecef_m, leader_v_ecef_m_s) -> np.ndarray:
    """:func:`mean_roe_from_ecef` in numpy (arrays of pairs; one pair when floats refuse)."""
    def mean_of(r, v):
        r_i, v_i = inertial_state_from_ecef(r, v)
        osc = _last_axis(_nonsingular(*_components(r_i), *_components(v_i), mu=GM_EARTH_M3_S2, f=ARRAY_FUNCTIONS))
        return _mean_array(osc, iterations=MEAN_ELEMENT_ITERATIONS, j2=J2_EARTH, r_earth_m=R_EARTH_M)

    chaser, leader = mean_of(chaser_r_ecef_m, chaser_v_ecef_m_s), mean_of(leader_r_ecef_m, leader_v_ecef_m_s)
    return _last_axis(_roe_terms(*_components(chaser), *_components(leader), sin=np.sin))


def centred_orbit_average(t_s, x, *, period_s: float) -> np.ndarray:
    """Centred running mean of samples ``x`` (time along axis 0) over one period (box filter).

    Trapezoidal over [t - T/2, t + T/2] with the two end samples weighted for the fraction of a
    step the window covers, so that a uniform sampling with T not a multiple of the step still
    averages whole periods: harmonics of the orbit frequency are removed to O(step^2 / T^2).
    NaN where the window leaves the samples.  Uniform sampling is assumed.
    """
    t = np.asarray(t_s, dtype=float)
    x = np.asarray(x, dtype=float)
    dt = float(t[1] - t[0])
    half = 0.5 * period_s / dt  # half-window in samples (fractional)
    m = int(np.floor(half))
    frac = half - m
    # cumulative trapezoid integral in units of samples
    seg = 0.5 * (x[1:] + x[:-1])
    cum = np.concatenate((np.zeros((1,) + x.shape[1:]), np.cumsum(seg, axis=0)))
    out = np.full(x.shape, np.nan)
    k = np.arange(m + 1, x.shape[0] - m - 1)
    if k.size == 0:
        return out
    inner = cum[k + m] - cum[k - m]
    # the fractional ends: linear interpolation of x over the extra fraction of a step
    def partial(k0, k1, f):  # integral from k0 over f of the way to k1
        return f * x[k0] + 0.5 * f * f * (x[k1] - x[k0])
    total = inner + partial(k + m, k + m + 1, frac) + partial(k - m, k - m - 1, frac)
    out[k] = total / (2.0 * half)
    return out
