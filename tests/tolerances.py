"""Tolerances of the comparisons between two different codes, each from the arithmetic it covers.

Two implementations of one formula (the truth side's and the flight software's, a scalar and a
vectorised version) round differently: other operation orders, fused multiply-adds where one
compiler or BLAS kernel uses them, numpy's SIMD transcendental functions against libm's.  Each
such result may differ by a few units in the last place (ulp) of the quantity, and no more: a
tolerance of about ten ulp at the largest magnitude the tests use passes every correct pair and
still fails any convention error, which is orders of magnitude larger.  Where identical bits are
the promise (the same code on the same machine: a seed twice, a resume, a state round trip, the
same FMU under another host) the tests compare exactly and say so beside the comparison.

ulp(x) = 2**-52 * 2**floor(log2 x):  ulp(1) = 2.2e-16, ulp(2 pi) = 8.9e-16, ulp(7.2e6 m) = 9.3e-10 m,
ulp(7.6e3 m/s) = 9.1e-13 m/s, ulp(6e3 m) = 9.1e-13 m.
"""

from __future__ import annotations

import math

import numpy as np

UNIT_VECTOR = 2e-15
"""Components of a unit vector or a rotation matrix (|x| <= 1): 9 ulp of 1."""

SMALL_MATRIX = 4e-15
"""Entries of order 1-3 built from sines and cosines (the Hill-state matrix, Eq. 5): ~9 ulp of 2."""

ANGLE_RAD = 1e-14
"""An angle in [0, 2 pi), compared modulo 2 pi: ~11 ulp of 2 pi."""

ORBIT_RADIUS_M = 1e-8
"""A semimajor axis, a position component or an element scaled by it (<= 7.2e6 m): ~11 ulp."""

ORBIT_SPEED_M_S = 1e-11
"""A velocity component (<= 7.6e3 m/s): ~11 ulp."""

FORMATION_M = 1e-11
"""A relative position or ROE of a formation (<= 6 km): ~11 ulp."""

ROE_FROM_ELEMENTS_M = 2e-8
"""ROE formed from two sets of elements (a times angle differences, Eq. 4): a few times 7.2e6 m x ulp(2 pi) = 6.4e-9 m."""

ECCENTRICITY = 1e-16
"""An eccentricity or eccentricity-vector component (<= 0.05): ~14 ulp of 0.05."""

GUIDANCE_M = 1e-12
"""A guidance quantity of tens of metres (Du targets and drifts, <= 100 m): ~70 ulp, for a sum of a few terms."""


def wrapped_difference(a, b):
    """``a - b`` modulo 2 pi, in (-pi, pi]: two codes may wrap an angle near 0 / 2 pi differently."""
    return np.remainder(np.asarray(a, dtype=float) - np.asarray(b, dtype=float) + math.pi, 2.0 * math.pi) - math.pi


def assert_angles_close(a, b, atol: float = ANGLE_RAD) -> None:
    """Angles equal modulo 2 pi within ``atol`` rad."""
    d = np.abs(wrapped_difference(a, b))
    assert np.all(d <= atol), f"angles differ by up to {np.max(d):.3g} rad (> {atol:g})"


def assert_keplerian_close(a, b) -> None:
    """Keplerian elements (a m, e, i, Omega, omega, M rad; last axis): a and e within their atol,
    the four angles modulo 2 pi."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    np.testing.assert_allclose(a[..., 0], b[..., 0], rtol=0, atol=ORBIT_RADIUS_M)
    np.testing.assert_allclose(a[..., 1], b[..., 1], rtol=0, atol=ECCENTRICITY)
    assert_angles_close(a[..., 2:], b[..., 2:])
