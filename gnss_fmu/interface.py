"""The gnss unit's FMU interface (``fmus/gnss.fmu``): every variable, declared once.

Where the defaults come from (details in docs/gnss.md): ``pos_sigma_rel_rtn_*`` and
``pos_bias_rel_rtn_*`` are the paper's Table 2 row "GPS navigation" (mean +- standard deviation
of the relative-position error, chaser RTN: R 0.0 +- 13.3, T 0.1 +- 5.6, N 0.1 +- 5.1 m);
``gm_tau`` is Sec. II.E, the receivers' own Kalman filter "smooths the receiver kinematic fixes
over a short time scale, typically 1 min"; ``vel_sigma_rtn_*`` a receiver meeting 0.01 m/s per
axis; ``isl_max_range`` Sec. I, the S-band ISL "can work at a distance of up to 4 km".
The measurement-level receiver model (``model = "measurement"``: GPS constellation,
pseudoranges, least-squares fixes; docs/gnss.md "Measurement model", where every default of it
comes from) has its parameters and outputs here too.  The order is the FMU's.  Standard
library only.
"""

from __future__ import annotations

from fmu_support.interface import AXES, BOOLEAN, CONTINUOUS, INTEGER, REAL, RTN, STRING, WHO, Interface, epoch_problem, inport, outport, parameter

from .windows import windows_problem

UNIT = "gnss"
INT_MAX = 2**31 - 1
MODELS = ("statistical", "measurement")
"""Values of the parameter ``model``."""
SELECTION_RULES = ("elevation", "random")
"""How a free channel picks among the visible, untracked satellites: highest elevation first,
or at random (a receiver searching without an elevation-ranked list)."""
WINDOW_PARAMETERS = ("isl_outages", "leader_rx_outages", "chaser_rx_outages", "leader_outlier_windows", "chaser_outlier_windows")
"""String parameters holding time windows ``"t0-t1,t2-t3"`` (s since epoch)."""


def names(who: str, quantity: str) -> tuple[str, str, str]:
    """``<who>_<quantity>_ecef_{x,y,z}``."""
    return tuple(f"{who}_{quantity}_ecef_{a}" for a in AXES)


def _p(name, type_, unit, default, range_, description, **kw):
    return parameter(name, type_, unit, default, range_, description, section=kw.pop("section", UNIT), **kw)


def _windows(name: str, description: str):
    return _p(name, STRING, "", "", None, description + " (windows 't0-t1,t2-t3', s since epoch)",
              check=lambda text, _name=name: windows_problem(text, _name))


_AXIS = {"r": "radial", "t": "along-track", "n": "cross-track"}
_OWN = {who: names(who, "r") + names(who, "v") for who in WHO}
_DEPENDS = {"leader": _OWN["leader"] + names("chaser", "r"), "chaser": _OWN["chaser"]}
"""Direct feedthrough: each solution from its own truth; the leader's also from the chaser's
position (the ISL range gate)."""

_M = (
    # name, type, unit, default, range, meaning: the measurement model's parameters (MeasurementConfig's fields)
    ("eph_sigma_r", REAL, "m", 0.4, "[0, 100]", "broadcast orbit error 1-sigma, radial"),
    ("eph_sigma_t", REAL, "m", 1.5, "[0, 100]", "broadcast orbit error 1-sigma, along-track"),
    ("eph_sigma_n", REAL, "m", 0.8, "[0, 100]", "broadcast orbit error 1-sigma, cross-track"),
    ("sat_clock_sigma", REAL, "m", 0.8, "[0, 100]", "broadcast clock error 1-sigma, as a range"),
    ("eph_tau", REAL, "s", 7200.0, "[60, 1e6]", "correlation time of the broadcast orbit and clock errors"),
    ("iono_vtec_day", REAL, "1/m2", 8e16, "[0, 1e18]", "electron content above the receiver, Sun at the zenith"),
    ("iono_vtec_night", REAL, "1/m2", 3e16, "[0, 1e18]", "electron content above the receiver, night side (at most the day's)"),
    ("iono_topside_scale_height", REAL, "m", 200e3, "[10e3, 5e6]", "scale height of the topside (O+) layer"),
    ("iono_plasmasphere_scale_height", REAL, "m", 4000e3, "[100e3, 2e7]", "scale height of the plasmasphere (H+) layer"),
    ("iono_plasmasphere_fraction", REAL, "1", 0.3, "[0, 1]", "share of the vertical content in the plasmasphere layer"),
    ("mask_deg", REAL, "deg", 5.0, "[-20, 60]", "elevation mask of the zenith-pointing antenna"),
    ("channels", INTEGER, "", 8, "[4, 64]", "tracking channels per receiver"),
    ("selection", STRING, "", "elevation", SELECTION_RULES, "channel assignment rule: 'elevation' or 'random'"),
    ("acq_time_max", REAL, "s", 30.0, "[0, 600]", "longest (re)acquisition time, uniform in [0, max], before ephemeris decoding"),
    ("cn0_zenith_dbhz", REAL, "1", 43.0, "[20, 60]", "carrier-to-noise density at the zenith, dB-Hz"),
    ("antenna_gain_horizon_db", REAL, "1", -12.0, "[-40, 0]", "antenna gain at the horizon relative to the zenith, dB"),
    ("dll_bandwidth", REAL, "Hz", 2.0, "[0.01, 20]", "code tracking loop noise bandwidth"),
    ("dll_spacing_chips", REAL, "1", 1.0, "[0.05, 1]", "early-late correlator spacing, C/A chips"),
    ("dll_integration_time", REAL, "s", 0.02, "[0.001, 0.02]", "coherent integration time of the code loop"),
    ("code_tau", REAL, "s", 60.0, "[0, 1e4]", "correlation time of the code errors reaching the solution (0: white)"),
    ("mp_sigma_floor", REAL, "m", 0.13, "[0, 20]", "multipath 1-sigma at high elevation, a in a + b exp(-E/10 deg)"),
    ("mp_sigma_low", REAL, "m", 0.53, "[0, 20]", "multipath 1-sigma growth at low elevation, b in a + b exp(-E/10 deg)"),
    ("mp_tau", REAL, "s", 100.0, "[1, 1e5]", "correlation time of the multipath errors"),
    ("range_rate_sigma", REAL, "m/s", 0.005, "[0, 10]", "range-rate (Doppler) noise 1-sigma"),
    ("pdop_max", REAL, "1", 6.0, "[1, 1000]", "largest PDOP of a valid solution"),
)
MEASUREMENT_PARAMETERS = (
    parameter("epoch_utc", STRING, "", "2012-06-01T00:00:00Z", None,
              "scenario epoch, ISO 8601 UTC (the master copies [orbit] epoch_utc; measurement model)", check=epoch_problem),
    *(parameter(name, type_, unit, default, None if type_ == STRING else range_, f"{meaning} (measurement model)", section=UNIT,
                choices=range_ if type_ == STRING else ()) for name, type_, unit, default, range_, meaning in _M),
)
"""The measurement model's parameters (fields of :class:`gnss_fmu.measurement_config.MeasurementConfig`)."""

