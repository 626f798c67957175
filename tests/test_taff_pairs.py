"""A maneuver pair is never left half-done.

Closed loop on the secular-J2 truth (tests/pair_events.py: noise-free, circular leader, started
in the steady state so that the first pair is a steady one), one event between M1 and M2, at
N = 3 and N = 15.  The bound on the peak of |Du - Du^n| is the window the guidance promises
(|Du^t - Du^n|, computed by the guidance functions, Eqs. 34-38 and 43) + 5 % + 1 m; before
this fix the same runs gave 20 m (N = 3) and 105 m (N = 15) for the three events (docs/taff.md).
"""

import math

import numpy as np
import pytest

from pair_events import NOMINAL_ROE_M, fork, advance, commands, orphaned_first_burns, peak_du_error_m, play, promised_window_m, start_at_first_burn
from taff_fmu.flight import AprioriManeuver, Flag, NavSolution, TaffFlightSoftware
from taff_fmu.observer import RelativeNavigationFilter
from taff_fmu.roe import DA, DU
from taff_fmu.safety import min_rn_separation_m
from taff_fmu.inplane_state import Pair, PairKind, SecondPending
from taff_fmu.state_machine import ControlContext, InPlaneState, InPlaneStateMachine, StepEvents, pair_blocked
from taff_fmu.telecommands import Telecommands

pytestmark = pytest.mark.unit

DA_AIM_TOLERANCE_M = 0.05
"""|Da| after an M2 aimed at Da = 0: a sixth of the Da^t (-0.3 m at N = 3 and 15) the pair would
otherwise leave, with room for the centimetre-level Da error of the noise-free loop."""


@pytest.fixture(scope="module", params=[3, 15], ids=["N3", "N15"])
def base(request):
    """The loop at the update where the first M1 was commanded."""
    return start_at_first_burn(request.param)


def bound_m(base) -> float:
    return 1.05 * promised_window_m(base.fsw) + 1.0


def second_burn(run):
    return next((t, o) for t, o, _ in run.records if o.new_command is not None and o.new_command.source == "inplane-2")


@pytest.mark.closedloop
def test_reference_pair_keeps_the_promised_window(base):
    """Without an event the loop keeps the window the guidance promises + 1 m + 5 % (measured 4.20 m
    against 3.53 m promised at N = 3, 21.09 m against 20.46 m at N = 15: the first pair starts from
    Da = 0, where the excursion is the printed Eq. (34), 1/(1 - 1/(2N)) times the stationary one)."""
    run = play(base, "none")
    assert orphaned_first_burns(run) == 0
    assert peak_du_error_m(run) <= bound_m(base)


@pytest.mark.closedloop
@pytest.mark.parametrize("event", ["ground", "isl_outage", "outlier"])
def test_event_between_the_burns_keeps_the_window_and_the_pair(base, event):
    run = play(base, event)
    assert orphaned_first_burns(run) == 0
    sources = [c.source for c in commands(run)]
    assert sources[:2] == ["inplane-1", "inplane-2"] and sources.count("inplane-1") == 2
    t_issue, out = second_burn(run)
    assert out.new_command.epoch_s == pytest.approx(base.t2_s)  # at its epoch
    if event == "ground":
        # the event is exercised: the covariance the ground maneuver adds makes the estimate unusable at M2
        assert not out.filter_converged and out.flags & Flag.SECOND_FROM_PREDICTION
    elif event == "isl_outage":
        assert out.flags & Flag.LEADER_MISSING and out.flags & Flag.SECOND_FROM_PREDICTION
    else:
        rejected = [t for t, o, _ in run.records if o.flags & Flag.MEASUREMENT_REJECTED]
        assert rejected and rejected[0] < t_issue  # the outlier was rejected, M2 came from the next good update
        assert out.filter_converged and not out.flags & Flag.SECOND_FROM_PREDICTION
    assert peak_du_error_m(run) <= bound_m(base)


@pytest.mark.closedloop
def test_disabled_between_the_burns_the_pair_is_completed_to_da_zero_then_off(base):
    """tc_inplane_enabled = false between M1 and M2: M2 is still commanded at its epoch, aimed at
    Da = 0 (no next pair will stop a drift), then the machine is OFF and commands nothing."""
    run = play(base, "disable")
    assert [c.source for c in commands(run)] == ["inplane-1", "inplane-2"]
    t_issue, out = second_burn(run)
    assert out.new_command.epoch_s == pytest.approx(base.t2_s)
    assert run.fsw.inplane.state == InPlaneState.OFF
    x_after = next(x for t, _, x in run.records if t > base.t2_s)
    assert abs(x_after[DA]) < DA_AIM_TOLERANCE_M
    assert peak_du_error_m(run) <= bound_m(base)


