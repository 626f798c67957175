"""The in-plane machine's planners and policies: pure functions of the estimate, the guidance and the
plan in force, each returning what the machine (:class:`taff_fmu.state_machine.InPlaneStateMachine`)
then commits.  Nothing here changes an object it is given.

Two policies serve every phase:

- :func:`delay_by_orbits`: delay epochs by whole orbits (the same orbit locations, Eq. 30) until
  they are clear; the pairs (and the out-of-plane maneuver) give up after :data:`MAX_DELAY_ORBITS`,
  M2 and a return's closing trim never do, a trim is dropped at once (``max_orbits=0``);
- :func:`lead_time`: a command is due from the lead time before its epoch on ready data; past its
  last call it is missed (M1, a trim, the out-of-plane maneuver) or commanded anyway (M2, a
  return's closing trim).
"""

from __future__ import annotations

import enum
import math
from dataclasses import replace
from typing import Callable, NamedTuple

import numpy as np

from .control import along_track_pair_at_latitude, second_maneuver_dv_t
from .dynamics import eccentricity_phase_rate_rad_s
from .guidance import CycleGuidance, target_da_m
from .inplane_state import ClosingSlot, DuPlan, Pair, PairKind
from .roe import DA, DEX, DEY, DU
from .safety import maneuver_worsens_safety

TWO_PI = 2.0 * math.pi

MAX_DELAY_ORBITS = 200
"""A pair (or a single burn that may wait) is delayed by at most this many whole orbits."""
REACTION_HORIZON_MIN_ORBITS = 0.4
"""The reaction pair's Du catch-up ends at the next regular first maneuver, at least this long after its M2 (orbits)."""


# -- the policies ------------------------------------------------------------------------------------
Windows = tuple[tuple[float, float], ...]


def delay_by_orbits(epochs_s: tuple[float, ...], *, orbit_s: float, skip: Callable[[tuple[float, ...]], int],
                    max_orbits: int | None = MAX_DELAY_ORBITS) -> tuple[float, ...] | None:
    """The epochs delayed by the fewest whole orbits k (each ``epoch + k orbit_s``) that ``skip`` finds clear.

    ``skip(epochs)`` is 0 for clear epochs, else the orbits to add at least (1 for a stepwise
    search, more to jump past a window).  None when k would exceed ``max_orbits``; with
    ``max_orbits=None`` the search never gives up (finite windows: it ends).
    """
    shifted, k = epochs_s, 0
    while True:
        more = skip(shifted)
        if more == 0:
            return shifted
        k += more
        if max_orbits is not None and k > max_orbits:
            return None
        shifted = tuple(e + k * orbit_s for e in epochs_s)


def in_exclusion_window(epoch_s: float, windows: Windows) -> bool:
    """True when epoch_s falls inside one of the maneuver exclusion windows."""
    return any(start <= epoch_s <= end for start, end in windows)


def pair_blocked(t1_s: float, t2_s: float, *, lead_s: float, windows: Windows, ground_epochs_s: tuple[float, ...]) -> bool:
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


def pair_clear(*, lead_s: float, windows: Windows, ground_epochs_s: tuple[float, ...]) -> Callable[[tuple[float, ...]], int]:
    """:func:`delay_by_orbits`'s test for a pair (t1, t2): one orbit more while :func:`pair_blocked`."""
    return lambda e: int(pair_blocked(e[0], e[1], lead_s=lead_s, windows=windows, ground_epochs_s=ground_epochs_s))


def points_clear(windows: Windows) -> Callable[[tuple[float, ...]], int]:
    """:func:`delay_by_orbits`'s test for single burns: one orbit more while one of them is in a window."""
    return lambda e: int(any(in_exclusion_window(x, windows) for x in e))


