"""Finite state machines of the in-plane and out-of-plane control sequences (Fig. 5).

The paper gives the GRAFCET chart without its text; the states, actions and transitions
below are this implementation's definition (docs/taff.md has the same tables).  A state's
action runs at every 10 s update while the state is active; a transition fires only from the
active state.  Any state returns to OFF (0) when control is disabled by telecommand, and the
states that need the estimate (PLAN, FIRST_PENDING, SECOND_PENDING / PENDING) abort to OFF
when it is not usable (unconverged, stale or invalid) -- no maneuver is ever commanded from
such an estimate.

In-plane (Eqs. 20-22, 29-31, 34-38, 43-44):

| state | name           | action                                                        | transition to next                     |
|-------|----------------|---------------------------------------------------------------|----------------------------------------|
| 0     | OFF            | none                                                          | enabled and estimate usable -> 2       |
| 1     | WAIT_CYCLE     | none                                                          | t >= start of next control cycle -> 2  |
| 2     | PLAN           | guidance; u_M1 (Eq. 30) and t_M1 outside exclusion windows    | plan made -> 3                         |
| 3     | FIRST_PENDING  | wait                                                          | t >= t_M1 - lead: command M1 -> 4      |
| 4     | SECOND_PENDING | wait                                                          | t >= t_M2 - lead: command M2 (Eq. 44) -> 5 |
| 5     | COMPLETE       | wait for M2 to be executed                                    | t > t_M2 -> 1 (-> 6 with the mid-period trim) |
| 6     | TRIM_PENDING   | (option, beyond the paper) wait for the next trim: the rest of the period split among max(1, (T - pi/n) / 5 orbits) trims, or one orbit after a ground maneuver (from 1) | t >= t_trim - lead and fresh data: command the trim -> 6 (next trim) or 1 |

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
from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from .control import along_track_pair_at_latitude, out_of_plane_maneuver, second_maneuver_dv_t
from .guidance import CycleGuidance, plan_cycle, target_da_m
from .observer import RelativeNavigationFilter
from .roe import DA, DEX, DEY, DIX, DIY, DU
from .safety import maneuver_worsens_safety
from .telecommands import Telecommands

TWO_PI = 2.0 * math.pi


class InPlaneState(IntEnum):
    OFF = 0
    WAIT_CYCLE = 1
    PLAN = 2
    FIRST_PENDING = 3
    SECOND_PENDING = 4
    COMPLETE = 5
    TRIM_PENDING = 6


class OutOfPlaneState(IntEnum):
    OFF = 0
    MONITOR = 1
    PENDING = 2
    COMPLETE = 3


@dataclass(frozen=True)
class ManeuverCommand:
    """An impulsive maneuver for the chaser's thrusters: epoch (s), RTN dv (m/s), and its origin."""

    epoch_s: float
    dv_rtn_m_s: tuple[float, float, float]
    source: str


@dataclass(frozen=True)
class ControlContext:
    """What the state machines see at one update."""

    t_s: float
    estimate_usable: bool
    fresh_measurement: bool
    """The estimate was updated with a valid measurement at this very update (commands need it)."""
    filt: RelativeNavigationFilter
    tc: Telecommands
    safety_alarm: bool
    max_dv_m_s: float
    drift_estimate_gain: float = 0.3
    drift_reference_span_orbits: float = 15.0


@dataclass
class StepEvents:
    """Side results of one update, for the flight software's flags."""

    inhibited_by_safety: bool = False
    postponed_by_exclusion: bool = False
    refused_too_large: bool = False
    aborted: bool = False


def next_epoch_at_latitude_s(*, t_s: float, u_now_rad: float, u_target_rad: float, n_rad_s: float, earliest_s: float) -> float:
    """First epoch >= earliest_s at which the mean argument of latitude equals u_target (u = u0 + n dt)."""
    epoch = t_s + ((u_target_rad - u_now_rad) % TWO_PI) / n_rad_s
    if epoch < earliest_s:
        epoch += math.ceil((earliest_s - epoch) * n_rad_s / TWO_PI) * TWO_PI / n_rad_s
    return epoch


TRIM_SPACING_ORBITS = 5.0
"""Trims are spaced by about this many orbits (N = 15: two; N = 3: one, in the middle)."""


