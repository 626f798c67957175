"""Finite state machines of the in-plane and out-of-plane control sequences (Fig. 5).

The paper gives the GRAFCET chart without its text; the states, actions and transitions
below are this implementation's definition (docs/taff.md has the same tables).  A state's
action runs at every 10 s update while the state is active; a transition fires only from the
active state.

A pair of along-track burns is one maneuver: the first (M1) raises Da by metres (Eq. 29) and
only the second (M2, Eq. 44) takes it back; an M1 left alone makes Du drift by 3 pi Da per
orbit without bound.  So "usable" (converged, fresh, no rejection) and the telecommands gate
the *start* of a pair, never its completion: once M1 is commanded, M2 is commanded at its
epoch whatever happens in between.  Any other state returns to OFF (0) when in-plane control
is disabled by telecommand, and the states that need the estimate (PLAN, FIRST_PENDING,
TRIM_PENDING, out-of-plane PENDING) abort to OFF when it is not usable -- no pair, trim or
cross-track maneuver is ever started from such an estimate.

In-plane (Eqs. 19-22, 29-31, 34-38, 43-44):

| state | name           | action                                                        | transition to next                     |
|-------|----------------|---------------------------------------------------------------|----------------------------------------|
| 0     | OFF            | none                                                          | enabled and estimate usable -> 2       |
| 0-3, 6 | (reaction)    | armed by an applied ground maneuver or a start of the filter (tc_ground_reaction) | abs(Da - Da_plan) > 3 sigma_Da, fresh usable data, no regular M1 since: reaction pair, M1 one lead time ahead (Eq. 44 aimed at Da_plan), M2 half an orbit later (Eq. 19 to the next regular M1) -> 3 |
| 1     | WAIT_CYCLE     | (option, N >= 6, with the reaction) a cycle due less than 4 orbits after an announced ground maneuver starts 1.5 orbits and two lead times before it | t >= start of next control cycle -> 2  |
| 2     | PLAN           | guidance; u_M1 (Eq. 30); t_M1, t_M2 moved by whole orbits until [t_M1, t_M2] meets no exclusion window and [t_M1 - lead, t_M2] holds no announced ground maneuver | plan made -> 3 |
| 3     | FIRST_PENDING  | the same check against windows and ground maneuvers announced since | t >= t_M1 - lead, fresh usable data, both burns (M1 and the planned M2, Eq. 29) within the gate: command M1 -> 4 |
| 4     | SECOND_PENDING | M2's slot moved by whole orbits out of an exclusion window set since (Da^t re-aimed, Eq. 19) | t >= t_M2 - lead and fresh usable data, or t >= t_M2 - lead/2 whatever the data: command M2 (Eq. 44 from the estimate predicted to t_M2; the planned Eq. 29 burn if the filter was lost or Eq. 44 exceeds the gate) -> 5 |
| 5     | COMPLETE       | wait for M2 to be executed                                    | t > t_M2 -> 1 (-> 6 with the mid-period trim); after a reaction pair -> 3 (closing pair, then -> 1 as scheduled) or -> 2 (restart) |
| 6     | TRIM_PENDING   | (option, beyond the paper) wait for the next trim: the rest of the period split among max(1, (T - pi/n) / 5 orbits) trims, or one orbit after a ground maneuver (from 1); at N >= 6 first the return check, half an orbit after M2 | t >= t_trim - lead and fresh data: command the trim -> 6 (next trim) or 1; the check: Du off the regular line beyond RETURN_MIN_DEVIATION_M: the return trim, its closing trim one orbit later (commanded whatever the estimate and telecommands, as M2) -> 6 or 1 |

SECOND_PENDING and a return's closing trim ignore "not usable" and a telecommand disabling in-plane control (the machine
goes to OFF after M2 is commanded); under a passive-safety alarm (Eq. 56) M2 is not inhibited:
the pair was admitted as a whole (M1 and its planned M2 together must not lower the Eq. 56
separation) and the along-track drift an M1 alone leaves is the hazard (docs/taff.md).

Out-of-plane (Eqs. 21-22, 25):

| state | name     | action                                                  | transition                                   |
|-------|----------|---------------------------------------------------------|----------------------------------------------|
| 0     | OFF      | none                                                    | enabled and estimate usable -> 1             |
| 1     | MONITOR  | compare Di with Di^man                                  | |dDi| > tolerance, in-plane idle -> 2       |
| 2     | PENDING  | wait                                                    | t >= t_M - lead: command (Eq. 25) -> 3       |
| 3     | COMPLETE | wait one orbit after the maneuver for the filter        | t > t_M + one orbit -> 1                     |
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from .control import along_track_pair_at_latitude, out_of_plane_maneuver, second_maneuver_dv_t
from .drift import DriftEstimator
from .dynamics import eccentricity_phase_rate_rad_s
from .interface import InPlaneState, OutOfPlaneState
from .guidance import CycleGuidance, plan_cycle, target_da_m
from .observer import RelativeNavigationFilter
from .roe import DA, DEX, DEY, DIX, DIY, DU
from .safety import maneuver_worsens_safety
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


@dataclass
class StepEvents:
    """Side results of one update, for the flight software's flags."""

    inhibited_by_safety: bool = False
    postponed_by_exclusion: bool = False
    refused_too_large: bool = False
    aborted: bool = False
    second_moved: bool = False
    """M2's slot fell in an exclusion window: moved by whole orbits, Da^t re-aimed."""
    second_from_prediction: bool = False
    """M2 commanded without a fresh usable estimate: Eq. (44) on the estimate predicted to t_M2."""
    second_planned: bool = False
    """M2 commanded as the burn planned with M1 (Eq. 29): filter lost since M1, or Eq. (44) beyond the gate."""
    reaction_planned: bool = False
    """A ground maneuver's (or a start of the filter's) Da deviation beyond the noise: a correction pair planned at once."""


def next_epoch_at_latitude_s(*, t_s: float, u_now_rad: float, u_target_rad: float, n_rad_s: float, earliest_s: float) -> float:
    """First epoch >= earliest_s at which the mean argument of latitude equals u_target (u = u0 + n dt)."""
    epoch = t_s + ((u_target_rad - u_now_rad) % TWO_PI) / n_rad_s
    if epoch < earliest_s:
        epoch += math.ceil((earliest_s - epoch) * n_rad_s / TWO_PI) * TWO_PI / n_rad_s
    return epoch


def next_epoch_at_latitude_mod_pi_s(*, t_s: float, u_now_rad: float, u_target_rad: float, n_rad_s: float, earliest_s: float) -> float:
    """First epoch >= earliest_s at which u equals u_target or u_target + pi (u = u0 + n dt)."""
    return min(next_epoch_at_latitude_s(t_s=t_s, u_now_rad=u_now_rad, u_target_rad=u, n_rad_s=n_rad_s, earliest_s=earliest_s)
               for u in (u_target_rad, u_target_rad + math.pi))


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


def regular_du_line_m(t_s: float, *, du_target_m: float, du_excursion_m: float, t_start_s: float, t_end_s: float) -> float:
    """aDu of the stationary cycle at t_s, between the second maneuver (t_start_s) and the end of the period (m).

    In the stationary cycle Du ends each period at Du^t (Eq. 37), the pair moves it by the
    stationary excursion dDu_T (:func:`~taff_fmu.guidance.du_excursion_stationary_m`) and Eq. (43)
    brings it back to Du^t at the period's end: Du^t + dDu_T (t_e - t) / (t_e - t_M2), its J2 and
    drag drifts taken as linear over the period.
    """
    return du_target_m + du_excursion_m * (t_end_s - t_s) / (t_end_s - t_start_s)


