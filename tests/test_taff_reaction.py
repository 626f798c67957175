"""The reaction to a ground maneuver (``tc_ground_reaction``): a correction pair as soon as the
estimate shows the maneuver's execution error, then the regular cycle (docs/taff.md).

Closed loop on the secular-J2 truth of tests/synthetic.py (mean elements: the ROE the flight
software's model describes, so that a control error of metres is not hidden by J2 short-periodic
terms).  The ground maneuver is the paper's, 5 cm/s along-track on both satellites (Sec. III.B),
announced a priori with its commanded impulse, with a known execution error on the chaser's burn:
the relative orbit changes by Eq. (24), Da by -2 dv_err / n, De by the same along (cos u, sin u).
"""

import math

import numpy as np
import pytest

from pair_events import GROUND_DV_M_S, LEADER_E, OUTAGE_S, OUTLIER_JUMP_M, commands, orphaned_first_burns
from synthetic import LEADER_DEFAULT, TABLE2_GPS_SIGMA_RTN_M, run_flight, secular_formation
from taff_fmu.constants import GM_EARTH_M3_S2
from taff_fmu.dynamics import maneuver_matrix
from taff_fmu.flight import AprioriManeuver, Flag, NavSolution, TaffFlightSoftware
from taff_fmu.roe import DA, DEX, DEY, DU
from taff_fmu.state_machine import (ADVANCE_CLEAR_ORBITS, REACTION_RESTART_MAX_ORBITS, REACTION_SIGMA, RETURN_CHECK_ORBITS, RETURN_HORIZON_ORBITS, RETURN_MIN_DEVIATION_M,
                                    RETURN_MIN_PERIOD_ORBITS, ade_after_along_track_burns_m, da_deviation_significant, regular_du_line_m)
from taff_fmu.telecommands import Telecommands

pytestmark = pytest.mark.closedloop

N_RAD_S = math.sqrt(GM_EARTH_M3_S2 / LEADER_DEFAULT["a"] ** 3)
ORBIT_S = 2.0 * math.pi / N_RAD_S
T_GROUND_S = 3.2 * ORBIT_S
"""The ground maneuver, in the first regular cycle's drift (after the first pair, before the next)."""
LARGE_ERROR_M_S = 0.002
"""Execution error of the chaser's ground burn: 4 % of 5 cm/s, Da by 2 dv / n = 3.6 m (about the
largest of the 10-day runs, 1.4 sigma of the differential 2 % error)."""
SMALL_ERROR_M_S = 0.0001
"""0.2 % of 5 cm/s: Da by 0.18 m, inside the steady-state 3-sigma of the Da estimate (3 x 0.11-0.2 m)."""


def ground_run(*, error_m_s: float, reaction: bool = True, noise: bool = True, hours: float = 10.0, seed: int = 3, corrupt=None, tc=None, stop=None,
               t_ground_s: float = T_GROUND_S):
    """The closed loop through a ground maneuver at ``t_ground_s``; returns the records and the flight software.

    ``stop(records) -> bool`` ends the loop early (checked at every update)."""
    tc = tc or Telecommands(inplane_enabled=True, control_period_orbits=3, ground_reaction=reaction)
    truth = secular_formation(roe0_m=(0.0, -150.0, -259.0, 0.0, 500.0, 65.0), mean_anomaly_rad=0.3, leader_e=LEADER_E)
    truth.impulse(t_ground_s, 0, (0.0, GROUND_DV_M_S, 0.0))
    truth.impulse(t_ground_s, 1, (0.0, GROUND_DV_M_S + error_m_s, 0.0))
    announced = tuple(AprioriManeuver(leader, 1, t_ground_s, (0.0, GROUND_DV_M_S, 0.0)) for leader in (True, False))
    fsw = TaffFlightSoftware(telecommands=tc)
    rng = np.random.default_rng(seed)
    sigma = TABLE2_GPS_SIGMA_RTN_M if noise else np.zeros(3)
    records = []
    for k in range(1, int((t_ground_s + hours * 3600.0) / 10.0)):
        records += run_flight(fsw, truth, steps=1, rng=rng, sigma_rtn_m=sigma, tc=tc, corrupt=corrupt, start_step=k, apriori=announced)
        if stop is not None and stop(records):
            break
    ground_run.truth = truth  # the last loop's truth, for a fork
    return records, fsw


def reaction_first_burn(records):
    """(issue time, command) of the first burn of the reaction pair: the first M1 after the flag."""
    t_flag = next(t for t, o, _ in records if o.flags & Flag.REACTION_PLANNED)
    return next((t, o.new_command) for t, o, _ in records if t >= t_flag and o.new_command is not None)


def peak_du_error_m(records) -> float:
    """max |Du - Du^n| of the truth after the ground maneuver (m)."""
    return max(abs(x[DU] - 65.0) for t, _, x in records if t >= T_GROUND_S)


