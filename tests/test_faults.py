"""Faults: every ``[[faults]]`` loader error, the master's fault injector on its own, and
every fault scenario of scenarios/faults/ through the co-simulation with the behaviour
docs/faults.md expects (the same checks ``taff faults`` applies)."""

import math
import textwrap
from types import SimpleNamespace

import numpy as np
import pytest

from master.experiment.connections import UNIT_ORDER
from master.campaigns.fault_campaign import assess, commands_while_invalid, fault_scenarios, first_burns_without_second, recovery_time_s
from master.engine.hooks import unit_hooks
from master.experiment.faults import parse_faults
from master.experiment.plan import RunPlan
from master.experiment.scenario import ScenarioError, load_scenario

pytestmark = pytest.mark.unit

HEAD = textwrap.dedent("""\
    [scenario]
    name = "t"
    days = 0.1
    """)


def _load(tmp_path, faults_toml: str, extra: str = ""):
    path = tmp_path / "s.toml"
    body = textwrap.dedent(faults_toml)
    # a top-level key must come before the first table header
    path.write_text(body + HEAD + extra if body.startswith("faults =") else HEAD + extra + "\n" + body)
    return load_scenario(path)


@pytest.mark.parametrize(
    "faults_toml, message",
    [
        ("faults = 3\n", "faults must be an array of tables"),
        ("faults = [1]\n", "[[faults]] #1: must be a table"),
        ("[[faults]]\nstart_s = 0.0\nend_s = 1.0\n", "kind: expected one of"),
        ("[[faults]]\nkind = \"meteor\"\nstart_s = 0.0\nend_s = 1.0\n", "kind: expected one of"),
        ("[[faults]]\nkind = \"isl_outage\"\nend_s = 1.0\n", "start_s: missing"),
        ("[[faults]]\nkind = \"isl_outage\"\nstart_s = 0.0\n", "end_s: missing"),
        ("[[faults]]\nkind = \"isl_outage\"\nstart_s = \"soon\"\nend_s = 1.0\n", "start_s: expected a number"),
        ("[[faults]]\nkind = \"isl_outage\"\nstart_s = -5.0\nend_s = 1.0\n", "start_s: expected a number in [0"),
        ("[[faults]]\nkind = \"isl_outage\"\nstart_s = nan\nend_s = 1.0\n", "start_s: expected a number"),
        ("[[faults]]\nkind = \"isl_outage\"\nstart_s = 0.0\nend_s = true\n", "end_s: expected a number"),
        ("[[faults]]\nkind = \"isl_outage\"\nstart_s = 10.0\nend_s = 10.0\n", "end_s: must be after start_s"),
        ("[[faults]]\nkind = \"isl_outage\"\nstart_s = 0.0\nend_s = 1.0\ntarget = \"leader\"\n", "this kind has no target"),
        ("[[faults]]\nkind = \"isl_outage\"\nstart_s = 0.0\nend_s = 1.0\nscale = 0.5\n", "unknown key 'scale'"),
        ("[[faults]]\nkind = \"rx_outage\"\nstart_s = 0.0\nend_s = 1.0\n", "target: expected one of leader, chaser"),
        ("[[faults]]\nkind = \"rx_outage\"\nstart_s = 0.0\nend_s = 1.0\ntarget = \"both\"\n", "target: expected one of leader, chaser"),
        ("[[faults]]\nkind = \"outlier\"\nstart_s = 0.0\nend_s = 1.0\ntarget = \"chaser\"\njump_rtn_m = [1.0, 2.0]\n", "jump_rtn_m: expected [r, t, n]"),
        ("[[faults]]\nkind = \"outlier\"\nstart_s = 0.0\nend_s = 1.0\ntarget = \"chaser\"\njump_rtn_m = [1.0, 2.0, inf]\n", "jump_rtn_m: expected a number"),
        ("[[faults]]\nkind = \"outlier\"\nstart_s = 0.0\nend_s = 1.0\ntarget = \"chaser\"\n[[faults]]\nkind = \"outlier\"\nstart_s = 5.0\nend_s = 6.0\ntarget = \"chaser\"\njump_rtn_m = [0.0, 1.0, 0.0]\n", "must share one jump_rtn_m"),
        ("[[faults]]\nkind = \"nan_solution\"\nstart_s = 0.0\nend_s = 1.0\ntarget = \"chaser\"\nvalue = \"huge\"\n", "value: expected one of nan, inf, -inf"),
        ("[[faults]]\nkind = \"stuck_solution\"\nstart_s = 0.0\nend_s = 1.0\ntarget = \"nobody\"\n", "target: expected one of leader, chaser, both"),
        ("[[faults]]\nkind = \"thruster_scale\"\nstart_s = 0.0\nend_s = 1.0\n", "scale: missing"),
        ("[[faults]]\nkind = \"thruster_scale\"\nstart_s = 0.0\nend_s = 1.0\nscale = 3.0\n", "scale: expected a number in [0, 2]"),
        ("[[faults]]\nkind = \"thruster_failure\"\nstart_s = 0.0\nend_s = 1.0\nscale = 0.5\n", "unknown key 'scale'"),
        ("[[faults]]\nkind = \"unannounced_maneuver\"\nstart_s = 0.0\nend_s = 1.0\n", "target: expected one of leader, chaser"),
        ("[[faults]]\nkind = \"telecommand\"\nstart_s = 0.0\nend_s = 1.0\n", "needs at least one tc_* key"),
        ("[[faults]]\nkind = \"telecommand\"\nstart_s = 0.0\nend_s = 1.0\ntc_warp_drive = true\n", "tc_warp_drive: unknown key"),
        ("[[faults]]\nkind = \"telecommand\"\nstart_s = 0.0\nend_s = 1.0\ntc_control_period_orbits = 2.5\n", "tc_control_period_orbits: expected integer"),
        ("[[faults]]\nkind = \"telecommand\"\nstart_s = 0.0\nend_s = 1.0\ntc_inplane_enabled = 1\n", "tc_inplane_enabled: expected true/false"),
        ("[[faults]]\nkind = \"telecommand\"\nstart_s = 0.0\nend_s = 1.0\ntc_inplane_enabled = true\nexpect = \"ignored\"\n", "expect: expected one of refused, accepted"),
        ("[[faults]]\nkind = \"safety_alarm\"\nstart_s = 0.0\nend_s = 1.0\ntarget = \"chaser\"\n", "this kind has no target"),
        ("[[faults]]\nkind = \"exclusion_window\"\nstart_s = 0.0\nend_s = 1.0\n[[faults]]\nkind = \"exclusion_window\"\nstart_s = 5.0\nend_s = 6.0\n", "at most one"),
        ("[[faults]]\nkind = \"isl_outage\"\nstart_s = 0.0\nend_s = 1.0\ndescription = 5\n", "description: expected a string"),
        ("[faults]\nkind = \"isl_outage\"\n", "faults must be an array of tables"),
    ],
)
def test_every_bad_faults_entry_is_refused_naming_file_entry_and_key(tmp_path, faults_toml, message):
    with pytest.raises(ScenarioError) as err:
        _load(tmp_path, faults_toml)
    text = str(err.value)
    assert message in text and str(tmp_path / "s.toml") in text and "\n" not in text