@pytest.mark.closedloop
def test_exclusion_window_over_the_second_burn_moves_it_by_whole_orbits(base):
    """A window telecommanded over M2's slot after M1: M2 one orbit later (same location, so the De
    correction of the pair holds), flagged; Da^t re-aimed (Eq. 19) so that Du is back in its window
    at the end of the period.  The Du excursion of the extra orbit, 3/2 n Da_1 per second with Da_1
    the Da left by M1, is the price of the window."""
    run = play(base, "exclusion")
    assert orphaned_first_burns(run) == 0
    assert any(o.flags & Flag.SECOND_MOVED for _, o, _ in run.records)
    _, out = second_burn(run)
    window = (run.t2_s - 300.0, run.t2_s + 300.0)
    delay = out.new_command.epoch_s - base.t2_s
    assert not window[0] <= out.new_command.epoch_s <= window[1]
    assert delay == pytest.approx(run.orbit_s, abs=1.0)  # one orbit of the filter's n (it follows the mean a)
    da_1 = next(x[DA] for t, _, x in run.records if t > base.t1_s)
    n = run.fsw.filter.n_rad_s
    assert peak_du_error_m(run) <= 1.05 * (promised_window_m(base.fsw) + 1.5 * n * abs(da_1) * delay) + 1.0
    next_first = [c for c in commands(run) if c.source == "inplane-1"][1]
    du_at_next = next(x[DU] for t, _, x in run.records if t >= next_first.epoch_s)
    assert abs(du_at_next - NOMINAL_ROE_M[DU]) <= bound_m(base)


def test_filter_lost_between_the_burns_commands_the_planned_second_burn(base):
    """An unannounced 30 cm/s radial impulse of the leader a minute after M1 (a|De| jumps by dv/n,
    about 270 m; Da is unchanged to first order) makes the measurements 5-sigma outliers within about
    10 min: after 30 rejected epochs and 120 raw solutions that agree under the dynamics, the filter
    re-initialises from a raw pair (sigma_Da 50 m) about 30 min after M1, before M2 is due. Eq. (44)
    from it would be meaningless, so M2 is the burn planned with M1 (Eq. 29), flagged; the noise-free
    loop executes M1 exactly, so the planned burn lands Da on its target."""
    run = fork(base)
    run.truth.impulse(run.t1_s + 60.0, 0, (0.3, 0.0, 0.0))  # 0: the leader
    planned, target = run.fsw.inplane.dv2_planned_m_s, run.fsw.inplane.da_target_m
    advance(run, run.t2_s + 600.0)
    t_issue, out = second_burn(run)
    assert any(o.flags & Flag.FILTER_REINITIALIZED for t, o, _ in run.records if run.t1_s < t < t_issue)
    assert out.flags & Flag.SECOND_PLANNED and not out.filter_converged
    assert out.new_command.epoch_s == pytest.approx(base.t2_s) and out.new_command.dv_rtn_m_s == (0.0, planned, 0.0)
    x_after = next(x for t, _, x in run.records if t > base.t2_s)
    assert x_after[DA] == pytest.approx(target, abs=DA_AIM_TOLERANCE_M)


def test_second_burn_under_a_safety_alarm_raised_between_the_burns_is_not_inhibited():
    """A formation whose pairs rotate De away from the e/i-parallel direction (nominal De = (150, -259) m:
    each M2 lowers Eq. (56) by about a metre); after M1 a telecommand sets a threshold above the current
    separation (with a larger nominal De, so the set is accepted): the alarm is raised, and M2 is still
    commanded although it lowers the true separation -- an M1 left alone would make Du drift by 3 pi Da
    per orbit, the along-track hazard passive safety exists to make harmless."""
    nominal = (0.0, 150.0, -259.0, 0.0, 500.0, 65.0)
    base = start_at_first_burn(3, nominal_roe_m=nominal)
    run = fork(base)
    separation_now = min_rn_separation_m(run.fsw.filter.x_m)
    raised = Telecommands(inplane_enabled=True, control_period_orbits=3, roe_nominal_m=(0.0, 200.0, -345.0, 0.0, 500.0, 65.0), safety_threshold_m=separation_now + 20.0)
    advance(run, run.t1_s + 0.25 * run.orbit_s)
    advance(run, run.t2_s + 600.0, tc=raised)
    assert run.fsw.tc == raised  # accepted
    t_issue, out = second_burn(run)
    assert out.safety_alarm and not out.flags & Flag.SAFETY_INHIBIT
    before = next(x for t, _, x in run.records if t > base.t2_s - 20.0)
    after = next(x for t, _, x in run.records if t > base.t2_s)
    assert min_rn_separation_m(after) < min_rn_separation_m(before)
    assert orphaned_first_burns(run) == 0