# -- flight-core functions --------------------------------------------------------------------
def test_deviation_test_is_k_sigma_of_the_estimate():
    assert REACTION_SIGMA == 3.0
    assert not da_deviation_significant(da_est_m=0.43, da_plan_m=-0.01, sigma_da_m=0.15)  # 2.93 sigma
    assert da_deviation_significant(da_est_m=0.45, da_plan_m=-0.01, sigma_da_m=0.15)  # 3.07 sigma
    assert da_deviation_significant(da_est_m=-4.0, da_plan_m=0.5, sigma_da_m=1.49)
    assert not da_deviation_significant(da_est_m=-4.0, da_plan_m=0.4, sigma_da_m=1.49)


def test_de_after_along_track_burns_is_eq24():
    """a De after along-track burns against the De rows of Eq. (24) (taff_fmu.dynamics.maneuver_matrix):
    a burn of dv_T at u moves Da by -(2/n) dv_T (row 1) and a De by the same times (cos u, sin u)."""
    ade0 = np.array([-150.0, -259.0])
    burns = ((0.7, 1.3e-3), (0.7 + math.pi, -0.4e-3))  # (u, dv_T m/s)
    expected = ade0.copy()
    changes = []
    for u, dv_t in burns:
        d = maneuver_matrix(u_rad=u, i_rad=LEADER_DEFAULT["i"], n_rad_s=N_RAD_S, dt_since_maneuver_s=0.0) @ np.array([0.0, dv_t, 0.0])
        expected += d[[DEX, DEY]]
        changes.append((u, float(d[DA])))
    np.testing.assert_allclose(ade_after_along_track_burns_m(ade0, tuple(changes)), expected, atol=1e-9)


# -- closed loop ------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def large_error_runs():
    return {reaction: ground_run(error_m_s=LARGE_ERROR_M_S, reaction=reaction) for reaction in (True, False)}


def test_large_execution_error_gets_its_correction_pair_within_the_bound(large_error_runs):
    """A 2 mm/s execution error (Da by -3.6 m): the reaction pair's M1 is commanded once the 3-sigma test
    passes and executed a lead time (and a step) later; M2 half an orbit after it.

    The bound: the filter's sigma_Da after the ground maneuver's covariance (2 % of 5 cm/s on both
    satellites: 2.6 m) depends on the measurement schedule only, not on the noise drawn; the test
    |Da - Da_plan| > 3 sigma_Da must pass once sigma_Da <= |D| / 4 if the estimate is then within one
    sigma of the truth (|D| - sigma > 3 sigma).  So M1's epoch is at most that time + lead + 10 s,
    with 5 % of an orbit for an estimate up to two sigma off; measured about 0.53 orbit after the
    ground maneuver."""
    records, fsw = large_error_runs[True]
    d_m = 2.0 * LARGE_ERROR_M_S / N_RAD_S
    t_sigma = next(t for t, o, _ in records if t > T_GROUND_S and o.roe_sigma_m[DA] <= d_m / 4.0)
    bound = t_sigma + fsw.tc.cmd_lead_time_s + 10.0 + 0.05 * ORBIT_S
    _, m1 = reaction_first_burn(records)
    assert m1.source == "inplane-1" and T_GROUND_S < m1.epoch_s <= bound
    assert m1.epoch_s - T_GROUND_S < 0.75 * ORBIT_S
    m2 = next(c for c in commands_after(records, m1.epoch_s) if c.source == "inplane-2")
    assert m2.epoch_s == pytest.approx(m1.epoch_s + 0.5 * ORBIT_S, abs=30.0)
    assert orphaned_first_burns_of(records, fsw) == 0


def test_the_reaction_bounds_the_along_track_drift(large_error_runs):
    """Against the regular cycle alone (reaction off, same noise): the peak |Du - Du^n| after the ground
    maneuver at most 60 % (measured 19 against 45 m), and within the Du drift of the error until the
    first slot (3 pi |D| per orbit over 0.75 orbit) plus the regular window (3.5 m) and 2 m of noise."""
    on, off = (peak_du_error_m(large_error_runs[r][0]) for r in (True, False))
    d_m = 2.0 * LARGE_ERROR_M_S / N_RAD_S
    assert on <= 0.6 * off
    assert on <= 3.0 * math.pi * d_m * 0.75 + 3.5 + 2.0


def test_reaction_off_is_the_regular_cycle(large_error_runs):
    """tc_ground_reaction false: no reaction pair; the burns after the ground maneuver are the regular
    cycle's, the first of them no earlier than one period after the last M1 before it less one orbit
    (a pair dropped while the estimate was unusable is re-planned at the next usable update)."""
    records, fsw = large_error_runs[False]
    assert not any(o.flags & Flag.REACTION_PLANNED for _, o, _ in records)
    firsts = [c.epoch_s for c in commands_of(records) if c.source == "inplane-1"]
    before = max(e for e in firsts if e < T_GROUND_S)
    after = min(e for e in firsts if e > T_GROUND_S)
    assert after >= before + 3 * ORBIT_S - ORBIT_S