def announced_ground_epochs_s(filt: RelativeNavigationFilter) -> tuple[float, ...]:
    """Epochs of the ground maneuvers the filter holds as announced and not yet applied (s)."""
    return tuple(m.epoch_s for m in filt.pending if not m.own)


def in_exclusion_window(epoch_s: float, windows: tuple[tuple[float, float], ...]) -> bool:
    """True when epoch_s falls inside one of the maneuver exclusion windows."""
    return any(start <= epoch_s <= end for start, end in windows)


def pair_blocked(t1_s: float, t2_s: float, *, lead_s: float, windows: tuple[tuple[float, float], ...], ground_epochs_s: tuple[float, ...]) -> bool:
    """True when a pair (M1 at t1_s, M2 at t2_s) would straddle an exclusion window or an announced ground maneuver.

    No burn may be executed in a window, and none should wait across one with Da raised:
    [t1, t2] may not meet a window.  The pair's Da^t (Eq. 43) is fixed when M1 is commanded,
    a lead time before t1, and a ground maneuver before M2 disturbs Da (its 2 % execution
    error) and the estimate (not usable for a third of an orbit): [t1 - lead, t2] may not hold
    the epoch of an announced ground maneuver.
    """
    if any(start <= t2_s and t1_s <= end for start, end in windows):
        return True
    return any(t1_s - lead_s <= g <= t2_s for g in ground_epochs_s)


def place_pair(
    t1_s: float, t2_s: float, *, orbit_s: float, lead_s: float, windows: tuple[tuple[float, float], ...], ground_epochs_s: tuple[float, ...], max_orbits: int = 200
) -> tuple[float, float] | None:
    """The pair delayed by the fewest whole orbits (same orbit locations, Eq. 30) that is not blocked; None beyond max_orbits."""
    for k in range(max_orbits + 1):
        a, b = t1_s + k * orbit_s, t2_s + k * orbit_s
        if not pair_blocked(a, b, lead_s=lead_s, windows=windows, ground_epochs_s=ground_epochs_s):
            return a, b
    return None


def next_slot_outside_exclusions(epoch_s: float, *, orbit_s: float, windows: tuple[tuple[float, float], ...]) -> float:
    """First epoch_s + k orbits (k >= 0, same orbit location) outside every exclusion window.

    Each step jumps past the end of a window that holds the epoch, so with finite windows
    (telecommands refuse others) a slot is always found.
    """
    epoch = epoch_s
    while True:
        ends = [end for start, end in windows if start <= epoch <= end]
        if not ends:
            return epoch
        epoch += (math.floor((max(ends) - epoch) / orbit_s) + 1) * orbit_s


def da_for_du_target_m(*, du_now_m: float, du_target_m: float, du_drift_other_m: float, n_rad_s: float, span_s: float) -> float:
    """Da that brings a Du to its target after span_s, Eq. (19): Du(t + S) = Du + other - 3/2 n Da S (m)."""
    return (du_now_m + du_drift_other_m - du_target_m) / (1.5 * n_rad_s * span_s)


def shift_past_exclusions(epochs_s: tuple[float, ...], *, orbit_s: float, windows: tuple[tuple[float, float], ...], max_orbits: int = 200) -> tuple[float, ...] | None:
    """Delay a group of maneuver epochs by whole orbits (same orbit location) until none is excluded."""
    for k in range(max_orbits + 1):
        shifted = tuple(e + k * orbit_s for e in epochs_s)
        if not any(in_exclusion_window(e, windows) for e in shifted):
            return shifted
    return None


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
REACTION_HORIZON_MIN_ORBITS = 0.4
"""The reaction pair's Du catch-up ends at the next regular first maneuver, at least this long after its M2 (orbits)."""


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


def ade_after_along_track_burns_m(ade_m: np.ndarray, burns: tuple[tuple[float, float], ...]) -> np.ndarray:
    """a De after along-track burns, each (u_rad, Da change m): Eq. (24), a dDe = dDa (cos u, sin u) (m).

    An along-track dv_T at u changes Da by -(2/n) dv_T and a De by -(2/n) dv_T (cos u, sin u).
    """
    out = np.array(ade_m, dtype=float)
    for u_rad, da_change_m in burns:
        out = out + da_change_m * np.array((math.cos(u_rad), math.sin(u_rad)))
    return out


def within_size_limit(dv: np.ndarray, max_dv_m_s: float) -> bool:
    """The gate's size limit: a finite dv no larger than max_dv_m_s (m/s)."""
    return bool(np.all(np.isfinite(dv))) and float(np.linalg.norm(dv)) <= max_dv_m_s


def burns_worsen_safety(ctx: ControlContext, burns: tuple[tuple[float, np.ndarray], ...]) -> bool:
    """Under a safety alarm: would these burns together, (epoch s, RTN dv m/s) each, lower the Eq. (56) separation?

    Compared on the estimate predicted to the first epoch, each burn mapped by Eq. (24); Eq. (56)
    depends on De and Di only, which the map changes independently of the time after the burn.
    """
    if not ctx.safety_alarm:
        return False
    filt = ctx.filt
    before = filt.predict(burns[0][0])
    after = before + sum(filt.maneuver_map(epoch_s=epoch, t_eval_s=epoch) @ dv for epoch, dv in burns)
    return maneuver_worsens_safety(before, after)


def _command(epoch_s: float, dv: np.ndarray, source: str) -> ManeuverCommand:
    return ManeuverCommand(epoch_s, (float(dv[0]), float(dv[1]), float(dv[2])), source)


def _check_and_command(ctx: ControlContext, events: StepEvents, epoch_s: float, dv: np.ndarray, source: str) -> ManeuverCommand | None:
    """The gate of a single burn (trim, out-of-plane): size limit and the passive-safety inhibition (Eq. 56)."""
    if not within_size_limit(dv, ctx.max_dv_m_s):
        events.refused_too_large = True
        return None
    if burns_worsen_safety(ctx, ((epoch_s, dv),)):
        events.inhibited_by_safety = True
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


