"""What the flight software decides, as named events: every one declared once, here, part of the
unit's interface (:data:`taff_fmu.interface.INTERFACE` carries them and their log category).

An event type (:class:`fmu_support.events.EventType`) has an id, a name, a severity (F Prime's
scale), typed arguments and a format string that makes its text from them.  The flight software
raises an event at the update it decides (:class:`~fmu_support.events.Event`: the update's time,
the type, the arguments' values); the FMU adapter sends each one through the FMI logger under the
log category :data:`LOG_CATEGORY` declared in modelDescription.xml, as one line
(:func:`fmu_support.events.event_line`), which every host shows and the master reads back into
``events.parquet``.  On the target link the same line travels as an event packet.  docs/taff.md's
event table is generated from :data:`EVENT_TYPES`.

Standard library only, like the rest of the unit's interface.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

from fmu_support.events import FMI_STATUS, Arg, Event, EventType, Severity, event_line
from fmu_support.interface import INTEGER, REAL, STRING

LOG_CATEGORY = "taffEvents"
"""The FMI log category of the flight software's events."""
LOG_CATEGORY_DESCRIPTION = "The flight software's events: its decisions, one line each (docs/taff.md, Events)."


_S = Arg("kind", STRING, "", "regular, reaction or closing")
_REASON = Arg("reason", STRING, "", "why")


def _e(id_: int, name: str, severity: Severity, format_: str, description: str, *args: Arg) -> EventType:
    return EventType(id_, name, severity, args, format_, description)


def _r(name: str, unit: str, description: str = "") -> Arg:
    return Arg(name, REAL, unit, description)


_A, _W = Severity.ACTIVITY_LO, Severity.WARNING_LO
_AH, _WH = Severity.ACTIVITY_HI, Severity.WARNING_HI

COMMAND_ISSUED = _e(1, "COMMAND_ISSUED", _AH, "command {cmd_id} ({source}) for {epoch_s:.1f} s: dv RTN ({dv_r:+.5f}, {dv_t:+.5f}, "
                    "{dv_n:+.5f}) m/s", "a maneuver command put on the outputs (cmd_id incremented)",
                    Arg("cmd_id", INTEGER, "", "the command's id"), Arg("source", STRING, "", "inplane-1, inplane-2, inplane-trim, "
                        "inplane-return, inplane-return-close or outofplane"), _r("epoch_s", "s", "its epoch"),
                    _r("dv_r", "m/s"), _r("dv_t", "m/s"), _r("dv_n", "m/s"))
TELECOMMANDS_ACCEPTED = _e(2, "TELECOMMANDS_ACCEPTED", _AH, "telecommand set accepted: {changed}", "a new telecommand set taken into force",
                           Arg("changed", STRING, "", "the telecommands it changed, name=value"))
TELECOMMANDS_REFUSED = _e(3, "TELECOMMANDS_REFUSED", _WH, "telecommand set refused (the previous set stays in force): {problems}",
                          "a telecommand set refused whole (tc_refused_count incremented)", Arg("problems", STRING, "", "every reason"))
GROUND_MANEUVER_ANNOUNCED = _e(4, "GROUND_MANEUVER_ANNOUNCED", _A, "{satellite}'s ground maneuver {count} announced for {epoch_s:.1f} s: "
                               "dv RTN ({dv_r:+.5f}, {dv_t:+.5f}, {dv_n:+.5f}) m/s", "an a-priori ground maneuver taken into the filter (Eq. 24)",
                               Arg("satellite", STRING, "", "leader or chaser"), Arg("count", INTEGER, "", "its sequence number"),
                               _r("epoch_s", "s"), _r("dv_r", "m/s"), _r("dv_t", "m/s"), _r("dv_n", "m/s"))
GROUND_MANEUVER_REFUSED = _e(5, "GROUND_MANEUVER_REFUSED", _W, "{satellite}'s ground maneuver {count} refused: not finite or 10 m/s and "
                             "more", "an announced ground maneuver with unusable values (once per sequence number; APRIORI_INVALID flag)",
                             Arg("satellite", STRING, "", "leader or chaser"), Arg("count", INTEGER, "", "its sequence number"))

