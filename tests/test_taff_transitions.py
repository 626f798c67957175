"""The state machines' transitions as data (taff_fmu/transitions.py): the rows name phases that
exist and methods of their machine, and a loop's transitions are recorded as rows (the closed-loop
modules of tests/conftest.py's RECORDED_MODULES are checked the same way, over all their loops)."""

from __future__ import annotations

import numpy as np
import pytest

from synthetic import default_formation, run_flight
from taff_fmu.flight import TaffFlightSoftware
from taff_fmu.inplane_state import PHASES
from taff_fmu.state_machine import OOP_PHASES, InPlaneStateMachine, OutOfPlaneStateMachine
from taff_fmu.telecommands import Telecommands
from taff_fmu.transitions import INPLANE_TRANSITIONS, OUTOFPLANE_TRANSITIONS, declared
from transition_recorder import TransitionRecorder

pytestmark = pytest.mark.unit


@pytest.mark.parametrize("machine, rows, phases", [(InPlaneStateMachine, INPLANE_TRANSITIONS, PHASES),
                                                   (OutOfPlaneStateMachine, OUTOFPLANE_TRANSITIONS, OOP_PHASES)])
def test_the_rows_name_phases_and_methods_of_their_machine(machine, rows, phases):
    names = {cls.__name__ for cls in phases}
    for row in rows:
        assert set(row.source) <= names and set(row.targets) <= names, row
        assert callable(getattr(machine, row.action, None)), row.action
    assert {cls.__name__ for cls in phases} == {s for row in rows for s in row.source} | {t for row in rows for t in row.targets}
    assert len({(r.source, r.action, r.targets) for r in rows}) == len(rows)


def test_a_loop_records_its_transitions_and_each_is_declared():
    """Two orbits of the regular N = 3 cycle from the start: 0 -> 2 -> 3 -> 4, each step by its method."""
    tc = Telecommands(inplane_enabled=True, outofplane_enabled=True, control_period_orbits=3, ground_reaction=False)
    fsw = TaffFlightSoftware(telecommands=tc)
    with TransitionRecorder() as recorder:
        run_flight(fsw, default_formation(mean_anomaly_rad=0.3), steps=2 * 569, rng=np.random.default_rng(5), tc=tc)
    taken = recorder.taken[InPlaneStateMachine]
    assert {("Off", "step", "Plan"), ("Plan", "_plan", "FirstPending"), ("FirstPending", "_first", "SecondPending")} <= taken
    assert ("OopOff", "step", "Monitor") in recorder.taken[OutOfPlaneStateMachine]
    assert taken <= declared(INPLANE_TRANSITIONS) and not recorder.undeclared()
    assert "__setattr__" not in vars(InPlaneStateMachine)  # uninstalled


def test_the_state_tables_of_docs_taff_are_generated_and_current():
    """docs/taff.md's state tables and diagrams are master/export/fsm_doc.py's output: regenerate with
    ``python -m master.export.fsm_doc --write`` after changing a phase or a row."""
    from master.export.fsm_doc import BEGIN, DOC_PATH, END, generate

    text = DOC_PATH.read_text(encoding="utf-8")
    assert text == generate(), "docs/taff.md is stale: python -m master.export.fsm_doc --write"
    section = text[text.index(BEGIN):text.index(END)]
    for row in INPLANE_TRANSITIONS + OUTOFPLANE_TRANSITIONS:
        assert f"| `{row.action}` |" in section
    assert section.count("stateDiagram-v2") == 2


def test_every_event_a_row_may_raise_is_declared_and_every_decision_event_is_some_rows():
    """The rows' events are names of taff_fmu/events.py; every event the state machines raise is in a row
    (the flight software's own, of its entry point and navigation, are not the machines')."""
    from taff_fmu.events import BY_NAME

    raised = {e for row in INPLANE_TRANSITIONS + OUTOFPLANE_TRANSITIONS for e in row.raises}
    assert raised <= set(BY_NAME)
    flight_software_own = {"TELECOMMANDS_ACCEPTED", "TELECOMMANDS_REFUSED", "GROUND_MANEUVER_ANNOUNCED", "GROUND_MANEUVER_REFUSED",
                           "FILTER_STARTED", "FILTER_REINITIALIZED", "MEASUREMENTS_REJECTED", "MEASUREMENTS_ACCEPTED", "REINIT_UNCONFIRMED",
                           "NAV_GAP_BEGAN", "NAV_GAP_ENDED", "ISL_GAP_BEGAN", "ISL_GAP_ENDED", "SAFETY_ALARM_RAISED", "SAFETY_ALARM_CLEARED",
                           "TIME_INVALID", "INTERNAL_ERROR"}
    assert raised | flight_software_own == set(BY_NAME)

