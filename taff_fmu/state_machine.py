"""Finite state machines of the in-plane and out-of-plane control sequences (Fig. 5).

The paper gives the GRAFCET chart without its text; the phases (:mod:`taff_fmu.inplane_state`,
and the out-of-plane ones below) and the transitions (:mod:`taff_fmu.transitions`, whose rows
docs/taff.md's state tables and diagrams are generated from) are this implementation's
definition.  A phase's action runs at every 10 s update while it is active; a transition fires
only from the active phase.  Each machine runs by one dispatch (``match`` on its phase); the
planners are pure functions (:mod:`taff_fmu.inplane_planning`).

A pair of along-track burns is one maneuver: the first (M1) raises Da by metres (Eq. 29) and
only the second (M2, Eq. 44) takes it back; an M1 left alone makes Du drift by 3 pi Da per
orbit without bound.  So "usable" (converged, fresh, no rejection) and the telecommands gate
the *start* of a pair, never its completion: once M1 is commanded, M2 is commanded at its
epoch whatever happens in between.  Any other state returns to OFF (0) when in-plane control
is disabled by telecommand, and the states that need the estimate (PLAN, FIRST_PENDING,
TRIM_PENDING, out-of-plane PENDING) abort to OFF when it is not usable -- no pair, trim or
cross-track maneuver is ever started from such an estimate.

SECOND_PENDING and a return's closing trim ignore "not usable" and a telecommand disabling in-plane
control (the machine goes to OFF after M2 is commanded); under a passive-safety alarm (Eq. 56) M2
is not inhibited: the pair was admitted as a whole (M1 and its planned M2 together must not lower
the Eq. 56 separation) and the along-track drift an M1 alone leaves is the hazard (docs/taff.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import NamedTuple

import numpy as np

from . import events as ev
from .control import out_of_plane_maneuver
from .drift import DriftEstimator
from .guidance import CycleGuidance, plan_cycle
from .inplane_planning import (MAX_DELAY_ORBITS, REACTION_HORIZON_MIN_ORBITS, DriftModel, Due, Gate, ade_after_along_track_burns_m,
                               burns_worsen_safety, da_for_du_target_m, delay_by_orbits, expected_ade_m, gate,
                               in_exclusion_window, lead_time, next_epoch_at_latitude_mod_pi_s, next_epoch_at_latitude_s, pair_blocked,
                               pair_burns, pair_clear, past_window, points_clear, reaction_burns, regular_du_line_m, regular_first_slot,
                               second_burn, trim_for_du, within_size_limit)
from .inplane_state import (PHASES, Complete, Cycle, DuPlan, FirstPending, Latches, Off, Pair, PairKind, Phase, Plan,
                            ReturnCheck, ReturnClosing, SecondPending, TrimPending, WaitCycle, phase, trim_epoch_s)
from .interface import Flag, InPlaneState, OutOfPlaneState
from .observer import RelativeNavigationFilter
from .roe import DA, DEX, DEY, DIX, DIY, DU
from .telecommands import Telecommands

TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class ManeuverCommand:
    """An impulsive maneuver for the chaser's thrusters: epoch (s), RTN dv (m/s), and its origin."""

    epoch_s: float
    dv_rtn_m_s: tuple[float, float, float]
    source: str


class ControlContext(NamedTuple):
    """What the state machines see at one update (immutable; a named tuple: formed at every update)."""

    t_s: float
    estimate_usable: bool
    fresh_measurement: bool
    """The estimate was updated with a valid measurement at this very update (commands need it)."""
    filt: RelativeNavigationFilter
    tc: Telecommands
    safety_alarm: bool
    max_dv_m_s: float
    filter_reset: bool = False
    """The filter was found lost and re-initialised (or marked for it) at this update."""


def _flag_property(bit: int, doc: str) -> property:
    """A boolean side result kept as its bit of :attr:`StepEvents.flags`."""
    def get(self) -> bool:
        return bool(self.flags & bit)

    def set_(self, raised: bool) -> None:
        self.flags = self.flags | bit if raised else self.flags & ~bit
    return property(get, set_, doc=doc)


class StepEvents:
    """Side results of one update: the flight software's flags (:attr:`flags`, bits of ``nav_flags``; each
    also a boolean attribute) and the events raised (:mod:`taff_fmu.events`)."""

    __slots__ = ("flags", "t_s", "raised")

    inhibited_by_safety = _flag_property(int(Flag.SAFETY_INHIBIT), "A burn inhibited by the passive-safety alarm (Eq. 56).")
    postponed_by_exclusion = _flag_property(int(Flag.EXCLUSION_POSTPONED), "A maneuver moved out of an exclusion window or past a ground maneuver.")
    refused_too_large = _flag_property(int(Flag.COMMAND_TOO_LARGE), "A burn beyond max_dv.")
    aborted = _flag_property(int(Flag.CONTROL_ABORTED), "A phase aborted or a command missed.")
    second_moved = _flag_property(int(Flag.SECOND_MOVED), "M2's slot fell in an exclusion window: moved by whole orbits, Da^t re-aimed.")
    second_from_prediction = _flag_property(int(Flag.SECOND_FROM_PREDICTION),
                                            "M2 commanded without a fresh usable estimate: Eq. (44) on the estimate predicted to t_M2.")
    second_planned = _flag_property(int(Flag.SECOND_PLANNED),
                                    "M2 commanded as the burn planned with M1 (Eq. 29): filter lost since M1, or Eq. (44) beyond the gate.")
    reaction_planned = _flag_property(int(Flag.REACTION_PLANNED), "A ground maneuver's (or a start of the filter's) Da deviation beyond "
                                      "the noise: a correction pair planned at once.")

    def __init__(self, t_s: float = math.nan, raised: list | None = None, **flags: bool) -> None:
        self.flags = 0
        """The side results' bits (``taff_fmu.interface.Flag``, plain int)."""
        self.t_s = t_s
        """The update's time (s), the time of the events raised."""
        self.raised = [] if raised is None else raised
        """The events raised at this update (:class:`taff_fmu.events.Event`), in order."""
        if flags:
            for name, value in flags.items():
                setattr(self, name, value)

    def emit(self, kind: ev.EventType, *args) -> None:
        """Raise an event of type ``kind`` with these arguments (in its declared order)."""
        self.raised.append(ev.Event(self.t_s, kind, args))

    def refused(self, verdict: Gate) -> str:
        """Raise the flag of a gate's refusal; returns why, for its event."""
        if verdict is Gate.TOO_LARGE:
            self.refused_too_large = True
        elif verdict is Gate.SAFETY:
            self.inhibited_by_safety = True
        return GATE_REASON.get(verdict, str(verdict))


GATE_REASON = {Gate.TOO_LARGE: "beyond max_dv", Gate.SAFETY: "would lower the Eq. (56) separation under the safety alarm"}
"""Why the gate refused burns, as the events say it."""


TRIM_SPACING_ORBITS = 5.0
"""Trims are spaced by about this many orbits (N = 15: two; N = 3: one, in the middle)."""


def trims_per_period(span_s: float, orbit_s: float) -> int:
    """Number of trims between the second maneuver and the end of the period (at least one)."""
    return max(1, int(span_s / (TRIM_SPACING_ORBITS * orbit_s)))