def test_no_reaction_pair_for_an_error_inside_the_threshold():
    """0.1 mm/s of execution error (Da by 0.18 m) never leaves 3 sigma of the Da estimate: no reaction,
    the regular cycle corrects it."""
    records, _ = ground_run(error_m_s=SMALL_ERROR_M_S, hours=8.0)
    assert not any(o.flags & Flag.REACTION_PLANNED for _, o, _ in records)


def commands_of(records):
    return [o.new_command for _, o, _ in records if o.new_command is not None]


def commands_after(records, t_s):
    return [c for c in commands_of(records) if c.epoch_s > t_s]


def orphaned_first_burns_of(records, fsw) -> int:
    class _Run:  # the pair_events helper's view of a run
        pass

    run = _Run()
    run.records, run.fsw = records, fsw
    return orphaned_first_burns(run)


# -- the pair guarantees for reaction pairs ----------------------------------------------------
def forked(stopped):
    """(records, flight software, command, truth) of a stopped loop, the last two copied to go on with."""
    import copy

    records, fsw, command, truth = stopped
    return records, copy.deepcopy(fsw), command, copy.deepcopy(truth)


def isl_outage(t_from_s: float, t_to_s: float):
    """A ``corrupt`` hook of run_flight: the leader's solution missing (the ISL lost) for t_from_s <= t < t_to_s."""
    def corrupt(k, chaser, leader):
        return (chaser, NavSolution.missing()) if t_from_s <= 10.0 * k < t_to_s else (chaser, leader)
    return corrupt


def _reaction_m1_commanded(records) -> bool:
    return any(o.flags & Flag.REACTION_PLANNED for _, o, _ in records[-200:]) and records[-1][1].new_command is not None


@pytest.fixture(scope="module")
def at_reaction_m1():
    """The noise-free loop stopped at the update where the reaction pair's M1 was commanded."""
    records, fsw = ground_run(error_m_s=LARGE_ERROR_M_S, noise=False, stop=_reaction_m1_commanded)
    m1 = records[-1][1].new_command
    assert m1.source == "inplane-1"
    truth = ground_run.truth
    truth.impulse(m1.epoch_s, 1, m1.dv_rtn_m_s)
    return records, fsw, m1, truth


@pytest.mark.parametrize("event", ["isl_outage", "outlier", "exclusion"])
def test_reaction_pair_is_completed_through_events_between_its_burns(at_reaction_m1, event):
    """Between the reaction pair's M1 and M2: a 15 min ISL outage ending a minute before M2, a 1 km
    outlier at M2's command time, or an exclusion window telecommanded over M2's slot.  M2 is still
    commanded (at its epoch; one orbit later out of the window), no first burn is left alone."""
    records0, fsw, m1, truth = forked(at_reaction_m1)
    t2 = fsw.inplane.t2_s
    lead = fsw.tc.cmd_lead_time_s
    tc = fsw.tc
    corrupt = None
    if event == "isl_outage":
        corrupt = isl_outage(t2 - 60.0 - OUTAGE_S, t2 - 60.0)
    elif event == "outlier":
        k_out = math.ceil((t2 - lead) / 10.0)

        def corrupt(k, chaser, leader):
            if k != k_out:
                return chaser, leader
            r = np.asarray(leader.r_ecef_m)
            return chaser, NavSolution(tuple(r + OUTLIER_JUMP_M * r / np.linalg.norm(r)), leader.v_ecef_m_s, leader.valid)
    else:
        from dataclasses import replace

        tc = replace(tc, exclusion_start_s=t2 - 300.0, exclusion_end_s=t2 + 300.0)
    records = list(records0)
    rng = np.random.default_rng(0)
    k0 = int(round(records0[-1][0] / 10.0)) + 1
    records += run_flight(fsw, truth, steps=int((t2 + ORBIT_S + 600.0) / 10.0) - k0, rng=rng, sigma_rtn_m=np.zeros(3), tc=tc,
                          corrupt=corrupt, start_step=k0, apriori=tuple(AprioriManeuver(b, 1, T_GROUND_S, (0.0, GROUND_DV_M_S, 0.0)) for b in (True, False)))
    after = commands_after(records, m1.epoch_s)
    m2 = next(c for c in after if c.source == "inplane-2")
    if event == "exclusion":
        assert m2.epoch_s == pytest.approx(t2 + ORBIT_S, abs=30.0)
        assert any(o.flags & Flag.SECOND_MOVED for _, o, _ in records)
    else:
        assert m2.epoch_s == pytest.approx(t2)
    assert orphaned_first_burns_of(records, fsw) == 0