@pytest.mark.closedloop
def test_a_pair_is_not_planned_across_an_announced_ground_maneuver():
    """A ground maneuver announced before the plan at the middle of where the first pair would fall:
    the pair is moved by whole orbits until [t_M1 - lead, t_M2] is clear of it, and says so."""
    reference = start_at_first_burn(3)
    epoch = 0.5 * (reference.t1_s + reference.t2_s)
    dv = (0.0, 0.05, 0.0)
    announced = (AprioriManeuver(True, 1, epoch, dv), AprioriManeuver(False, 1, epoch, dv))
    run = start_at_first_burn(3, apriori=announced, ground_impulse_s=epoch)
    lead = run.tc.cmd_lead_time_s
    assert any(o.flags & Flag.EXCLUSION_POSTPONED for _, o, _ in run.records)
    assert not run.t1_s - lead <= epoch <= run.t2_s
    orbits_later = (run.t1_s - reference.t1_s) / run.orbit_s
    assert orbits_later == pytest.approx(round(orbits_later), abs=0.01) and round(orbits_later) >= 1


def test_pair_blocked_by_windows_and_ground_maneuvers():
    """The straddle rule on its own: [t1, t2] against windows, [t1 - lead, t2] against ground epochs."""
    kw = dict(lead_s=600.0)
    assert not pair_blocked(1000.0, 4000.0, windows=((0.0, 999.0),), ground_epochs_s=(), **kw)
    assert pair_blocked(1000.0, 4000.0, windows=((2000.0, 2100.0),), ground_epochs_s=(), **kw)  # inside the pair
    assert pair_blocked(1000.0, 4000.0, windows=((3999.0, 9000.0),), ground_epochs_s=(), **kw)
    assert pair_blocked(1000.0, 4000.0, windows=(), ground_epochs_s=(500.0,), **kw)  # after M1 was commanded
    assert not pair_blocked(1000.0, 4000.0, windows=(), ground_epochs_s=(399.0, 4001.0), **kw)


def _machine_at_second_burn() -> InPlaneStateMachine:
    """An in-plane machine with M1 commanded at 0 s: M2 due at 2845 s, Da^t -0.3 m, planned as 2 mm/s."""
    pair = Pair(PairKind.REGULAR, t1_s=0.0, t2_s=2845.0, u1_rad=math.nan, da_target_m=-0.3, dv2_planned_m_s=0.002)
    return InPlaneStateMachine(phase=SecondPending(pair))


def test_uninitialised_filter_still_completes_the_pair():
    """The machine alone: a lost filter (not initialised) at M2's last call gives the planned burn, at
    its epoch, flagged; with control disabled meanwhile, moved by -(n/2)(0 - Da^t) to aim at Da = 0."""
    filt = RelativeNavigationFilter()
    filt.n_rad_s = 2.0 * math.pi / 5690.0
    for enabled, expected in ((True, 0.002), (False, 0.002 - 0.5 * filt.n_rad_s * 0.3)):
        fsm = _machine_at_second_burn()
        ctx = ControlContext(t_s=2845.0 - 290.0, estimate_usable=False, fresh_measurement=False, filt=filt, tc=Telecommands(inplane_enabled=enabled), safety_alarm=False, max_dv_m_s=0.05)
        events = StepEvents()
        command = fsm.step(ctx, events, other_busy=False)
        assert command is not None and command.epoch_s == 2845.0 and command.dv_rtn_m_s[1] == pytest.approx(expected, rel=1e-12)
        assert events.second_planned and fsm.state == InPlaneState.COMPLETE


def test_a_returns_closing_trim_is_commanded_while_the_filter_is_uninitialised():
    """TaffFlightSoftware steps the in-plane machine without a filter also when a return's
    closing trim is pending: at its last call it is commanded as the opposite of the return trim."""
    from taff_fmu.inplane_state import ReturnClosing

    fsw = TaffFlightSoftware(telecommands=Telecommands(inplane_enabled=True))
    fsw.filter.n_rad_s = 2.0 * math.pi / 5690.0
    fsw.inplane = InPlaneStateMachine(phase=ReturnClosing(2845.0, 0.001))
    out = fsw.step(2845.0 - 290.0, chaser=NavSolution.missing(), leader=NavSolution.missing())
    assert out.new_command is not None and out.cmd_id == 1
    assert out.new_command.source == "inplane-return-close" and out.new_command.dv_rtn_m_s == (0.0, -0.001, 0.0)
    assert out.new_command.epoch_s == 2845.0 and [m.epoch_s for m in fsw.filter.pending] == [2845.0]


def test_flight_software_completes_the_pair_while_its_filter_is_uninitialised():
    """TaffFlightSoftware steps the in-plane machine while the filter is not initialised when (and only
    when) a pair is in progress; the command is fed back as a pending maneuver of the filter."""
    fsw = TaffFlightSoftware(telecommands=Telecommands(inplane_enabled=True))
    fsw.filter.n_rad_s = 2.0 * math.pi / 5690.0
    fsw.inplane = _machine_at_second_burn()
    out = fsw.step(2845.0 - 290.0, chaser=NavSolution.missing(), leader=NavSolution.missing())
    assert out.new_command is not None and out.flags & Flag.SECOND_PLANNED and out.cmd_id == 1
    assert [m.epoch_s for m in fsw.filter.pending] == [2845.0]