RETURN_MIN_PERIOD_ORBITS = 6
"""A return (two trims) follows a pair only at control periods of at least this many orbits, where
Eq. (43) would spread a Du offset over the whole period (at N = 3 the next pair comes first)."""
ADVANCE_CLEAR_ORBITS = 1.5
"""A cycle brought forward before an announced ground maneuver starts this many orbits (and two lead
times) before it: M1 at most an orbit after the cycle's start (Eq. 30), M2 half an orbit later."""
ADVANCE_AFTER_ORBITS = 4.0
"""A regular cycle due less than this many orbits after an announced ground maneuver is brought
forward: later than that, the reaction (REACTION_CLOSING_MIN_ORBITS left in the period) fits first."""
RETURN_CHECK_ORBITS = 0.5
"""The Du offset from the regular line is checked this long after the second maneuver (orbits):
at u_M2 + pi, the filter has taken in M2 (measured at N = 15: 0.5 gives 18.4 m along-track std,
1.0 gives 19.4 m with a one-orbit horizon)."""
RETURN_HORIZON_ORBITS = 1
"""A return brings Du back onto the regular line over this many whole orbits: its two trims then
fall at the same argument of latitude, and their a De changes (Eq. 24) cancel (measured at N = 15:
one orbit 18.4 m, 125.7 mm/s; two orbits 19.0 m, 113.2 mm/s)."""
RETURN_MIN_DEVIATION_M = 10.0
"""No return for a Du offset below this (m): 3 sigma of the estimate's aDu (1.1-1.4 m RMS: 4 m)
and the offset a pair's Da error of 0.5 m (the largest after a regular pair) leaves half an orbit
after M2, (3/2) pi x 0.5 = 2.4 m, together 6.4 m; measured at N = 15, 5 m instead of 10 m gives
two returns more for 0.2 m less along-track std."""


def announced_ground_epochs_s(filt: RelativeNavigationFilter) -> tuple[float, ...]:
    """Epochs of the ground maneuvers the filter holds as announced and not yet applied (s)."""
    return tuple(m.epoch_s for m in filt.pending if not m.own)


REACTION_SIGMA = 3.0
"""A Da deviation from the plan larger than this many 1-sigma of the estimate's Da is not noise (docs/taff.md)."""
REACTION_MAX_DEVIATION_M = 15.0
"""The largest Da deviation a reaction answers (m): 5.8 sigma of the Da step the paper's 2 % execution
error of 5 cm/s on both satellites gives (2.6 m).  Beyond, the deviation is not an execution error but
an estimate gone wrong (a maneuver applied that was not executed, or the reverse): no reaction."""
REACTION_RESTART_MAX_ORBITS = 5
"""A reaction that cannot be closed within the period (the regular cycle due soon) restarts the cycle
only for periods up to this many orbits; beyond, the regular pair comes as planned (docs/taff.md)."""
REACTION_CLOSING_MIN_ORBITS = 3.5
"""A reaction is closed within the period when at least this much of it is left (reaction pair,
closing pair and 1.5 orbits) (orbits)."""


def da_deviation_significant(*, da_est_m: float, da_plan_m: float, sigma_da_m: float, k_sigma: float = REACTION_SIGMA) -> bool:
    """True when the estimated Da departs from the Da the plan in force expects by more than k_sigma sigma_Da (m).

    The plan's Da is where its last burn put Da (Eq. 44, or a trim); besides an unknown
    execution error, the estimate departs from it only by the errors the filter's covariance
    already holds (its own noise, the 2 % execution error of the plan's burns added through
    Eq. 24, the process noise standing for drag), so under "no disturbance" the deviation is
    within k_sigma of sigma_Da with the normal probability (0.27 % per independent look at 3).
    A deviation that passes this test also exceeds the Da the Du window tolerates (docs/taff.md).
    """
    return abs(da_est_m - da_plan_m) > k_sigma * sigma_da_m


def cycle_guidance(ctx: ControlContext, *, da_rate_m_s: float = 0.0, compensate_drift: bool = False, paper_du_law: bool = False) -> CycleGuidance:
    """The guidance of a control cycle from the telecommands and the filter's orbit (:func:`plan_cycle`, Eqs. 20-22, 31, 34-38)."""
    f = ctx.filt
    return plan_cycle(roe_nominal_m=np.asarray(ctx.tc.roe_nominal_m, dtype=float), n_orbits=ctx.tc.control_period_orbits, n_rad_s=f.n_rad_s,
                      a_m=f.a_m, i_rad=f.i_rad, da_rate_m_s=da_rate_m_s, compensate_drift=compensate_drift, paper_du_law=paper_du_law)


def _command(epoch_s: float, dv: np.ndarray, source: str) -> ManeuverCommand:
    return ManeuverCommand(epoch_s, (float(dv[0]), float(dv[1]), float(dv[2])), source)


def _check_and_command(ctx: ControlContext, events: StepEvents, epoch_s: float, dv: np.ndarray, source: str,
                       dropped: tuple[ev.EventType, tuple]) -> ManeuverCommand | None:
    """The gate of a single burn (trim, out-of-plane): size limit and the passive-safety inhibition (Eq. 56);
    refused, the burn is dropped: the event ``dropped`` (its type, the arguments before the epoch and the reason)."""
    verdict = gate(ctx, ((epoch_s, dv),))
    if verdict is not Gate.PASS:
        kind, first_args = dropped
        events.emit(kind, *first_args, epoch_s, f"refused, {events.refused(verdict)}")
        return None
    return _command(epoch_s, dv, source)


LATEST_COMMAND_LEAD_FRACTION = 0.25
"""A command is issued no later than this share of the lead time before its epoch (later, the
burn, which starts half its length before the epoch, may not be executable)."""
SECOND_LAST_CALL_LEAD_FRACTION = 0.5
"""M2 waits for a fresh, usable estimate until this share of the lead time is left, then is
commanded from the prediction: issued then, it reaches the thrusters one 10 s step later, half
the lead time less 10 s before its epoch, room for a burn (centred on the epoch) of the lead
time less 20 s (580 s for 600 s: 17 mm/s at 40 mN on 1340 kg; the pairs' burns stay below 8 mm/s)."""

_PROTECTED = (SecondPending, ReturnClosing)
"""Phases stepped whatever the estimate and the telecommands (a pair's M2, a return's closing trim)."""
_NEED_ESTIMATE = (Plan, FirstPending, TrimPending, ReturnCheck)
"""Phases that abort to OFF when the estimate is not usable."""
_REACTION_FROM = (Off, WaitCycle, Plan, FirstPending, TrimPending, ReturnCheck)
"""Phases a reaction pair may replace (no pair of either kind in progress)."""
_TRIM_NAME = {TrimPending: "trim", ReturnCheck: "return check"}
"""What the events call the burn or check a state-6 phase waits for."""


class _Phased:
    """What a machine with a ``phase`` reports: ``state``, the phase's output code (``fsm_inplane_state``,
    ``fsm_outofplane_state``), and ``busy`` (the other machine waits)."""

    @property
    def state(self) -> InPlaneState | OutOfPlaneState:
        return self.phase.code

    @property
    def busy(self) -> bool:
        return self.phase.busy