INTERFACE = Interface(UNIT, (
    _p("seed", INTEGER, "", 1, f"[0, {INT_MAX}]", "seed of the receivers' random streams; the master derives it from the scenario seed", section=""),
    *(_p(f"pos_sigma_rel_rtn_{c}", REAL, "m", s, "[0, 1e3]", f"1-sigma relative-position error, {_AXIS[c]} (Table 2, GPS navigation)")
      for c, s in zip(RTN, (13.3, 5.6, 5.1))),
    *(_p(f"pos_bias_rel_rtn_{c}", REAL, "m", b, "[-1e3, 1e3]", f"mean relative-position error, {_AXIS[c]} (Table 2); carried by the leader's receiver")
      for c, b in zip(RTN, (0.0, 0.1, 0.1))),
    *(_p(f"vel_sigma_rtn_{c}", REAL, "m/s", 0.01, "[0, 10]", f"1-sigma velocity error of each receiver, {_AXIS[c]}") for c in RTN),
    _p("gm_tau", REAL, "s", 60.0, "[1, 1e5]", "correlation time of the first-order Gauss-Markov error (Sec. II.E, ~1 min)"),
    _p("white_fraction", REAL, "1", 0.1, "[0, 1]", "share of each error variance that is white noise; the rest is Gauss-Markov"),
    _p("rx_correlation", REAL, "1", 0.0, "[0, 0.99]", "correlation coefficient between the two receivers' errors, same axis"),
    _p("isl_max_range", REAL, "m", 4000.0, "(0, 1e7]", "largest separation at which the ISL delivers the leader's solution (Sec. I)"),
    *(_p(f"{who}_outlier_rtn_{c}", REAL, "m", 0.0, "[-1e6, 1e6]", f"{who}'s outlier position jump, {_AXIS[c]} ({who} RTN)")
      for who in WHO for c in RTN),
    _windows("isl_outages", "ISL outages: the leader's solution is not delivered"),
    _windows("leader_rx_outages", "leader receiver outages: no leader solution"),
    _windows("chaser_rx_outages", "chaser receiver outages: no chaser solution"),
    _windows("leader_outlier_windows", "windows in which the leader's position carries the outlier jump"),
    _windows("chaser_outlier_windows", "windows in which the chaser's position carries the outlier jump"),
    *(inport(n, REAL, "m" if q == "r" else "m/s", 0.0, f"true {'position' if q == 'r' else 'velocity'} of the {who}, ITRF (from orbit)",
             variability=CONTINUOUS)
      for who in WHO for q in ("r", "v") for n in names(who, q)),
    *(v for who in WHO for v in (
        *(outport(n, REAL, "m" if q == "nav_r" else "m/s", float("nan"),
                  f"{who}'s navigation solution, {'position' if q == 'nav_r' else 'velocity'}, ITRF; NaN when missing"
                  + ("; received over the ISL" if who == "leader" else ""), variability=CONTINUOUS, depends=_DEPENDS[who])
          for q in ("nav_r", "nav_v") for n in names(who, q)),
        outport(f"{who}_nav_valid", BOOLEAN, "", False, f"{who}'s solution valid" + (" as received over the ISL" if who == "leader" else ""),
                depends=_DEPENDS[who]),
    )),
    outport("isl_range", REAL, "m", float("nan"), "true leader-chaser separation", variability=CONTINUOUS,
            depends=names("leader", "r") + names("chaser", "r")),
    _p("model", STRING, "", "statistical", None, "receiver model: statistical (error generator) or measurement", choices=MODELS),
    *MEASUREMENT_PARAMETERS,
    *(outport(f"{who}_sats_used", INTEGER, "", 0, f"satellites tracked for the {who} receiver's fix (0 in an outage; measurement model)",
              depends=_OWN[who]) for who in WHO),
    outport("shared_sats", INTEGER, "", 0, "satellites used by both valid fixes (measurement model)", depends=_OWN["leader"] + _OWN["chaser"]),
    *(outport(f"{who}_pdop", REAL, "1", float("nan"), f"PDOP of the {who} receiver's satellites (NaN below 4; measurement model)",
              depends=_OWN[who]) for who in WHO),
))
"""Every variable of fmus/gnss.fmu."""

__all__ = ["INTERFACE", "MEASUREMENT_PARAMETERS", "MODELS", "SELECTION_RULES", "UNIT", "WINDOW_PARAMETERS", "names"]
