"""The TAFF flight software's FMU interface (``fmus/taff.fmu``): every variable, declared once.

Inputs every step: the gnss unit's navigation solutions (ECEF; NaN and false when missing)
and the a-priori ground maneuvers (Eq. 24) fed from the orbit unit's reports; telecommands
``tc_*``, inputs the master sets before initialisation (and a fault may change during a run);
parameters of the observer and the controller.  Every output depends on every input within a
step (direct feedthrough).  A new telecommand is one line here plus its field in
:class:`taff_fmu.telecommands.Telecommands` (the names map: ``tc_<field without unit suffix>``).

The order is the FMU's.  Standard library only, like the rest of the FMU's metadata.
"""

from __future__ import annotations

from enum import IntEnum, IntFlag

from fmu_support.interface import BOOLEAN, CONTINUOUS, INTEGER, REAL, Interface, inport, outport, parameter

from .events import EVENT_TYPES, LOG_CATEGORY
from .tuning import MEASUREMENT_SIGMA_RTN_M

UNIT = "taff"
WHO = ("leader", "chaser")
AXES = ("x", "y", "z")
RTN = ("r", "t", "n")
ROE = ("da", "dex", "dey", "dix", "diy", "du")
"""Components of the ROE vector (Da, aDex, aDey, aDix, aDiy, aDu), the suffixes of ``roe_*``."""

MAX_CONTROL_PERIOD_ORBITS = 50
"""Largest control period N of Eq. (31) a telecommand may set (orbits)."""
MAX_NOMINAL_ROE_M = 20_000.0
"""Largest |component| of a nominal ROE telecommand (m)."""
NOMINAL_ROE_M = (0.0, -150.0, -259.0, 0.0, 500.0, 65.0)
"""The paper's TanDEM-X formation (Da, aDex, aDey, aDix, aDiy, aDu), m: the default nominal ROE."""
PROCESS_NOISE_M2_S = (1e-6, 1e-5, 1e-5, 1e-5, 1e-5, 1e-4)
"""Default diagonal process noise density of Eq. (51), Q = q dt (m^2/s)."""


class Flag(IntFlag):
    """Bits of the output ``nav_flags`` (``FlightOutput.flags``) raised at one update (docs/taff.md)."""

    NONE = 0
    CHASER_MISSING = 1
    LEADER_MISSING = 2
    CHASER_INVALID_VALUES = 4
    LEADER_INVALID_VALUES = 8
    INCONSISTENT_PAIR = 16
    MEASUREMENT_REJECTED = 32
    TIME_INVALID = 64
    TELECOMMAND_REFUSED = 128
    INTERNAL_ERROR = 256
    FILTER_REINITIALIZED = 512
    SAFETY_INHIBIT = 1024
    EXCLUSION_POSTPONED = 2048
    COMMAND_TOO_LARGE = 4096
    CONTROL_ABORTED = 8192
    APRIORI_INVALID = 16384
    CHASER_STALE = 32768
    LEADER_STALE = 65536
    SECOND_MOVED = 131072
    """The second burn of the pair in progress was moved by whole orbits out of an exclusion window (Da^t re-aimed)."""
    SECOND_FROM_PREDICTION = 262144
    """The second burn was commanded without a fresh, usable estimate: Eq. (44) on the prediction to its epoch."""
    SECOND_PLANNED = 524288
    """The second burn was commanded as planned with the first (Eq. 29): filter lost since, or Eq. (44) too large."""
    REINIT_UNCONFIRMED = 1048576
    """Measurements rejected for 30 epochs or more, but the raw solutions do not yet agree under the dynamics: the filter keeps its propagated state."""
    REACTION_PLANNED = 2097152
    """A ground maneuver (or a start of the filter) moved Da beyond three of its 1-sigma from the plan: a correction pair planned at once (docs/taff.md)."""


class InPlaneState(IntEnum):
    """States of the in-plane machine, the output ``fsm_inplane_state`` (Fig. 5; docs/taff.md)."""

    OFF = 0
    WAIT_CYCLE = 1
    PLAN = 2
    FIRST_PENDING = 3
    SECOND_PENDING = 4
    COMPLETE = 5
    TRIM_PENDING = 6


