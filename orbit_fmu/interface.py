"""The orbit unit's FMU interface (``fmus/orbit.fmu``): every variable, declared once.

Names follow ``<who>_<quantity>_<frame>_<axis>``, who in {leader, chaser}, frame in {eci (GCRF),
ecef (ITRF), rtn (Hill frame of the satellite named)}; SI units.  The order is the FMU's.
The config (:mod:`orbit_fmu.config`), the slave, the scenario schema, the Monte Carlo
dispersion and docs/interfaces.md all take names, defaults and ranges from here.
Standard library only.
"""

from __future__ import annotations

from fmu_support.interface import BOOLEAN, CONTINUOUS, INTEGER, REAL, RTN, STRING, WHO, Interface, epoch_problem, inport, outport, parameter

UNIT = "orbit"
INT_MAX = 2**31 - 1
"""Largest fmi2Integer."""

GM_EARTH_M3_S2 = 3.986004415e14
"""Earth's gravitational parameter of the truth model (brahe's ``GM_EARTH``, EGM2008), m^3/s^2.
The master derives the orbit period of a scenario from it (tested equal to brahe's)."""
MAX_GRAVITY_DEGREE = 120
"""Highest degree/order of the EGM2008 field shipped inside brahe (EGM2008_120)."""


def _p(name, type_, unit, default, range_, description, **kw):
    return parameter(name, type_, unit, default, range_, description, section=kw.pop("section", UNIT), **kw)


SPACECRAFT_FIELDS = ("mass", "drag_area", "cd", "srp_area", "cr")
"""Per-satellite parameters ``<who>_<field>`` (fields of :class:`orbit_fmu.config.SpacecraftConfig`)."""
_SPACECRAFT = {
    # field: (unit, leader default, chaser default, range, description)
    "mass": ("kg", 1340.0, 1340.0, "[1, 1e5]", "mass (held constant: the maneuvers use < 1 kg of propellant)"),
    "drag_area": ("m2", 3.2, 3.2 * 1.02, "[0, 1e3]", "drag reference area (chaser default: ballistic coefficient 2 % above the leader's)"),
    "cd": ("1", 2.3, 2.3, "[0, 5]", "drag coefficient"),
    "srp_area": ("m2", 3.2, 3.2 * 1.02, "[0, 1e3]", "solar radiation pressure area"),
    "cr": ("1", 1.3, 1.3, "[0, 5]", "radiation pressure coefficient"),
}

STATE_OUTPUTS = tuple(f"{who}_{q}_{frame}_{axis}" for who in WHO for frame in ("eci", "ecef") for q in ("r", "v") for axis in "xyz")
"""Real outputs of the truth states, in the order the model fills them."""
_FRAME = {"eci": "GCRF", "ecef": "ITRF"}