def past_window(windows: Windows, *, orbit_s: float) -> Callable[[tuple[float, ...]], int]:
    """:func:`delay_by_orbits`'s test for one burn that jumps past the end of the window holding it."""
    def skip(e: tuple[float, ...]) -> int:
        ends = [end for start, end in windows if start <= e[0] <= end]
        return 0 if not ends else math.floor((max(ends) - e[0]) / orbit_s) + 1
    return skip


class Due(enum.Enum):
    """Where a command stands against its lead time (:func:`lead_time`)."""

    EARLY = "early"
    """Before the lead time."""
    WAIT = "wait"
    """Within the lead time, the data not ready, before the last call."""
    DUE = "due"
    """Within the lead time on ready data: command it."""
    LAST_CALL = "last call"
    """Past the last call without ready data: command it anyway (from the prediction)."""
    MISSED = "missed"
    """Past the last call without ready data: give it up."""


def lead_time(t_s: float, epoch_s: float, *, lead_s: float, ready: bool, last_call_fraction: float, anyway: bool) -> Due:
    """The command lead time: a command for ``epoch_s`` is due from ``lead_s`` before it on ready data; when
    none came and only ``last_call_fraction`` of the lead time is left it is commanded ``anyway`` from
    the prediction (:attr:`Due.LAST_CALL`) or given up (:attr:`Due.MISSED`)."""
    if t_s < epoch_s - lead_s:
        return Due.EARLY
    if ready:
        return Due.DUE
    if t_s >= epoch_s - last_call_fraction * lead_s:
        return Due.LAST_CALL if anyway else Due.MISSED
    return Due.WAIT


# -- shared geometry ---------------------------------------------------------------------------------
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


def ade_after_along_track_burns_m(ade_m: np.ndarray, burns: tuple[tuple[float, float], ...]) -> np.ndarray:
    """a De after along-track burns, each (u_rad, Da change m): Eq. (24), a dDe = dDa (cos u, sin u) (m).

    An along-track dv_T at u changes Da by -(2/n) dv_T and a De by -(2/n) dv_T (cos u, sin u).
    """
    out = np.array(ade_m, dtype=float)
    for u_rad, da_change_m in burns:
        out = out + da_change_m * np.array((math.cos(u_rad), math.sin(u_rad)))
    return out


def da_for_du_target_m(*, du_now_m: float, du_target_m: float, du_drift_other_m: float, n_rad_s: float, span_s: float) -> float:
    """Da that brings a Du to its target after span_s, Eq. (19): Du(t + S) = Du + other - 3/2 n Da S (m)."""
    return (du_now_m + du_drift_other_m - du_target_m) / (1.5 * n_rad_s * span_s)


def regular_du_line_m(t_s: float, *, du_target_m: float, du_excursion_m: float, t_start_s: float, t_end_s: float) -> float:
    """aDu of the stationary cycle at t_s, between the second maneuver (t_start_s) and the end of the period (m).

    In the stationary cycle Du ends each period at Du^t (Eq. 37), the pair moves it by the
    stationary excursion dDu_T (:func:`~taff_fmu.guidance.du_excursion_stationary_m`) and Eq. (43)
    brings it back to Du^t at the period's end: Du^t + dDu_T (t_e - t) / (t_e - t_M2), its J2 and
    drag drifts taken as linear over the period.
    """
    return du_target_m + du_excursion_m * (t_end_s - t_s) / (t_end_s - t_start_s)


class DriftModel(NamedTuple):
    """The Du drifts an Eq. (19) re-aim takes over a span: the guidance's law and the drift estimate."""

    guidance: CycleGuidance | None
    da_rate_m_s: float
    """The drift estimator's Da drift rate (m/s)."""
    n_rad_s: float

    def over_m(self, span_s: float) -> tuple[float, float]:
        """(other, J2) Du drifts over span_s: the J2 one (Eq. 35) pro rata, and what the guidance's law
        puts into Eq. (43) (:meth:`CycleGuidance.du_drift_other_over_m`) (m)."""
        g = self.guidance
        if g is None:
            return 0.0, 0.0
        j2 = g.du_drift_j2_m * span_s / g.period_s
        return g.du_drift_other_over_m(span_s, da_rate_m_s=self.da_rate_m_s, n_rad_s=self.n_rad_s), j2