@dataclass
class InPlaneStateMachine(_Phased):
    """In-plane control sequence: a pair of along-track maneuvers per control period.

    Its phase (:mod:`taff_fmu.inplane_state`) carries the data of the step it is in; the cycle's
    schedule, the Du plan in force, the latches, the guidance and the drift estimate outlive it.
    The planners are :mod:`taff_fmu.inplane_planning`'s.
    """

    phase: Phase = field(default_factory=Off)
    cycle: Cycle = field(default_factory=Cycle)
    plan: DuPlan = field(default_factory=DuPlan)
    """The Du plan in force."""
    latches: Latches = field(default_factory=Latches)
    guidance: CycleGuidance | None = None
    drift: DriftEstimator = field(default_factory=DriftEstimator)
    """On-board estimate of the slow drift of Da (differential drag), fed the Du residual of each cycle."""

    # -- what the outputs and the tests read (and ``state``, ``busy``) ----------------------------------
    @property
    def protected(self) -> bool:
        """A pair's M2 or a return's closing trim is pending: stepped whatever the estimate (even without one)."""
        return isinstance(self.phase, _PROTECTED)

    @property
    def pair(self) -> Pair | None:
        """The pair planned or in progress (states 3-5), else None."""
        return getattr(self.phase, "pair", None)

    @property
    def t2_s(self) -> float:
        """Epoch of the pair's second maneuver (s); NaN without a pair."""
        return self.pair.t2_s if self.pair is not None else math.nan

    @property
    def da_target_m(self) -> float:
        """Da^t of the pair in progress (m); NaN without one."""
        return self.pair.da_target_m if self.pair is not None else math.nan

    @property
    def dv2_planned_m_s(self) -> float:
        """M2 as planned with M1 (m/s); NaN without a pair."""
        return self.pair.dv2_planned_m_s if self.pair is not None else math.nan

    @property
    def t_trim_s(self) -> float:
        """Epoch of the pending state-6 burn or check (s); NaN in another phase."""
        return trim_epoch_s(self.phase)

    @property
    def t_next_cycle_s(self) -> float:
        return self.cycle.t_next_cycle_s

    @property
    def reaction_handled_s(self) -> float:
        return self.latches.reaction_handled_s

    @property
    def da_drift_rate_m_s(self) -> float:
        """The drift estimator's Da drift rate (m/s)."""
        return self.drift.da_rate_m_s

    def _drift_model(self, ctx: ControlContext) -> DriftModel:
        return DriftModel(self.guidance, self.da_drift_rate_m_s, ctx.filt.n_rad_s)

    def _guidance(self, ctx: ControlContext) -> CycleGuidance:
        return cycle_guidance(ctx, da_rate_m_s=self.da_drift_rate_m_s, compensate_drift=ctx.tc.drift_compensation, paper_du_law=ctx.tc.paper_du_law)

    # -- the dispatch ------------------------------------------------------------------------------------
    def step(self, ctx: ControlContext, events: StepEvents, *, other_busy: bool) -> ManeuverCommand | None:
        """One update: the protected phases, then the pre-emptions (disabled, estimate not usable, a
        reaction due), then the phase's own action and transitions."""
        phase = self.phase
        if isinstance(phase, SecondPending):
            return self._complete_pair(ctx, events, phase.pair)  # whatever the estimate and the telecommands
        if isinstance(phase, ReturnClosing):
            return self._close_return(ctx, events, phase)  # whatever the estimate and the telecommands
        if self._to_off(ctx, events, phase):
            return None
        if self._reaction_due(ctx, events, other_busy=other_busy):
            self._plan_reaction(ctx, events)
            return None
        if isinstance(phase, (WaitCycle, TrimPending, ReturnCheck)) and ctx.tc.midcycle_trim:
            self._advance_before_ground_maneuver(ctx, events)
        match self.phase:
            case Off():
                if ctx.estimate_usable:
                    self.phase = Plan()
            case WaitCycle():
                self._wait_cycle(ctx, events)
            case Plan():
                if not other_busy:
                    self._plan(ctx, events)
            case FirstPending(pair=pair):
                return self._first_pending(ctx, events, pair)
            case Complete(pair=pair):
                if ctx.t_s > pair.t2_s:
                    self._finish_cycle(ctx, events, pair)
            case TrimPending() | ReturnCheck():
                return self._trim_pending(ctx, events)
            case _:  # unknown phase: fall back to the safe one
                self.phase = Off()
        return None

    def _to_off(self, ctx: ControlContext, events: StepEvents, phase: Phase) -> bool:
        """The pre-emptions to OFF: in-plane control disabled (a reaction, and its horizon for the next plan,
        ends here too), or a phase that needs the estimate without a usable one (aborted)."""
        if not ctx.tc.inplane_enabled:
            if not isinstance(phase, Off):
                events.emit(ev.CONTROL_DISABLED, "in-plane", type(phase).__name__)
            self.phase, self.cycle = Off(), replace(self.cycle, m1_earliest_s=-math.inf)
            return True
        if isinstance(phase, _NEED_ESTIMATE) and not ctx.estimate_usable:
            events.aborted = True
            events.emit(ev.CONTROL_ABORTED, "in-plane", type(phase).__name__)
            self.phase = Off()
            return True
        return False

    # -- states 1-3: the cycle and its pair ----------------------------------------------------------
    def _wait_cycle(self, ctx: ControlContext, events: StepEvents) -> None:
        """State 1: the next cycle starts (-> 2, or 0 without a usable estimate); before it, with the
        trim, a ground maneuver inside the period brings a trim (-> 6)."""
        if ctx.t_s >= self.cycle.t_next_cycle_s:
            self.phase = Plan() if ctx.estimate_usable else Off()
        elif ctx.tc.midcycle_trim:
            self._trim_after_ground_maneuver(ctx, events)

    def _plan(self, ctx: ControlContext, events: StepEvents) -> None:
        """State 2 -> 3: guidance of the cycle, location of the first maneuver (Eq. 30), exclusion windows.

        After a reaction pair the first maneuver is not before ``cycle.m1_earliest_s``: the end
        of the reaction's horizon, where its M2 aimed Du (Eq. 19)."""
        f = ctx.filt
        self.guidance = g = self._guidance(ctx)
        t1, u1 = regular_first_slot(g, f.x_m, t_s=ctx.t_s, u_rad=f.u_rad, n_rad_s=f.n_rad_s, lead_s=ctx.tc.cmd_lead_time_s,
                                    m1_earliest_s=self.cycle.m1_earliest_s)
        orbit = TWO_PI / f.n_rad_s
        self.cycle = replace(self.cycle, m1_earliest_s=-math.inf)
        self.phase = FirstPending(Pair(PairKind.REGULAR, t1, t1 + 0.5 * orbit, u1))
        events.emit(ev.PAIR_PLANNED, "regular", t1, t1 + 0.5 * orbit)
        self._keep_pair_clear(ctx, events)

    def _keep_pair_clear(self, ctx: ControlContext, events: StepEvents) -> bool:
        """States 2-3: move the planned pair by whole orbits off the exclusion windows and the announced
        ground maneuvers (``pair_blocked``); both may be telecommanded or announced after the plan.
        False (-> 1, one orbit later) when no slot is free within MAX_DELAY_ORBITS."""
        f = ctx.filt
        pair = self.phase.pair
        orbit = TWO_PI / f.n_rad_s
        windows = ctx.tc.exclusion_windows_s()
        placed = delay_by_orbits((pair.t1_s, pair.t2_s), orbit_s=orbit, skip=pair_clear(
            lead_s=ctx.tc.cmd_lead_time_s, windows=windows, ground_epochs_s=announced_ground_epochs_s(f)))
        if placed is None:
            events.postponed_by_exclusion = True
            self.cycle = replace(self.cycle, t_next_cycle_s=ctx.t_s + orbit)
            self.phase = WaitCycle()
            events.emit(ev.CYCLE_SKIPPED, f"no slot for the {pair.kind.name.lower()} pair clear of the exclusion windows and ground "
                        f"maneuvers within {MAX_DELAY_ORBITS} orbits", self.cycle.t_next_cycle_s)
            return False
        if placed[0] != pair.t1_s:
            events.postponed_by_exclusion = True
            self.phase = FirstPending(replace(pair, t1_s=placed[0], t2_s=placed[1]))
            in_window = pair_blocked(pair.t1_s, pair.t2_s, lead_s=ctx.tc.cmd_lead_time_s, windows=windows, ground_epochs_s=())
            events.emit(ev.PAIR_POSTPONED, pair.kind.name.lower(), round((placed[0] - pair.t1_s) / orbit),
                        "exclusion window" if in_window else "announced ground maneuver", pair.t1_s, placed[0])
        return True

    def _first_pending(self, ctx: ControlContext, events: StepEvents, pair: Pair) -> ManeuverCommand | None:
        """State 3 -> 4: the pair kept clear, M1 commanded from a lead time before t_M1 on an update with
        fresh data; none before a quarter of the lead time is left: the cycle is skipped (-> 1)."""
        if not self._keep_pair_clear(ctx, events):
            return None
        pair = self.phase.pair
        due = lead_time(ctx.t_s, pair.t1_s, lead_s=ctx.tc.cmd_lead_time_s, ready=ctx.fresh_measurement,
                        last_call_fraction=LATEST_COMMAND_LEAD_FRACTION, anyway=False)
        if due is Due.DUE:
            match pair.kind:
                case PairKind.REACTION:
                    return self._first_reaction(ctx, events, pair)
                case PairKind.CLOSING:
                    return self._first_closing(ctx, events, pair)
            return self._first(ctx, events, pair)
        if due is Due.MISSED:
            events.aborted = True
            self._skip_cycle(ctx, events, f"no fresh data for the {pair.kind.name.lower()} pair's M1 by a quarter of the lead time")
        return None

    def _first(self, ctx: ControlContext, events: StepEvents, pair: Pair) -> ManeuverCommand | None:
        """State 3 -> 4: the first maneuver of the pair from the estimate predicted to t_M1, Eqs. (29), (43)
        (:func:`~taff_fmu.inplane_planning.pair_burns`); refused by the gate: the cycle is skipped (-> 1)."""
        f = ctx.filt
        x1 = f.predict(pair.t1_s)
        plan = self.plan
        if plan.from_reaction:
            self.plan = replace(plan, from_reaction=False)
        else:
            self.drift.learn(du_now_m=float(x1[DU]), t_now_s=pair.t1_s, du_target_m=plan.du_target_m, plan_t_start_s=plan.t_start_s,
                             plan_t_end_s=plan.t_end_s, plan_other_m=plan.other_m, plan_j2_m=plan.j2_m, n_rad_s=f.n_rad_s,
                             t_last_external_maneuver_s=f.t_last_external_maneuver_s)
        g = self.guidance = self._guidance(ctx)
        dde = g.ade_desired_m - np.array((x1[DEX], x1[DEY]))
        da_t, dv1, dv2 = pair_burns(dde, x1, u1_rad=pair.u1_rad, du_target_m=g.adu_target_m, n_orbits=ctx.tc.control_period_orbits,
                                    du_drift_other_m=g.du_drift_other_m, n_rad_s=f.n_rad_s)
        first, second = np.array([0.0, dv1, 0.0]), np.array([0.0, dv2, 0.0])
        verdict = gate(ctx, ((pair.t1_s, first), (pair.t2_s, second)))  # the pair is one maneuver
        if verdict is not Gate.PASS:
            events.emit(ev.PAIR_REFUSED, "regular", events.refused(verdict), dv1, dv2)
            self._skip_cycle(ctx, events, "the pair refused")
            return None
        self.plan = self.plan.with_span(g.adu_target_m, pair.t1_s, pair.t1_s + g.period_s, g.du_drift_other_m, g.du_drift_j2_m)
        self.latches = replace(self.latches, reaction_handled_s=self._event_epoch_s(ctx))  # the pair corrects what the estimate shows now
        self.phase = SecondPending(replace(pair, da_target_m=da_t, dv2_planned_m_s=dv2, filter_lost=False, second_moved=False))
        return _command(pair.t1_s, first, "inplane-1")

    def _skip_cycle(self, ctx: ControlContext, events: StepEvents, reason: str) -> None:
        """A command was refused or inhibited, or missed: no maneuver this cycle, try again one orbit later (-> 1)."""
        self.cycle = replace(self.cycle, t_next_cycle_s=ctx.t_s + TWO_PI / ctx.filt.n_rad_s)
        self.phase = WaitCycle()
        events.emit(ev.CYCLE_SKIPPED, reason, self.cycle.t_next_cycle_s)

    # -- the reaction to a ground maneuver (tc_ground_reaction) -------------------------------
    def _event_epoch_s(self, ctx: ControlContext) -> float:
        """Epoch of the last ground maneuver applied or start of the filter from raw solutions (s)."""
        f = ctx.filt
        return max(f.t_last_external_maneuver_s, f.t_last_jump_s)

    def _plan_da(self, ctx: ControlContext) -> float:
        """The Da the plan in force expects (m): ``plan.da_m``, Da^n before any burn."""
        return self.plan.da_m if math.isfinite(self.plan.da_m) else float(ctx.tc.roe_nominal_m[DA])

    def _da_deviation(self, ctx: ControlContext) -> tuple[float, float]:
        """The estimated Da minus the plan's (m), and the estimate's 1-sigma of Da (m)."""
        f = ctx.filt
        return float(f.x_m[DA]) - self._plan_da(ctx), math.sqrt(float(np.sum(f.sqrt_p_m[DA] ** 2)))

    def _reaction_due(self, ctx: ControlContext, events: StepEvents, *, other_busy: bool) -> bool:
        """States 0-3, 6 -> reaction: a ground maneuver (or start of the filter) not yet answered by a pair,
        a usable estimate with fresh data, and a Da deviation from the plan beyond the noise
        (:func:`da_deviation_significant`).  No pair of either kind is in progress (states 4-5), nor
        a reaction or closing pair planned."""
        if not ctx.tc.ground_reaction or other_busy or not (ctx.estimate_usable and ctx.fresh_measurement):
            return False
        phase = self.phase
        if not isinstance(phase, _REACTION_FROM) or (isinstance(phase, FirstPending) and phase.pair.kind is not PairKind.REGULAR):
            return False
        if not self._event_epoch_s(ctx) > self.latches.reaction_handled_s:
            return False
        f = ctx.filt
        deviation, sigma_da = self._da_deviation(ctx)
        if not da_deviation_significant(da_est_m=float(f.x_m[DA]), da_plan_m=self._plan_da(ctx), sigma_da_m=sigma_da):
            return False
        left = self.plan.t_end_s - ctx.t_s if math.isfinite(self.plan.t_end_s) else 0.0  # of the plan in force
        too_large = abs(deviation) > REACTION_MAX_DEVIATION_M  # not an execution error: the regular cycle
        too_late = ctx.tc.control_period_orbits > REACTION_RESTART_MAX_ORBITS and not left >= REACTION_CLOSING_MIN_ORBITS * TWO_PI / f.n_rad_s
        if too_large or too_late:  # too late: the regular pair, due soon, corrects it
            self.latches = replace(self.latches, reaction_handled_s=self._event_epoch_s(ctx))
            events.emit(ev.REACTION_DECLINED, f"beyond {REACTION_MAX_DEVIATION_M:g} m, not an execution error: the regular cycle corrects it"
                        if too_large else f"less than {REACTION_CLOSING_MIN_ORBITS:g} orbits of the period left: the regular pair corrects it",
                        deviation, self._event_epoch_s(ctx))
            return False
        return True

    def _plan_reaction(self, ctx: ControlContext, events: StepEvents) -> None:
        """Reaction (-> 3): a pair at the first slot, M1 one lead time (and a step) from now, M2 half an orbit
        later, replacing a regular pair or trim not yet started; exclusion windows and announced ground
        maneuvers are kept clear as for any pair (``_keep_pair_clear``)."""
        f = ctx.filt
        orbit = TWO_PI / f.n_rad_s
        t1 = ctx.t_s + ctx.tc.cmd_lead_time_s + 10.0
        u1 = (f.u_rad + f.n_rad_s * (t1 - ctx.t_s)) % TWO_PI
        events.reaction_planned = True
        self._replaced_by_reaction(events)
        self.phase = FirstPending(Pair(PairKind.REACTION, t1, t1 + 0.5 * orbit, u1))
        deviation, sigma_da = self._da_deviation(ctx)
        events.emit(ev.REACTION_PLANNED, deviation, abs(deviation) / sigma_da, self._event_epoch_s(ctx))
        events.emit(ev.PAIR_PLANNED, "reaction", t1, t1 + 0.5 * orbit)
        self._keep_pair_clear(ctx, events)

    def _replaced_by_reaction(self, events: StepEvents) -> None:
        """What a reaction pair replaces, said: a regular pair planned (``PAIR_REPLACED``) or a trim or return
        check pending (``TRIM_DROPPED``)."""
        phase = self.phase
        if isinstance(phase, FirstPending):
            events.emit(ev.PAIR_REPLACED, phase.pair.kind.name.lower(), phase.pair.t1_s)
        elif isinstance(phase, (TrimPending, ReturnCheck)):
            events.emit(ev.TRIM_DROPPED, _TRIM_NAME[type(phase)], trim_epoch_s(phase), "replaced by a reaction pair")

    def _first_reaction(self, ctx: ControlContext, events: StepEvents, pair: Pair) -> ManeuverCommand | None:
        """State 3 -> 4 for a reaction pair (:func:`~taff_fmu.inplane_planning.reaction_burns`, Eqs. 44, 19):
        M1 puts Da back where the plan expects it, the planned M2 re-aims Du at the regular target at the
        next regular first maneuver (or on the regular line at the closing pair); M2 itself is recomputed
        in real time the same way.  The De the ground maneuver left is the next regular pair's (Eq. 30)
        or the closing pair's.  Refused by the gate: no reaction, the regular plan at once (-> 2)."""
        f = ctx.filt
        g = self.guidance = self._guidance(ctx)
        r = reaction_burns(f, g, self.plan, t1_s=pair.t1_s, t2_s=pair.t2_s, u1_rad=pair.u1_rad, da_plan_m=self._plan_da(ctx),
                           t_next_cycle_s=self.cycle.t_next_cycle_s, drift=self._drift_model(ctx))
        self.latches = replace(self.latches, reaction_handled_s=self._event_epoch_s(ctx))
        verdict = gate(ctx, ((pair.t1_s, r.first), (pair.t2_s, r.second)))
        if verdict is not Gate.PASS:
            events.emit(ev.PAIR_REFUSED, "reaction", events.refused(verdict), float(r.first[1]), float(r.second[1]))
            self.phase = Plan()
            return None
        self.plan = replace(self.plan.with_span(r.du_aim_m, pair.t2_s, r.t_end_s, r.other_m, r.j2_m), from_reaction=True)
        orbit = TWO_PI / f.n_rad_s
        self.cycle = replace(self.cycle, m1_earliest_s=r.t_end_s - 0.25 * orbit)  # the regular pair's passage (mod pi) nearest to t_end
        self.phase = SecondPending(replace(pair, da_target_m=r.da2_m, dv2_planned_m_s=float(r.second[1]), closing=r.closing,
                                           filter_lost=False, second_moved=False))
        return _command(pair.t1_s, r.first, "inplane-1")

    def _first_closing(self, ctx: ControlContext, events: StepEvents, pair: Pair) -> ManeuverCommand | None:
        """State 3 -> 4 for the pair closing a reaction: Eq. (29) at its fixed location for the De back to
        the plan's (the part along u_M1), Da^t by Eq. (43) over what is left of the regular period (its
        N the remaining orbits, its target the regular Du^t); then the regular cycle as scheduled.
        Refused by the gate: the regular cycle restarts (-> 2)."""
        f = ctx.filt
        n = f.n_rad_s
        _, _, du_target, t_end, _ = pair.closing
        x1 = f.predict(pair.t1_s)
        dde = expected_ade_m(self.plan, pair.t1_s, n_rad_s=n, a_m=f.a_m, i_rad=f.i_rad) - np.array((x1[DEX], x1[DEY]))
        span = t_end - pair.t1_s
        other, j2 = self._drift_model(ctx).over_m(span)
        da_t, dv1, dv2 = pair_burns(dde, x1, u1_rad=pair.u1_rad, du_target_m=du_target, n_orbits=span * n / TWO_PI, du_drift_other_m=other, n_rad_s=n)
        first, second = np.array([0.0, dv1, 0.0]), np.array([0.0, dv2, 0.0])
        verdict = gate(ctx, ((pair.t1_s, first), (pair.t2_s, second)))
        if verdict is not Gate.PASS:
            events.emit(ev.PAIR_REFUSED, "closing", events.refused(verdict), dv1, dv2)
            self.phase = Plan()
            return None
        self.plan = replace(self.plan.with_span(du_target, pair.t1_s, t_end, other, j2), from_reaction=True)
        self.phase = SecondPending(replace(pair, da_target_m=da_t, dv2_planned_m_s=dv2, filter_lost=False, second_moved=False))
        return _command(pair.t1_s, first, "inplane-1")

    # -- states 4-5: the second maneuver and the end of the pair -------------------------------------
    def _complete_pair(self, ctx: ControlContext, events: StepEvents, pair: Pair) -> ManeuverCommand | None:
        """State 4 -> 5: once M1 is commanded, M2 is commanded at its epoch, whatever the estimate and the telecommands.

        It waits for an update with fresh data and a usable estimate from a lead time before
        t_M2; when none has come with half the lead time left it is commanded anyway, from the
        estimate predicted to t_M2 (``second_from_prediction``).  An exclusion window set over
        its slot since M1 moves it by whole orbits (``_second_slot``).
        """
        if (ctx.filter_reset or not ctx.filt.initialized) and not pair.filter_lost:
            pair = replace(pair, filter_lost=True)
        pair = self._second_slot(ctx, events, pair)
        if pair is not self.phase.pair:
            self.phase = SecondPending(pair)
        due = lead_time(ctx.t_s, pair.t2_s, lead_s=ctx.tc.cmd_lead_time_s, ready=ctx.fresh_measurement and ctx.estimate_usable,
                        last_call_fraction=SECOND_LAST_CALL_LEAD_FRACTION, anyway=True)
        if due not in (Due.DUE, Due.LAST_CALL):
            return None
        self.phase = Complete(pair)
        b = second_burn(ctx.filt, pair, self.plan, usable=ctx.estimate_usable, inplane_enabled=ctx.tc.inplane_enabled,
                        max_dv_m_s=ctx.max_dv_m_s, drift=self._drift_model(ctx))
        events.refused_too_large |= b.refused_too_large
        kind = pair.kind.name.lower()
        if b.planned:
            events.second_planned = True
            events.emit(ev.SECOND_PLANNED, kind, "Eq. (44) beyond max_dv" if b.refused_too_large else "the filter lost since M1")
        else:
            events.second_from_prediction = due is Due.LAST_CALL
            if due is Due.LAST_CALL:
                events.emit(ev.SECOND_FROM_PREDICTION, kind)
        self.plan = b.plan
        return _command(pair.t2_s, b.dv, "inplane-2")

    def _second_slot(self, ctx: ControlContext, events: StepEvents, pair: Pair) -> Pair:
        """Move M2 by whole orbits (u_M1 + pi stays, so the De correction of the pair too) while its slot
        is in an exclusion window (never giving up) or too close to be executed (updates missed past its last call)."""
        orbit = TWO_PI / ctx.filt.n_rad_s
        windows = ctx.tc.exclusion_windows_s()
        t2 = pair.t2_s
        late = ctx.t_s - (t2 - LATEST_COMMAND_LEAD_FRACTION * ctx.tc.cmd_lead_time_s)
        if late > 0.0:
            t2 += math.ceil(late / orbit) * orbit
        late_t2 = t2
        (t2,) = delay_by_orbits((t2,), orbit_s=orbit, skip=past_window(windows, orbit_s=orbit), max_orbits=None)
        if t2 == pair.t2_s:
            return pair
        events.second_moved = True
        events.emit(ev.SECOND_MOVED, pair.kind.name.lower(), "exclusion window" if t2 != late_t2 else "updates missed past its last call",
                    pair.t2_s, t2)
        return replace(pair, t2_s=t2, second_moved=True)

    def _finish_cycle(self, ctx: ControlContext, events: StepEvents, pair: Pair) -> None:
        """State 5 -> 1: the next cycle is planned so that its first maneuver falls one period after this one.
        After a reaction pair, 5 -> 3 (the closing pair) or 5 -> 2 (the regular cycle resumes at once, its
        M1 at the reaction's horizon end); after a closing pair, 5 -> 1 as the regular cycle was scheduled."""
        orbit = TWO_PI / ctx.filt.n_rad_s
        if pair.kind is PairKind.REACTION:
            if pair.closing is None:
                self.phase = Plan()
                return
            t1 = pair.closing[0]
            self.cycle = replace(self.cycle, m1_earliest_s=-math.inf)
            self.phase = FirstPending(Pair(PairKind.CLOSING, t1, t1 + 0.5 * orbit, pair.closing[1], closing=pair.closing))
            events.emit(ev.PAIR_PLANNED, "closing", t1, t1 + 0.5 * orbit)
            return
        if pair.kind is PairKind.CLOSING:  # back to the regular cycle as it was scheduled
            self.cycle = replace(self.cycle, t_next_cycle_s=pair.closing[4])
        else:
            period = orbit * ctx.tc.control_period_orbits
            self.cycle = replace(self.cycle, t_next_cycle_s=pair.t1_s + period - 0.5 * orbit - ctx.tc.cmd_lead_time_s - 10.0)
        self.phase = WaitCycle()
        if ctx.tc.midcycle_trim:
            self.cycle = replace(self.cycle, trims_left=trims_per_period(self.plan.t_end_s - pair.t2_s, orbit))
            self._schedule_trim(ctx, events, after_s=pair.t2_s)
            if pair.kind is PairKind.REGULAR:
                self._schedule_return_check(ctx, events, pair)

    # -- state 6: trims and returns (option, beyond the paper) ------------------------------------------
    def _advance_before_ground_maneuver(self, ctx: ControlContext, events: StepEvents) -> None:
        """States 1, 6 -> 1 (option, N >= 6, with the reaction): a regular cycle due from ADVANCE_CLEAR
        before to ADVANCE_AFTER_ORBITS after an announced ground maneuver starts ADVANCE_CLEAR before
        it instead, so that its pair is made before the maneuver and the maneuver's execution error
        falls early in the next period, where the reaction can correct it and close within the period."""
        f = ctx.filt
        if not (ctx.tc.ground_reaction and ctx.tc.control_period_orbits >= RETURN_MIN_PERIOD_ORBITS and f.initialized):
            return
        orbit = TWO_PI / f.n_rad_s
        clear = ADVANCE_CLEAR_ORBITS * orbit + 2.0 * ctx.tc.cmd_lead_time_s
        upcoming = [t for t in announced_ground_epochs_s(f) if t > ctx.t_s]
        if not upcoming:
            return
        t_g = min(upcoming)
        if t_g == self.latches.advanced_for_s:  # brought forward already: the start stays as given (the one the
            t_start = self.cycle.t_next_cycle_s  # rule computes moves with the estimated orbit period)
        else:
            t_start = t_g - clear
            if not (ctx.t_s < t_start < self.cycle.t_next_cycle_s <= t_g + ADVANCE_AFTER_ORBITS * orbit):
                return
            events.emit(ev.CYCLE_ADVANCED, self.cycle.t_next_cycle_s, t_start, t_g)
            self.latches = replace(self.latches, advanced_for_s=t_g)
            self.cycle = replace(self.cycle, t_next_cycle_s=t_start)
        if isinstance(self.phase, (TrimPending, ReturnCheck)) and trim_epoch_s(self.phase) > t_start - ctx.tc.cmd_lead_time_s:
            events.emit(ev.TRIM_DROPPED, _TRIM_NAME[type(self.phase)], trim_epoch_s(self.phase), "the cycle brought forward before a ground maneuver")
            self.phase = WaitCycle()

    def _trim_after_ground_maneuver(self, ctx: ControlContext, events: StepEvents) -> None:
        """States 1, 6 -> 6: with the trim on, a ground maneuver inside the period brings the trim forward
        (or adds one) to one orbit after it, when the filter has taken in the maneuver's execution error:
        the formation "can be corrected right after the perturbation" (Sec. III.B) instead of drifting
        to the end of the period.  Dropped when less than two orbits of the period remain or in a window."""
        f = ctx.filt
        t_ext = f.t_last_external_maneuver_s
        if not (math.isfinite(self.plan.t_end_s) and t_ext > self.plan.t_start_s and t_ext > self.latches.external_handled_s):
            return
        self.latches = replace(self.latches, external_handled_s=t_ext)
        orbit = TWO_PI / f.n_rad_s
        t_trim = max(t_ext + orbit, ctx.t_s + ctx.tc.cmd_lead_time_s + 10.0)
        what = "trim after a ground maneuver"
        if t_trim > self.plan.t_end_s - 2.0 * orbit:
            events.emit(ev.TRIM_DROPPED, what, t_trim, "within the period's last two orbits")
            return
        if not self._trim_dropped(ctx, events, what, (t_trim,)):
            if isinstance(self.phase, (TrimPending, ReturnCheck)):  # a mid-period trim (or check) not yet made
                events.emit(ev.TRIM_DROPPED, _TRIM_NAME[type(self.phase)], trim_epoch_s(self.phase), f"replaced by the {what}")
            self.phase = TrimPending(t_trim)
            events.emit(ev.TRIM_SCHEDULED, what, t_trim)

    def _trim_dropped(self, ctx: ControlContext, events: StepEvents, what: str, epochs_s: tuple[float, ...]) -> bool:
        """A trim (or a return's two) in an exclusion window is dropped: the delay policy with no orbit to spare."""
        dropped = delay_by_orbits(epochs_s, orbit_s=TWO_PI / ctx.filt.n_rad_s, skip=points_clear(ctx.tc.exclusion_windows_s()),
                                  max_orbits=0) is None
        if dropped:
            events.emit(ev.TRIM_DROPPED, what, epochs_s[0], "in an exclusion window")
        return dropped

    def _schedule_trim(self, ctx: ControlContext, events: StepEvents, *, after_s: float) -> None:
        """Next trim (-> 6): the rest of the period after ``after_s`` split evenly among the trims left."""
        if self.cycle.trims_left <= 0:
            return
        t_trim = after_s + (self.plan.t_end_s - after_s) / (self.cycle.trims_left + 1)
        if not self._trim_dropped(ctx, events, "trim", (t_trim,)):
            self.phase = TrimPending(t_trim)
            events.emit(ev.TRIM_SCHEDULED, "trim", t_trim)

    def _schedule_return_check(self, ctx: ControlContext, events: StepEvents, pair: Pair) -> None:
        """State 5 -> 6 (option, N >= 6): check Du's offset from the regular line RETURN_CHECK_ORBITS after
        M2, ahead of the regular trims (the first of them kept for after the check); the return's two
        trims must fall outside the exclusion windows and before the period's last two orbits."""
        orbit = TWO_PI / ctx.filt.n_rad_s
        if ctx.tc.control_period_orbits < RETURN_MIN_PERIOD_ORBITS or self.guidance is None:
            return
        t_check = pair.t2_s + RETURN_CHECK_ORBITS * orbit
        t_close = t_check + RETURN_HORIZON_ORBITS * orbit
        if t_close > self.plan.t_end_s - 2.0 * orbit:
            events.emit(ev.TRIM_DROPPED, "return check", t_check, "its closing trim within the period's last two orbits")
            return
        if self._trim_dropped(ctx, events, "return check", (t_check, t_close)):
            return
        resume = self.phase.t_trim_s if isinstance(self.phase, TrimPending) else math.nan
        self.phase = ReturnCheck(t_check, pair.t2_s, resume)
        events.emit(ev.TRIM_SCHEDULED, "return check", t_check)

    def _trim_pending(self, ctx: ControlContext, events: StepEvents) -> ManeuverCommand | None:
        """State 6: a ground maneuver since may bring the trim forward; the trim (or the return check) from
        a lead time before its epoch on fresh data; none before a quarter of the lead time is left: a
        check gives way to the regular trim after it, a trim is dropped (-> 1: the cycle goes on)."""
        self._trim_after_ground_maneuver(ctx, events)
        phase = self.phase
        due = lead_time(ctx.t_s, trim_epoch_s(phase), lead_s=ctx.tc.cmd_lead_time_s, ready=ctx.fresh_measurement,
                        last_call_fraction=LATEST_COMMAND_LEAD_FRACTION, anyway=False)
        if due is Due.DUE:
            return self._start_return(ctx, events, phase) if isinstance(phase, ReturnCheck) else self._trim(ctx, events, phase.t_trim_s)
        if due is Due.MISSED:
            events.emit(ev.TRIM_DROPPED, _TRIM_NAME[type(phase)], trim_epoch_s(phase), "no fresh data by a quarter of the lead time")
            if isinstance(phase, ReturnCheck) and math.isfinite(phase.resume_trim_s):
                self.phase = TrimPending(phase.resume_trim_s)  # no return check: the regular trims go on
                return None
            events.aborted = True
            self.phase = WaitCycle()  # no trim this period; the cycle goes on
        return None

    def _trim(self, ctx: ControlContext, events: StepEvents, t_trim_s: float) -> ManeuverCommand | None:
        """State 6 -> 6 or 1 (option): one along-track trim burn (of ``trims_per_period``) re-aims Du at the
        plan's target at the end of the period, Eqs. (19), (24) (:func:`~taff_fmu.inplane_planning.trim_for_du`).

        ``other`` is the drift over the span that the law of the cycle puts into Eq. (43) (J2, and
        drag when compensating; none with the paper's law).  It halves the lever arm of the Da error
        of the pair (3/2 n T per metre) and removes a ground maneuver's error within the period.
        """
        plan = self.plan
        da_new, dv_t, other, j2 = trim_for_du(ctx.filt.predict(t_trim_s), t_trim_s=t_trim_s, du_target_m=plan.du_target_m,
                                              t_end_s=plan.t_end_s, drift=self._drift_model(ctx))
        self.phase = WaitCycle()
        self.cycle = replace(self.cycle, trims_left=self.cycle.trims_left - 1)
        command = _check_and_command(ctx, events, t_trim_s, np.array([0.0, dv_t, 0.0]), "inplane-trim", (ev.TRIM_DROPPED, ("trim",)))
        if command is not None:
            self.plan = replace(plan.with_span(plan.du_target_m, t_trim_s, plan.t_end_s, other, j2), da_m=da_new)
        self._schedule_trim(ctx, events, after_s=t_trim_s)
        return command

    def _start_return(self, ctx: ControlContext, events: StepEvents, check: ReturnCheck) -> ManeuverCommand | None:
        """State 6 -> 6 (option): Du off the regular line (:func:`regular_du_line_m`) by more than
        RETURN_MIN_DEVIATION_M after a pair: a trim aims Du at the line RETURN_HORIZON_ORBITS later
        (Eq. 19; dv_T = -(n/2)(Da' - Da), Eq. 24), and the closing trim there re-aims Du at the
        period's target (the regular trim's Eq. 19).  Otherwise the regular trims go on as planned."""
        f = ctx.filt
        orbit = TWO_PI / f.n_rad_s
        x = f.predict(check.t_check_s)
        t_close = check.t_check_s + RETURN_HORIZON_ORBITS * orbit
        line = dict(du_target_m=self.plan.du_target_m, du_excursion_m=self.guidance.du_excursion_m, t_start_s=check.t2_s, t_end_s=self.plan.t_end_s)
        offset = float(x[DU]) - regular_du_line_m(check.t_check_s, **line)
        events.emit(ev.RETURN_CHECKED, offset)
        command = None
        if abs(offset) > RETURN_MIN_DEVIATION_M:
            da_new, dv_t, _, _ = trim_for_du(x, t_trim_s=check.t_check_s, du_target_m=regular_du_line_m(t_close, **line), t_end_s=t_close,
                                             drift=self._drift_model(ctx))
            command = _check_and_command(ctx, events, check.t_check_s, np.array([0.0, dv_t, 0.0]), "inplane-return",
                                         (ev.TRIM_DROPPED, ("return trim",)))
        if command is not None:
            self.plan = replace(self.plan, da_m=da_new)
            self.phase = ReturnClosing(t_close, dv_t)
            events.emit(ev.TRIM_SCHEDULED, "return closing", t_close)
            return command
        self.phase = TrimPending(check.resume_trim_s) if math.isfinite(check.resume_trim_s) else WaitCycle()
        return None

    def _close_return(self, ctx: ControlContext, events: StepEvents, closing: ReturnClosing) -> ManeuverCommand | None:
        """State 6 -> 6 or 1: the closing trim of a return, like M2 commanded whatever happens: moved by
        whole orbits past an exclusion window set since (never giving up, as M2's slot); on
        fresh usable data the regular trim's re-aim of Du at the period's target; from the prediction
        when the data stay stale until half the lead time is left; the opposite of the first trim (Da
        back where the pair left it) when in-plane control was disabled, the filter is not initialised
        or the re-aim exceeds the size limit.  Not inhibited by the passive-safety alarm: the first
        trim alone is the hazard."""
        t_close = closing.t_close_s
        due = lead_time(ctx.t_s, t_close, lead_s=ctx.tc.cmd_lead_time_s, ready=ctx.estimate_usable and ctx.fresh_measurement,
                        last_call_fraction=SECOND_LAST_CALL_LEAD_FRACTION, anyway=True)
        if due is Due.EARLY:
            return None
        orbit = TWO_PI / ctx.filt.n_rad_s
        (moved,) = delay_by_orbits((t_close,), orbit_s=orbit, skip=past_window(ctx.tc.exclusion_windows_s(), orbit_s=orbit), max_orbits=None)
        if moved != t_close:  # a window set since: whole orbits later
            self.phase = replace(closing, t_close_s=moved)
            events.postponed_by_exclusion = True
            events.emit(ev.RETURN_CLOSING_POSTPONED, t_close, moved)
            return None
        if due is Due.WAIT:
            return None
        dv = self._closing_trim_dv(ctx, events, closing)
        self.cycle = replace(self.cycle, trims_left=self.cycle.trims_left - 1)
        self.phase = WaitCycle() if ctx.tc.inplane_enabled else Off()
        if ctx.tc.inplane_enabled:
            self._schedule_trim(ctx, events, after_s=t_close)
        return _command(t_close, dv, "inplane-return-close")

    def _closing_trim_dv(self, ctx: ControlContext, events: StepEvents, closing: ReturnClosing) -> np.ndarray:
        """The return's closing trim (RTN m/s): the re-aim at the period's target (the plan then starts
        here), else the opposite of the return's first trim (:meth:`_close_return`)."""
        f = ctx.filt
        t_close = closing.t_close_s
        dv = np.array([0.0, -closing.return_dv_t_m_s, 0.0])
        if ctx.tc.inplane_enabled and f.initialized:
            plan = self.plan
            da_new, dv_t, other, j2 = trim_for_du(f.predict(t_close), t_trim_s=t_close, du_target_m=plan.du_target_m, t_end_s=plan.t_end_s,
                                                  drift=self._drift_model(ctx))
            reaim = np.array([0.0, dv_t, 0.0])
            if within_size_limit(reaim, ctx.max_dv_m_s):
                dv = reaim
                self.plan = replace(plan.with_span(plan.du_target_m, t_close, plan.t_end_s, other, j2), da_m=da_new)
            else:
                events.refused_too_large = True
        return dv


