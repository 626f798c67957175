"""Every bad-input path of the flight core's entry point: it never raises, flags the input,
propagates, and never commands a maneuver from an invalid or unconverged estimate."""

import ast
import math
import pathlib
import sys

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from synthetic import default_formation, run_flight
from taff_fmu.flight import AprioriManeuver, Flag, NavSolution, TaffFlightSoftware
from taff_fmu.telecommands import Telecommands, telecommand_problems

pytestmark = pytest.mark.unit

ORBIT_STEPS = 569
TAFF_DIR = pathlib.Path(__file__).resolve().parents[1] / "taff_fmu"


@pytest.fixture(scope="module")
def converged_state():
    """A flight software converged on one orbit of data, with in-plane control on (state saved as a factory)."""
    tc = Telecommands(inplane_enabled=True)
    truth = default_formation(mean_anomaly_rad=0.2)
    fsw = TaffFlightSoftware(telecommands=tc)
    run_flight(fsw, truth, steps=ORBIT_STEPS, rng=np.random.default_rng(1), tc=tc, execute=False)
    assert fsw.out.filter_converged
    return fsw, truth, tc


def _fresh(converged_state):
    import copy

    fsw, truth, tc = converged_state
    return copy.deepcopy(fsw), copy.deepcopy(truth), tc


def _nav(k, truth):
    t = 10.0 * k
    truth.step_to(t)
    (rl, vl), (rc, vc) = truth.ecef(0), truth.ecef(1)
    return t, NavSolution(tuple(rc), tuple(vc), True), NavSolution(tuple(rl), tuple(vl), True)


BAD_SOLUTIONS = {
    "flag invalid": lambda s: NavSolution(s.r_ecef_m, s.v_ecef_m_s, False),
    "nan position": lambda s: NavSolution((math.nan, 0.0, 0.0), s.v_ecef_m_s, True),
    "inf velocity": lambda s: NavSolution(s.r_ecef_m, (math.inf, 0.0, 0.0), True),
    "huge position": lambda s: NavSolution((1e30, 1e30, 1e30), s.v_ecef_m_s, True),
    "zero vector": lambda s: NavSolution((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), True),
    "wrong shape": lambda s: NavSolution((1.0, 2.0), s.v_ecef_m_s, True),
    "not numbers": lambda s: NavSolution(("a", "b", "c"), s.v_ecef_m_s, True),
    "missing": lambda s: NavSolution.missing(),
}


@pytest.mark.parametrize("who", ["chaser", "leader"])
@pytest.mark.parametrize("kind", sorted(BAD_SOLUTIONS))
def test_bad_solution_is_flagged_and_propagated(converged_state, who, kind):
    fsw, truth, _ = _fresh(converged_state)
    x_before = fsw.filter.x_m.copy()
    k = ORBIT_STEPS + 1
    t, chaser, leader = _nav(k, truth)
    if who == "chaser":
        chaser = BAD_SOLUTIONS[kind](chaser)
    else:
        leader = BAD_SOLUTIONS[kind](leader)
    out = fsw.step(t, chaser=chaser, leader=leader)
    expected = {"chaser": Flag.CHASER_MISSING | Flag.CHASER_INVALID_VALUES, "leader": Flag.LEADER_MISSING | Flag.LEADER_INVALID_VALUES}[who]
    assert out.flags & expected
    assert not out.flags & Flag.INTERNAL_ERROR
    assert fsw.filter.t_s == t  # propagated, not frozen
    assert np.all(np.isfinite(out.roe_est_m))
    assert np.max(np.abs(out.roe_est_m - x_before)) < 5.0


@pytest.mark.closedloop
def test_long_leader_outage_stops_control_then_it_reconverges_and_resumes(converged_state):
    """No ISL for 40 minutes: estimate stale after 10 min, no command until it has converged again."""
    fsw, truth, tc = _fresh(converged_state)
    start, end = ORBIT_STEPS + 1, ORBIT_STEPS + 240

    def outage(k, chaser, leader):
        return (chaser, NavSolution.missing()) if start <= k < end else (chaser, leader)

    records = run_flight(fsw, truth, steps=3 * ORBIT_STEPS, rng=np.random.default_rng(2), tc=tc, corrupt=outage, start_step=start)
    for t, o, _ in records:
        if o.new_command is not None:
            assert o.filter_converged
    during = [o for t, o, _ in records if t > 10.0 * start + 700.0 and t < 10.0 * end]
    assert during and not any(o.filter_converged for o in during)
    assert not any(o.new_command for o in during)
    assert records[-1][1].filter_converged
    assert any(o.new_command for t, o, _ in records if t > 10.0 * end)


