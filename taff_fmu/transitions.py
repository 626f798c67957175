"""The transitions of the two state machines, declared once, as data (Fig. 5 as this implementation has it).

Each :class:`Transition` names the phases it leaves from, its guard, the machine's method that makes
it (the one that sets the new phase), the phases it may lead to, the flags (:class:`StepEvents`
fields) and the events (:mod:`taff_fmu.events`) it may raise and the paper's equations it applies.
The machines run by one dispatch each
(:meth:`InPlaneStateMachine.step`, :meth:`OutOfPlaneStateMachine.step`); these rows document it:
docs/taff.md's state tables and diagram are generated from them (``python -m master.export.fsm_doc
--write``), and a test checks that every transition the closed-loop tests take is a row.

A phase change within one update goes through every row on the way: from state 5 a regular pair
ends in 1 (``_finish_cycle``), the trim is scheduled from there (``_schedule_trim``, 1 -> 6) and the
return check after it (``_schedule_return_check``, 6 -> 6).
"""

from __future__ import annotations

from dataclasses import dataclass

IDLE = ("Off", "WaitCycle", "Plan")
TRIMS = ("TrimPending", "ReturnCheck")


@dataclass(frozen=True)
class Transition:
    """One transition (or a choice of targets) of a state machine."""

    source: tuple[str, ...]
    """The phases (class names) it leaves from."""
    guard: str
    action: str
    """The method that sets the new phase."""
    targets: tuple[str, ...]
    flags: tuple[str, ...] = ()
    """The :class:`~taff_fmu.state_machine.StepEvents` flags it may raise (bits of ``nav_flags``)."""
    eqs: str = ""
    """The paper's equations it applies."""
    raises: tuple[str, ...] = ()
    """The events it may raise (:data:`taff_fmu.events.EVENT_TYPES` names)."""