class OutOfPlaneState(IntEnum):
    """States of the out-of-plane machine, the output ``fsm_outofplane_state`` (Fig. 5; docs/taff.md)."""

    OFF = 0
    MONITOR = 1
    PENDING = 2
    COMPLETE = 3


_AXIS = {"r": "radial", "t": "along-track", "n": "cross-track"}
_ROE_NAME = {"da": "Da", "dex": "aDex", "dey": "aDey", "dix": "aDix", "diy": "aDiy", "du": "aDu"}


def nav_names(who: str, quantity: str) -> tuple[str, str, str]:
    """``<who>_nav_<quantity>_ecef_{x,y,z}``, quantity r or v."""
    return tuple(f"{who}_nav_{quantity}_ecef_{a}" for a in AXES)


def _tc(name, type_, unit, default, range_, description):
    return inport(name, type_, unit, default, description, range=range_, section="telecommands", required=False)


def _p(name, type_, unit, default, range_, description):
    return parameter(name, type_, unit, default, range_, description, section=UNIT)


_PARAMETERS = (
    *(_p(f"meas_sigma_{c}", REAL, "m", s, "[1e-3, 1e3]", f"measurement sigma of Eq. (53), {_AXIS[c]} relative position "
         "(Table 2's GPS row made equivalent-white for a 60 s correlation time)") for c, s in zip(RTN, MEASUREMENT_SIGMA_RTN_M)),
    *(_p(f"process_noise_{c}", REAL, "m2/s", q, "[0, 1e3]", f"process noise density of Eq. (51), {_ROE_NAME[c]}")
      for c, q in zip(ROE, PROCESS_NOISE_M2_S)),
    _p("gate_sigma", REAL, "1", 5.0, "[1, 100]", "innovation gate: a scalar innovation above gate_sigma sqrt(S) is rejected"),
    _p("max_dv", REAL, "m/s", 0.05, "[1e-4, 1]", "no command larger than this is issued"),
)
_NAV_INPUTS = (
    *(inport(n, REAL, "m" if q == "r" else "m/s", float("nan"), f"{who}'s navigation solution, {'position' if q == 'r' else 'velocity'}, ITRF (from gnss); NaN when missing",
             variability=CONTINUOUS) for who in WHO for q in ("r", "v") for n in nav_names(who, q)),
    *(inport(f"{who}_nav_valid", BOOLEAN, "", False, f"{who}'s solution valid (from gnss)") for who in WHO),
)
TELECOMMANDS = (
    *(_tc(f"tc_roe_nominal_{c}", REAL, "m", v, f"[{-MAX_NOMINAL_ROE_M:g}, {MAX_NOMINAL_ROE_M:g}]", f"nominal {_ROE_NAME[c]} of the formation")
      for c, v in zip(ROE, NOMINAL_ROE_M)),
    _tc("tc_exclusion_start", REAL, "s", -1.0, None, "start of the maneuver exclusion window"),
    _tc("tc_exclusion_end", REAL, "s", -1.0, None, "end of the maneuver exclusion window; < 0: no window"),
    _tc("tc_cmd_lead_time", REAL, "s", 600.0, "[30, 3000]", "a command is issued this long before its epoch (covers half the longest burn)"),
    _tc("tc_oop_tolerance", REAL, "m", 10.0, "(0, inf)", "out-of-plane control: a |dDi| correction above this triggers a cross-track maneuver"),
    _tc("tc_safety_threshold", REAL, "m", 100.0, "[0, inf)", "passive-safety alarm: Eq. (56) minimum R/N separation below this"),
    _tc("tc_inplane_enabled", BOOLEAN, "", False, None, "in-plane control on"),
    _tc("tc_outofplane_enabled", BOOLEAN, "", False, None, "out-of-plane control on"),
    _tc("tc_drift_compensation", BOOLEAN, "", False, None, "differential-drag drift of Du (Eq. 36, estimated on board) in the control law (off in the paper)"),
    _tc("tc_midcycle_trim", BOOLEAN, "", False, None, "beyond the paper: along-track trim burns within each period re-aim Du at its target"),
    _tc("tc_ground_reaction", BOOLEAN, "", True, None, "after a ground maneuver (announced or detected), or a start of the filter, that moved Da beyond 3 sigma from the plan, "
        "a correction pair at once instead of the next cycle (Sec. III.B); false: only the regular cycle"),
    _tc("tc_paper_du_law", BOOLEAN, "", False, None, "the paper's Du guidance: Eq. (34) as printed, the J2 drift of Du in the window (Eq. 38) instead of Eq. (43)"),
    _tc("tc_control_period_orbits", INTEGER, "", 3, f"[1, {MAX_CONTROL_PERIOD_ORBITS}]", "control period N of Eq. (31), orbits"),
)
"""The telecommand inputs (scenario section ``[telecommands]``)."""
_APRIORI_INPUTS = (
    *(v for who in WHO for v in (
        inport(f"apriori_{who}_man_epoch", REAL, "s", 0.0, f"epoch of the {who}'s announced ground maneuver (from orbit)", required=False),
        *(inport(f"apriori_{who}_man_dv_rtn_{c}", REAL, "m/s", 0.0, f"impulse of the {who}'s announced ground maneuver, own RTN {c.upper()}",
                 required=False) for c in RTN),
    )),
    *(inport(f"apriori_{who}_man_count", INTEGER, "", 0, f"sequence number of the {who}'s announced ground maneuver; a new value announces one",
             required=False) for who in WHO),
)
_INPUT_NAMES = tuple(v.name for v in (*_NAV_INPUTS, *TELECOMMANDS, *_APRIORI_INPUTS))