def trims_per_period(span_s: float, orbit_s: float) -> int:
    """Number of trims between the second maneuver and the end of the period (at least one)."""
    return max(1, int(span_s / (TRIM_SPACING_ORBITS * orbit_s)))


def in_exclusion_window(epoch_s: float, windows: tuple[tuple[float, float], ...]) -> bool:
    """True when epoch_s falls inside one of the maneuver exclusion windows."""
    return any(start <= epoch_s <= end for start, end in windows)


def shift_past_exclusions(epochs_s: tuple[float, ...], *, orbit_s: float, windows: tuple[tuple[float, float], ...], max_orbits: int = 200) -> tuple[float, ...] | None:
    """Delay a group of maneuver epochs by whole orbits (same orbit location) until none is excluded."""
    for k in range(max_orbits + 1):
        shifted = tuple(e + k * orbit_s for e in epochs_s)
        if not any(in_exclusion_window(e, windows) for e in shifted):
            return shifted
    return None


def _check_and_command(ctx: ControlContext, events: StepEvents, epoch_s: float, dv: np.ndarray, source: str) -> ManeuverCommand | None:
    """Common gate of every command: size limit and the passive-safety inhibition (Eq. 56)."""
    if not np.all(np.isfinite(dv)) or float(np.linalg.norm(dv)) > ctx.max_dv_m_s:
        events.refused_too_large = True
        return None
    if ctx.safety_alarm:
        filt = ctx.filt
        before = filt.predict(epoch_s)
        after = before + filt.maneuver_map(epoch_s=epoch_s, t_eval_s=epoch_s) @ dv
        if maneuver_worsens_safety(before, after):
            events.inhibited_by_safety = True
            return None
    return ManeuverCommand(epoch_s, (float(dv[0]), float(dv[1]), float(dv[2])), source)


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
    da_drift_rate_m_s: float = 0.0
    """On-board estimate of the slow drift of Da (differential drag), from the Du residual of each cycle."""
    t_trim_s: float = math.nan
    trims_left: int = 0
    external_handled_s: float = -math.inf
    # the Du plan in force: the target at its end, and the drift it assumed (for the drift estimate)
    plan_du_target_m: float = math.nan
    plan_t_start_s: float = math.nan
    plan_t_end_s: float = math.nan
    plan_other_m: float = 0.0
    plan_j2_m: float = 0.0

    @property
    def busy(self) -> bool:
        return self.state in (InPlaneState.FIRST_PENDING, InPlaneState.SECOND_PENDING, InPlaneState.COMPLETE, InPlaneState.TRIM_PENDING)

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
        if not ctx.tc.inplane_enabled:
            self.state = InPlaneState.OFF
            return None
        needs_estimate = self.state in (InPlaneState.PLAN, InPlaneState.FIRST_PENDING, InPlaneState.SECOND_PENDING, InPlaneState.TRIM_PENDING)
        if needs_estimate and not ctx.estimate_usable:
            events.aborted = True
            self.state = InPlaneState.OFF
            return None
        if self.state == InPlaneState.OFF:
            if ctx.estimate_usable:
                self.state = InPlaneState.PLAN
            return None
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
            return self._when_due(ctx, events, self.t1_s, self._first)
        if self.state == InPlaneState.SECOND_PENDING:
            return self._when_due(ctx, events, self.t2_s, self._second)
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
            if ctx.t_s >= self.t_trim_s - 0.25 * ctx.tc.cmd_lead_time_s:
                events.aborted = True
                self.state = InPlaneState.WAIT_CYCLE  # no trim this period; the cycle goes on
            return None
        # unknown state: fall back to the safe one
        self.state = InPlaneState.OFF
        return None

    def _when_due(self, ctx: ControlContext, events: StepEvents, epoch_s: float, issue) -> ManeuverCommand | None:
        """Issue a pending maneuver from lead time before its epoch, on an update with fresh data.

        If no fresh measurement came before a quarter of the lead time remains, the cycle is
        skipped (a command issued later could not be executed in time).
        """
        if ctx.t_s < epoch_s - ctx.tc.cmd_lead_time_s:
            return None
        if ctx.fresh_measurement:
            return issue(ctx, events)
        if ctx.t_s >= epoch_s - 0.25 * ctx.tc.cmd_lead_time_s:
            events.aborted = True
            self._skip_cycle(ctx)
        return None

    def _plan(self, ctx: ControlContext, events: StepEvents) -> None:
        """State 2: guidance of the cycle, location of the first maneuver (Eq. 30), exclusion windows."""
        f = ctx.filt
        self.guidance = g = self._guidance(ctx)
        dde = g.ade_desired_m - np.array((f.x_m[DEX], f.x_m[DEY]))
        self.u1_rad = math.atan2(float(dde[1]), float(dde[0])) % TWO_PI
        orbit = TWO_PI / f.n_rad_s
        t1 = next_epoch_at_latitude_s(
            t_s=ctx.t_s, u_now_rad=f.u_rad, u_target_rad=self.u1_rad, n_rad_s=f.n_rad_s, earliest_s=ctx.t_s + ctx.tc.cmd_lead_time_s + 10.0
        )
        shifted = shift_past_exclusions((t1, t1 + 0.5 * orbit), orbit_s=orbit, windows=ctx.tc.exclusion_windows_s())
        if shifted is None:
            events.postponed_by_exclusion = True
            self.t_next_cycle_s = ctx.t_s + orbit
            self.state = InPlaneState.WAIT_CYCLE
            return
        if shifted[0] != t1:
            events.postponed_by_exclusion = True
        self.t1_s, self.t2_s = shifted
        self.state = InPlaneState.FIRST_PENDING

    def _first(self, ctx: ControlContext, events: StepEvents) -> ManeuverCommand | None:
        """State 3 -> 4: the first maneuver of the pair from the estimate predicted to t_M1, Eqs. (29), (43)."""
        f = ctx.filt
        x1 = f.predict(self.t1_s)
        self._update_drift_estimate(ctx, x1)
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
        dv1, _, _ = along_track_pair_at_latitude(
            ade_correction_m=dde, da_correction_m=self.da_target_m - float(x1[DA]), u1_rad=self.u1_rad, n_rad_s=f.n_rad_s
        )
        command = _check_and_command(ctx, events, self.t1_s, np.array([0.0, dv1, 0.0]), "inplane-1")
        if command is None:
            self._skip_cycle(ctx)
            return None
        self._set_plan(g.adu_target_m, self.t1_s, self.t1_s + g.period_s, g.du_drift_other_m, g.du_drift_j2_m)
        self.state = InPlaneState.SECOND_PENDING
        return command

    def _set_plan(self, du_target_m: float, t_start_s: float, t_end_s: float, other_m: float, j2_m: float) -> None:
        self.plan_du_target_m, self.plan_t_start_s, self.plan_t_end_s, self.plan_other_m, self.plan_j2_m = du_target_m, t_start_s, t_end_s, other_m, j2_m

    def _update_drift_estimate(self, ctx: ControlContext, x1: np.ndarray) -> None:
        """Learn the Du drift of differential drag from the residual of the last plan.

        At the first maneuver of a cycle Du should sit at the target of the plan in force (Eq. 43,
        or the mid-period trim; both exact in the linear model).  The residual, plus the drift the
        plan assumed, minus its J2 part (Eq. 35), is the observed drag drift over the plan's span
        S; through Eq. (36), a dDu_d = -3/4 n (dDa/dt) S^2, it gives an observed Da drift rate,
        and the estimate moves a fraction ``drift_estimate_gain`` towards it.  Plans disturbed by
        a ground maneuver (2 % of 5 cm/s: metres of Da) or not ending at this maneuver are not used.

        What is learned is the effective drift the control sees: besides drag it holds the
        filter's lag behind a drifting Da (measured: about 1.5 times 2 f_T / n, docs/validation.md).
        """
        f = ctx.filt
        if not math.isfinite(self.plan_du_target_m):
            return
        if abs(self.t1_s - self.plan_t_end_s) > 0.1 * TWO_PI / f.n_rad_s or f.t_last_external_maneuver_s >= self.plan_t_start_s:
            return
        span = self.plan_t_end_s - self.plan_t_start_s
        residual = float(x1[DU]) - self.plan_du_target_m
        drag_observed = residual + self.plan_other_m - self.plan_j2_m
        rate_observed = drag_observed / (-0.75 * f.n_rad_s * span**2)
        # the residual's noise (metres, whatever the span) weighs 1/S^2 in the rate: short spans count less
        weight = min(1.0, (span / (ctx.drift_reference_span_orbits * TWO_PI / f.n_rad_s)) ** 2)
        self.da_drift_rate_m_s += ctx.drift_estimate_gain * weight * (rate_observed - self.da_drift_rate_m_s)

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
        """State 6 -> 1 (option): one along-track burn in the middle of the period re-aims Du at its target.

        With t_e the end of the period (the next first maneuver) and S = t_e - t_trim, Eq. (19)
        gives Du(t_e) = Du + other - 3/2 n Da' S, so Da' = (Du + other - Du^t) / (3/2 n S) and
        dv_T = -(n/2)(Da' - Da) (Eq. 24); ``other`` is the drift over S that the law of the
        cycle puts into Eq. (43) (J2, and drag when compensating; none with the paper's law).
        It halves the lever arm of the Da error of the pair (3/2 n T per metre) and removes a
        ground maneuver's error within the period.
        """
        f = ctx.filt
        x = f.predict(self.t_trim_s)
        span = self.plan_t_end_s - self.t_trim_s
        g = self.guidance
        j2 = g.du_drift_j2_m * span / g.period_s if g is not None else 0.0
        other = g.du_drift_other_over_m(span, da_rate_m_s=self.da_drift_rate_m_s, n_rad_s=f.n_rad_s) if g is not None else 0.0
        da_new = (float(x[DU]) + other - self.plan_du_target_m) / (1.5 * f.n_rad_s * span)
        dv_t = -0.5 * f.n_rad_s * (da_new - float(x[DA]))
        self.state = InPlaneState.WAIT_CYCLE
        self.trims_left -= 1
        command = _check_and_command(ctx, events, self.t_trim_s, np.array([0.0, dv_t, 0.0]), "inplane-trim")
        if command is not None:
            self._set_plan(self.plan_du_target_m, self.t_trim_s, self.plan_t_end_s, other, j2)
        self._schedule_trim(ctx, after_s=self.t_trim_s)
        return command

    def _second(self, ctx: ControlContext, events: StepEvents) -> ManeuverCommand | None:
        """State 4 -> 5: the second maneuver recomputed from the current estimate, Eq. (44)."""
        f = ctx.filt
        windows = ctx.tc.exclusion_windows_s()
        if in_exclusion_window(self.t2_s, windows):
            shifted = shift_past_exclusions((self.t2_s,), orbit_s=TWO_PI / f.n_rad_s, windows=windows)
            events.postponed_by_exclusion = True
            if shifted is None:
                self._skip_cycle(ctx)
                return None
            self.t2_s = shifted[0]
            return None
        x2 = f.predict(self.t2_s)
        dv_t = second_maneuver_dv_t(da_target_m=self.da_target_m, da_now_m=float(x2[DA]), n_rad_s=f.n_rad_s)
        command = _check_and_command(ctx, events, self.t2_s, np.array([0.0, dv_t, 0.0]), "inplane-2")
        if command is None:
            self._skip_cycle(ctx)
            return None
        self.state = InPlaneState.COMPLETE
        return command

    def _finish_cycle(self, ctx: ControlContext) -> None:
        """State 5 -> 1: the next cycle is planned so that its first maneuver falls one period after this one."""
        orbit = TWO_PI / ctx.filt.n_rad_s
        period = orbit * ctx.tc.control_period_orbits
        self.t_next_cycle_s = self.t1_s + period - 0.5 * orbit - ctx.tc.cmd_lead_time_s - 10.0
        self.state = InPlaneState.WAIT_CYCLE
        if ctx.tc.midcycle_trim:
            self.trims_left = trims_per_period(self.plan_t_end_s - self.t2_s, orbit)
            self._schedule_trim(ctx, after_s=self.t2_s)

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
                if ctx.t_s >= self.t_m_s - 0.25 * ctx.tc.cmd_lead_time_s:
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