def test_inconsistent_pair_is_flagged(converged_state):
    fsw, truth, _ = _fresh(converged_state)
    t, chaser, leader = _nav(ORBIT_STEPS + 1, truth)
    far = NavSolution(tuple(np.asarray(leader.r_ecef_m) + np.array([1e5, 0.0, 0.0])), leader.v_ecef_m_s, True)
    out = fsw.step(t, chaser=chaser, leader=far)
    assert out.flags & Flag.INCONSISTENT_PAIR


@pytest.mark.parametrize("t_bad", [math.nan, math.inf, -5.0, "later", None])
def test_time_not_increasing_or_not_a_number_is_flagged_and_nothing_changes(converged_state, t_bad):
    fsw, truth, _ = _fresh(converged_state)
    _, chaser, leader = _nav(ORBIT_STEPS + 1, truth)
    x_before = fsw.filter.x_m.copy()
    out = fsw.step(t_bad, chaser=chaser, leader=leader)
    assert out.flags & Flag.TIME_INVALID and out.new_command is None
    np.testing.assert_array_equal(fsw.filter.x_m, x_before)


@pytest.mark.parametrize(
    "change,field",
    [
        (dict(control_period_orbits=0), "control_period_orbits"),
        (dict(control_period_orbits=2.5), "control_period_orbits"),
        (dict(oop_tolerance_m=-1.0), "oop_tolerance_m"),
        (dict(roe_nominal_m=(0.0, 300.0, 0.0, 0.0, 0.0, 0.0)), "passive safety"),
        (dict(roe_nominal_m=(0.0, -300.0, 0.0, 0.0, 500.0, 65.0)), "passive safety"),
        (dict(roe_nominal_m=(math.nan,) * 6), "roe_nominal_m"),
        (dict(exclusion_start_s=100.0), "exclusion"),
        (dict(exclusion_start_s=100.0, exclusion_end_s=50.0), "exclusion"),
        (dict(exclusion_start_s=100.0, exclusion_end_s=math.inf), "exclusion"),  # M2 could never be placed
        (dict(cmd_lead_time_s=0.0), "cmd_lead_time_s"),
        (dict(safety_threshold_m=math.nan), "safety_threshold_m"),
    ],
)
def test_out_of_range_telecommand_is_refused_and_the_previous_one_kept(converged_state, change, field):
    fsw, truth, tc = _fresh(converged_state)
    bad = Telecommands(**{**tc.__dict__, **change})
    assert any(field in p for p in telecommand_problems(bad))
    t, chaser, leader = _nav(ORBIT_STEPS + 1, truth)
    out = fsw.step(t, chaser=chaser, leader=leader, tc=bad)
    assert out.flags & Flag.TELECOMMAND_REFUSED and out.tc_refused_count == 1 and field.split()[0] in out.tc_last_refusal
    assert fsw.tc == tc
    # the same refused set again is not counted twice; a good one is accepted
    t, chaser, leader = _nav(ORBIT_STEPS + 2, truth)
    out = fsw.step(t, chaser=chaser, leader=leader, tc=bad)
    assert out.tc_refused_count == 1
    good = Telecommands(**{**tc.__dict__, "control_period_orbits": 5})
    t, chaser, leader = _nav(ORBIT_STEPS + 3, truth)
    out = fsw.step(t, chaser=chaser, leader=leader, tc=good)
    assert not out.flags & Flag.TELECOMMAND_REFUSED and fsw.tc == good


def test_invalid_apriori_maneuver_is_flagged_and_ignored(converged_state):
    fsw, truth, _ = _fresh(converged_state)
    t, chaser, leader = _nav(ORBIT_STEPS + 1, truth)
    bad = (AprioriManeuver(by_leader=True, count=1, epoch_s=math.nan, dv_rtn_m_s=(0.0, 0.05, 0.0)), AprioriManeuver(by_leader=False, count=1, epoch_s=t, dv_rtn_m_s=(0.0, math.inf, 0.0)))
    out = fsw.step(t, chaser=chaser, leader=leader, apriori=bad)
    assert out.flags & Flag.APRIORI_INVALID and not fsw.filter.pending