FILTER_STARTED = _e(10, "FILTER_STARTED", _AH, "relative navigation filter started from the raw solutions",
                    "the filter initialised (Eq. 23) from the first consistent pair of solutions")
FILTER_REINITIALIZED = _e(11, "FILTER_REINITIALIZED", _WH, "relative navigation filter re-initialised: {reason}",
                          "the filter restarted, or marked to restart at the next consistent pair (FILTER_REINITIALIZED flag)", _REASON)
MEASUREMENTS_REJECTED = _e(12, "MEASUREMENTS_REJECTED", _W, "measurements rejected by the innovation gate: a rejection run begins",
                           "the first epoch of a run of epochs with rejected measurements (MEASUREMENT_REJECTED flag)")
MEASUREMENTS_ACCEPTED = _e(13, "MEASUREMENTS_ACCEPTED", _A, "measurements accepted again after a rejection run of {duration_s:.0f} s",
                           "a rejection run ended by a full measurement accepted", _r("duration_s", "s", "since the run began"))
REINIT_UNCONFIRMED = _e(14, "REINIT_UNCONFIRMED", _W, "measurements rejected for {epochs} epochs: re-initialisation waits for the raw "
                        "solutions to agree", "the rejection run reached max_rejected_epochs (REINIT_UNCONFIRMED flag from here)",
                        Arg("epochs", INTEGER, "", "epochs of the run"))
NAV_GAP_BEGAN = _e(15, "NAV_GAP_BEGAN", _W, "chaser navigation gap begins: {reason}", "the chaser's own solution not usable", _REASON)
NAV_GAP_ENDED = _e(16, "NAV_GAP_ENDED", _A, "chaser navigation gap ended after {duration_s:.0f} s", "the chaser's solution usable again",
                   _r("duration_s", "s"))
ISL_GAP_BEGAN = _e(17, "ISL_GAP_BEGAN", _W, "ISL gap begins (the leader's solution): {reason}", "the leader's solution over the ISL not usable",
                   _REASON)
ISL_GAP_ENDED = _e(18, "ISL_GAP_ENDED", _A, "ISL gap ended after {duration_s:.0f} s", "the leader's solution usable again", _r("duration_s", "s"))
SAFETY_ALARM_RAISED = _e(19, "SAFETY_ALARM_RAISED", _WH, "passive-safety alarm: minimum R/N separation {min_rn_m:.2f} m below {threshold_m:.2f} m",
                         "Eq. (56) below tc_safety_threshold (safety_alarm true)", _r("min_rn_m", "m"), _r("threshold_m", "m"))
SAFETY_ALARM_CLEARED = _e(20, "SAFETY_ALARM_CLEARED", _A, "passive-safety alarm cleared: minimum R/N separation {min_rn_m:.1f} m",
                          "Eq. (56) back above the threshold", _r("min_rn_m", "m"))

PAIR_PLANNED = _e(30, "PAIR_PLANNED", _A, "{kind} pair planned: M1 at {t1_s:.1f} s, M2 at {t2_s:.1f} s", "a pair of along-track burns placed "
                  "(Eq. 30; a reaction's or a closing pair's slot)", _S, _r("t1_s", "s"), _r("t2_s", "s"))
PAIR_POSTPONED = _e(31, "PAIR_POSTPONED", _W, "{kind} pair postponed by {orbits} orbit(s) ({reason}): M1 {t1_old_s:.1f} s -> {t1_s:.1f} s",
                    "a planned pair moved by whole orbits (EXCLUSION_POSTPONED flag)", _S, Arg("orbits", INTEGER, "", "whole orbits"),
                    _REASON, _r("t1_old_s", "s"), _r("t1_s", "s"))