def test_announced_ground_maneuver_keeps_the_reaction_and_regular_pairs_off_its_burn():
    """The ground maneuver announced from the start (a plan uploaded ahead): no pair's [t_M1 - lead, t_M2]
    holds its epoch, so no TAFF burn is made or decided across it (docs/taff.md, "A pair is one maneuver")."""
    records, fsw = ground_run(error_m_s=LARGE_ERROR_M_S, hours=6.0)
    lead = fsw.tc.cmd_lead_time_s
    cmds = commands_of(records)
    firsts = [c for c in cmds if c.source == "inplane-1"]
    for m1 in firsts:
        m2 = next(c for c in cmds if c.source == "inplane-2" and c.epoch_s > m1.epoch_s)
        assert not m1.epoch_s - lead <= T_GROUND_S <= m2.epoch_s


def test_long_period_reaction_is_closed_and_the_regular_cycle_keeps_its_schedule():
    """N = 15, the ground maneuver 3.2 orbits into a 15-orbit period: the reaction pair, then the closing
    pair (De back to the plan's, Du onto the regular plan's line), then nothing until the cycle that was
    scheduled.  Without the reaction the error drifts Du for the rest of the period (measured 458 m);
    with it the peak stays within the Du drift until the first slot (3 pi |D| per orbit over 0.75 orbit)
    plus the N = 15 window (20.5 m) and 2 m of noise (measured 25 m)."""
    tc = Telecommands(inplane_enabled=True, control_period_orbits=15)
    records, fsw = ground_run(error_m_s=LARGE_ERROR_M_S, hours=6.0, tc=tc)
    firsts = [c.epoch_s for c in commands_of(records) if c.source == "inplane-1"]
    after = [e for e in firsts if e > T_GROUND_S]
    assert len(after) == 2  # the reaction's and the closing pair's
    assert fsw.inplane.t_next_cycle_s > firsts[0] + 14 * ORBIT_S  # the cycle scheduled before the ground maneuver
    d_m = 2.0 * LARGE_ERROR_M_S / N_RAD_S
    assert peak_du_error_m(records) <= 3.0 * math.pi * d_m * 0.75 + 20.5 + 2.0
    assert orphaned_first_burns_of(records, fsw) == 0


@pytest.mark.parametrize("da_est_m, expected", [(0.0, False), (3.0, True), (40.0, False)])
def test_reaction_answers_execution_errors_only(da_est_m, expected):
    """The trigger alone: armed by a ground maneuver, sigma_Da 0.2 m, Da_plan 0: no reaction inside
    3 sigma, a reaction for 3 m, none beyond REACTION_MAX_DEVIATION_M (15 m: an estimate gone wrong,
    as in the unannounced_maneuver fault, not an execution error) -- then marked answered."""
    from taff_fmu.observer import RelativeNavigationFilter
    from taff_fmu.inplane_state import DuPlan, WaitCycle
    from taff_fmu.state_machine import REACTION_MAX_DEVIATION_M, ControlContext, InPlaneStateMachine, StepEvents

    assert 3.0 < REACTION_MAX_DEVIATION_M < 40.0
    filt = RelativeNavigationFilter()
    filt.initialized, filt.n_rad_s = True, N_RAD_S
    filt.x_m = np.array([da_est_m, -150.0, -259.0, 0.0, 500.0, 65.0])
    filt.sqrt_p_m = np.diag([0.2, 0.5, 0.5, 0.5, 0.5, 1.0])
    filt.t_last_external_maneuver_s = 1000.0
    fsm = InPlaneStateMachine(phase=WaitCycle(), plan=DuPlan(da_m=0.0, t_end_s=1000.0 + 15 * ORBIT_S))
    ctx = ControlContext(t_s=3000.0, estimate_usable=True, fresh_measurement=True, filt=filt, tc=Telecommands(inplane_enabled=True),
                         safety_alarm=False, max_dv_m_s=0.05)
    events = StepEvents(t_s=3000.0)
    assert fsm._reaction_due(ctx, events, other_busy=False) is expected
    assert (fsm.reaction_handled_s == 1000.0) is (da_est_m == 40.0)
    declined = [(e.type.name, e.args[1:]) for e in events.raised]  # the decision to leave it to the regular cycle, and why
    assert declined == ([("REACTION_DECLINED", (40.0, 1000.0))] if da_est_m == 40.0 else [])



