"""The gnss unit's FMU interface (``fmus/gnss.fmu``): every variable, declared once.

Where the defaults come from (details in docs/gnss.md): ``pos_sigma_rel_rtn_*`` and
``pos_bias_rel_rtn_*`` are the paper's Table 2 row "GPS navigation" (mean +- standard deviation
of the relative-position error, chaser RTN: R 0.0 +- 13.3, T 0.1 +- 5.6, N 0.1 +- 5.1 m);
``gm_tau`` is Sec. II.E, the receivers' own Kalman filter "smooths the receiver kinematic fixes
over a short time scale, typically 1 min"; ``vel_sigma_rtn_*`` a receiver meeting 0.01 m/s per
axis; ``isl_max_range`` Sec. I, the S-band ISL "can work at a distance of up to 4 km".
The order is the FMU's.  Standard library only.
"""

from __future__ import annotations

from fmu_support.interface import BOOLEAN, CONTINUOUS, INTEGER, REAL, STRING, Interface, inport, outport, parameter

from .windows import windows_problem

UNIT = "gnss"
WHO = ("leader", "chaser")
AXES = ("x", "y", "z")
RTN = ("r", "t", "n")
INT_MAX = 2**31 - 1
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
))
"""Every variable of fmus/gnss.fmu."""

__all__ = ["INTERFACE", "UNIT", "WINDOW_PARAMETERS", "names"]