INPLANE_TRANSITIONS: tuple[Transition, ...] = (
    Transition(IDLE + ("FirstPending", "Complete") + TRIMS, "in-plane control disabled by telecommand (a reaction or closing "
               "pair ends, and with it the reaction's horizon for the next plan)", "_to_off", ("Off",), raises=("CONTROL_DISABLED",)),
    Transition(("Plan", "FirstPending") + TRIMS, "the estimate not usable", "_to_off", ("Off",), ("aborted",), raises=("CONTROL_ABORTED",)),
    Transition(IDLE + ("FirstPending",) + TRIMS, "`tc_ground_reaction`; a ground maneuver (or a start of the filter) not yet "
               "answered, fresh usable data, abs(Da - Da_plan) > 3 sigma_Da and at most 15 m, at N > 5 at least 3.5 orbits of the "
               "plan left; no reaction or closing pair planned; out-of-plane idle: the reaction pair, M1 a lead time "
               "(and a step) ahead, M2 half an orbit later", "_plan_reaction", ("FirstPending",), ("reaction_planned",),
               raises=("REACTION_PLANNED", "REACTION_DECLINED", "PAIR_REPLACED", "TRIM_DROPPED", "PAIR_PLANNED", "PAIR_POSTPONED", "CYCLE_SKIPPED")),
    Transition(("Off",), "the estimate usable", "step", ("Plan",)),
    Transition(("WaitCycle",), "t >= start of the next cycle (-> Off without a usable estimate)", "_wait_cycle", ("Plan", "Off")),
    Transition(TRIMS, "(option, N >= 6, with the reaction) a cycle due from 1.5 orbits and two lead times before to 4 orbits after "
               "an announced ground maneuver starts 1.5 orbits and two lead times before it; a trim pending after that start is "
               "dropped", "_advance_before_ground_maneuver", ("WaitCycle",), raises=("CYCLE_ADVANCED", "TRIM_DROPPED")),
    Transition(("WaitCycle",) + TRIMS, "(option) a ground maneuver applied inside the period and not yet answered: a trim one "
               "orbit after it (at least a lead time ahead); none within the period's last two orbits or in an exclusion window",
               "_trim_after_ground_maneuver", ("TrimPending",), eqs="Sec. III.B", raises=("TRIM_SCHEDULED", "TRIM_DROPPED")),
    Transition(("Plan",), "out-of-plane idle: guidance, u_M1 and its next passage a lead time ahead (after a reaction not before "
               "its horizon end, at u_M1 or u_M1 + pi), t_M2 = t_M1 + pi/n", "_plan", ("FirstPending",), eqs="20-22, 30-31, 35-38",
               raises=("PAIR_PLANNED", "PAIR_POSTPONED", "CYCLE_SKIPPED")),
    Transition(("FirstPending",), "[t_M1, t_M2] meets an exclusion window or [t_M1 - lead, t_M2] holds an announced ground "
               "maneuver: whole orbits later; none free within 200 orbits: the next cycle one orbit later", "_keep_pair_clear",
               ("FirstPending", "WaitCycle"), ("postponed_by_exclusion",), "30", raises=("PAIR_POSTPONED", "CYCLE_SKIPPED")),
    Transition(("FirstPending",), "a regular pair; t >= t_M1 - lead and fresh data; both burns within `max_dv` and, under an "
               "alarm, the pair not lowering the separation: command M1", "_first", ("SecondPending",), eqs="29, 43, 56",
               raises=("COMMAND_ISSUED",)),
    Transition(("FirstPending",), "a regular pair refused by the gate, or no fresh data with a quarter of the lead time left: "
               "no pair this cycle, the next try one orbit later", "_skip_cycle", ("WaitCycle",),
               ("refused_too_large", "inhibited_by_safety", "aborted"), "56", raises=("PAIR_REFUSED", "CYCLE_SKIPPED")),
    Transition(("FirstPending",), "a reaction pair, due as a regular one: M1 takes Da back to the plan's, the planned M2 re-aims "
               "Du at the next regular M1 (or on the regular line at the closing pair); refused by the gate: the regular plan at "
               "once (-> Plan)", "_first_reaction", ("SecondPending", "Plan"), ("refused_too_large", "inhibited_by_safety"),
               "44, 19, 24, 30, 17, 56", raises=("COMMAND_ISSUED", "PAIR_REFUSED")),
    Transition(("FirstPending",), "a closing pair, due as a regular one: De back to the plan's, Da^t over what is left of the "
               "regular period; refused by the gate: the regular cycle restarts (-> Plan)", "_first_closing",
               ("SecondPending", "Plan"), ("refused_too_large", "inhibited_by_safety"), "17, 29, 43, 56",
               raises=("COMMAND_ISSUED", "PAIR_REFUSED")),
    Transition(("SecondPending",), "whatever the estimate and the telecommands: M2's slot moved by whole orbits out of an "
               "exclusion window (or past missed updates, Da^t re-aimed); t >= t_M2 - lead on fresh usable data, or t >= t_M2 - "
               "lead/2 from the prediction: command M2 (the planned burn when the filter was lost or Eq. 44 exceeds `max_dv`)",
               "_complete_pair", ("SecondPending", "Complete"),
               ("second_moved", "second_from_prediction", "second_planned", "refused_too_large"), "19, 24, 29, 44",
               raises=("SECOND_MOVED", "SECOND_FROM_PREDICTION", "SECOND_PLANNED", "COMMAND_ISSUED")),
    Transition(("Complete",), "t > t_M2: a regular or closing pair -> WaitCycle (the next M1 one period after this one; after a "
               "closing pair, the cycle as scheduled); a reaction pair -> FirstPending (its closing pair) or Plan (restart)",
               "_finish_cycle", ("WaitCycle", "FirstPending", "Plan"), raises=("PAIR_PLANNED",)),
    Transition(("WaitCycle",), "(option) trims left in the period: the next one where the rest of the period splits evenly "
               "among them; none in an exclusion window", "_schedule_trim", ("TrimPending",), raises=("TRIM_SCHEDULED", "TRIM_DROPPED")),
    Transition(("WaitCycle", "TrimPending"), "(option, N >= 6) after a regular pair: the return check half an orbit after M2, "
               "ahead of the regular trims; its two trims outside the windows and before the period's last two orbits",
               "_schedule_return_check", ("ReturnCheck",), raises=("TRIM_SCHEDULED", "TRIM_DROPPED")),
    Transition(TRIMS, "no fresh data with a quarter of the lead time left: a check gives way to the regular trim after it, a "
               "trim is dropped (the cycle goes on)", "_trim_pending", ("TrimPending", "WaitCycle"), ("aborted",),
               raises=("TRIM_DROPPED",)),
    Transition(("TrimPending",), "t >= t_trim - lead and fresh data: the trim re-aims Du at the period's target, if within the "
               "gate", "_trim", ("WaitCycle",), ("refused_too_large", "inhibited_by_safety"), "19, 24, 56",
               raises=("COMMAND_ISSUED", "TRIM_DROPPED")),
    Transition(("ReturnCheck",), "t >= t_check - lead and fresh data: Du more than 10 m off the regular line: the return trim, its "
               "closing trim one orbit later; else the regular trim after it (or none)", "_start_return",
               ("ReturnClosing", "TrimPending", "WaitCycle"), ("refused_too_large", "inhibited_by_safety"), "19, 24, 56",
               raises=("RETURN_CHECKED", "COMMAND_ISSUED", "TRIM_SCHEDULED", "TRIM_DROPPED")),
    Transition(("ReturnClosing",), "whatever the estimate and the telecommands: moved by whole orbits out of an exclusion window "
               "(never giving up); t >= t_close - lead on fresh usable data, or t >= t_close - lead/2: the re-aim at the "
               "period's target, else the opposite of the return trim; -> Off when disabled", "_close_return",
               ("ReturnClosing", "WaitCycle", "Off"), ("postponed_by_exclusion", "refused_too_large"), "19, 24",
               raises=("RETURN_CLOSING_POSTPONED", "COMMAND_ISSUED")),
)
"""The in-plane machine's transitions (:class:`~taff_fmu.state_machine.InPlaneStateMachine`)."""

