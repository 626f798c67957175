"""Physical constants of the flight core, SI units, one place for each.

The flight software uses the same values as the truth model where both need
them (EGM2008 / WGS-84 values as shipped by brahe), so a test can compare the
two without a constant mismatch posing as a model error.
"""

GM_EARTH_M3_S2 = 3.986004415e14
"""Earth's gravitational parameter mu (EGM2008), m^3/s^2."""

R_EARTH_M = 6378136.3
"""Equatorial radius of the Earth R_E (EGM2008), m."""

J2 = 1.0826358191967e-3
"""Second-order zonal coefficient J2 of the geopotential (EGM2008, unnormalised)."""

OMEGA_EARTH_RAD_S = 7.292115146706979e-5
"""Earth's rotation rate omega_E (IERS nominal), rad/s, Eq. (45)."""

STEP_S = 10.0
"""Flight-software call period and co-simulation communication step h, s."""