def expected_ade_m(plan: DuPlan, t_s: float, *, n_rad_s: float, a_m: float, i_rad: float) -> np.ndarray | None:
    """a De the plan in force expects at t_s: what its last pair left, turned by J2, Eq. (17) (m); None: no plan."""
    if plan.ade_m is None:
        return None
    angle = eccentricity_phase_rate_rad_s(n_rad_s=n_rad_s, a_m=a_m, i_rad=i_rad) * (t_s - plan.ade_t_s)
    c, s_ = math.cos(angle), math.sin(angle)
    x, y = plan.ade_m
    return np.array((c * x - s_ * y, s_ * x + c * y))


# -- the pairs -----------------------------------------------------------------------------------------
def regular_first_slot(g: CycleGuidance, x_m: np.ndarray, *, t_s: float, u_rad: float, n_rad_s: float, lead_s: float,
                       m1_earliest_s: float) -> tuple[float, float]:
    """(t_M1 s, u_M1 rad) of the cycle's pair: u_M1 = atan2 of the De correction, Eq. (30), its next passage
    a lead time (and a step) from now.  After a reaction (``m1_earliest_s`` finite) not before that epoch,
    at u_M1 or u_M1 + pi, whichever comes first (a pair at u + pi makes the same correction, Eq. 29)."""
    dde = g.ade_desired_m - np.array((x_m[DEX], x_m[DEY]))
    u1 = math.atan2(float(dde[1]), float(dde[0])) % TWO_PI
    earliest = max(t_s + lead_s + 10.0, m1_earliest_s)
    t1 = next_epoch_at_latitude_s(t_s=t_s, u_now_rad=u_rad, u_target_rad=u1, n_rad_s=n_rad_s, earliest_s=earliest)
    if math.isfinite(m1_earliest_s):
        t1_opposite = next_epoch_at_latitude_s(t_s=t_s, u_now_rad=u_rad, u_target_rad=u1 + math.pi, n_rad_s=n_rad_s, earliest_s=earliest)
        if t1_opposite < t1:
            t1, u1 = t1_opposite, (u1 + math.pi) % TWO_PI
    return t1, u1


def pair_burns(dde: np.ndarray, x1: np.ndarray, *, u1_rad: float, du_target_m: float, n_orbits: float, du_drift_other_m: float,
               n_rad_s: float) -> tuple[float, float, float]:
    """(Da^t m, dv_T1 m/s, dv_T2 m/s) of a pair at u1 from the state x1 predicted to M1: Da^t by Eq. (43)
    with the part of the De correction ``dde`` achievable along u1, the burns by Eq. (29)."""
    direction = np.array((math.cos(u1_rad), math.sin(u1_rad)))
    c = float(dde @ direction)  # the part of the correction achievable at the planned location
    da_t = target_da_m(adu_target_m=du_target_m, adu_now_m=float(x1[DU]), da_now_m=float(x1[DA]), ade_correction_norm_m=c,
                       n_orbits=n_orbits, du_drift_other_m=du_drift_other_m)
    dv1, dv2, _ = along_track_pair_at_latitude(ade_correction_m=dde, da_correction_m=da_t - float(x1[DA]), u1_rad=u1_rad, n_rad_s=n_rad_s)
    return da_t, dv1, dv2