def test_exclusion_window_fault_conflicts_with_the_telecommand_one(tmp_path):
    with pytest.raises(ScenarioError, match="already sets tc_exclusion"):
        _load(tmp_path, "[[faults]]\nkind = \"exclusion_window\"\nstart_s = 0.0\nend_s = 1.0\n", "[telecommands]\ntc_exclusion_start = 5.0\ntc_exclusion_end = 9.0\n")


def test_faults_map_to_the_gnss_parameters_and_initial_telecommands(tmp_path):
    s = _load(tmp_path, """
        [[faults]]
        kind = "isl_outage"
        start_s = 100.0
        end_s = 200.0
        [[faults]]
        kind = "rx_outage"
        target = "chaser"
        start_s = 300.0
        end_s = 400.0
        [[faults]]
        kind = "outlier"
        target = "leader"
        start_s = 500.0
        end_s = 510.0
        jump_rtn_m = [0.0, 1000.0, -3.0]
        [[faults]]
        kind = "exclusion_window"
        start_s = 700.0
        end_s = 900.0
        """, "[gnss]\nisl_outages = \"10-20\"\n")
    plan = RunPlan.from_scenario(s)
    g = plan.start_values["gnss"]
    assert g["isl_outages"] == "10-20,100.0-200.0"
    assert g["chaser_rx_outages"] == "300.0-400.0" and "leader_rx_outages" not in g
    assert g["leader_outlier_windows"] == "500.0-510.0"
    assert (g["leader_outlier_rtn_r"], g["leader_outlier_rtn_t"], g["leader_outlier_rtn_n"]) == (0.0, 1000.0, -3.0)
    tc = plan.start_values["taff"]
    assert (tc["tc_exclusion_start"], tc["tc_exclusion_end"]) == (700.0, 900.0)
    # the gnss unit accepts them
    from gnss_fmu.config import GnssConfig

    GnssConfig(**{k: v for k, v in g.items() if k != "seed"})
    # with_days keeps the faults
    assert s.with_days(0.2).faults == s.faults