# -- the out-of-plane machine -------------------------------------------------------------------------
@phase(OutOfPlaneState.OFF, busy=False)
class OopOff:
    """Out-of-plane state 0: disabled, or no usable estimate yet."""


@phase(OutOfPlaneState.MONITOR, busy=False)
class Monitor:
    """Out-of-plane state 1: Di compared with Di^man at every update."""


@phase(OutOfPlaneState.PENDING, busy=True)
class OopPending:
    """Out-of-plane state 2: the cross-track maneuver planned at u_M (Eq. 25)."""

    t_m_s: float
    u_m_rad: float


@phase(OutOfPlaneState.COMPLETE, busy=True)
class OopComplete:
    """Out-of-plane state 3: commanded; the filter takes it in for an orbit after its epoch."""

    t_m_s: float


OopPhase = OopOff | Monitor | OopPending | OopComplete
OOP_PHASES: tuple[type, ...] = (OopOff, Monitor, OopPending, OopComplete)


@dataclass
class OutOfPlaneStateMachine(_Phased):
    """Out-of-plane control: one cross-track maneuver when Di leaves its tolerance (Eq. 25)."""

    phase: OopPhase = field(default_factory=OopOff)

    def _correction_m(self, ctx: ControlContext, x: np.ndarray) -> np.ndarray:
        """dDi = Di^man - Di of the state x, Di^man of the cycle's guidance (Eqs. 21-22) (m)."""
        return cycle_guidance(ctx).adi_desired_m - np.array((x[DIX], x[DIY]))

    def step(self, ctx: ControlContext, events: StepEvents, *, other_busy: bool) -> ManeuverCommand | None:
        """One update: disabled -> 0; a pending maneuver without a usable estimate aborts to 0; else the phase's action."""
        if not ctx.tc.outofplane_enabled:
            if not isinstance(self.phase, OopOff):
                events.emit(ev.CONTROL_DISABLED, "out-of-plane", type(self.phase).__name__)
            self.phase = OopOff()
            return None
        if isinstance(self.phase, OopPending) and not ctx.estimate_usable:
            events.aborted = True
            events.emit(ev.CONTROL_ABORTED, "out-of-plane", "OopPending")
            self.phase = OopOff()
            return None
        match self.phase:
            case OopOff():
                if ctx.estimate_usable:
                    self.phase = Monitor()
            case Monitor():
                if ctx.estimate_usable and not other_busy:
                    self._monitor(ctx, events)
            case OopPending() as pending:
                return self._pending(ctx, events, pending)
            case OopComplete(t_m_s=t_m):
                if ctx.t_s > t_m + TWO_PI / ctx.filt.n_rad_s:
                    self.phase = Monitor()
            case _:
                self.phase = OopOff()
        return None

    def _monitor(self, ctx: ControlContext, events: StepEvents) -> None:
        """State 1 -> 2: |dDi| beyond the tolerance: the maneuver at u_M (Eq. 25), its first passage a lead
        time (and a step) from now, delayed by whole orbits past the exclusion windows (given up past
        MAX_DELAY_ORBITS: the next update tries again)."""
        f = ctx.filt
        ddi = self._correction_m(ctx, f.x_m)
        if float(np.linalg.norm(ddi)) <= ctx.tc.oop_tolerance_m:
            return
        u_m = out_of_plane_maneuver(ddi, f.n_rad_s).u_rad
        orbit = TWO_PI / f.n_rad_s
        t_m = next_epoch_at_latitude_s(
            t_s=ctx.t_s, u_now_rad=f.u_rad, u_target_rad=u_m, n_rad_s=f.n_rad_s, earliest_s=ctx.t_s + ctx.tc.cmd_lead_time_s + 10.0
        )
        shifted = delay_by_orbits((t_m,), orbit_s=orbit, skip=points_clear(ctx.tc.exclusion_windows_s()))
        if shifted is None:
            events.postponed_by_exclusion = True
            events.emit(ev.OOP_POSTPONED, f"not planned: no slot clear of the exclusion windows within {MAX_DELAY_ORBITS} orbits "
                        "(tried again at the next update)")
            return
        if shifted[0] != t_m:  # a flag another machine raised at this update stays
            events.postponed_by_exclusion = True
            events.emit(ev.OOP_POSTPONED, f"moved by {round((shifted[0] - t_m) / orbit)} orbits out of an exclusion window: {t_m:.1f} s -> "
                        f"{shifted[0]:.1f} s")
        self.phase = OopPending(shifted[0], u_m)
        events.emit(ev.OOP_PLANNED, shifted[0], float(np.linalg.norm(ddi)))

    def _pending(self, ctx: ControlContext, events: StepEvents, pending: OopPending) -> ManeuverCommand | None:
        """State 2 -> 3: commanded from a lead time before t_M on fresh data (Eq. 25 at the fixed location
        u_M); none before a quarter of the lead time is left, or refused by the gate: -> 1."""
        f = ctx.filt
        due = lead_time(ctx.t_s, pending.t_m_s, lead_s=ctx.tc.cmd_lead_time_s, ready=ctx.fresh_measurement,
                        last_call_fraction=LATEST_COMMAND_LEAD_FRACTION, anyway=False)
        if due is Due.MISSED:
            events.aborted = True
            events.emit(ev.OOP_DROPPED, pending.t_m_s, "no fresh data by a quarter of the lead time")
            self.phase = Monitor()
        if due is not Due.DUE:
            return None
        ddi = self._correction_m(ctx, f.predict(pending.t_m_s))
        direction = np.array((math.cos(pending.u_m_rad), math.sin(pending.u_m_rad)))
        dv_n = -f.n_rad_s * float(ddi @ direction)  # Eq. (25) at the fixed location u_M
        command = _check_and_command(ctx, events, pending.t_m_s, np.array([0.0, 0.0, dv_n]), "outofplane", (ev.OOP_DROPPED, ()))
        self.phase = OopComplete(pending.t_m_s) if command is not None else Monitor()
        return command