def test_no_command_before_convergence():
    tc = Telecommands(inplane_enabled=True)
    truth = default_formation(roe0_m=(20.0, -150.0, -259.0, 0.0, 500.0, 65.0))
    fsw = TaffFlightSoftware(telecommands=tc)
    for t, o, _ in run_flight(fsw, truth, steps=400, rng=np.random.default_rng(4), tc=tc):
        assert o.new_command is None or o.filter_converged
        if not o.filter_converged:
            assert o.fsm_inplane_state in (0, 1)


finite = st.floats(allow_nan=True, allow_infinity=True, width=64)
vec3 = st.tuples(finite, finite, finite)
solution = st.builds(NavSolution, vec3, vec3, st.booleans())


@pytest.mark.closedloop
@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(steps=st.lists(st.tuples(st.floats(allow_nan=True, allow_infinity=True), solution, solution), min_size=1, max_size=8))
def test_fuzz_entry_point_never_raises_and_never_commands_from_garbage(converged_state, steps):
    """Random, NaN, huge and inconsistent inputs fed to a converged flight software."""
    fsw, _, _ = _fresh(converged_state)
    for t, chaser, leader in steps:
        out = fsw.step(t, chaser=chaser, leader=leader)
        assert not out.flags & Flag.INTERNAL_ERROR
        assert out.new_command is None  # garbage never makes a converged-looking estimate here