def _faults(text):
    return parse_faults("x", __import__("tomllib").loads(textwrap.dedent(text))["faults"])


def _gnss(t):
    out = {f"{w}_nav_{q}_ecef_{a}": 7e6 + t + i for i, (w, q, a) in enumerate((w, q, a) for w in ("leader", "chaser") for q in "rv" for a in "xyz")}
    out.update(leader_nav_valid=1, chaser_nav_valid=1, isl_range=100.0)
    return out


def test_injector_nan_and_stuck_solutions():
    inj = unit_hooks(_faults("""
        [[faults]]
        kind = "nan_solution"
        target = "leader"
        value = "-inf"
        start_s = 20.0
        end_s = 40.0
        [[faults]]
        kind = "stuck_solution"
        target = "chaser"
        start_s = 50.0
        end_s = 70.0
        """), telecommands_before={})["gnss"]
    seen = {}
    for t in (10.0, 20.0, 30.0, 40.0, 50.0, 60.0, 70.0):
        g = _gnss(t)
        inj.nav(t, g)
        seen[t] = g
    assert seen[10.0] == _gnss(10.0) and seen[40.0] == _gnss(40.0) and seen[70.0] == _gnss(70.0)
    for t in (20.0, 30.0):
        assert all(seen[t][f"leader_nav_{q}_ecef_{a}"] == -math.inf for q in "rv" for a in "xyz") and seen[t]["leader_nav_valid"] == 1
        assert seen[t]["chaser_nav_r_ecef_x"] == _gnss(t)["chaser_nav_r_ecef_x"]
    for t in (50.0, 60.0):  # the chaser's last solution before the window (t = 40 s), held
        assert all(seen[t][n] == _gnss(40.0)[n] for n in seen[t] if n.startswith("chaser_nav"))
        assert seen[t]["leader_nav_r_ecef_x"] == _gnss(t)["leader_nav_r_ecef_x"]


def _cmd(i, epoch, dv_t):
    return {"cmd_id": i, "cmd_epoch": epoch, "cmd_dv_rtn_r": 0.0, "cmd_dv_rtn_t": dv_t, "cmd_dv_rtn_n": 0.0}


def test_injector_thruster_failure_and_scale_judge_each_command_by_its_epoch():
    fail = unit_hooks(_faults('[[faults]]\nkind = "thruster_failure"\nstart_s = 100.0\nend_s = 200.0\n'), telecommands_before={})["orbit"]
    assert fail.command_view(_cmd(0, 0.0, 0.0))["cmd_id"] == 0
    assert fail.command_view(_cmd(1, 50.0, 1e-3)) == _cmd(1, 50.0, 1e-3)
    assert fail.command_view(_cmd(2, 150.0, 2e-3)) == _cmd(1, 50.0, 1e-3)  # never reaches the thrusters
    assert fail.command_view(_cmd(2, 150.0, 2e-3)) == _cmd(1, 50.0, 1e-3)
    assert fail.command_view(_cmd(3, 250.0, 3e-3)) == _cmd(3, 250.0, 3e-3)
    assert fail.commands_dropped == 1
    first = unit_hooks(_faults('[[faults]]\nkind = "thruster_failure"\nstart_s = 0.0\nend_s = 200.0\n'), telecommands_before={})["orbit"]
    assert first.command_view(_cmd(1, 50.0, 1e-3))["cmd_id"] == 0  # the very first command dropped: "no command" to the orbit unit
    half = unit_hooks(_faults('[[faults]]\nkind = "thruster_scale"\nscale = 0.5\nstart_s = 100.0\nend_s = 200.0\n'), telecommands_before={})["orbit"]
    assert half.command_view(_cmd(1, 150.0, 2e-3)) == _cmd(1, 150.0, 1e-3)
    assert half.command_view(_cmd(2, 250.0, 2e-3)) == _cmd(2, 250.0, 2e-3)


