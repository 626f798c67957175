"""What the taff unit's FMU state holds beside its variables (fmu_support/state_format.py).

The flight software is rebuilt from the state's parameters (:meth:`taff_fmu.taff_slave.Taff._build`),
then given back what evolves: the filter (its configuration stays as built), both state machines
and the drift estimate, the telecommands in force and the last seen, the last output, the
a-priori maneuvers already taken, the last solutions (for the stale-solution check) and the
orbit-averaged semi-major axis.  Every attribute of these objects is declared below, as state or
as fixed configuration: an attribute added to one of them without a declaration makes the state
unwritable (tests/test_fmu_state.py), so the state and its loader cannot drift apart.
"""

from __future__ import annotations

from fmu_support.interface import BOOLEAN, INTEGER, REAL
from fmu_support.state_format import (BOOL, FLOAT, INT, STR, Attrs, EnumOf, Keys, Nullable, Record, SetOf, Seq, Tuple,
                                      dataclass_fields, f8, floats)

from .drift import DriftEstimator
from .flight import FlightOutput, TaffFlightSoftware
from .guidance import CycleGuidance
from .interface import TELECOMMANDS, InPlaneState, OutOfPlaneState
from .observer import KnownManeuver, RawSolutionRun, RelativeNavigationFilter
from .state_machine import InPlaneStateMachine, ManeuverCommand, OutOfPlaneStateMachine
from .telecommands import Telecommands

TELECOMMAND_SET = Record(Telecommands, dataclass_fields(Telecommands, roe_nominal_m=floats(6)))
MANEUVER_COMMAND = Record(ManeuverCommand, dataclass_fields(ManeuverCommand, dv_rtn_m_s=floats(3)))
KNOWN_MANEUVER = Record(KnownManeuver, dataclass_fields(KnownManeuver, dv_rtn_m_s=floats(3)))
RAW_SOLUTION_RUN = Record(RawSolutionRun, dataclass_fields(RawSolutionRun, anchor_m=f8(6), anchor_cov_m2=f8(6, 6), sum_m=f8(6)))
CYCLE_GUIDANCE = Record(CycleGuidance, dataclass_fields(CycleGuidance, ade_desired_m=f8(2), adi_desired_m=f8(2)))

FILTER = Attrs(RelativeNavigationFilter, dataclass_fields(
    RelativeNavigationFilter, fixed=("config",), x_m=f8(6), sqrt_p_m=f8(6, 6), pending=Seq(KNOWN_MANEUVER),
    confirmation=RAW_SOLUTION_RUN), fixed=("config",))
INPLANE = Attrs(InPlaneStateMachine, dataclass_fields(
    InPlaneStateMachine, state=EnumOf(InPlaneState), guidance=Nullable(CYCLE_GUIDANCE),
    plan_ade_m=Nullable(floats(2)), closing=Nullable(floats(5)),
    drift=Attrs(DriftEstimator, dataclass_fields(DriftEstimator, fixed=("gain", "reference_span_orbits")),
                fixed=("gain", "reference_span_orbits"))))
OUTOFPLANE = Attrs(OutOfPlaneStateMachine, dataclass_fields(OutOfPlaneStateMachine, state=EnumOf(OutOfPlaneState)))
OUTPUT = Record(FlightOutput, dataclass_fields(
    FlightOutput, roe_est_m=f8(6), roe_sigma_m=f8(6), cmd_dv_rtn_m_s=floats(3), new_command=Nullable(MANEUVER_COMMAND)))

FLIGHT_SOFTWARE = Attrs(TaffFlightSoftware, {
    "filter": FILTER,
    "tc": TELECOMMAND_SET,
    "inplane": INPLANE,
    "outofplane": OUTOFPLANE,
    "out": OUTPUT,
    "_last_t_s": FLOAT,
    "_last_seen_tc": TELECOMMAND_SET,
    "_known_apriori": SetOf(Tuple(BOOL, INT)),
    "_last_solution": Keys({who: Nullable(floats(6)) for who in ("chaser", "leader")}),
    "_a_mean_m": FLOAT,
    "_t_geometry_s": FLOAT,
}, fixed=("controller_config",))
"""The flight software's evolving state (its controller configuration is rebuilt from the parameters)."""

_TC_INPUT_SPEC = {REAL: FLOAT, INTEGER: INT, BOOLEAN: BOOL}
INTERNAL = Keys({
    "_model": Nullable(FLIGHT_SOFTWARE),
    "_last_tc_inputs": Nullable(Tuple(*(_TC_INPUT_SPEC[v.type] for v in TELECOMMANDS))),
    "_init_error": STR,
})
"""The internal state of the taff slave: the flight software (None before initialization), the
telecommand inputs last turned into a set, and why initialization failed ("" if it did not)."""

__all__ = ["FLIGHT_SOFTWARE", "INTERNAL"]