PAIR_REFUSED = _e(32, "PAIR_REFUSED", _WH, "{kind} pair refused ({reason}): M1 {dv1_m_s:+.5f} m/s, M2 {dv2_m_s:+.5f} m/s", "a pair's burns "
                  "refused by the gate: beyond max_dv (COMMAND_TOO_LARGE) or lowering the Eq. (56) separation under an alarm (SAFETY_INHIBIT)",
                  _S, _REASON, _r("dv1_m_s", "m/s", "M1, along-track"), _r("dv2_m_s", "m/s", "M2 as planned, along-track"))
PAIR_REPLACED = _e(46, "PAIR_REPLACED", _W, "{kind} pair planned for M1 at {t1_s:.1f} s replaced by a reaction pair", "a pair not "
                   "started, given up for the reaction to a ground maneuver", _S, _r("t1_s", "s"))
SECOND_MOVED = _e(33, "SECOND_MOVED", _W, "M2 of the {kind} pair moved: {t2_old_s:.1f} s -> {t2_s:.1f} s ({reason})", "M2's slot moved by "
                  "whole orbits (SECOND_MOVED flag)", _S, _REASON, _r("t2_old_s", "s"), _r("t2_s", "s"))
SECOND_FROM_PREDICTION = _e(34, "SECOND_FROM_PREDICTION", _W, "M2 of the {kind} pair commanded from the prediction: no fresh usable "
                            "estimate by half the lead time", "Eq. (44) on the estimate predicted to t_M2 (SECOND_FROM_PREDICTION flag)", _S)
SECOND_PLANNED = _e(35, "SECOND_PLANNED", _WH, "M2 of the {kind} pair commanded as planned with M1 ({reason})", "Eq. (29)'s M2: the filter "
                    "lost since M1, or Eq. (44) beyond max_dv (SECOND_PLANNED flag)", _S, _REASON)
REACTION_PLANNED = _e(36, "REACTION_PLANNED", _AH, "Da {deviation_m:+.2f} m off the plan ({sigmas:.1f} sigma) after the event at "
                      "{t_event_s:.1f} s: a reaction pair planned", "a ground maneuver's (or a filter start's) Da deviation beyond "
                      "3 sigma (REACTION_PLANNED flag)", _r("deviation_m", "m", "estimated Da minus the plan's"),
                      _r("sigmas", "1", "the deviation in 1-sigma of Da"), _r("t_event_s", "s", "the ground maneuver or the filter start"))
REACTION_DECLINED = _e(37, "REACTION_DECLINED", _W, "no reaction to Da {deviation_m:+.2f} m off the plan after the event at "
                       "{t_event_s:.1f} s: {reason}", "a significant Da deviation left to the regular cycle", _REASON,
                       _r("deviation_m", "m"), _r("t_event_s", "s"))
CYCLE_SKIPPED = _e(38, "CYCLE_SKIPPED", _W, "in-plane cycle skipped ({reason}): the next from {t_next_s:.1f} s", "no pair this cycle",
                   _REASON, _r("t_next_s", "s", "start of the next cycle"))
CYCLE_ADVANCED = _e(39, "CYCLE_ADVANCED", _A, "in-plane cycle brought forward from {t_old_s:.1f} s to {t_new_s:.1f} s, before the ground "
                    "maneuver at {t_ground_s:.1f} s", "a cycle started ahead of an announced ground maneuver (option)",
                    _r("t_old_s", "s"), _r("t_new_s", "s"), _r("t_ground_s", "s"))
CONTROL_ABORTED = _e(40, "CONTROL_ABORTED", _W, "{machine} control aborted in {phase}: the estimate not usable", "a phase that needs the "
                     "estimate left for OFF (CONTROL_ABORTED flag)", Arg("machine", STRING, "", "in-plane or out-of-plane"),
                     Arg("phase", STRING, "", "the phase left"))
CONTROL_DISABLED = _e(41, "CONTROL_DISABLED", _A, "{machine} control disabled by telecommand in {phase}", "a machine sent to OFF by the "
                      "telecommands", Arg("machine", STRING, "", "in-plane or out-of-plane"), Arg("phase", STRING, "", "the phase left"))