INTERFACE = Interface(UNIT, (
    _p("epoch_utc", STRING, "", "2012-06-01T00:00:00Z", None, "scenario epoch t0, ISO 8601 UTC; time is seconds since it", check=epoch_problem),
    _p("leader_a", REAL, "m", 6892.0e3, "[6.5e6, 8e6]", "leader osculating semimajor axis (GCRF)"),
    _p("leader_e", REAL, "1", 0.001, "[0, 0.05]", "leader osculating eccentricity"),
    _p("leader_i_deg", REAL, "deg", 97.44, "(0, 180)", "leader osculating inclination"),
    _p("leader_raan_deg", REAL, "deg", 0.0, "[-360, 360]", "leader right ascension of the ascending node"),
    _p("leader_argp_deg", REAL, "deg", 90.0, "[-360, 360]", "leader argument of perigee"),
    _p("leader_mean_anomaly_deg", REAL, "deg", 0.0, "[-360, 360]", "leader mean anomaly"),
    _p("roe0_da", REAL, "m", 0.0, "[-2e4, 2e4]", "initial relative semimajor axis a_l - a_c (Eq. 4)"),
    _p("roe0_dex", REAL, "m", -150.0, "[-2e4, 2e4]", "initial a_c (e_l cos w_l - e_c cos w_c) (Eq. 4)"),
    _p("roe0_dey", REAL, "m", -259.0, "[-2e4, 2e4]", "initial a_c (e_l sin w_l - e_c sin w_c) (Eq. 4)"),
    _p("roe0_dix", REAL, "m", 0.0, "[-2e4, 2e4]", "initial a_c (i_l - i_c) (Eq. 4)"),
    _p("roe0_diy", REAL, "m", 500.0, "[-2e4, 2e4]", "initial a_c (Omega_l - Omega_c) sin i_c (Eq. 4)"),
    _p("roe0_du", REAL, "m", 65.0, "[-2e4, 2e4]", "initial a_c (u_l - u_c), u = mean argument of latitude (Eq. 4)"),
    _p("thrust_n", REAL, "N", 0.040, "[1e-4, 100]", "cold-gas thrust level of TAFF commands"),
    _p("thrust_mag_sigma", REAL, "1", 0.02, "[0, 0.5]", "1-sigma relative magnitude error of a TAFF burn"),
    _p("thrust_dir_sigma_deg", REAL, "deg", 1.0, "[0, 30]", "1-sigma direction error per axis perpendicular to the thrust"),
    _p("max_dv", REAL, "m/s", 0.1, "(0, 10]", "largest accepted TAFF command |dv|"),
    _p("ground_thrust_n", REAL, "N", 1.0, "[1e-3, 1e3]", "hydrazine thrust level of the ground (absolute) maneuvers"),
    _p("ground_mag_sigma", REAL, "1", 0.02, "[0, 0.5]", "1-sigma relative magnitude error of a ground maneuver"),
    _p("ground_man_dv", REAL, "m/s", 0.05, "[0, 10]", "along-track (+T) dv of each planned ground maneuver, both satellites"),
    _p("ground_man_first", REAL, "s", 86400.0, "[0, 1e8]", "epoch (centre) of the first ground maneuver; at least half a ground burn"),
    _p("ground_man_interval", REAL, "s", 172800.0, "[0, 1e8]", "interval between ground maneuvers; 0 disables the plan"),
    *(_p(f"{who}_{f}", REAL, unit, (leader if who == "leader" else chaser), rng, f"{who}'s {doc}")
      for who in WHO for f, (unit, leader, chaser, rng, doc) in _SPACECRAFT.items()),
    _p("gravity_degree", INTEGER, "", 30, f"[0, {MAX_GRAVITY_DEGREE}]", "degree = order of the EGM2008 field; 0 or 1: point-mass gravity"),
    _p("seed", INTEGER, "", 1, f"[0, {INT_MAX}]", "seed of every random draw of the unit (thruster errors); the master derives it from the scenario seed", section=""),
    _p("drag_enabled", BOOLEAN, "", True, None, "NRLMSISE-00 drag with brahe's bundled space weather"),
    _p("srp_enabled", BOOLEAN, "", True, None, "solar radiation pressure with the conical Earth shadow"),
    _p("third_body_enabled", BOOLEAN, "", True, None, "Sun and Moon point-mass perturbations"),
    _p("relativity_enabled", BOOLEAN, "", True, None, "post-Newtonian (Schwarzschild) correction"),
    inport("cmd_id", INTEGER, "", 0, "TAFF command id (from taff); a new value is a new command, 0 none"),
    inport("cmd_epoch", REAL, "s", 0.0, "centre of the commanded burn (from taff)"),
    *(inport(f"cmd_dv_rtn_{c}", REAL, "m/s", 0.0, f"commanded impulse, chaser RTN {c.upper()} (from taff)") for c in RTN),
    *(outport(n, REAL, "m" if "_r_" in n else "m/s", 0.0, f"true {'position' if '_r_' in n else 'velocity'} of the {n.split('_')[0]}, {_FRAME[n.split('_')[2]]}",
              variability=CONTINUOUS) for n in STATE_OUTPUTS),
    outport("chaser_cmd_exec_epoch", REAL, "s", 0.0, "epoch of the last TAFF command executed (held until the next)"),
    *(outport(f"chaser_cmd_exec_dv_rtn_{c}", REAL, "m/s", 0.0, f"actual impulse of the last TAFF command executed, chaser RTN {c.upper()}") for c in RTN),
    *(v for who in WHO for v in (
        outport(f"{who}_ground_man_epoch", REAL, "s", 0.0, f"epoch of the {who}'s last ground maneuver"),
        *(outport(f"{who}_ground_man_dv_cmd_rtn_{c}", REAL, "m/s", 0.0, f"planned impulse of the {who}'s last ground maneuver, own RTN {c.upper()}") for c in RTN),
        *(outport(f"{who}_ground_man_dv_rtn_{c}", REAL, "m/s", 0.0, f"actual impulse of the {who}'s last ground maneuver, own RTN {c.upper()}") for c in RTN),
    )),
    outport("chaser_cmd_exec_id", INTEGER, "", 0, "id of the last TAFF command executed"),
    outport("cmd_refused_count", INTEGER, "", 0, "TAFF commands refused (burn starting before the step, too large, longer than half an orbit)"),
    outport("cmd_refused_id", INTEGER, "", 0, "id of the last refused command, 0 if none"),
    *(outport(f"{who}_ground_man_count", INTEGER, "", 0, f"ground maneuvers of the {who} completed") for who in WHO),
))
"""Every variable of fmus/orbit.fmu.  No output depends on an input within a step: a command
is executed at its epoch, at least one step later."""

REPORT_OUTPUTS_REAL = INTERFACE.names("output", REAL)[len(STATE_OUTPUTS):]
"""Real outputs reporting executed maneuvers, in FMU order."""
REPORT_OUTPUTS_INT = INTERFACE.names("output", INTEGER)
"""Integer outputs reporting executed and refused maneuvers, in FMU order."""

__all__ = ["GM_EARTH_M3_S2", "INTERFACE", "MAX_GRAVITY_DEGREE", "REPORT_OUTPUTS_INT", "REPORT_OUTPUTS_REAL",
           "SPACECRAFT_FIELDS", "STATE_OUTPUTS", "UNIT"]