@dataclass
class InPlaneStateMachine:
    """In-plane control sequence: a pair of along-track maneuvers per control period."""

    state: InPlaneState = InPlaneState.OFF
    t_next_cycle_s: float = -math.inf
    t1_s: float = math.nan
    t2_s: float = math.nan
    u1_rad: float = math.nan
    da_target_m: float = math.nan
    guidance: CycleGuidance | None = None
    drift: DriftEstimator = field(default_factory=DriftEstimator)
    """On-board estimate of the slow drift of Da (differential drag), fed the Du residual of each cycle."""
    t_trim_s: float = math.nan
    trims_left: int = 0
    return_check_s: float = math.nan
    """Epoch of the check for a return (Du's offset from the regular line after a pair): the trim
    pending at this epoch is that check (s); a trim moved or given up since leaves it unmatched."""
    return_closing: bool = False
    """The trim pending closes a return: it is commanded whatever the estimate and the telecommands."""
    return_dv_t_m_s: float = 0.0
    """Along-track size of the return's first trim (m/s): its opposite is the closing trim's fallback."""
    return_next_trim_s: float = math.nan
    """The regular trim a return check gives way to when no return is needed (s)."""
    external_handled_s: float = -math.inf
    # the Du plan in force: the target at its end, and the drift it assumed (for the drift estimate)
    plan_du_target_m: float = math.nan
    plan_t_start_s: float = math.nan
    plan_t_end_s: float = math.nan
    plan_other_m: float = 0.0
    plan_j2_m: float = 0.0
    # the pair in progress (between M1 and M2)
    dv2_planned_m_s: float = math.nan
    """Along-track size of M2 planned with M1, Eq. (29): the fallback when Eq. (44) cannot be used (m/s)."""
    filter_lost_since_first: bool = False
    second_moved: bool = False
    # the reaction to a ground maneuver (tc_ground_reaction)
    reaction_pair: bool = False
    """The pair planned or in progress is a reaction pair (M1 cancels the Da deviation, M2 re-aims Du, Eq. 19)."""
    plan_da_m: float = math.nan
    """The Da the plan in force expects: where its last burn put it (Eq. 44 target, trim, reaction M1) (m); NaN: Da^n."""
    reaction_handled_s: float = -math.inf
    """Epoch of the last ground maneuver (or start of the filter) answered by a pair (reaction or regular)."""
    next_m1_earliest_s: float = -math.inf
    """After a reaction pair: the regular first maneuver not before this epoch (the reaction's horizon end, less a quarter orbit)."""
    plan_from_reaction: bool = False
    """The plan in force comes from a reaction pair: its Du residual does not teach the drift estimator."""
    plan_ade_m: tuple[float, float] | None = None
    """a De the plan left after its last pair (m), at ``plan_ade_t_s``; J2 turns it at phi_dot (Eq. 17)."""
    plan_ade_t_s: float = math.nan
    closing_pair: bool = False
    """The pair planned or in progress closes a reaction: the De it left, Du back on the regular plan."""
    closing: tuple[float, float, float, float, float] | None = None
    """After a reaction pair: (t_M1 s, u_M1 rad) of the closing pair and the regular plan it returns to
    (Du^t m, its end s, the next cycle's start s); None: the regular cycle restarts instead."""

    @property
    def busy(self) -> bool:
        return self.state in (InPlaneState.FIRST_PENDING, InPlaneState.SECOND_PENDING, InPlaneState.COMPLETE, InPlaneState.TRIM_PENDING)

    @property
    def da_drift_rate_m_s(self) -> float:
        """The drift estimator's Da drift rate (m/s)."""
        return self.drift.da_rate_m_s

    def _guidance(self, ctx: ControlContext) -> CycleGuidance:
        f = ctx.filt
        return plan_cycle(
            roe_nominal_m=np.asarray(ctx.tc.roe_nominal_m, dtype=float),
            n_orbits=ctx.tc.control_period_orbits,
            n_rad_s=f.n_rad_s,
            a_m=f.a_m,
            i_rad=f.i_rad,
            da_rate_m_s=self.da_drift_rate_m_s,
            compensate_drift=ctx.tc.drift_compensation,
            paper_du_law=ctx.tc.paper_du_law,
        )

    def step(self, ctx: ControlContext, events: StepEvents, *, other_busy: bool) -> ManeuverCommand | None:
        if self.state == InPlaneState.SECOND_PENDING:
            return self._complete_pair(ctx, events)  # whatever the estimate and the telecommands
        if self.state == InPlaneState.TRIM_PENDING and self.return_closing:
            return self._close_return(ctx, events)  # whatever the estimate and the telecommands
        if not ctx.tc.inplane_enabled:
            self.state = InPlaneState.OFF
            return None
        needs_estimate = self.state in (InPlaneState.PLAN, InPlaneState.FIRST_PENDING, InPlaneState.TRIM_PENDING)
        if needs_estimate and not ctx.estimate_usable:
            events.aborted = True
            self.reaction_pair = self.closing_pair = False
            self.state = InPlaneState.OFF
            return None
        if self._reaction_due(ctx, other_busy=other_busy):
            self._plan_reaction(ctx, events)
            return None
        if self.state == InPlaneState.OFF:
            if ctx.estimate_usable:
                self.state = InPlaneState.PLAN
            return None
        if self.state in (InPlaneState.WAIT_CYCLE, InPlaneState.TRIM_PENDING) and ctx.tc.midcycle_trim:
            self._advance_before_ground_maneuver(ctx)
        if self.state == InPlaneState.WAIT_CYCLE:
            if ctx.t_s >= self.t_next_cycle_s:
                self.state = InPlaneState.PLAN if ctx.estimate_usable else InPlaneState.OFF
            elif ctx.tc.midcycle_trim:
                self._trim_after_ground_maneuver(ctx)
            return None
        if self.state == InPlaneState.PLAN:
            if not other_busy:
                self._plan(ctx, events)
            return None
        if self.state == InPlaneState.FIRST_PENDING:
            if not self._keep_pair_clear(ctx, events):
                return None
            return self._when_due(ctx, events, self.t1_s, self._first)
        if self.state == InPlaneState.COMPLETE:
            if ctx.t_s > self.t2_s:
                self._finish_cycle(ctx)
            return None
        if self.state == InPlaneState.TRIM_PENDING:
            self._trim_after_ground_maneuver(ctx)
            if ctx.t_s < self.t_trim_s - ctx.tc.cmd_lead_time_s:
                return None
            if ctx.fresh_measurement:
                return self._trim(ctx, events)
            if ctx.t_s >= self.t_trim_s - LATEST_COMMAND_LEAD_FRACTION * ctx.tc.cmd_lead_time_s:
                if self.t_trim_s == self.return_check_s and math.isfinite(self.return_next_trim_s):
                    self.t_trim_s = self.return_next_trim_s  # no return check: the regular trims go on
                    return None
                events.aborted = True
                self.state = InPlaneState.WAIT_CYCLE  # no trim this period; the cycle goes on
            return None
        # unknown state: fall back to the safe one
        self.state = InPlaneState.OFF
        return None

    def _when_due(self, ctx: ControlContext, events: StepEvents, epoch_s: float, issue) -> ManeuverCommand | None:
        """Issue the first maneuver from lead time before its epoch, on an update with fresh data.

        If no fresh measurement came before a quarter of the lead time remains, the cycle is
        skipped (a command issued later could not be executed in time).
        """
        if ctx.t_s < epoch_s - ctx.tc.cmd_lead_time_s:
            return None
        if ctx.fresh_measurement:
            return issue(ctx, events)
        if ctx.t_s >= epoch_s - LATEST_COMMAND_LEAD_FRACTION * ctx.tc.cmd_lead_time_s:
            events.aborted = True
            self._skip_cycle(ctx)
        return None

    def _plan(self, ctx: ControlContext, events: StepEvents) -> None:
        """State 2: guidance of the cycle, location of the first maneuver (Eq. 30), exclusion windows.

        After a reaction pair the first maneuver is not before ``next_m1_earliest_s``: the end
        of the reaction's horizon, where its M2 aimed Du (Eq. 19)."""
        f = ctx.filt
        self.guidance = g = self._guidance(ctx)
        dde = g.ade_desired_m - np.array((f.x_m[DEX], f.x_m[DEY]))
        self.u1_rad = math.atan2(float(dde[1]), float(dde[0])) % TWO_PI
        orbit = TWO_PI / f.n_rad_s
        earliest = max(ctx.t_s + ctx.tc.cmd_lead_time_s + 10.0, self.next_m1_earliest_s)
        t1 = next_epoch_at_latitude_s(t_s=ctx.t_s, u_now_rad=f.u_rad, u_target_rad=self.u1_rad, n_rad_s=f.n_rad_s, earliest_s=earliest)
        if math.isfinite(self.next_m1_earliest_s):  # after a reaction: the pair at u_M1 or u_M1 + pi, whichever comes first
            t1_opposite = next_epoch_at_latitude_s(t_s=ctx.t_s, u_now_rad=f.u_rad, u_target_rad=self.u1_rad + math.pi, n_rad_s=f.n_rad_s, earliest_s=earliest)
            if t1_opposite < t1:
                t1, self.u1_rad = t1_opposite, (self.u1_rad + math.pi) % TWO_PI
        self.next_m1_earliest_s = -math.inf
        self.t1_s, self.t2_s = t1, t1 + 0.5 * orbit
        self.reaction_pair = self.closing_pair = False
        self.state = InPlaneState.FIRST_PENDING
        self._keep_pair_clear(ctx, events)

    # -- the reaction to a ground maneuver (tc_ground_reaction) -------------------------------
    def _event_epoch_s(self, ctx: ControlContext) -> float:
        """Epoch of the last ground maneuver applied or start of the filter from raw solutions (s)."""
        f = ctx.filt
        return max(f.t_last_external_maneuver_s, f.t_last_jump_s)

    def _plan_da(self, ctx: ControlContext) -> float:
        """The Da the plan in force expects (m): ``plan_da_m``, Da^n before any burn."""
        return self.plan_da_m if math.isfinite(self.plan_da_m) else float(ctx.tc.roe_nominal_m[DA])

    def _reaction_due(self, ctx: ControlContext, *, other_busy: bool) -> bool:
        """States 0-3, 6 -> reaction: a ground maneuver (or start of the filter) not yet answered by a pair,
        a usable estimate with fresh data, and a Da deviation from the plan beyond the noise
        (:func:`da_deviation_significant`).  No pair of either kind is in progress (states 4-5)."""
        if not ctx.tc.ground_reaction or other_busy or not (ctx.estimate_usable and ctx.fresh_measurement):
            return False
        if self.state not in (InPlaneState.OFF, InPlaneState.WAIT_CYCLE, InPlaneState.PLAN, InPlaneState.FIRST_PENDING, InPlaneState.TRIM_PENDING):
            return False
        if self.reaction_pair or self.closing_pair or not self._event_epoch_s(ctx) > self.reaction_handled_s:
            return False
        f = ctx.filt
        sigma_da = math.sqrt(float(np.sum(f.sqrt_p_m[DA] ** 2)))
        deviation = float(f.x_m[DA]) - self._plan_da(ctx)
        if not da_deviation_significant(da_est_m=float(f.x_m[DA]), da_plan_m=self._plan_da(ctx), sigma_da_m=sigma_da):
            return False
        if abs(deviation) > REACTION_MAX_DEVIATION_M:
            self.reaction_handled_s = self._event_epoch_s(ctx)  # not an execution error: the regular cycle
            return False
        left = self.plan_t_end_s - ctx.t_s if math.isfinite(self.plan_t_end_s) else 0.0  # of the plan in force
        if ctx.tc.control_period_orbits > REACTION_RESTART_MAX_ORBITS and not left >= REACTION_CLOSING_MIN_ORBITS * TWO_PI / f.n_rad_s:
            self.reaction_handled_s = self._event_epoch_s(ctx)  # the regular pair, due soon, corrects it
            return False
        return True

    def _plan_reaction(self, ctx: ControlContext, events: StepEvents) -> None:
        """Reaction: a pair at the first slot, M1 one lead time (and a step) from now, M2 half an orbit
        later, replacing a regular pair or trim not yet started; exclusion windows and announced ground
        maneuvers are kept clear as for any pair (``_keep_pair_clear``)."""
        f = ctx.filt
        orbit = TWO_PI / f.n_rad_s
        t1 = ctx.t_s + ctx.tc.cmd_lead_time_s + 10.0
        self.u1_rad = (f.u_rad + f.n_rad_s * (t1 - ctx.t_s)) % TWO_PI
        self.t1_s, self.t2_s = t1, t1 + 0.5 * orbit
        self.reaction_pair = True
        events.reaction_planned = True
        self.state = InPlaneState.FIRST_PENDING
        self._keep_pair_clear(ctx, events)

    def _reaction_horizon_end_s(self, ctx: ControlContext, x1: np.ndarray, da_change_1_m: float, da_change_2_m: float = 0.0) -> float:
        """Where the reaction's Du catch-up ends: the next regular first maneuver, predicted.

        After M1 and M2 (Da changes ``da_change_1_m`` at u_M1, ``da_change_2_m`` at u_M1 + pi, Eq. 24)
        the next regular pair will sit at u = atan2(dDe) of the De it then sees (Eq. 30); its first
        passage, at u or u + pi (a pair at u + pi makes the same correction with the signs of Eq. 29
        swapped), at least REACTION_HORIZON_MIN_ORBITS after M2.
        """
        f = ctx.filt
        u2 = (self.u1_rad + math.pi) % TWO_PI
        ade_after = ade_after_along_track_burns_m(np.array((x1[DEX], x1[DEY])), ((self.u1_rad, da_change_1_m), (u2, da_change_2_m)))
        dde = self.guidance.ade_desired_m - ade_after
        u_next = math.atan2(float(dde[1]), float(dde[0])) % TWO_PI
        orbit = TWO_PI / f.n_rad_s
        return next_epoch_at_latitude_mod_pi_s(t_s=self.t2_s, u_now_rad=u2, u_target_rad=u_next, n_rad_s=f.n_rad_s,
                                               earliest_s=self.t2_s + REACTION_HORIZON_MIN_ORBITS * orbit)

    def _expected_ade_m(self, ctx: ControlContext, t_s: float) -> np.ndarray | None:
        """a De the plan in force expects at t_s: what its last pair left, turned by J2, Eq. (17) (m); None: no plan."""
        if self.plan_ade_m is None:
            return None
        f = ctx.filt
        angle = eccentricity_phase_rate_rad_s(n_rad_s=f.n_rad_s, a_m=f.a_m, i_rad=f.i_rad) * (t_s - self.plan_ade_t_s)
        c, s_ = math.cos(angle), math.sin(angle)
        x, y = self.plan_ade_m
        return np.array((c * x - s_ * y, s_ * x + c * y))

    def _closing_pair_slot(self, ctx: ControlContext, x1: np.ndarray, burns: tuple[float, float], regular) -> tuple | None:
        """(t_M1, u_M1, Du^t, end, next cycle) of the pair that closes a reaction, or None (restart the cycle).

        The closing pair takes a De back to the plan's (``_expected_ade_m``): its axis is that of the
        De the ground maneuver and the reaction left (atan2 of the difference, Eq. 30, mod pi), its
        first passage at least REACTION_HORIZON_MIN_ORBITS after the reaction's M2.  Only when the
        regular plan has at least 1.5 orbits left after the closing pair; otherwise the regular cycle
        restarts right after the reaction (the next period is near anyway).
        """
        f = ctx.filt
        du_target, t_end, t_next_cycle = regular
        u2 = (self.u1_rad + math.pi) % TWO_PI
        orbit = TWO_PI / f.n_rad_s
        expected = self._expected_ade_m(ctx, self.t2_s)
        if expected is None or not (math.isfinite(du_target) and math.isfinite(t_end) and math.isfinite(t_next_cycle)):
            return None
        ade_after = ade_after_along_track_burns_m(np.array((x1[DEX], x1[DEY])), ((self.u1_rad, burns[0]), (u2, burns[1])))
        dde = expected - ade_after
        u_c = math.atan2(float(dde[1]), float(dde[0])) % TWO_PI
        t_c = next_epoch_at_latitude_mod_pi_s(t_s=self.t2_s, u_now_rad=u2, u_target_rad=u_c, n_rad_s=f.n_rad_s,
                                              earliest_s=self.t2_s + REACTION_HORIZON_MIN_ORBITS * orbit)
        if t_end - (t_c + 0.5 * orbit) < 1.5 * orbit:
            return None
        u_at = (u2 + f.n_rad_s * (t_c - self.t2_s)) % TWO_PI
        return (t_c, u_at, du_target, t_end, t_next_cycle)

    def _first_closing(self, ctx: ControlContext, events: StepEvents) -> ManeuverCommand | None:
        """State 3 -> 4 for the pair closing a reaction: Eq. (29) at its fixed location for the De back to
        the plan's (the part along u_M1), Da^t by Eq. (43) over what is left of the regular period (its
        N the remaining orbits, its target the regular Du^t); then the regular cycle as scheduled.
        Refused by the gate: the regular cycle restarts (state 2)."""
        f = ctx.filt
        n = f.n_rad_s
        _, _, du_target, t_end, _ = self.closing
        x1 = f.predict(self.t1_s)
        dde = self._expected_ade_m(ctx, self.t1_s) - np.array((x1[DEX], x1[DEY]))
        direction = np.array((math.cos(self.u1_rad), math.sin(self.u1_rad)))
        c = float(dde @ direction)
        span = t_end - self.t1_s
        other, j2 = self._du_drift_over_m(ctx, span)
        da_t = target_da_m(adu_target_m=du_target, adu_now_m=float(x1[DU]), da_now_m=float(x1[DA]), ade_correction_norm_m=c,
                           n_orbits=span * n / TWO_PI, du_drift_other_m=other)
        dv1, dv2, _ = along_track_pair_at_latitude(ade_correction_m=dde, da_correction_m=da_t - float(x1[DA]), u1_rad=self.u1_rad, n_rad_s=n)
        first, second = np.array([0.0, dv1, 0.0]), np.array([0.0, dv2, 0.0])
        refused = not (within_size_limit(first, ctx.max_dv_m_s) and within_size_limit(second, ctx.max_dv_m_s))
        inhibited = not refused and burns_worsen_safety(ctx, ((self.t1_s, first), (self.t2_s, second)))
        if refused or inhibited:
            events.refused_too_large |= refused
            events.inhibited_by_safety |= inhibited
            self.closing_pair, self.closing = False, None
            self.state = InPlaneState.PLAN
            return None
        self._set_plan(du_target, self.t1_s, t_end, other, j2)
        self.plan_from_reaction = True
        self.da_target_m = da_t
        self.dv2_planned_m_s = dv2
        self.filter_lost_since_first = self.second_moved = False
        self.state = InPlaneState.SECOND_PENDING
        return _command(self.t1_s, first, "inplane-1")

    def _first_reaction(self, ctx: ControlContext, events: StepEvents) -> ManeuverCommand | None:
        """State 3 -> 4 for a reaction pair: M1 puts Da back where the plan expects it (Eq. 44 aimed at
        the plan's Da: the Du drift stops), the planned M2 re-aims Du at the regular target Du^t
        (Eq. 38) at the next regular first maneuver (Eq. 19); M2 itself is recomputed in real time
        the same way.  The De the ground maneuver left is the next regular pair's (Eq. 30), half an
        orbit to an orbit and a half later.  Refused by the gate: no reaction, the regular plan at once."""
        f = ctx.filt
        n = f.n_rad_s
        x1 = f.predict(self.t1_s)
        g = self.guidance = self._guidance(ctx)
        da_plan = self._plan_da(ctx)
        first = np.array([0.0, second_maneuver_dv_t(da_target_m=da_plan, da_now_m=float(x1[DA]), n_rad_s=n), 0.0])
        x2 = f.predict(self.t2_s) + f.maneuver_map(epoch_s=self.t1_s, t_eval_s=self.t2_s) @ first
        orbit = TWO_PI / n
        regular = (self.plan_du_target_m, self.plan_t_end_s, self.t_next_cycle_s)
        da2, du_aim, closing = da_plan, g.adu_target_m, None
        for _ in range(2):  # the horizon end depends on M2's De change, M2 on the horizon: one refinement
            burns = (da_plan - float(x1[DA]), da2 - da_plan)
            t_end = self._reaction_horizon_end_s(ctx, x1, *burns)
            du_aim = g.adu_target_m
            closing = self._closing_pair_slot(ctx, x1, burns, regular)
            if closing is not None:  # Du back on the regular plan's line at the closing pair (Eq. 19)
                t_end = closing[0]
                du_aim = regular[0] + 1.5 * n * da_plan * (regular[1] - t_end) - self._du_drift_over_m(ctx, regular[1] - t_end)[0]
            span = t_end - self.t2_s
            other, j2 = self._du_drift_over_m(ctx, span)
            da2 = da_for_du_target_m(du_now_m=float(x2[DU]), du_target_m=du_aim, du_drift_other_m=other, n_rad_s=n, span_s=span)
        second = np.array([0.0, second_maneuver_dv_t(da_target_m=da2, da_now_m=float(x2[DA]), n_rad_s=n), 0.0])
        self.reaction_handled_s = self._event_epoch_s(ctx)
        refused = not (within_size_limit(first, ctx.max_dv_m_s) and within_size_limit(second, ctx.max_dv_m_s))
        inhibited = not refused and burns_worsen_safety(ctx, ((self.t1_s, first), (self.t2_s, second)))
        if refused or inhibited:
            events.refused_too_large |= refused
            events.inhibited_by_safety |= inhibited
            self.reaction_pair = self.closing_pair = False
            self.state = InPlaneState.PLAN
            return None
        self._set_plan(du_aim, self.t2_s, t_end, other, j2)
        self.plan_from_reaction = True
        self.da_target_m = da2
        self.dv2_planned_m_s = float(second[1])
        self.closing = closing
        self.next_m1_earliest_s = t_end - 0.25 * orbit  # the regular pair's passage (mod pi) nearest to t_end
        self.filter_lost_since_first = self.second_moved = False
        self.state = InPlaneState.SECOND_PENDING
        return _command(self.t1_s, first, "inplane-1")

    def _keep_pair_clear(self, ctx: ControlContext, events: StepEvents) -> bool:
        """States 2-3: move the planned pair by whole orbits off the exclusion windows and the announced
        ground maneuvers (``pair_blocked``); both may be telecommanded or announced after the plan.
        False (-> 1, one orbit later) when no slot is free within 200 orbits."""
        f = ctx.filt
        orbit = TWO_PI / f.n_rad_s
        placed = place_pair(self.t1_s, self.t2_s, orbit_s=orbit, lead_s=ctx.tc.cmd_lead_time_s, windows=ctx.tc.exclusion_windows_s(), ground_epochs_s=announced_ground_epochs_s(f))
        if placed is None:
            events.postponed_by_exclusion = True
            self.t_next_cycle_s = ctx.t_s + orbit
            self.reaction_pair = self.closing_pair = False
            self.state = InPlaneState.WAIT_CYCLE
            return False
        if placed[0] != self.t1_s:
            events.postponed_by_exclusion = True
            self.t1_s, self.t2_s = placed
        return True

    def _first(self, ctx: ControlContext, events: StepEvents) -> ManeuverCommand | None:
        """State 3 -> 4: the first maneuver of the pair from the estimate predicted to t_M1, Eqs. (29), (43)."""
        if self.reaction_pair:
            return self._first_reaction(ctx, events)
        if self.closing_pair:
            return self._first_closing(ctx, events)
        f = ctx.filt
        x1 = f.predict(self.t1_s)
        if self.plan_from_reaction:
            self.plan_from_reaction = False
        else:
            self.drift.learn(du_now_m=float(x1[DU]), t_now_s=self.t1_s, du_target_m=self.plan_du_target_m, plan_t_start_s=self.plan_t_start_s,
                             plan_t_end_s=self.plan_t_end_s, plan_other_m=self.plan_other_m, plan_j2_m=self.plan_j2_m, n_rad_s=f.n_rad_s,
                             t_last_external_maneuver_s=f.t_last_external_maneuver_s)
        g = self.guidance = self._guidance(ctx)
        dde = g.ade_desired_m - np.array((x1[DEX], x1[DEY]))
        direction = np.array((math.cos(self.u1_rad), math.sin(self.u1_rad)))
        c = float(dde @ direction)  # the part of the correction achievable at the planned location
        self.da_target_m = target_da_m(
            adu_target_m=g.adu_target_m,
            adu_now_m=float(x1[DU]),
            da_now_m=float(x1[DA]),
            ade_correction_norm_m=c,
            n_orbits=ctx.tc.control_period_orbits,
            du_drift_other_m=g.du_drift_other_m,
        )
        dv1, dv2, _ = along_track_pair_at_latitude(
            ade_correction_m=dde, da_correction_m=self.da_target_m - float(x1[DA]), u1_rad=self.u1_rad, n_rad_s=f.n_rad_s
        )
        first, second = np.array([0.0, dv1, 0.0]), np.array([0.0, dv2, 0.0])
        # the pair is one maneuver: both burns must pass the gate before the first is commanded
        if not (within_size_limit(first, ctx.max_dv_m_s) and within_size_limit(second, ctx.max_dv_m_s)):
            events.refused_too_large = True
            self._skip_cycle(ctx)
            return None
        if burns_worsen_safety(ctx, ((self.t1_s, first), (self.t2_s, second))):
            events.inhibited_by_safety = True
            self._skip_cycle(ctx)
            return None
        self._set_plan(g.adu_target_m, self.t1_s, self.t1_s + g.period_s, g.du_drift_other_m, g.du_drift_j2_m)
        self.reaction_handled_s = self._event_epoch_s(ctx)  # the pair corrects what the estimate shows now
        self.dv2_planned_m_s = dv2
        self.filter_lost_since_first = self.second_moved = False
        self.state = InPlaneState.SECOND_PENDING
        return _command(self.t1_s, first, "inplane-1")

    def _set_plan(self, du_target_m: float, t_start_s: float, t_end_s: float, other_m: float, j2_m: float) -> None:
        self.plan_du_target_m, self.plan_t_start_s, self.plan_t_end_s, self.plan_other_m, self.plan_j2_m = du_target_m, t_start_s, t_end_s, other_m, j2_m

    def _advance_before_ground_maneuver(self, ctx: ControlContext) -> None:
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
        t_start = t_g - clear
        if not (ctx.t_s < t_start < self.t_next_cycle_s <= t_g + ADVANCE_AFTER_ORBITS * orbit):
            return
        self.t_next_cycle_s = t_start
        if self.state == InPlaneState.TRIM_PENDING and self.t_trim_s > t_start - ctx.tc.cmd_lead_time_s:
            self.state = InPlaneState.WAIT_CYCLE

    def _trim_after_ground_maneuver(self, ctx: ControlContext) -> None:
        """With the trim on, a ground maneuver inside the period brings the trim forward (or adds one)
        to one orbit after it, when the filter has taken in the maneuver's execution error: the
        formation "can be corrected right after the perturbation" (Sec. III.B) instead of drifting
        to the end of the period.  Skipped when less than two orbits of the period remain."""
        f = ctx.filt
        t_ext = f.t_last_external_maneuver_s
        if not (math.isfinite(self.plan_t_end_s) and t_ext > self.plan_t_start_s and t_ext > self.external_handled_s):
            return
        self.external_handled_s = t_ext
        orbit = TWO_PI / f.n_rad_s
        t_trim = max(t_ext + orbit, ctx.t_s + ctx.tc.cmd_lead_time_s + 10.0)
        if t_trim > self.plan_t_end_s - 2.0 * orbit or in_exclusion_window(t_trim, ctx.tc.exclusion_windows_s()):
            return
        self.t_trim_s = t_trim  # replaces a mid-period trim not yet made
        self.state = InPlaneState.TRIM_PENDING

    def _trim(self, ctx: ControlContext, events: StepEvents) -> ManeuverCommand | None:
        """State 6 -> 6 or 1 (option): one along-track trim burn (of ``trims_per_period``) re-aims Du at its target.

        With t_e the end of the period (the next first maneuver) and S = t_e - t_trim, Eq. (19)
        gives Du(t_e) = Du + other - 3/2 n Da' S, so Da' = (Du + other - Du^t) / (3/2 n S) and
        dv_T = -(n/2)(Da' - Da) (Eq. 24); ``other`` is the drift over S that the law of the
        cycle puts into Eq. (43) (J2, and drag when compensating; none with the paper's law).
        It halves the lever arm of the Da error of the pair (3/2 n T per metre) and removes a
        ground maneuver's error within the period.
        """
        if self.t_trim_s == self.return_check_s:
            return self._start_return(ctx, events)
        da_new, dv_t, other, j2 = self._reaim_at_period_end(ctx)
        self.state = InPlaneState.WAIT_CYCLE
        self.trims_left -= 1
        command = _check_and_command(ctx, events, self.t_trim_s, np.array([0.0, dv_t, 0.0]), "inplane-trim")
        if command is not None:
            self._set_plan(self.plan_du_target_m, self.t_trim_s, self.plan_t_end_s, other, j2)
            self.plan_da_m = da_new
        self._schedule_trim(ctx, after_s=self.t_trim_s)
        return command

    def _reaim_at_period_end(self, ctx: ControlContext) -> tuple[float, float, float, float]:
        """The trim at t_trim that re-aims Du at the plan's target at the end of the period (:meth:`_trim_for_du`)."""
        return self._trim_for_du(ctx, ctx.filt.predict(self.t_trim_s), du_target_m=self.plan_du_target_m, t_end_s=self.plan_t_end_s)

    def _trim_for_du(self, ctx: ControlContext, x_m: np.ndarray, *, du_target_m: float, t_end_s: float) -> tuple[float, float, float, float]:
        """The trim at t_trim, from the state x_m predicted to it, that brings Du to du_target_m at t_end_s,
        Eqs. (19), (24): ``(Da' m, dv_T m/s, other m, J2 m)``, the last two the drifts over the span
        (:meth:`_du_drift_over_m`)."""
        n = ctx.filt.n_rad_s
        span = t_end_s - self.t_trim_s
        other, j2 = self._du_drift_over_m(ctx, span)
        da_new = da_for_du_target_m(du_now_m=float(x_m[DU]), du_target_m=du_target_m, du_drift_other_m=other, n_rad_s=n, span_s=span)
        return da_new, -0.5 * n * (da_new - float(x_m[DA])), other, j2

    def _du_drift_over_m(self, ctx: ControlContext, span_s: float) -> tuple[float, float]:
        """(other, J2) Du drifts over span_s for an Eq. (19) re-aim: the J2 one (Eq. 35) pro rata, and
        what the guidance's law puts into Eq. (43) (:meth:`CycleGuidance.du_drift_other_over_m`) (m)."""
        g = self.guidance
        if g is None:
            return 0.0, 0.0
        j2 = g.du_drift_j2_m * span_s / g.period_s
        return g.du_drift_other_over_m(span_s, da_rate_m_s=self.da_drift_rate_m_s, n_rad_s=ctx.filt.n_rad_s), j2

    def _complete_pair(self, ctx: ControlContext, events: StepEvents) -> ManeuverCommand | None:
        """State 4 -> 5: once M1 is commanded, M2 is commanded at its epoch, whatever the estimate and the telecommands.

        It waits for an update with fresh data and a usable estimate from a lead time before
        t_M2; when none has come with half the lead time left it is commanded anyway, from the
        estimate predicted to t_M2 (``second_from_prediction``).  An exclusion window set over
        its slot since M1 moves it by whole orbits (``_second_slot``).
        """
        if ctx.filter_reset or not ctx.filt.initialized:
            self.filter_lost_since_first = True
        self._second_slot(ctx, events)
        lead = ctx.tc.cmd_lead_time_s
        if ctx.t_s < self.t2_s - lead:
            return None
        good = ctx.fresh_measurement and ctx.estimate_usable
        if not good and ctx.t_s < self.t2_s - SECOND_LAST_CALL_LEAD_FRACTION * lead:
            return None
        self.state = InPlaneState.COMPLETE
        return self._second(ctx, events, from_prediction=not good)

    def _second_slot(self, ctx: ControlContext, events: StepEvents) -> None:
        """Move M2 by whole orbits (u_M1 + pi stays, so the De correction of the pair too) while its slot
        is in an exclusion window or too close to be executed (updates missed past its last call)."""
        f = ctx.filt
        orbit = TWO_PI / f.n_rad_s
        windows = ctx.tc.exclusion_windows_s()
        t2 = self.t2_s
        late = ctx.t_s - (t2 - LATEST_COMMAND_LEAD_FRACTION * ctx.tc.cmd_lead_time_s)
        if late > 0.0:
            t2 += math.ceil(late / orbit) * orbit
        t2 = next_slot_outside_exclusions(t2, orbit_s=orbit, windows=windows)
        if t2 != self.t2_s:
            self.t2_s = t2
            self.second_moved = events.second_moved = True

    def _second(self, ctx: ControlContext, events: StepEvents, *, from_prediction: bool) -> ManeuverCommand:
        """The second maneuver: Eq. (44) on the estimate predicted to t_M2, else the burn planned with M1 (Eq. 29).

        The planned burn is used when the filter was lost (re-initialised since M1 and not usable
        again: the raw pair it restarted from knows less than the plan) or when Eq. (44) exceeds
        the size limit; both burns passed the gate when M1 was commanded.  A moved M2 re-aims
        Da^t with Eq. (19) so that Du still reaches its target at the end of the period (if at
        least an orbit of it is left).  Not subject to the safety inhibition (module docstring).
        """
        f = ctx.filt
        lost = not f.initialized or (self.filter_lost_since_first and not ctx.estimate_usable)
        dv = np.array([0.0, math.nan, 0.0])
        if not lost:
            x2 = f.predict(self.t2_s)
            aim = self._second_da_target_m(ctx, x2)
            dv[1] = second_maneuver_dv_t(da_target_m=aim, da_now_m=float(x2[DA]), n_rad_s=f.n_rad_s)
            if not within_size_limit(dv, ctx.max_dv_m_s):
                events.refused_too_large = True
                lost = True
        if lost:
            # the planned burn reaches the pair's Da^t; aiming at 0 instead moves Da by -Da^t (Eq. 24)
            aim = 0.0 if not ctx.tc.inplane_enabled else self.da_target_m
            dv[1] = self.dv2_planned_m_s - 0.5 * f.n_rad_s * (aim - self.da_target_m)
            events.second_planned = True
        else:
            events.second_from_prediction = from_prediction
        self.plan_da_m = aim
        if not self.reaction_pair and f.initialized:  # where the pair left De: the plan's, until the next
            x_after = f.predict(self.t2_s)
            self.plan_ade_m = tuple(float(v) for v in ade_after_along_track_burns_m(
                np.array((x_after[DEX], x_after[DEY])), (((self.u1_rad + math.pi) % TWO_PI, -2.0 / f.n_rad_s * float(dv[1])),)))
            self.plan_ade_t_s = self.t2_s
        return _command(self.t2_s, dv, "inplane-2")

    def _second_da_target_m(self, ctx: ControlContext, x2: np.ndarray) -> float:
        """Da^t for M2: the pair's (Eq. 43); for a moved M2 the Da that brings Du from its value
        predicted at the new t_M2 to the plan's target at the end of the period (Eq. 19); and 0
        when in-plane control was disabled since M1: no next pair will stop the Du drift that a
        Da^t sweeps through the window, so the pair leaves the formation without one."""
        if not ctx.tc.inplane_enabled:
            return 0.0
        f = ctx.filt
        span = self.plan_t_end_s - self.t2_s
        reaim = (self.second_moved and span >= TWO_PI / f.n_rad_s) or (self.reaction_pair and span > 0.0)
        if not reaim:
            return self.da_target_m
        other, j2 = self._du_drift_over_m(ctx, span)
        self._set_plan(self.plan_du_target_m, self.t2_s, self.plan_t_end_s, other, j2)
        return da_for_du_target_m(du_now_m=float(x2[DU]), du_target_m=self.plan_du_target_m, du_drift_other_m=other, n_rad_s=f.n_rad_s, span_s=span)

    def _finish_cycle(self, ctx: ControlContext) -> None:
        """State 5 -> 1: the next cycle is planned so that its first maneuver falls one period after this one.
        After a reaction pair, 5 -> 2: the regular cycle resumes at once (its M1 at the reaction's horizon end)."""
        orbit = TWO_PI / ctx.filt.n_rad_s
        if self.reaction_pair:
            self.reaction_pair = False
            if self.closing is None:
                self.state = InPlaneState.PLAN
                return
            self.t1_s, self.u1_rad = self.closing[0], self.closing[1]
            self.t2_s = self.t1_s + 0.5 * orbit
            self.closing_pair = True
            self.next_m1_earliest_s = -math.inf
            self.state = InPlaneState.FIRST_PENDING
            return
        if self.closing_pair:  # back to the regular cycle as it was scheduled
            self.closing_pair = False
            self.t_next_cycle_s = self.closing[4]
            self.closing = None
            self.state = InPlaneState.WAIT_CYCLE
            if ctx.tc.midcycle_trim:
                self.trims_left = trims_per_period(self.plan_t_end_s - self.t2_s, orbit)
                self._schedule_trim(ctx, after_s=self.t2_s)
            return
        period = orbit * ctx.tc.control_period_orbits
        self.t_next_cycle_s = self.t1_s + period - 0.5 * orbit - ctx.tc.cmd_lead_time_s - 10.0
        self.state = InPlaneState.WAIT_CYCLE
        if ctx.tc.midcycle_trim:
            self.trims_left = trims_per_period(self.plan_t_end_s - self.t2_s, orbit)
            self._schedule_trim(ctx, after_s=self.t2_s)
            self._schedule_return_check(ctx)

    def _schedule_return_check(self, ctx: ControlContext) -> None:
        """State 5 -> 6 (option, N >= 6): check Du's offset from the regular line RETURN_CHECK_ORBITS after
        M2, ahead of the regular trims (the first of them kept for after the check); the return's two
        trims must fall outside the exclusion windows and before the period's last two orbits."""
        orbit = TWO_PI / ctx.filt.n_rad_s
        if ctx.tc.control_period_orbits < RETURN_MIN_PERIOD_ORBITS or self.guidance is None:
            return
        t_check = self.t2_s + RETURN_CHECK_ORBITS * orbit
        t_close = t_check + RETURN_HORIZON_ORBITS * orbit
        windows = ctx.tc.exclusion_windows_s()
        if t_close > self.plan_t_end_s - 2.0 * orbit or in_exclusion_window(t_check, windows) or in_exclusion_window(t_close, windows):
            return
        self.return_next_trim_s = self.t_trim_s if self.state == InPlaneState.TRIM_PENDING else math.nan
        self.return_check_s = self.t_trim_s = t_check
        self.state = InPlaneState.TRIM_PENDING

    def _start_return(self, ctx: ControlContext, events: StepEvents) -> ManeuverCommand | None:
        """State 6 -> 6 (option): Du off the regular line (:func:`regular_du_line_m`) by more than
        RETURN_MIN_DEVIATION_M after a pair: a trim aims Du at the line RETURN_HORIZON_ORBITS later
        (Eq. 19; dv_T = -(n/2)(Da' - Da), Eq. 24), and the closing trim there re-aims Du at the
        period's target (the regular trim's Eq. 19).  Otherwise the regular trims go on as planned."""
        self.return_check_s = math.nan
        f = ctx.filt
        g = self.guidance
        orbit = TWO_PI / f.n_rad_s
        x = f.predict(self.t_trim_s)
        t_close = self.t_trim_s + RETURN_HORIZON_ORBITS * orbit
        line = dict(du_target_m=self.plan_du_target_m, du_excursion_m=g.du_excursion_m, t_start_s=self.t2_s, t_end_s=self.plan_t_end_s)
        offset = float(x[DU]) - regular_du_line_m(self.t_trim_s, **line)
        command = None
        if abs(offset) > RETURN_MIN_DEVIATION_M:
            da_new, dv_t, _, _ = self._trim_for_du(ctx, x, du_target_m=regular_du_line_m(t_close, **line), t_end_s=t_close)
            command = _check_and_command(ctx, events, self.t_trim_s, np.array([0.0, dv_t, 0.0]), "inplane-return")
        if command is not None:
            self.plan_da_m = da_new
            self.return_dv_t_m_s = dv_t
            self.return_closing = True
            self.t_trim_s = t_close
            return command
        if math.isfinite(self.return_next_trim_s):
            self.t_trim_s = self.return_next_trim_s
        else:
            self.state = InPlaneState.WAIT_CYCLE
        return None

    def _close_return(self, ctx: ControlContext, events: StepEvents) -> ManeuverCommand | None:
        """State 6 -> 6 or 1: the closing trim of a return, like M2 commanded whatever happens: moved by
        whole orbits out of an exclusion window set since; on fresh usable data the regular trim's
        re-aim of Du at the period's target; from the prediction when the data stay stale until half
        the lead time is left; the opposite of the first trim (Da back where the pair left it) when
        in-plane control was disabled, the filter is not initialised or the re-aim exceeds the size
        limit.  Not inhibited by the passive-safety alarm: the first trim alone is the hazard."""
        if ctx.t_s < self.t_trim_s - ctx.tc.cmd_lead_time_s:
            return None
        if in_exclusion_window(self.t_trim_s, ctx.tc.exclusion_windows_s()):  # a window set since: whole orbits later
            moved = shift_past_exclusions((self.t_trim_s,), orbit_s=TWO_PI / ctx.filt.n_rad_s, windows=ctx.tc.exclusion_windows_s())
            if moved is not None:
                self.t_trim_s = moved[0]
                events.postponed_by_exclusion = True
                return None
        usable = ctx.estimate_usable and ctx.fresh_measurement
        if not usable and ctx.t_s < self.t_trim_s - SECOND_LAST_CALL_LEAD_FRACTION * ctx.tc.cmd_lead_time_s:
            return None
        self.return_closing = False
        f = ctx.filt
        dv = np.array([0.0, -self.return_dv_t_m_s, 0.0])
        if ctx.tc.inplane_enabled and f.initialized:
            da_new, dv_t, other, j2 = self._reaim_at_period_end(ctx)
            reaim = np.array([0.0, dv_t, 0.0])
            if within_size_limit(reaim, ctx.max_dv_m_s):
                dv = reaim
                self._set_plan(self.plan_du_target_m, self.t_trim_s, self.plan_t_end_s, other, j2)
                self.plan_da_m = da_new
            else:
                events.refused_too_large = True
        t_burn = self.t_trim_s
        self.trims_left -= 1
        self.state = InPlaneState.WAIT_CYCLE if ctx.tc.inplane_enabled else InPlaneState.OFF
        if ctx.tc.inplane_enabled:
            self._schedule_trim(ctx, after_s=t_burn)
        return _command(t_burn, dv, "inplane-return-close")

    def _schedule_trim(self, ctx: ControlContext, *, after_s: float) -> None:
        """Next trim: the rest of the period after ``after_s`` split evenly among the trims left."""
        if self.trims_left <= 0:
            return
        self.t_trim_s = after_s + (self.plan_t_end_s - after_s) / (self.trims_left + 1)
        if not in_exclusion_window(self.t_trim_s, ctx.tc.exclusion_windows_s()):
            self.state = InPlaneState.TRIM_PENDING

    def _skip_cycle(self, ctx: ControlContext) -> None:
        """A command was refused or inhibited: no maneuver this cycle, try again one orbit later."""
        self.t_next_cycle_s = ctx.t_s + TWO_PI / ctx.filt.n_rad_s
        self.reaction_pair = self.closing_pair = False
        self.state = InPlaneState.WAIT_CYCLE


