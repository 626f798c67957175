"""The state machines of Fig. 5 in closed loop with a J2 truth: a full in-plane cycle, the
out-of-plane maneuver, exclusion windows and the safety inhibition."""

import math

import numpy as np
import pytest

from synthetic import default_formation, run_flight
from taff_fmu.flight import ControllerConfig, Flag, TaffFlightSoftware
from taff_fmu.guidance import control_period_s
from taff_fmu import events as ev
from taff_fmu.roe import DA, DIX, DIY, DU
from taff_fmu.state_machine import InPlaneState, OutOfPlaneState
from taff_fmu.telecommands import Telecommands

pytestmark = pytest.mark.unit

ORBIT_S = 5690.0
ORBIT_STEPS = int(ORBIT_S // 10)


def states_visited(records, attr):
    seq = []
    for _, o, _ in records:
        s = getattr(o, attr)
        if not seq or seq[-1] != s:
            seq.append(s)
    return seq


@pytest.fixture(scope="module")
def inplane_run():
    """Start 3 m of Da and 20 m of Du off nominal, in-plane control on, N = 3, three periods: the regular
    cycle alone (tc_ground_reaction off; with it on, the start's Da offset gets a reaction pair first,
    tests/test_taff_reaction.py)."""
    tc = Telecommands(inplane_enabled=True, control_period_orbits=3, ground_reaction=False)
    truth = default_formation(roe0_m=(3.0, -145.0, -262.0, 0.0, 500.0, 85.0), mean_anomaly_rad=0.3)
    fsw = TaffFlightSoftware(telecommands=tc)
    return run_flight(fsw, truth, steps=10 * ORBIT_STEPS, rng=np.random.default_rng(5), tc=tc), fsw


@pytest.mark.closedloop
def test_inplane_full_cycle_visits_every_state_in_order(inplane_run):
    records, _ = inplane_run
    seq = states_visited(records, "fsm_inplane_state")
    assert seq[:7] == [InPlaneState.OFF, InPlaneState.PLAN, InPlaneState.FIRST_PENDING, InPlaneState.SECOND_PENDING, InPlaneState.COMPLETE, InPlaneState.WAIT_CYCLE, InPlaneState.PLAN]
    commands = [(t, o.new_command) for t, o, _ in records if o.new_command is not None]
    assert [c.source for _, c in commands[:4]] == ["inplane-1", "inplane-2", "inplane-1", "inplane-2"]
    ids = [o.cmd_id for _, o, _ in records]
    assert ids == sorted(ids) and ids[-1] == len(commands)


def test_commands_are_issued_ahead_half_an_orbit_apart_one_period_apart(inplane_run):
    records, fsw = inplane_run
    commands = [(t, o.new_command) for t, o, _ in records if o.new_command is not None]
    lead = Telecommands().cmd_lead_time_s
    for t_issue, c in commands:
        assert c.epoch_s - t_issue >= lead - 10.0
        assert np.linalg.norm(c.dv_rtn_m_s) < 0.01
        assert c.dv_rtn_m_s[0] == 0.0 and c.dv_rtn_m_s[2] == 0.0
    n = fsw.filter.n_rad_s
    firsts = [c for _, c in commands if c.source == "inplane-1"]
    seconds = [c for _, c in commands if c.source == "inplane-2"]
    for a1, a2 in zip(firsts, seconds):
        assert a2.epoch_s - a1.epoch_s == pytest.approx(math.pi / n, abs=30.0)
    # after the first (transient) cycle, each first maneuver falls one control period after the
    # previous one (the same orbit location, Sec. II.D)
    assert len(firsts) >= 3
    for a1, b1 in zip(firsts[1:], firsts[2:]):
        assert b1.epoch_s - a1.epoch_s == pytest.approx(control_period_s(3, n), abs=0.1 * ORBIT_S)


def test_the_pair_reaches_the_targeted_da_and_keeps_du_near_nominal(inplane_run):
    records, fsw = inplane_run
    commands = [c for _, o, _ in records if (c := o.new_command) is not None]
    second_epochs = [c.epoch_s for c in commands if c.source == "inplane-2"]
    # after the second maneuver of a cycle the true Da sits at the (small) target value
    for epoch in second_epochs[1:]:
        x = next(x for t, _, x in records if t > epoch + 600.0)
        assert abs(x[DA]) < 2.0
    late = np.array([x[DU] for t, _, x in records if t > 4 * ORBIT_S])
    assert abs(late.mean() - 65.0) < 10.0 and late.std() < 15.0


@pytest.mark.closedloop
def test_out_of_plane_maneuver_corrects_di():
    tc = Telecommands(outofplane_enabled=True, oop_tolerance_m=5.0)
    truth = default_formation(roe0_m=(0.0, -150.0, -259.0, 15.0, 490.0, 65.0), mean_anomaly_rad=1.1)
    fsw = TaffFlightSoftware(telecommands=tc)
    records = run_flight(fsw, truth, steps=3 * ORBIT_STEPS, rng=np.random.default_rng(6), tc=tc)
    seq = states_visited(records, "fsm_outofplane_state")
    assert seq[:4] == [OutOfPlaneState.OFF, OutOfPlaneState.MONITOR, OutOfPlaneState.PENDING, OutOfPlaneState.COMPLETE]
    commands = [c for _, o, _ in records if (c := o.new_command) is not None]
    assert len(commands) == 1 and commands[0].source == "outofplane"
    assert commands[0].dv_rtn_m_s[0] == 0.0 and commands[0].dv_rtn_m_s[1] == 0.0
    x_end = records[-1][2]
    assert np.hypot(x_end[DIX] - 0.0, x_end[DIY] - 500.0) < 5.0


@pytest.mark.closedloop
def test_exclusion_window_postpones_the_pair_to_the_same_orbit_location():
    """A window over the first maneuver's epoch: the pair moves by whole orbits, nothing in the window."""
    base_tc = Telecommands(inplane_enabled=True)
    truth = default_formation(roe0_m=(3.0, -145.0, -262.0, 0.0, 500.0, 85.0), mean_anomaly_rad=0.3)
    fsw = TaffFlightSoftware(telecommands=base_tc)
    reference = run_flight(fsw, truth, steps=2 * ORBIT_STEPS, rng=np.random.default_rng(5), tc=base_tc)
    first = next(c for _, o, _ in reference if (c := o.new_command) is not None)
    window = (first.epoch_s - 300.0, first.epoch_s + 300.0)
    tc = Telecommands(inplane_enabled=True, exclusion_start_s=window[0], exclusion_end_s=window[1])
    truth = default_formation(roe0_m=(3.0, -145.0, -262.0, 0.0, 500.0, 85.0), mean_anomaly_rad=0.3)
    fsw = TaffFlightSoftware(telecommands=tc)
    records = run_flight(fsw, truth, steps=3 * ORBIT_STEPS, rng=np.random.default_rng(5), tc=tc)
    commands = [c for _, o, _ in records if (c := o.new_command) is not None]
    assert any(o.flags & Flag.EXCLUSION_POSTPONED for _, o, _ in records)
    assert all(not (window[0] <= c.epoch_s <= window[1]) for c in commands)
    orbits_later = (commands[0].epoch_s - first.epoch_s) / ORBIT_S
    assert orbits_later == pytest.approx(round(orbits_later), abs=0.05) and round(orbits_later) >= 1


@pytest.mark.closedloop
def test_safety_alarm_is_raised_and_the_controller_works_towards_safety():
    """A formation with De rotated 60 deg from the nominal (Eq. 56: 65 m) and a safe nominal: the alarm is
    raised from the first converged estimate, and control brings the separation up."""
    tc = Telecommands(inplane_enabled=True, safety_threshold_m=100.0)
    truth = default_formation(roe0_m=(0.0, -290.0, -75.0, 0.0, 500.0, 65.0), mean_anomaly_rad=0.8)  # Eq. (56): 65 m
    fsw = TaffFlightSoftware(telecommands=tc, controller_config=ControllerConfig(max_dv_m_s=0.1))
    records = run_flight(fsw, truth, steps=6 * ORBIT_STEPS, rng=np.random.default_rng(8), tc=tc)
    converged = [o for _, o, _ in records if o.filter_converged]
    assert converged[0].safety_alarm and converged[0].min_rn_separation_m < 100.0
    assert not converged[-1].safety_alarm and converged[-1].min_rn_separation_m > 150.0


def test_under_alarm_a_command_that_reduces_the_separation_is_inhibited():
    """The command gate: under alarm, of two opposite radial impulses (Eq. 24 moves a De by
    -+dv_R/n) the one that lowers Eq. (56) is refused, the other one passes."""
    from taff_fmu.observer import RelativeNavigationFilter
    from taff_fmu.safety import min_rn_separation_m
    from taff_fmu.inplane_planning import Gate
    from taff_fmu.state_machine import GATE_REASON, ControlContext, StepEvents, _check_and_command

    filt = RelativeNavigationFilter()
    filt.initialize(t_s=0.0, dr_rtn_m=np.zeros(3), dv_rtn_m_s=np.zeros(3), u_rad=0.0, i_rad=math.radians(97.44), n_rad_s=2 * math.pi / ORBIT_S, a_m=6892e3)
    filt.x_m = np.array([0.0, 60.0, 30.0, 0.0, 500.0, 65.0])
    ctx = ControlContext(t_s=0.0, estimate_usable=True, fresh_measurement=True, filt=filt, tc=Telecommands(), safety_alarm=True, max_dv_m_s=0.05)
    dv = np.array([0.005, 0.0, 0.0])
    separation = {sign: min_rn_separation_m(filt.x_m + filt.maneuver_map(epoch_s=0.0, t_eval_s=0.0) @ (sign * dv)) for sign in (1, -1)}
    worse_sign = min(separation, key=separation.get)
    assert separation[worse_sign] < min_rn_separation_m(filt.x_m) < separation[-worse_sign]
    worse, better = StepEvents(), StepEvents()
    assert _check_and_command(ctx, worse, 0.0, worse_sign * dv, "test", (ev.TRIM_DROPPED, ("trim",))) is None and worse.inhibited_by_safety
    assert _check_and_command(ctx, better, 0.0, -worse_sign * dv, "test", (ev.TRIM_DROPPED, ("trim",))) is not None and not better.inhibited_by_safety
    assert [(e.type, e.args) for e in worse.raised] == [(ev.TRIM_DROPPED, ("trim", 0.0, "refused, " + GATE_REASON[Gate.SAFETY]))]
    assert not better.raised  # the drop event the caller named, and nothing for a burn commanded


@pytest.mark.closedloop
def test_drift_compensation_learns_the_differential_drag_and_removes_the_du_bias():
    """A constant differential along-track acceleration on the leader (drag-like, 10x TanDEM-X's
    so that a day shows it) makes Da drift at 2 f / n (Gauss) and biases Du under the paper's law.
    The on-board estimate, learned from the cycles' Du residuals with the compensation on, has the
    drift's sign and size (it learns the effective drift, which includes the filter's lag behind a
    drifting Da: measured 1.55 x, hence bounds of 0.7..2.5 x 2 f / n).  With the compensation and
    the mid-period trim the mean along-track error of the second half-day is under half the paper
    law's (measured 1.0 m against 9.3 m; compensation alone 5.2 m)."""
    f_t = -1e-8  # m/s^2, leader minus chaser
    results = {}
    for compensate, trim in ((False, False), (True, False), (True, True)):
        tc = Telecommands(inplane_enabled=True, control_period_orbits=3, drift_compensation=compensate, midcycle_trim=trim)
        truth = default_formation(mean_anomaly_rad=0.3)
        truth.leader_along_track_accel = f_t
        # a day of N = 3 cycles: let them teach the estimate with the full gain (default: N >= 15)
        fsw = TaffFlightSoftware(telecommands=tc, controller_config=ControllerConfig(drift_reference_span_orbits=2.0))
        records = run_flight(fsw, truth, steps=8640, rng=np.random.default_rng(9), tc=tc)
        late = np.array([x[DU] for t, _, x in records if t > 43200.0])
        results[(compensate, trim)] = (fsw.inplane.da_drift_rate_m_s, late.mean() - 65.0)
    expected_rate = 2.0 * f_t / (2 * math.pi / ORBIT_S)
    assert 0.7 < results[(True, False)][0] / expected_rate < 2.5
    assert abs(results[(True, True)][1]) < 0.5 * abs(results[(False, False)][1])


def test_the_out_of_plane_machine_keeps_a_postponement_the_in_plane_one_flagged_at_the_same_update():
    """At an update where the in-plane machine postponed its pair (EXCLUSION_POSTPONED raised)
    and the out-of-plane one plans a maneuver that needs no delay, the flag stays raised."""
    from taff_fmu.observer import RelativeNavigationFilter
    from taff_fmu.state_machine import ControlContext, Monitor, OopPending, OutOfPlaneStateMachine, StepEvents

    filt = RelativeNavigationFilter()
    filt.initialize(t_s=0.0, dr_rtn_m=np.zeros(3), dv_rtn_m_s=np.zeros(3), u_rad=0.0, i_rad=math.radians(97.44), n_rad_s=2 * math.pi / ORBIT_S, a_m=6892e3)
    filt.x_m = np.array([0.0, -150.0, -259.0, 0.0, 560.0, 65.0])  # Di 60 m off nominal: beyond the tolerance
    tc = Telecommands(outofplane_enabled=True)
    ctx = ControlContext(t_s=0.0, estimate_usable=True, fresh_measurement=True, filt=filt, tc=tc, safety_alarm=False, max_dv_m_s=0.05)
    events = StepEvents(postponed_by_exclusion=True)
    machine = OutOfPlaneStateMachine(phase=Monitor())
    assert machine.step(ctx, events, other_busy=False) is None and isinstance(machine.phase, OopPending)
    assert events.postponed_by_exclusion