def test_in_plane_control_disabled_during_a_reaction_pair_leaves_nothing_behind():
    """Disabled while a reaction pair waits for its M2's epoch (state 5), the machine goes to 0
    and, re-enabled, answers the next ground maneuver's deviation at once (as the trigger test's 3 m)
    and plans its next regular pair without the reaction's horizon: the pair ended with the control."""
    from taff_fmu.observer import RelativeNavigationFilter
    from taff_fmu.inplane_state import Complete, Cycle, DuPlan, FirstPending, Off, Pair, PairKind
    from taff_fmu.state_machine import ControlContext, InPlaneStateMachine, StepEvents

    filt = RelativeNavigationFilter()
    filt.initialized, filt.n_rad_s = True, N_RAD_S
    filt.x_m = np.array([3.0, -150.0, -259.0, 0.0, 500.0, 65.0])
    filt.sqrt_p_m = np.diag([0.2, 0.5, 0.5, 0.5, 0.5, 1.0])
    filt.t_last_external_maneuver_s = 1000.0
    reaction = Pair(PairKind.REACTION, t1_s=-ORBIT_S, t2_s=-0.5 * ORBIT_S, u1_rad=0.0, da_target_m=0.0, dv2_planned_m_s=0.0)
    fsm = InPlaneStateMachine(phase=Complete(reaction), cycle=Cycle(m1_earliest_s=2.0 * ORBIT_S),
                              plan=DuPlan(da_m=0.0, t_end_s=1000.0 + 15 * ORBIT_S))
    for t_s, enabled in ((2990.0, False), (3000.0, True)):
        ctx = ControlContext(t_s=t_s, estimate_usable=True, fresh_measurement=True, filt=filt,
                             tc=Telecommands(inplane_enabled=enabled), safety_alarm=False, max_dv_m_s=0.05)
        events = StepEvents()
        fsm.step(ctx, events, other_busy=False)
        if not enabled:
            assert isinstance(fsm.phase, Off) and fsm.cycle.m1_earliest_s == -math.inf
    assert events.reaction_planned and isinstance(fsm.phase, FirstPending) and fsm.phase.pair.kind is PairKind.REACTION


def test_a_returns_closing_trim_is_never_commanded_inside_an_exclusion_window():
    """An exclusion window over a return's closing trim that lasts longer than 200 orbits moves
    the trim past its end (whole orbits, as M2's slot), as a short one does; it is not commanded in it."""
    from taff_fmu.observer import RelativeNavigationFilter
    from taff_fmu.inplane_state import ReturnClosing
    from taff_fmu.state_machine import ControlContext, InPlaneStateMachine, StepEvents

    filt = RelativeNavigationFilter()
    filt.n_rad_s = N_RAD_S
    t_close = 50_000.0
    for orbits in (3, 250):
        tc = Telecommands(inplane_enabled=True, exclusion_start_s=t_close - 300.0, exclusion_end_s=t_close + orbits * ORBIT_S)
        fsm = InPlaneStateMachine(phase=ReturnClosing(t_close, 0.001))
        ctx = ControlContext(t_s=t_close - 200.0, estimate_usable=True, fresh_measurement=True, filt=filt, tc=tc, safety_alarm=False,
                             max_dv_m_s=0.05)
        events = StepEvents()
        assert fsm.step(ctx, events, other_busy=False) is None and events.postponed_by_exclusion
        assert isinstance(fsm.phase, ReturnClosing) and fsm.phase.t_close_s > tc.exclusion_end_s
        assert fsm.phase.t_close_s == pytest.approx(t_close + (orbits + 1) * ORBIT_S, abs=1e-6)

# -- the acquisition: the filter's first start arms the reaction -------------------------------
ACQUISITION_DA_M = 8.0
"""Initial Da offset of the acquisition runs (m): 1.6 sigma of the Monte Carlo's 5 m dispersion."""


def acquisition_run(*, reaction: bool, hours: float = 8.0, seed: int = 5):
    """The closed loop from the first update with the chaser ACQUISITION_DA_M off in Da (the rest nominal)."""
    tc = Telecommands(inplane_enabled=True, control_period_orbits=3, ground_reaction=reaction)
    truth = secular_formation(roe0_m=(ACQUISITION_DA_M, -150.0, -259.0, 0.0, 500.0, 65.0), mean_anomaly_rad=0.3, leader_e=LEADER_E)
    fsw = TaffFlightSoftware(telecommands=tc)
    records = run_flight(fsw, truth, steps=int(hours * 360), rng=np.random.default_rng(seed), tc=tc)
    return records, fsw


@pytest.fixture(scope="module")
def acquisition_runs():
    return {reaction: acquisition_run(reaction=reaction) for reaction in (True, False)}


def test_acquisition_gets_a_reaction_pair_at_the_first_usable_estimate(acquisition_runs):
    """The filter's first start (Eq. 23) arms the reaction as a re-initialisation does: the controller
    knew nothing of the relative orbit before.  With Da 8 m off (more than 3 sigma_Da once the
    estimate is usable, sigma_Da < 1.5 m), the first burn is a reaction pair's M1, commanded at the
    first usable update with fresh data and executed a lead time and a step later (bound: that update
    + lead + 10 s), which takes Da back to Da^n = 0 within the estimate's error (3 sigma_Da at M1
    plus the 2 % execution error of the burn, about 0.2 m); M2 half an orbit later."""
    records, fsw = acquisition_runs[True]
    t_usable = next(t for t, o, _ in records if o.filter_converged)
    m1 = next(o.new_command for _, o, _ in records if o.new_command is not None)
    assert any(o.flags & Flag.REACTION_PLANNED for t, o, _ in records if t <= m1.epoch_s)
    assert m1.source == "inplane-1" and m1.epoch_s <= t_usable + fsw.tc.cmd_lead_time_s + 10.0 + 10.0
    sigma_da_at_m1 = next(o.roe_sigma_m[DA] for t, o, _ in records if t >= m1.epoch_s - fsw.tc.cmd_lead_time_s)
    da_after_m1 = next(x[DA] for t, _, x in records if t > m1.epoch_s)
    assert abs(da_after_m1) <= 3.0 * sigma_da_at_m1 + 0.02 * ACQUISITION_DA_M
    m2 = next(c for c in commands_after(records, m1.epoch_s) if c.source == "inplane-2")
    assert m2.epoch_s == pytest.approx(m1.epoch_s + 0.5 * ORBIT_S, abs=30.0)
    assert orphaned_first_burns_of(records, fsw) == 0