TRIM_SCHEDULED = _e(42, "TRIM_SCHEDULED", _A, "{what} scheduled for {t_s:.1f} s", "a trim, a return check or a return's closing trim "
                    "placed (option)", Arg("what", STRING, "", "trim, trim after a ground maneuver, return check, return closing"),
                    _r("t_s", "s"))
TRIM_DROPPED = _e(43, "TRIM_DROPPED", _W, "{what} at {t_s:.1f} s dropped: {reason}", "a trim or a return check not made", Arg("what", STRING),
                  _r("t_s", "s"), _REASON)
RETURN_CHECKED = _e(44, "RETURN_CHECKED", Severity.DIAGNOSTIC, "Du {offset_m:+.2f} m off the regular line half an orbit after M2",
                    "the return check (option, N >= 6): a return beyond 10 m", _r("offset_m", "m"))
RETURN_CLOSING_POSTPONED = _e(45, "RETURN_CLOSING_POSTPONED", _W, "return's closing trim moved by whole orbits out of an exclusion window: "
                              "{t_old_s:.1f} s -> {t_s:.1f} s", "EXCLUSION_POSTPONED flag", _r("t_old_s", "s"), _r("t_s", "s"))
OOP_PLANNED = _e(50, "OOP_PLANNED", _A, "cross-track maneuver planned at {t_s:.1f} s for dDi {ddi_m:.1f} m", "Di out of tolerance: the "
                 "maneuver at u_M (Eq. 25)", _r("t_s", "s"), _r("ddi_m", "m", "|Di^man - Di|"))
OOP_POSTPONED = _e(51, "OOP_POSTPONED", _W, "cross-track maneuver {reason}", "exclusion windows over its slots (EXCLUSION_POSTPONED flag)",
                   _REASON)
OOP_DROPPED = _e(52, "OOP_DROPPED", _W, "cross-track maneuver at {t_s:.1f} s dropped: {reason}", "back to monitoring", _r("t_s", "s"), _REASON)
TIME_INVALID = _e(60, "TIME_INVALID", _WH, "update time {t_s} not finite or not after the last one: nothing done", "TIME_INVALID flag",
                  _r("t_s", "s"))
INTERNAL_ERROR = _e(61, "INTERNAL_ERROR", Severity.FATAL, "internal error at this update, nothing commanded: {what}", "INTERNAL_ERROR flag",
                    Arg("what", STRING))

EVENT_TYPES: tuple[EventType, ...] = tuple(sorted((v for v in dict(globals()).values() if isinstance(v, EventType)), key=lambda e: e.id))
"""Every event type of the flight software (the declarations above), by id."""
BY_NAME = {e.name: e for e in EVENT_TYPES}


@dataclass
class Watch:
    """What the flight software remembers to report a condition once when it begins and once when it ends."""

    nav_gap_since_s: float = math.nan
    """Start of the chaser's navigation gap in progress (s); NaN: none."""
    isl_gap_since_s: float = math.nan
    """Start of the ISL gap (the leader's solution) in progress (s); NaN: none."""
    rejecting_since_s: float = math.nan
    """Start of the rejection run in progress (s); NaN: none."""
    refused_announcements: set = field(default_factory=set)
    """The a-priori ground maneuvers (by leader, count) already refused."""


def watch_gap(since_s: float, t_s: float, reason: str, began: EventType, ended: EventType, emit: Callable[..., None]) -> float:
    """A gap's start (s; NaN: none) after the update at ``t_s``: begun when ``reason`` says why the data are
    not usable (event ``began``), ended when it is empty again (event ``ended``, with its duration)."""
    if reason:
        if math.isnan(since_s):
            emit(began, reason)
            return t_s
        return since_s
    if not math.isnan(since_s):
        emit(ended, t_s - since_s)
    return math.nan


__all__ = ["EVENT_TYPES", "BY_NAME", "FMI_STATUS", "LOG_CATEGORY", "LOG_CATEGORY_DESCRIPTION", "Event", "EventType", "Severity", "Watch",
           "event_line", "watch_gap"]