OUTOFPLANE_TRANSITIONS: tuple[Transition, ...] = (
    Transition(("OopOff", "Monitor", "OopPending", "OopComplete"), "out-of-plane control disabled by telecommand", "step", ("OopOff",),
               raises=("CONTROL_DISABLED",)),
    Transition(("OopPending",), "the estimate not usable", "step", ("OopOff",), ("aborted",), raises=("CONTROL_ABORTED",)),
    Transition(("OopOff",), "the estimate usable", "step", ("Monitor",)),
    Transition(("Monitor",), "the estimate usable, in-plane idle, abs(Di^man - Di) > `tc_oop_tolerance`: the maneuver at the next "
               "passage of u_M a lead time ahead, whole orbits later out of the exclusion windows (none within 200 orbits: "
               "stay)", "_monitor", ("OopPending",), ("postponed_by_exclusion",), "21-22, 25", raises=("OOP_PLANNED", "OOP_POSTPONED")),
    Transition(("OopPending",), "t >= t_M - lead and fresh data: command (within the gate); no fresh data with a quarter of the "
               "lead time left, or refused: -> Monitor", "_pending", ("OopComplete", "Monitor"),
               ("aborted", "refused_too_large", "inhibited_by_safety"), "25, 56", raises=("COMMAND_ISSUED", "OOP_DROPPED")),
    Transition(("OopComplete",), "t > t_M + one orbit (the filter has taken the maneuver in)", "step", ("Monitor",)),
)
"""The out-of-plane machine's transitions (:class:`~taff_fmu.state_machine.OutOfPlaneStateMachine`)."""


def declared(transitions: tuple[Transition, ...]) -> set[tuple[str, str, str]]:
    """Every (source, action, target) the rows allow."""
    return {(s, t.action, target) for t in transitions for s in t.source for target in t.targets}
