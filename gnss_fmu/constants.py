"""Physical constants of the gnss unit (the sensor side), SI units, one place for each.

The sensor's own, not the flight software's (tests/test_truth_side.py compares them with brahe's
and the flight software's).  J2 is EGM2008's (unnormalised C20), as the flight software's; brahe
ships a J2 1e-5 smaller in relative terms, which moves a GPS orbit by centimetres over a day.
"""

GM_EARTH_M3_S2 = 3.986004415e14
"""Earth's gravitational parameter (EGM2008; brahe's ``GM_EARTH``), m^3/s^2."""
R_EARTH_M = 6378136.3
"""Equatorial radius of the Earth (EGM2008; brahe's ``R_EARTH``), m."""
J2 = 1.0826358191967e-3
"""Second-order zonal coefficient of the geopotential (EGM2008, unnormalised)."""
OMEGA_EARTH_RAD_S = 7.292115146706979e-5
"""Earth's rotation rate (IERS nominal; brahe's ``OMEGA_EARTH``), rad/s."""
