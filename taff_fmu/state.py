"""What the taff unit's FMU state holds beside its variables (fmu_support/state_format.py).

The flight software is rebuilt from the state's parameters (:meth:`taff_fmu.taff_slave.Taff._build`),
then given back what evolves: the filter (its configuration stays as built), both state machines
(each phase by its class, with its data; the in-plane cycle, Du plan, latches and guidance) and the
drift estimate, the telecommands in force and the last seen, the last output, the
a-priori maneuvers already taken, the last solutions (for the stale-solution check), the
orbit-averaged semi-major axis and what the events watch (gaps and rejection runs in progress, the
announcements refused).  The events of the last update are reported once and not kept.  Every attribute of these objects is declared below, as state or
as fixed configuration: an attribute added to one of them without a declaration makes the state
unwritable (tests/test_fmu_state.py), so the state and its loader cannot drift apart.
"""

from __future__ import annotations

import dataclasses

from fmu_support.interface import BOOLEAN, INTEGER, REAL
from fmu_support.state_format import (BOOL, FLOAT, INT, STR, Attrs, ByClass, EnumOf, Keys, Nullable, Record, SetOf, Seq, Tuple,
                                      dataclass_fields, f8, floats)

from .drift import DriftEstimator
from .events import Watch
from .flight import FlightOutput, TaffFlightSoftware
from .guidance import CycleGuidance
from .inplane_state import PHASES, ClosingSlot, Cycle, DuPlan, Latches, Pair, PairKind
from .interface import TELECOMMANDS
from .observer import KnownManeuver, RawSolutionRun, RelativeNavigationFilter
from .state_machine import OOP_PHASES, InPlaneStateMachine, ManeuverCommand, OutOfPlaneStateMachine
from .telecommands import Telecommands

TELECOMMAND_SET = Record(Telecommands, dataclass_fields(Telecommands, roe_nominal_m=floats(6)))
MANEUVER_COMMAND = Record(ManeuverCommand, dataclass_fields(ManeuverCommand, dv_rtn_m_s=floats(3)))
KNOWN_MANEUVER = Record(KnownManeuver, dataclass_fields(KnownManeuver, dv_rtn_m_s=floats(3)))
RAW_SOLUTION_RUN = Record(RawSolutionRun, dataclass_fields(RawSolutionRun, anchor_m=f8(6), anchor_cov_m2=f8(6, 6), sum_m=f8(6)))
CYCLE_GUIDANCE = Record(CycleGuidance, dataclass_fields(CycleGuidance, ade_desired_m=f8(2), adi_desired_m=f8(2)))

FILTER = Attrs(RelativeNavigationFilter, dataclass_fields(
    RelativeNavigationFilter, fixed=("config",), x_m=f8(6), sqrt_p_m=f8(6, 6), pending=Seq(KNOWN_MANEUVER),
    confirmation=RAW_SOLUTION_RUN), fixed=("config",))
CLOSING_SLOT = Record(ClosingSlot, {name: FLOAT for name in ClosingSlot._fields})
PAIR = Record(Pair, dataclass_fields(Pair, kind=EnumOf(PairKind), closing=Nullable(CLOSING_SLOT)))
_PHASE_DATA = {"pair": PAIR}


def _phase_record(cls: type) -> Record:
    """A phase class's record: its floats as annotated, its pair as declared above."""
    names = {f.name for f in dataclasses.fields(cls)}
    return Record(cls, dataclass_fields(cls, **{name: spec for name, spec in _PHASE_DATA.items() if name in names}))


INPLANE_PHASE = ByClass(*(_phase_record(cls) for cls in PHASES))
"""The in-plane phase: one of the phase classes with its data (taff_fmu/inplane_state.py)."""
INPLANE = Attrs(InPlaneStateMachine, dataclass_fields(
    InPlaneStateMachine, phase=INPLANE_PHASE, cycle=Record(Cycle, dataclass_fields(Cycle)),
    plan=Record(DuPlan, dataclass_fields(DuPlan, ade_m=Nullable(floats(2)))), latches=Record(Latches, dataclass_fields(Latches)),
    guidance=Nullable(CYCLE_GUIDANCE),
    drift=Attrs(DriftEstimator, dataclass_fields(DriftEstimator, fixed=("gain", "reference_span_orbits")),
                fixed=("gain", "reference_span_orbits"))))
OUTOFPLANE = Attrs(OutOfPlaneStateMachine, dataclass_fields(
    OutOfPlaneStateMachine, phase=ByClass(*(Record(cls, dataclass_fields(cls)) for cls in OOP_PHASES))))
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
    "watch": Attrs(Watch, dataclass_fields(Watch, refused_announcements=SetOf(Tuple(BOOL, INT)))),
}, fixed=("controller_config", "events"))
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