def test_the_acquisition_reaction_bounds_the_along_track_drift(acquisition_runs):
    """Against the regular cycle alone (reaction off, same noise): the peak |Du - Du^n| of the
    acquisition within the Du drift of the offset until the reaction's M1 (3 pi |Da| per orbit) plus
    the regular window (3.5 m) and 2 m of noise, and at most 60 % of the regular cycle's (measured 61
    against 137 m); the RMS of Du - Du^n over the first 5 orbits, the acquisition, at most half of it
    (measured 35 against 80 m; the closing pair's De correction lets Du overshoot by up to 46 m)."""
    peak, rms = {}, {}
    for reaction in (True, False):
        records, _ = acquisition_runs[reaction]
        du = np.array([x[DU] - 65.0 for t, _, x in records if t <= 5.0 * ORBIT_S])
        peak[reaction], rms[reaction] = float(np.max(np.abs(du))), float(np.sqrt(np.mean(du * du)))
    records, _ = acquisition_runs[True]
    m1 = next(o.new_command for _, o, _ in records if o.new_command is not None)
    assert peak[True] <= 3.0 * math.pi * ACQUISITION_DA_M * m1.epoch_s / ORBIT_S + 3.5 + 2.0
    assert peak[True] <= 0.6 * peak[False]
    assert rms[True] <= 0.5 * rms[False]


def test_acquisition_without_the_reaction_waits_for_the_regular_cycle(acquisition_runs):
    """tc_ground_reaction false: no reaction pair; the first burn is the regular cycle's M1 at the
    Eq. (30) latitude (the behaviour of the paper)."""
    records, _ = acquisition_runs[False]
    assert not any(o.flags & Flag.REACTION_PLANNED for _, o, _ in records)
    assert next(o.new_command for _, o, _ in records if o.new_command is not None).source == "inplane-1"


# -- the return after a pair at long periods (tc_midcycle_trim, N >= 6) -------------------------
RETURN_N = 6
"""The shortest control period with the return (RETURN_MIN_PERIOD_ORBITS)."""
T_GROUND_LATE_S = 5.8 * ORBIT_S
"""A ground maneuver an orbit before the end of the first regular period (its pair at about 0.8 orbit,
the next 6 orbits later): too late in the period for a reaction (3.5 orbits needed), so the regular
pair follows it, as the ground maneuvers of ``tandemx_n15_drift_comp`` do."""


def late_ground_run(*, error_m_s: float, reaction: bool = False, hours: float = 9.0, stop=None):
    """N = 6 with the trim through the late ground maneuver; without the reaction (the default here) the
    regular cycle is not brought forward and its pair follows the maneuver."""
    tc = Telecommands(inplane_enabled=True, control_period_orbits=RETURN_N, midcycle_trim=True, ground_reaction=reaction)
    return ground_run(error_m_s=error_m_s, tc=tc, hours=hours, stop=stop, t_ground_s=T_GROUND_LATE_S)


def pair_after(records, t_s):
    """(M1, M2) of the first pair whose M1 comes after t_s."""
    cmds = commands_after(records, t_s)
    m1 = next(c for c in cmds if c.source == "inplane-1")
    return m1, next(c for c in cmds if c.source == "inplane-2" and c.epoch_s > m1.epoch_s)


def du_offset_from_line_m(records, fsw, t_s, *, t2_s: float) -> float:
    """True aDu at t_s minus the regular line of the period in force, from the pair's M2 at t2_s (m)."""
    du = next(x[DU] for t, _, x in records if t >= t_s)
    f = fsw.inplane
    return du - regular_du_line_m(t_s, du_target_m=f.plan.du_target_m, du_excursion_m=f.guidance.du_excursion_m,
                                  t_start_s=t2_s, t_end_s=f.plan.t_end_s)


def test_regular_du_line_runs_from_the_excursion_to_the_target():
    line = dict(du_target_m=85.0, du_excursion_m=-40.0, t_start_s=100.0, t_end_s=1100.0)
    assert regular_du_line_m(100.0, **line) == pytest.approx(45.0)
    assert regular_du_line_m(600.0, **line) == pytest.approx(65.0)
    assert regular_du_line_m(1100.0, **line) == pytest.approx(85.0)
    assert RETURN_MIN_PERIOD_ORBITS > REACTION_RESTART_MAX_ORBITS  # N = 3 never returns