def _absolute_imports(path):
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            yield from (a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0:
            yield node.module


def test_flight_core_imports_only_the_standard_library_and_numpy():
    """The flight core: stdlib and numpy; its interface (the FMU's metadata) and the neutral
    spec helper it uses (bundled into the FMU): stdlib only; its state declaration: stdlib, numpy
    and the bundled interface and state-format helpers."""
    stdlib = set(sys.stdlib_module_names)
    bundled = {"interface.py": {"fmu_support.interface"}, "events.py": {"fmu_support.events", "fmu_support.interface"},
               "state.py": {"numpy", "fmu_support.interface", "fmu_support.state_format"}}
    for path in TAFF_DIR.glob("*.py"):
        if path.name == "taff_slave.py":
            continue  # the FMI adapter imports pythonfmu and fmu_support.slave; the flight core does not
        allowed = stdlib | bundled.get(path.name, {"numpy"})
        for name in _absolute_imports(path):
            assert name in allowed or name.split(".")[0] in allowed, f"{path.name} imports {name}"
    for helper in ("interface.py", "events.py"):
        spec_helper = TAFF_DIR.parent / "fmu_support" / helper
        assert all(name.split(".")[0] in stdlib or name == "fmu_support.interface" for name in _absolute_imports(spec_helper))


BAD_INPUT = (Flag.CHASER_MISSING | Flag.LEADER_MISSING | Flag.CHASER_INVALID_VALUES | Flag.LEADER_INVALID_VALUES | Flag.INCONSISTENT_PAIR
             | Flag.MEASUREMENT_REJECTED | Flag.TIME_INVALID | Flag.INTERNAL_ERROR | Flag.CHASER_STALE | Flag.LEADER_STALE)


def commanded_from_good_data(out) -> bool:
    """A command comes from a converged estimate at an update whose input was entirely good -- or it
    is the second burn of a pair in progress, which is always commanded and then says how
    (``SECOND_FROM_PREDICTION`` / ``SECOND_PLANNED``, docs/taff.md)."""
    c = out.new_command
    if c is None or (out.filter_converged and not out.flags & BAD_INPUT):
        return True
    return c.source == "inplane-2" and bool(out.flags & (Flag.SECOND_FROM_PREDICTION | Flag.SECOND_PLANNED))


@pytest.mark.closedloop
@pytest.mark.parametrize("frozen", ["both", "chaser", "leader"])
def test_frozen_solution_is_flagged_stale_used_as_missing_and_control_resumes(converged_state, frozen):
    """Stuck receiver: a pair frozen in ECEF keeps a constant relative position and a constant
    u, which the filter cannot tell from a good pair; an exact repeat of a receiver's last solution is
    therefore treated as missing (found by the stuck_solution fault scenario: before this check the
    frozen pair was accepted and a maneuver was commanded from it)."""
    fsw, truth, tc = _fresh(converged_state)
    start, end = ORBIT_STEPS + 1, ORBIT_STEPS + 181  # 30 min frozen
    held = {}

    def stuck(k, chaser, leader):
        if not start <= k < end:
            return chaser, leader
        held.setdefault("pair", (chaser, leader))
        c, l = held["pair"]
        return (c if frozen in ("both", "chaser") else chaser), (l if frozen in ("both", "leader") else leader)

    records = run_flight(fsw, truth, steps=2 * ORBIT_STEPS, rng=np.random.default_rng(5), tc=tc, corrupt=stuck, start_step=start)
    bits = {"both": Flag.CHASER_STALE | Flag.LEADER_STALE, "chaser": Flag.CHASER_STALE, "leader": Flag.LEADER_STALE}[frozen]
    window = [o for t, o, _ in records if 10.0 * start < t < 10.0 * end]  # the first frozen update is still the real one
    assert window and all(o.flags & bits == bits for o in window)
    assert not any(o.new_command for o in window)
    assert not any(o.filter_converged for t, o, _ in records if 10.0 * start + 700.0 < t < 10.0 * end)
    for t, o, _ in records:
        assert commanded_from_good_data(o), (t, Flag(o.flags))
    assert records[-1][1].filter_converged and any(o.new_command for t, o, _ in records if t > 10.0 * end)


@pytest.mark.closedloop
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(faults=st.lists(st.tuples(st.sampled_from(["good", "freeze", "jump", "swap", "nan", "invalid", "far", "time"]), st.sampled_from(["chaser", "leader", "both"]), st.floats(-5e3, 5e3)), min_size=20, max_size=60))
def test_fuzz_plausible_but_wrong_inputs_never_command_from_invalid_data(converged_state, faults):
    """Realistic solutions with faults mixed in (frozen, 1 km-class jumps, swapped satellites, NaN,
    flagged invalid, far apart, time repeated): never raises, and a command comes only from a
    converged estimate at an update whose input was entirely good, or is a flagged second burn."""
    fsw, truth, tc = _fresh(converged_state)
    k0 = ORBIT_STEPS + 1
    last = {}

    def corrupt(k, chaser, leader):
        kind, who, x = faults[(k - k0) % len(faults)]
        pair = {"chaser": chaser, "leader": leader}
        if kind == "good":
            last.update(pair)
            return chaser, leader
        for w in (("chaser", "leader") if who == "both" else (who,)):
            s = pair[w]
            if kind == "freeze":
                pair[w] = last.get(w, s)
            elif kind == "jump":
                pair[w] = NavSolution(tuple(np.asarray(s.r_ecef_m) + np.array([x, -x, 0.5 * x])), s.v_ecef_m_s, True)
            elif kind == "swap":
                pair = {"chaser": leader, "leader": chaser}
            elif kind == "nan":
                pair[w] = NavSolution((s.r_ecef_m[0], math.nan, s.r_ecef_m[2]), s.v_ecef_m_s, True)
            elif kind == "invalid":
                pair[w] = NavSolution(s.r_ecef_m, s.v_ecef_m_s, False)
            elif kind == "far":
                pair[w] = NavSolution(tuple(np.asarray(s.r_ecef_m) * (1.0 + abs(x) * 1e-5)), s.v_ecef_m_s, True)
        last.update({"chaser": chaser, "leader": leader})
        return pair["chaser"], pair["leader"]

    for k in range(k0, k0 + 3 * len(faults)):
        t = 10.0 * k
        truth.step_to(t)
        (rl, vl), (rc, vc) = truth.ecef(0), truth.ecef(1)
        chaser, leader = corrupt(k, NavSolution(tuple(rc), tuple(vc), True), NavSolution(tuple(rl), tuple(vl), True))
        t_in = t - 10.0 if faults[(k - k0) % len(faults)][0] == "time" else t
        out = fsw.step(t_in, chaser=chaser, leader=leader, tc=tc)
        assert not out.flags & Flag.INTERNAL_ERROR
        assert commanded_from_good_data(out), (t, Flag(out.flags))