def _orbit(count, epoch):
    out = {"leader_ground_man_count": count, "leader_ground_man_epoch": epoch, "chaser_ground_man_count": count, "chaser_ground_man_epoch": epoch}
    for w in ("leader", "chaser"):
        out.update({f"{w}_ground_man_dv_cmd_rtn_{c}": (0.05 if c == "t" and count else 0.0) for c in "rtn"})
    return out


def test_injector_withholds_the_announcement_of_a_ground_maneuver_in_the_window_for_good():
    inj = unit_hooks(_faults('[[faults]]\nkind = "unannounced_maneuver"\ntarget = "chaser"\nstart_s = 100.0\nend_s = 200.0\n'), telecommands_before={})["taff"]
    assert inj.apriori_view(_orbit(0, 0.0)) == _orbit(0, 0.0)
    v = inj.apriori_view(_orbit(1, 150.0))
    assert v["chaser_ground_man_count"] == 0 and v["chaser_ground_man_dv_cmd_rtn_t"] == 0.0
    assert v["leader_ground_man_count"] == 1 and v["leader_ground_man_epoch"] == 150.0  # the leader's is announced
    assert inj.apriori_view(_orbit(1, 150.0))["chaser_ground_man_count"] == 0  # still withheld later
    v = inj.apriori_view(_orbit(2, 400.0))
    assert v["chaser_ground_man_count"] == 2 and v["chaser_ground_man_epoch"] == 400.0
    assert inj.announcements_withheld == 1


def test_injector_sets_telecommands_at_start_and_restores_them_at_end():
    inj = unit_hooks(_faults("""
        [[faults]]
        kind = "telecommand"
        start_s = 100.0
        end_s = 200.0
        tc_control_period_orbits = 0
        [[faults]]
        kind = "telecommand"
        start_s = 150.0
        end_s = 300.0
        tc_oop_tolerance = -5.0
        """), telecommands_before={"tc_control_period_orbits": 3, "tc_oop_tolerance": 10.0})["taff"]
    got = {t: inj.telecommand_changes(t) for t in (90.0, 100.0, 110.0, 150.0, 200.0, 300.0, 310.0)}
    assert got == {90.0: {}, 100.0: {"tc_control_period_orbits": 0}, 110.0: {}, 150.0: {"tc_oop_tolerance": -5.0},
                   200.0: {"tc_control_period_orbits": 3}, 300.0: {"tc_oop_tolerance": 10.0}, 310.0: {}}


def test_metrics_recovery_and_commands_while_invalid_on_a_made_up_series():
    t = 10.0 * np.arange(1, 201)
    zeros = np.zeros_like(t)
    s = {"time": t, "filter_converged": (t < 500) | (t >= 800), "nav_flags": zeros.copy(), "cmd_id": zeros.copy(), "fsm_inplane_state": zeros.copy()}
    for c in ("da", "dex", "dey", "dix", "diy", "du"):
        s[f"roe_est_{c}"], s[f"roe_true_{c}"] = zeros.copy(), zeros.copy()
    s["roe_est_da"][(t >= 800) & (t < 900)] = 50.0  # converged but grossly wrong until 900 s
    assert recovery_time_s(s, 600.0) == 300.0
    assert recovery_time_s(s, 1500.0) == math.inf  # no 600 s stretch left after it
    s["cmd_id"][t >= 600] = 1  # a command at 600 s, unconverged
    s["cmd_id"][t >= 1000] = 2  # one at 1000 s with a rejection
    s["nav_flags"][t == 1000] = 32
    s["cmd_id"][t >= 1200] = 3  # a good one
    assert np.flatnonzero(commands_while_invalid(s)).tolist() == [59, 99]
    # second burns of a pair (in-plane state 5) at a bad update: allowed when flagged as such only
    s["cmd_id"][t >= 1500] = 4
    s["cmd_id"][t >= 1700] = 5
    s["fsm_inplane_state"][(t == 1500) | (t == 1700)] = 5
    s["nav_flags"][t == 1500] = 2 + 262144  # leader missing, SECOND_FROM_PREDICTION
    s["nav_flags"][t == 1700] = 2  # leader missing, not flagged
    assert np.flatnonzero(commands_while_invalid(s)).tolist() == [59, 99, 169]