@pytest.fixture(scope="module")
def late_runs():
    return {e: late_ground_run(error_m_s=e) for e in (LARGE_ERROR_M_S, SMALL_ERROR_M_S)}


def test_a_pair_after_a_ground_maneuver_is_followed_by_a_return(late_runs):
    """The regular pair after the ground maneuver (2 mm/s of execution error) leaves Du off the regular
    line by the drift of the error until it: the return trim comes RETURN_CHECK_ORBITS after M2 and
    its closing trim RETURN_HORIZON_ORBITS later (same argument of latitude: opposite along-track burns,
    their De changes cancel), after which the true Du is back within RETURN_MIN_DEVIATION_M of the
    line (measured: the regular pair 2.4 orbits after the ground maneuver, the offset 59 m at the return
    trim, 0.6 m after its closing; 2.9 m, no return, for the small error)."""
    records, fsw = late_runs[LARGE_ERROR_M_S]
    assert not any(o.flags & Flag.REACTION_PLANNED for t, o, _ in records if t > T_GROUND_LATE_S)
    _, m2 = pair_after(records, T_GROUND_LATE_S)
    cmds = commands_after(records, m2.epoch_s)
    ret = next(c for c in cmds if c.source == "inplane-return")
    close = next(c for c in cmds if c.source == "inplane-return-close")
    assert ret.epoch_s == pytest.approx(m2.epoch_s + RETURN_CHECK_ORBITS * ORBIT_S, abs=30.0)
    assert close.epoch_s == pytest.approx(ret.epoch_s + RETURN_HORIZON_ORBITS * ORBIT_S, abs=1.0)
    assert close.dv_rtn_m_s[1] * ret.dv_rtn_m_s[1] < 0.0
    assert abs(du_offset_from_line_m(records, fsw, ret.epoch_s, t2_s=m2.epoch_s)) > RETURN_MIN_DEVIATION_M
    assert abs(du_offset_from_line_m(records, fsw, close.epoch_s + 60.0, t2_s=m2.epoch_s)) <= RETURN_MIN_DEVIATION_M
    assert orphaned_first_burns_of(records, fsw) == 0


def test_no_return_for_an_offset_inside_the_threshold(late_runs):
    """0.1 mm/s of execution error: the pair after it leaves Du on the line; no return, the regular trim."""
    records, _ = late_runs[SMALL_ERROR_M_S]
    sources = {c.source for c in commands_after(records, T_GROUND_LATE_S)}
    assert "inplane-return" not in sources and "inplane-trim" in sources


def test_a_cycle_due_after_an_announced_ground_maneuver_is_brought_before_it(late_runs):
    """With the reaction on, the regular cycle due an orbit after the announced ground maneuver starts
    ADVANCE_CLEAR_ORBITS and two lead times before it: its pair is made before the maneuver, whose
    execution error then falls early in the next period, where the reaction pair and its closing pair
    correct it.  Against the same run without the reaction (regular pair after the maneuver, then the
    return): peak |Du - Du^n| after the maneuver at most half (measured 15.7 against 72.3 m), and within
    the Du drift of the error until the reaction's first slot (3 pi |D| per orbit over 0.75 orbit), the
    N = 6 window and 2 m of noise."""
    records, fsw = late_ground_run(error_m_s=LARGE_ERROR_M_S, reaction=True)
    cmds = commands_of(records)
    lead = fsw.tc.cmd_lead_time_s
    firsts = [c for c in cmds if c.source == "inplane-1"]
    before = [m1 for m1 in firsts if 0.0 < m1.epoch_s < T_GROUND_LATE_S and m1.epoch_s > firsts[0].epoch_s]
    assert len(before) == 1  # the cycle brought forward
    m2 = next(c for c in cmds if c.source == "inplane-2" and c.epoch_s > before[0].epoch_s)
    assert before[0].epoch_s >= T_GROUND_LATE_S - (ADVANCE_CLEAR_ORBITS + 1.0) * ORBIT_S - 2.0 * lead
    assert m2.epoch_s < T_GROUND_LATE_S
    assert any(o.flags & Flag.REACTION_PLANNED for t, o, _ in records if t > T_GROUND_LATE_S)
    d_m = 2.0 * LARGE_ERROR_M_S / N_RAD_S
    window_m = fsw.inplane.guidance.du_window_half_width_m
    on = max(abs(x[DU] - 65.0) for t, _, x in records if t >= T_GROUND_LATE_S)
    off = max(abs(x[DU] - 65.0) for t, _, x in late_runs[LARGE_ERROR_M_S][0] if t >= T_GROUND_LATE_S)
    assert on <= 0.5 * off
    assert on <= 3.0 * math.pi * d_m * 0.75 + window_m + 2.0
    assert orphaned_first_burns_of(records, fsw) == 0