def de_axis_passage_s(ade_target_m: np.ndarray, x1: np.ndarray, burns: tuple[float, float], *, u1_rad: float, t2_s: float,
                      n_rad_s: float) -> tuple[float, float]:
    """(epoch s, u_axis rad): the first passage, at least REACTION_HORIZON_MIN_ORBITS after M2 at t2_s, of
    the axis (mod pi) of the De correction that is left after a pair's Da changes ``burns`` at u1 and
    u1 + pi (Eq. 24): atan2 of ade_target - a De after, Eq. (30)."""
    u2 = (u1_rad + math.pi) % TWO_PI
    ade_after = ade_after_along_track_burns_m(np.array((x1[DEX], x1[DEY])), ((u1_rad, burns[0]), (u2, burns[1])))
    dde = ade_target_m - ade_after
    u_axis = math.atan2(float(dde[1]), float(dde[0])) % TWO_PI
    orbit = TWO_PI / n_rad_s
    return next_epoch_at_latitude_mod_pi_s(t_s=t2_s, u_now_rad=u2, u_target_rad=u_axis, n_rad_s=n_rad_s,
                                           earliest_s=t2_s + REACTION_HORIZON_MIN_ORBITS * orbit), u_axis


def closing_pair_slot(expected_m: np.ndarray | None, x1: np.ndarray, burns: tuple[float, float], regular: tuple[float, float, float], *,
                      u1_rad: float, t2_s: float, n_rad_s: float) -> ClosingSlot | None:
    """The pair that closes a reaction (pair at u1, M2 at t2_s, Da changes ``burns``), or None (restart the cycle).

    It takes a De back to the plan's (``expected_m``, :func:`expected_ade_m`): its axis is that of
    the De the ground maneuver and the reaction left (Eq. 30, mod pi, :func:`de_axis_passage_s`).
    Only when the regular plan (``regular``: Du^t m, its end s, the next cycle's start s) has at
    least 1.5 orbits left after the closing pair; otherwise the regular cycle restarts right after
    the reaction (the next period is near anyway).
    """
    du_target, t_end, t_next_cycle = regular
    u2 = (u1_rad + math.pi) % TWO_PI
    orbit = TWO_PI / n_rad_s
    if expected_m is None or not (math.isfinite(du_target) and math.isfinite(t_end) and math.isfinite(t_next_cycle)):
        return None
    t_c, _ = de_axis_passage_s(expected_m, x1, burns, u1_rad=u1_rad, t2_s=t2_s, n_rad_s=n_rad_s)
    if t_end - (t_c + 0.5 * orbit) < 1.5 * orbit:
        return None
    u_at = (u2 + n_rad_s * (t_c - t2_s)) % TWO_PI
    return ClosingSlot(t_c, u_at, du_target, t_end, t_next_cycle)


class ReactionBurns(NamedTuple):
    """A reaction pair's burns (RTN m/s) and the plan they make."""

    first: np.ndarray
    second: np.ndarray
    da2_m: float
    """Da^t of M2 (Eq. 19) (m)."""
    du_aim_m: float
    t_end_s: float
    """The horizon end: the next regular M1, or the closing pair's (s)."""
    other_m: float
    j2_m: float
    closing: ClosingSlot | None