def test_first_burns_without_their_second_on_made_up_state_sequences():
    """A first burn puts the in-plane machine in 4; it must leave 4 by commanding the second (-> 5)."""
    def series(states, commanded):
        return {"fsm_inplane_state": np.array(states, dtype=float), "cmd_id": np.cumsum(commanded).astype(float)}

    #            plan  M1   wait  M2   done
    completed = series([2, 4, 4, 5, 1], [0, 1, 0, 1, 0])
    orphaned = series([2, 4, 4, 0, 2, 4, 5], [0, 1, 0, 0, 0, 1, 1])  # aborted to OFF, then a good pair
    pending = series([2, 4, 4, 4], [0, 1, 0, 0])  # still waiting at the end: not counted
    assert [first_burns_without_second(s) for s in (completed, orphaned, pending)] == [0, 1, 0]


@pytest.fixture(scope="module")
def fault_runs(tmp_path_factory, built_fmu):
    for name in UNIT_ORDER:
        built_fmu(name)
    return tmp_path_factory.mktemp("faults")


@pytest.mark.closedloop
@pytest.mark.parametrize("path", fault_scenarios(), ids=lambda p: p.stem)
def test_fault_scenario_behaves_as_documented(fault_runs, path):
    """Each fault scenario (half a day) through the master: docs/faults.md's checks all pass."""
    from master.engine.cosim import run_scenario
    from master.fmutools.build import project_fmus
    from master.results.timeseries import read_time_series

    scenario = load_scenario(path)
    assert scenario.faults and scenario.days <= 1.0
    result = run_scenario(scenario, fault_runs / path.stem, quiet=True, fmu_paths=project_fmus())
    series = read_time_series(fault_runs / path.stem)
    for fault in scenario.faults:
        row = assess(path.stem, series, fault, status=result.status, orbit_s=RunPlan.from_scenario(scenario).orbit_s)
        assert row.passed, (fault.label, row.checks, row.did)
        assert row.commands_invalid == 0 and row.recover_s <= 5690.0  # one orbit of the 514 km leader
    refused = [f.start_s for f in scenario.faults if f.kind == "telecommand" and f.expect == "refused"]
    assert result.summary["telecommands_refused"] == {"count": len(refused), "at_s": refused}


def test_every_kind_has_a_fault_scenario():
    from master.experiment.faults import KINDS

    kinds = {f.kind for p in fault_scenarios() for f in load_scenario(p).faults}
    assert kinds == set(KINDS)
    targets = {(f.kind, f.target) for p in fault_scenarios() for f in load_scenario(p).faults}
    assert {("rx_outage", "leader"), ("rx_outage", "chaser"), ("nan_solution", "leader"), ("nan_solution", "chaser")} <= targets
    tcs = {k for p in fault_scenarios() for f in load_scenario(p).faults for k in f.telecommands}
    assert {"tc_control_period_orbits", "tc_oop_tolerance", "tc_roe_nominal_dex"} <= tcs


def test_assess_flags_a_command_from_invalid_data_as_a_failure():
    """The table's check can fail: a series with a command at a rejected update is reported."""
    t = 10.0 * np.arange(1, 1001)
    s = {k: np.zeros_like(t) for k in ("nav_flags", "cmd_id", "fsm_inplane_state", "tc_refused_count", "safety_alarm",
                                        "ctrl_err_r", "ctrl_err_t", "ctrl_err_n", "chaser_cmd_exec_id")}
    s["time"], s["filter_converged"] = t, np.ones_like(t)
    for c in ("da", "dex", "dey", "dix", "diy", "du"):
        s[f"roe_est_{c}"], s[f"roe_true_{c}"] = np.zeros_like(t), np.zeros_like(t)
    s["nav_flags"][(t >= 1000) & (t < 2000)] = 2
    s["cmd_id"][t >= 1500] = 1
    fault = SimpleNamespace(kind="isl_outage", target="", start_s=1000.0, end_s=2000.0)
    row = assess("made_up", s, fault, status="completed", orbit_s=5690.0)
    assert not row.passed and row.commands_invalid == 1
    assert any("invalid" in c for c in row.checks) and any("in the window" in c for c in row.checks)