@dataclass
class OutOfPlaneStateMachine:
    """Out-of-plane control: one cross-track maneuver when Di leaves its tolerance (Eq. 25)."""

    state: OutOfPlaneState = OutOfPlaneState.OFF
    t_m_s: float = math.nan
    u_m_rad: float = math.nan

    @property
    def busy(self) -> bool:
        return self.state in (OutOfPlaneState.PENDING, OutOfPlaneState.COMPLETE)

    def _correction_m(self, ctx: ControlContext, x: np.ndarray) -> np.ndarray:
        f = ctx.filt
        g = plan_cycle(
            roe_nominal_m=np.asarray(ctx.tc.roe_nominal_m, dtype=float),
            n_orbits=ctx.tc.control_period_orbits,
            n_rad_s=f.n_rad_s,
            a_m=f.a_m,
            i_rad=f.i_rad,
        )
        return g.adi_desired_m - np.array((x[DIX], x[DIY]))

    def step(self, ctx: ControlContext, events: StepEvents, *, other_busy: bool) -> ManeuverCommand | None:
        if not ctx.tc.outofplane_enabled:
            self.state = OutOfPlaneState.OFF
            return None
        if self.state == OutOfPlaneState.PENDING and not ctx.estimate_usable:
            events.aborted = True
            self.state = OutOfPlaneState.OFF
            return None
        f = ctx.filt
        if self.state == OutOfPlaneState.OFF:
            if ctx.estimate_usable:
                self.state = OutOfPlaneState.MONITOR
            return None
        if self.state == OutOfPlaneState.MONITOR:
            if not ctx.estimate_usable or other_busy:
                return None
            ddi = self._correction_m(ctx, f.x_m)
            if float(np.linalg.norm(ddi)) <= ctx.tc.oop_tolerance_m:
                return None
            self.u_m_rad = out_of_plane_maneuver(ddi, f.n_rad_s).u_rad
            orbit = TWO_PI / f.n_rad_s
            t_m = next_epoch_at_latitude_s(
                t_s=ctx.t_s, u_now_rad=f.u_rad, u_target_rad=self.u_m_rad, n_rad_s=f.n_rad_s, earliest_s=ctx.t_s + ctx.tc.cmd_lead_time_s + 10.0
            )
            shifted = shift_past_exclusions((t_m,), orbit_s=orbit, windows=ctx.tc.exclusion_windows_s())
            if shifted is None:
                events.postponed_by_exclusion = True
                return None
            events.postponed_by_exclusion = shifted[0] != t_m
            self.t_m_s = shifted[0]
            self.state = OutOfPlaneState.PENDING
            return None
        if self.state == OutOfPlaneState.PENDING:
            if ctx.t_s < self.t_m_s - ctx.tc.cmd_lead_time_s:
                return None
            if not ctx.fresh_measurement:
                if ctx.t_s >= self.t_m_s - LATEST_COMMAND_LEAD_FRACTION * ctx.tc.cmd_lead_time_s:
                    events.aborted = True
                    self.state = OutOfPlaneState.MONITOR
                return None
            ddi = self._correction_m(ctx, f.predict(self.t_m_s))
            direction = np.array((math.cos(self.u_m_rad), math.sin(self.u_m_rad)))
            dv_n = -f.n_rad_s * float(ddi @ direction)  # Eq. (25) at the fixed location u_M
            command = _check_and_command(ctx, events, self.t_m_s, np.array([0.0, 0.0, dv_n]), "outofplane")
            self.state = OutOfPlaneState.COMPLETE if command is not None else OutOfPlaneState.MONITOR
            return command
        if self.state == OutOfPlaneState.COMPLETE:
            if ctx.t_s > self.t_m_s + TWO_PI / f.n_rad_s:
                self.state = OutOfPlaneState.MONITOR
            return None
        self.state = OutOfPlaneState.OFF
        return None