def reaction_burns(filt, g: CycleGuidance, plan: DuPlan, *, t1_s: float, t2_s: float, u1_rad: float, da_plan_m: float,
                   t_next_cycle_s: float, drift: DriftModel) -> ReactionBurns:
    """A reaction pair: M1 puts Da back where the plan expects it (Eq. 44 aimed at the plan's Da), M2
    re-aims Du (Eq. 19) at the regular target Du^t (Eq. 38) at the next regular first maneuver, or on
    the regular plan's line at the closing pair (Eqs. 24, 30, 17 for where they fall)."""
    n = filt.n_rad_s
    x1 = filt.predict(t1_s)
    first = np.array([0.0, second_maneuver_dv_t(da_target_m=da_plan_m, da_now_m=float(x1[DA]), n_rad_s=n), 0.0])
    x2 = filt.predict(t2_s) + filt.maneuver_map(epoch_s=t1_s, t_eval_s=t2_s) @ first
    regular = (plan.du_target_m, plan.t_end_s, t_next_cycle_s)
    expected = expected_ade_m(plan, t2_s, n_rad_s=n, a_m=filt.a_m, i_rad=filt.i_rad)
    da2, du_aim, closing = da_plan_m, g.adu_target_m, None
    for _ in range(2):  # the horizon end depends on M2's De change, M2 on the horizon: one refinement
        burns = (da_plan_m - float(x1[DA]), da2 - da_plan_m)
        t_end, _ = de_axis_passage_s(g.ade_desired_m, x1, burns, u1_rad=u1_rad, t2_s=t2_s, n_rad_s=n)
        du_aim = g.adu_target_m
        closing = closing_pair_slot(expected, x1, burns, regular, u1_rad=u1_rad, t2_s=t2_s, n_rad_s=n)
        if closing is not None:  # Du back on the regular plan's line at the closing pair (Eq. 19)
            t_end = closing[0]
            du_aim = regular[0] + 1.5 * n * da_plan_m * (regular[1] - t_end) - drift.over_m(regular[1] - t_end)[0]
        span = t_end - t2_s
        other, j2 = drift.over_m(span)
        da2 = da_for_du_target_m(du_now_m=float(x2[DU]), du_target_m=du_aim, du_drift_other_m=other, n_rad_s=n, span_s=span)
    second = np.array([0.0, second_maneuver_dv_t(da_target_m=da2, da_now_m=float(x2[DA]), n_rad_s=n), 0.0])
    return ReactionBurns(first, second, da2, du_aim, t_end, other, j2, closing)


def second_da_target_m(x2: np.ndarray, plan: DuPlan, pair: Pair, *, inplane_enabled: bool, drift: DriftModel) -> tuple[float, DuPlan]:
    """(Da^t m, plan) for M2 from the state x2 predicted to it: the pair's (Eq. 43); for a moved M2 (an
    orbit or more of the plan left) and a reaction's, the Da that brings Du from x2 to the plan's
    target at its end (Eq. 19), the plan then starting at t_M2; 0 when in-plane control was disabled
    since M1: no next pair will stop the Du drift that a Da^t sweeps through the window, so the pair
    leaves the formation without one."""
    if not inplane_enabled:
        return 0.0, plan
    span = plan.t_end_s - pair.t2_s
    reaim = (pair.second_moved and span >= TWO_PI / drift.n_rad_s) or (pair.kind is PairKind.REACTION and span > 0.0)
    if not reaim:
        return pair.da_target_m, plan
    other, j2 = drift.over_m(span)
    plan = plan.with_span(plan.du_target_m, pair.t2_s, plan.t_end_s, other, j2)
    return da_for_du_target_m(du_now_m=float(x2[DU]), du_target_m=plan.du_target_m, du_drift_other_m=other, n_rad_s=drift.n_rad_s, span_s=span), plan


class SecondBurn(NamedTuple):
    """The second maneuver's RTN dv (m/s), the plan it leaves, and how it was made."""

    dv: np.ndarray
    plan: DuPlan
    refused_too_large: bool
    """Eq. (44) exceeded the size limit (the planned burn instead)."""
    planned: bool
    """The burn planned with M1 (Eq. 29): filter lost since M1, or Eq. (44) beyond the gate."""