__all__ = [
    "ADVANCE_AFTER_ORBITS", "ADVANCE_CLEAR_ORBITS", "ControlContext", "InPlaneState", "InPlaneStateMachine", "LATEST_COMMAND_LEAD_FRACTION",
    "MAX_DELAY_ORBITS", "ManeuverCommand", "OOP_PHASES", "OutOfPlaneState", "OutOfPlaneStateMachine", "PHASES", "REACTION_CLOSING_MIN_ORBITS",
    "REACTION_HORIZON_MIN_ORBITS", "REACTION_MAX_DEVIATION_M", "REACTION_RESTART_MAX_ORBITS", "REACTION_SIGMA", "RETURN_CHECK_ORBITS",
    "RETURN_HORIZON_ORBITS", "RETURN_MIN_DEVIATION_M", "RETURN_MIN_PERIOD_ORBITS", "SECOND_LAST_CALL_LEAD_FRACTION", "StepEvents",
    "TRIM_SPACING_ORBITS", "ade_after_along_track_burns_m", "announced_ground_epochs_s", "burns_worsen_safety", "da_deviation_significant",
    "da_for_du_target_m", "in_exclusion_window", "next_epoch_at_latitude_mod_pi_s", "next_epoch_at_latitude_s", "pair_blocked",
    "regular_du_line_m", "trims_per_period", "within_size_limit",
]