def _out(name, type_, unit, default, description):
    return outport(name, type_, unit, default, description, depends=_INPUT_NAMES)


INTERFACE = Interface(UNIT, (
    *_PARAMETERS,
    *_NAV_INPUTS,
    *TELECOMMANDS,
    *_APRIORI_INPUTS,
    *(_out(f"roe_est_{c}", REAL, "m", float("nan"), f"estimated {_ROE_NAME[c]}") for c in ROE),
    *(_out(f"roe_sigma_{c}", REAL, "m", float("nan"), f"1-sigma of the estimated {_ROE_NAME[c]}") for c in ROE),
    _out("cmd_epoch", REAL, "s", 0.0, "epoch of the last command"),
    *(_out(f"cmd_dv_rtn_{c}", REAL, "m/s", 0.0, f"impulse of the last command, chaser RTN {c.upper()}") for c in RTN),
    _out("min_rn_separation", REAL, "m", float("nan"), "predicted minimum separation perpendicular to the flight direction (Eq. 56)"),
    _out("da_drift_rate_est", REAL, "m/s", 0.0, "on-board estimate of the differential-drag drift of Da"),
    _out("fsm_inplane_state", INTEGER, "", 0, "state of the in-plane state machine (docs/taff.md)"),
    _out("fsm_outofplane_state", INTEGER, "", 0, "state of the out-of-plane state machine (docs/taff.md)"),
    _out("cmd_id", INTEGER, "", 0, "command id, incremented per new command"),
    _out("nav_flags", INTEGER, "", 0, "bit field taff_fmu.interface.Flag of this update (docs/taff.md)"),
    _out("tc_refused_count", INTEGER, "", 0, "telecommand sets refused so far"),
    _out("filter_converged", BOOLEAN, "", False, "the estimate is usable for control"),
    _out("safety_alarm", BOOLEAN, "", False, "min_rn_separation below tc_safety_threshold"),
), events=EVENT_TYPES, event_category=LOG_CATEGORY)
"""Every variable of fmus/taff.fmu, and the events its flight software raises (taff_fmu/events.py)."""

__all__ = ["Flag", "INTERFACE", "InPlaneState", "OutOfPlaneState", "MAX_CONTROL_PERIOD_ORBITS", "MAX_NOMINAL_ROE_M", "NOMINAL_ROE_M", "PROCESS_NOISE_M2_S", "ROE",
           "TELECOMMANDS", "UNIT", "nav_names"]