def _return_commanded(records) -> bool:
    return records[-1][1].new_command is not None and records[-1][1].new_command.source == "inplane-return"


@pytest.fixture(scope="module")
def at_return():
    """The noise-free loop stopped at the update where the return trim was commanded."""
    records, fsw = late_ground_run(error_m_s=LARGE_ERROR_M_S, stop=_return_commanded)
    ret = records[-1][1].new_command
    truth = ground_run.truth
    truth.impulse(ret.epoch_s, 1, ret.dv_rtn_m_s)
    return records, fsw, ret, truth


@pytest.mark.parametrize("event", ["isl_outage", "disabled", "exclusion"])
def test_return_is_closed_through_events_between_its_trims(at_return, event):
    """Between the return trim and its closing trim: the ISL lost from before the closing's command time
    to after its epoch, in-plane control disabled by telecommand, or an exclusion window over the
    closing's slot.  The closing trim is still commanded: at its epoch from the prediction; as the
    opposite of the return trim (Da back where the pair left it); one orbit later."""
    from dataclasses import replace

    records0, fsw, ret, truth = forked(at_return)
    t_close = fsw.inplane.t_trim_s
    tc = fsw.tc
    corrupt = None
    if event == "isl_outage":
        corrupt = isl_outage(t_close - 2.0 * fsw.tc.cmd_lead_time_s, t_close + 70.0)
    elif event == "disabled":
        tc = replace(tc, inplane_enabled=False)
    else:
        tc = replace(tc, exclusion_start_s=t_close - 300.0, exclusion_end_s=t_close + 300.0)
    records = list(records0)
    k0 = int(round(records0[-1][0] / 10.0)) + 1
    records += run_flight(fsw, truth, steps=int((t_close + ORBIT_S + 600.0) / 10.0) - k0, rng=np.random.default_rng(0), sigma_rtn_m=np.zeros(3),
                          tc=tc, corrupt=corrupt, start_step=k0,
                          apriori=tuple(AprioriManeuver(b, 1, T_GROUND_LATE_S, (0.0, GROUND_DV_M_S, 0.0)) for b in (True, False)))
    close = next(c for c in commands_after(records, ret.epoch_s) if c.source == "inplane-return-close")
    if event == "exclusion":
        assert close.epoch_s == pytest.approx(t_close + ORBIT_S, abs=30.0)
    else:
        assert close.epoch_s == pytest.approx(t_close)
    if event == "disabled":
        assert close.dv_rtn_m_s[1] == pytest.approx(-ret.dv_rtn_m_s[1], abs=1e-15)
    assert close.dv_rtn_m_s[1] * ret.dv_rtn_m_s[1] < 0.0


def test_a_cycle_brought_before_a_ground_maneuver_is_brought_once():
    """The advance is one decision per announced ground maneuver.  At the updates after it the orbit
    period the filter estimates moves by parts per million, and with it the start the rule computes
    (ADVANCE_CLEAR_ORBITS and two lead times before the maneuver): the cycle keeps the start it was
    given, and one CYCLE_ADVANCED says so (not one at every update, each moving the start by a tenth
    of a second)."""
    from taff_fmu.inplane_state import Cycle, WaitCycle
    from taff_fmu.observer import KnownManeuver, RelativeNavigationFilter
    from taff_fmu.state_machine import ControlContext, InPlaneStateMachine, StepEvents

    t_g = 100_000.0
    filt = RelativeNavigationFilter()
    filt.initialized = True
    filt.pending = [KnownManeuver(t_g, (0.0, 0.05, 0.0), True, 0.02, 0.0)]  # announced, the leader's
    tc = Telecommands(inplane_enabled=True, midcycle_trim=True, ground_reaction=True, control_period_orbits=15)
    fsm = InPlaneStateMachine(phase=WaitCycle(), cycle=Cycle(t_next_cycle_s=t_g + ORBIT_S))
    starts, raised = [], []
    for k, n_rad_s in enumerate((N_RAD_S, N_RAD_S * (1.0 - 2e-6), N_RAD_S * (1.0 - 4e-6))):  # the orbit a little longer each time
        filt.n_rad_s = n_rad_s
        ctx = ControlContext(t_s=t_g - 4.0 * ORBIT_S + 10.0 * k, estimate_usable=True, fresh_measurement=True, filt=filt, tc=tc,
                             safety_alarm=False, max_dv_m_s=0.05)
        events = StepEvents(t_s=ctx.t_s)
        fsm._advance_before_ground_maneuver(ctx, events)
        starts.append(fsm.cycle.t_next_cycle_s)
        raised += [e.type.name for e in events.raised]
    assert starts[0] == pytest.approx(t_g - ADVANCE_CLEAR_ORBITS * ORBIT_S - 2.0 * tc.cmd_lead_time_s)
    assert starts == [starts[0]] * 3 and raised == ["CYCLE_ADVANCED"]