def second_burn(filt, pair: Pair, plan: DuPlan, *, usable: bool, inplane_enabled: bool, max_dv_m_s: float, drift: DriftModel) -> SecondBurn:
    """The second maneuver: Eq. (44) on the estimate predicted to t_M2 (:func:`second_da_target_m`), else the
    burn planned with M1 (Eq. 29) moved by -(n/2)(aim - Da^t) (Eq. 24) when the filter was lost (not
    initialised, or re-initialised since M1 and not usable again) or Eq. (44) exceeds the size limit.
    The plan then expects Da at the aim and, after a regular or closing pair, the De the pair left."""
    lost = not filt.initialized or (pair.filter_lost and not usable)
    refused = False
    dv = np.array([0.0, math.nan, 0.0])
    if not lost:
        x2 = filt.predict(pair.t2_s)
        aim, plan = second_da_target_m(x2, plan, pair, inplane_enabled=inplane_enabled, drift=drift)
        dv[1] = second_maneuver_dv_t(da_target_m=aim, da_now_m=float(x2[DA]), n_rad_s=filt.n_rad_s)
        if not within_size_limit(dv, max_dv_m_s):
            refused = lost = True
    if lost:
        # the planned burn reaches the pair's Da^t; aiming at 0 instead moves Da by -Da^t (Eq. 24)
        aim = 0.0 if not inplane_enabled else pair.da_target_m
        dv[1] = pair.dv2_planned_m_s - 0.5 * filt.n_rad_s * (aim - pair.da_target_m)
    plan = replace(plan, da_m=aim)
    if pair.kind is not PairKind.REACTION and filt.initialized:  # where the pair left De: the plan's, until the next
        x_after = filt.predict(pair.t2_s)
        plan = replace(plan, ade_t_s=pair.t2_s, ade_m=tuple(float(v) for v in ade_after_along_track_burns_m(
            np.array((x_after[DEX], x_after[DEY])), (((pair.u1_rad + math.pi) % TWO_PI, -2.0 / filt.n_rad_s * float(dv[1])),))))
    return SecondBurn(dv, plan, refused, lost)


# -- the gate --------------------------------------------------------------------------------------------
def within_size_limit(dv: np.ndarray, max_dv_m_s: float) -> bool:
    """The gate's size limit: a finite dv no larger than max_dv_m_s (m/s)."""
    return bool(np.all(np.isfinite(dv))) and float(np.linalg.norm(dv)) <= max_dv_m_s


def burns_worsen_safety(ctx, burns: tuple[tuple[float, np.ndarray], ...]) -> bool:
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


class Gate(enum.Enum):
    """The gate's verdict on a burn or a pair."""

    PASS = "pass"
    TOO_LARGE = "too large"
    """Beyond the size limit (or not finite)."""
    SAFETY = "safety"
    """Under a passive-safety alarm, it would lower the Eq. (56) separation."""


def gate(ctx, burns: tuple[tuple[float, np.ndarray], ...]) -> Gate:
    """The gate of a burn or a pair, (epoch s, RTN dv m/s) each: every burn within the size limit, then,
    under the alarm, not lowering the Eq. (56) separation together (a pair is one maneuver)."""
    if not all(within_size_limit(dv, ctx.max_dv_m_s) for _, dv in burns):
        return Gate.TOO_LARGE
    if burns_worsen_safety(ctx, burns):
        return Gate.SAFETY
    return Gate.PASS


def trim_for_du(x_m: np.ndarray, *, t_trim_s: float, du_target_m: float, t_end_s: float, drift: DriftModel) -> tuple[float, float, float, float]:
    """The trim at t_trim_s, from the state x_m predicted to it, that brings Du to du_target_m at t_end_s,
    Eqs. (19), (24): ``(Da' m, dv_T m/s, other m, J2 m)``, the last two the drifts over the span.

    With S = t_end - t_trim, Eq. (19) gives Du(t_end) = Du + other - 3/2 n Da' S, so
    Da' = (Du + other - Du^t) / (3/2 n S), and dv_T = -(n/2)(Da' - Da) (Eq. 24).
    """
    n = drift.n_rad_s
    span = t_end_s - t_trim_s
    other, j2 = drift.over_m(span)
    da_new = da_for_du_target_m(du_now_m=float(x_m[DU]), du_target_m=du_target_m, du_drift_other_m=other, n_rad_s=n, span_s=span)
    return da_new, -0.5 * n * (da_new - float(x_m[DA])), other, j2
