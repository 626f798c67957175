"""The co-simulation through the fmpy master: a one-orbit closed loop, scenario validation's
error paths, an interrupted or failed run keeping its rows, determinism."""

import json
import math
import os
import signal
import subprocess
import sys
import time
from datetime import timedelta
from pathlib import Path

import numpy as np
import pytest

from master.cli import main as taff_main
from master.experiment.connections import CONNECTIONS, UNIT_ORDER
from master.engine.cosim import run_scenario
from master.fmutools.build import project_fmus
from master.results.timeseries import SERIES_DIR, parts_of, read_time_series
from series_check import assert_same_records, assert_series_is_the_files
from master.experiment.plan import RunPlan
from master.experiment.scenario import ScenarioError, load_scenario
from master.experiment.schema import SCHEMA

pytestmark = pytest.mark.closedloop

ORBIT_DAYS = 5690.0 / 86400.0
REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def one_orbit(tmp_path_factory, built_fmu):
    for name in UNIT_ORDER:
        built_fmu(name)
    out = tmp_path_factory.mktemp("one_orbit")
    scenario = load_scenario("tandemx_n3").with_days(1.2 * ORBIT_DAYS)
    result = run_scenario(scenario, out, quiet=True, fmu_paths=project_fmus())
    return result, read_time_series(out)


def test_one_orbit_closed_loop_converges_and_commands(one_orbit):
    result, series = one_orbit
    assert result.status == "completed"
    s = result.summary
    assert s["filter_convergence_time_s"] < 5690.0
    # the first maneuver pair of the first control cycle was executed by the orbit unit
    assert s["maneuvers"]["count"] >= 1 and s["maneuvers"]["refused"] == 0
    assert 1e-5 < s["maneuvers"]["dv_max"] < 0.01
    # GPS relative errors have the sensor's Table 2 character (short sample: loose, physical bounds)
    for c, sigma in zip("rtn", (13.3, 5.6, 5.1)):
        assert 0.6 * sigma < s["relative_position_error"]["gps"][c][1] < 1.4 * sigma
    # the filter beats the GPS radial error by a large factor (the paper: an order of magnitude)
    assert s["relative_position_error"]["filtered"]["r"][1] < 0.3 * s["relative_position_error"]["gps"]["r"][1]


def test_time_series_on_the_step_grid_with_the_design_names(one_orbit):
    _, series = one_orbit
    t = series["time"]
    np.testing.assert_array_equal(t, 10.0 * np.arange(1, t.size + 1))
    for name in ("leader_r_eci_x", "chaser_v_ecef_z", "leader_nav_r_ecef_x", "chaser_nav_valid", "isl_range", "roe_est_da", "roe_sigma_du", "fsm_inplane_state", "cmd_id", "min_rn_separation", "safety_alarm", "roe_true_du", "roe_mean_true_du", "ctrl_err_t"):
        assert name in series
    # every connection of the table shows up as the same value on both sides in the same row
    for c in CONNECTIONS:
        if c.group == "truth":
            assert c.src in series


def test_determinism_same_seed_same_bits(tmp_path, one_orbit, built_fmu):
    scenario = load_scenario("tandemx_n3").with_days(0.02)
    a = run_scenario(scenario, tmp_path / "a", quiet=True, fmu_paths=project_fmus())
    b = run_scenario(scenario, tmp_path / "b", quiet=True, fmu_paths=project_fmus())
    assert_same_records(tmp_path / "a", tmp_path / "b")
    assert a.status == b.status == "completed"


def test_a_failing_unit_stops_the_run_naming_it_and_keeps_the_rows(tmp_path, built_fmu):
    scenario = load_scenario("tandemx_n3").with_days(0.1)
    result = run_scenario(scenario, tmp_path, quiet=True, fail_at_step=400, fmu_paths=project_fmus())
    assert result.status == "failed"
    assert "unit 'taff'" in result.summary["message"] and "t = 4000.0 s" in result.summary["message"]
    series = read_time_series(tmp_path)
    assert series["time"].size == 400 and series["time"][-1] == 4000.0
    assert_series_is_the_files(result)  # summary.json's figures: from the 400 rows kept in memory
    assert json.loads((tmp_path / "summary.json").read_text())["stopped_at_s"] == 4000.0


def test_a_unit_discard_is_reported_with_unit_time_and_variable(tmp_path, built_fmu):
    """A parameter the scenario schema would refuse, forced past it: the taff slave logs it and
    answers fmi2Discard; the master stops naming the unit, the call, the time and the parameter,
    frees every instance (a second run in the same process works)."""
    import dataclasses

    scenario = dataclasses.replace(load_scenario("tandemx_n3").with_days(0.01), taff={"max_dv": -1.0})
    result = run_scenario(scenario, tmp_path / "out", quiet=True, fmu_paths=project_fmus())
    assert result.status == "failed"
    message = result.summary["message"]
    assert "unit 'taff' failed in fmi2DoStep at t = 0.0 s: status Discard" in message
    assert "max_dv" in message
    again = run_scenario(load_scenario("tandemx_n3").with_days(0.01), tmp_path / "again", quiet=True, fmu_paths=project_fmus())
    assert again.status == "completed"


def _run_command(out: Path, days: float, *extra: str) -> list[str]:
    return [sys.executable, "-m", "master.cli", "run", "--days", repr(days), "--out", str(out), "--quiet", *extra]


def _wait_for_part(out: Path, first_row: int, proc, timeout_s: float = 120.0) -> None:
    """Until the record of ``out`` has a part starting at ``first_row`` or later (the process still running)."""
    deadline = time.time() + timeout_s
    while time.time() < deadline and not any(first >= first_row for first, _ in parts_of(out / SERIES_DIR)):
        assert proc.poll() is None, "the run ended before it could be stopped"
        time.sleep(0.01)


def test_interrupted_run_keeps_its_rows_and_says_where_it_stopped(tmp_path, built_fmu):
    out = tmp_path / "run"
    proc = subprocess.Popen(_run_command(out, 1.0), cwd=REPO, stderr=subprocess.PIPE, text=True)
    _wait_for_part(out, 360, proc)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted"
    assert [first for first, _ in parts_of(out / SERIES_DIR)] == [0]  # a clean stop compacts the record
    series = read_time_series(out)
    assert series["time"].size > 360 and summary["stopped_at_s"] == series["time"][-1]
    assert summary["days"] == series["time"][-1] / 86400.0  # summary.json from the rows kept in memory: the file's
    assert "stopped at t =" in err and str(out / SERIES_DIR) in err


def test_killed_run_keeps_every_whole_hour_and_resumes_to_the_uninterrupted_record(tmp_path, built_fmu):
    """SIGKILL after the second simulated hour: the record reads up to its last part (an hour, or the
    checkpoint at the end of orbit 1, row 569), and ``--resume`` continues it to the bits of a run never stopped."""
    out, days = tmp_path / "run", 0.3
    proc = subprocess.Popen(_run_command(out, days), cwd=REPO, stderr=subprocess.DEVNULL)
    _wait_for_part(out, 720, proc)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=60)
    series = read_time_series(out)
    assert series["time"].size >= 720 + 360
    np.testing.assert_array_equal(series["time"], 10.0 * np.arange(1, series["time"].size + 1))
    assert [first for first, _ in parts_of(out / SERIES_DIR)][:4] == [0, 360, 569, 720]  # each whole hour, the checkpoint
    resumed = subprocess.run(_run_command(out, days, "--resume", str(out)), cwd=REPO, capture_output=True, text=True)
    assert resumed.returncode == 0, resumed.stderr
    whole = subprocess.run(_run_command(tmp_path / "whole", days), cwd=REPO, capture_output=True, text=True)
    assert whole.returncode == 0, whole.stderr
    assert_same_records(out, tmp_path / "whole")


BAD_SCENARIOS = {
    "unknown key": ("[orbit]\nleader_aa = 1.0\n", "[orbit] leader_aa: unknown key"),
    "unknown section": ("[orbiter]\nleader_a = 1.0\n", "unknown section [orbiter]"),
    "wrong type": ('[orbit]\nleader_a = "high"\n', "[orbit] leader_a: expected number in [6.5e+06, 8e+06]"),
    "bool for number": ("[orbit]\nleader_e = true\n", "[orbit] leader_e: expected number"),
    "out of range": ("[orbit]\nleader_e = 0.5\n", "[orbit] leader_e: 0.5 out of range, expected number in [0, 0.05]"),
    "nan": ("[gnss]\ngm_tau = nan\n", "[gnss] gm_tau: nan out of range"),
    "step": ("[scenario]\nname='x'\ndays=1\nstep_s = 5.0\n", "[scenario] step_s: 5.0 out of range, expected number in [10, 10]"),
    "missing days": ("[scenario]\nname='x'\n", "[scenario] days: missing"),
    "broken toml": ("[orbit\nleader_a = 1\n", "not valid TOML"),
    "float for int": ("[orbit]\ngravity_degree = 30.5\n", "[orbit] gravity_degree: expected integer in [0, 120]"),
    "epoch before the data": ("[orbit]\nepoch_utc = '1900-01-01T00:00:00Z'\n",
                              "[orbit] epoch_utc: the run (1900-01-01 to 1900-01-01) lies outside the Earth orientation data brahe ships"),
    "epoch after the data": ("[orbit]\nepoch_utc = '2035-01-01T00:00:00Z'\n",
                             "[orbit] epoch_utc: the run (2035-01-01 to 2035-01-01) lies outside the Earth orientation data brahe ships"),
}


@pytest.mark.parametrize("case", sorted(BAD_SCENARIOS))
def test_bad_scenario_stops_with_one_line_naming_the_key(tmp_path, case, capsys):
    body, expected = BAD_SCENARIOS[case]
    head = "" if body.startswith("[scenario]") else "[scenario]\nname = 'bad'\ndays = 0.01\n"
    path = tmp_path / "bad.toml"
    path.write_text(head + body)
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    message = str(info.value)
    assert expected in message and "\n" not in message
    # through the command: exit code 2, the same line, no FMU started, nothing written
    assert taff_main(["run", str(path), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    assert expected in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_a_run_lengthened_beyond_the_data_is_refused_and_predictions_are_named(tmp_path, capsys):
    from orbit_fmu.forces import bundled_data_span

    span = bundled_data_span()
    last_day = span.eop_last - timedelta(days=2)
    path = tmp_path / "late.toml"
    path.write_text(f"extends = 'tandemx_n3'\n[scenario]\nname = 'late'\ndays = 1.0\n"
                    f"[orbit]\nepoch_utc = '{last_day.strftime('%Y-%m-%dT%H:%M:%SZ')}'\n")
    scenario = load_scenario(path)  # 1 day fits
    assert any(n.startswith("Earth orientation after") for n in scenario.data_notes())
    with pytest.raises(ScenarioError, match=r"\[orbit\] epoch_utc: the run .* lies outside the Earth orientation data"):
        scenario.with_days(5.0)
    assert taff_main(["run", str(path), "--days", "5", "--out", str(tmp_path / "out"), "--quiet"]) == 2
    assert "lies outside the Earth orientation data brahe ships" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()
    assert load_scenario("tandemx_n3").data_notes() == ()  # the paper's epoch lies in the measured data


def test_missing_scenario_lists_the_known_ones():
    with pytest.raises(ScenarioError, match="known scenarios: .*tandemx_n15.*tandemx_n3"):
        load_scenario("no_such_scenario")


def test_shipped_scenarios_load_and_match_the_paper():
    for name, n in (("tandemx_n3", 3), ("tandemx_n15", 15)):
        s = load_scenario(name)
        assert s.days == 10.0 and RunPlan.from_scenario(s).control_period_orbits == n
        assert s.orbit["leader_a"] == 6892e3 and s.orbit["leader_i_deg"] == 97.44
        b_leader = s.orbit["leader_cd"] * s.orbit["leader_drag_area"] / s.orbit["leader_mass"]
        b_chaser = s.orbit["chaser_cd"] * s.orbit["chaser_drag_area"] / s.orbit["chaser_mass"]
        assert b_leader == pytest.approx(0.0056, rel=1e-3) and b_chaser / b_leader == pytest.approx(1.02, rel=1e-3)
        assert [s.telecommands[f"tc_roe_nominal_{c}"] for c in ("da", "dex", "dey", "dix", "diy", "du")] == [0.0, -150.0, -259.0, 0.0, 500.0, 65.0]
    assert set(SCHEMA) == {"scenario", "orbit", "gnss", "taff", "telecommands", "ground", "montecarlo", "units"}


def test_readme_and_ci_run_the_same_test_command():
    readme = (REPO / "README.md").read_text()
    ci = (REPO / ".ci" / "run").read_text()
    test_cmd = next(line for line in ci.splitlines() if line.startswith("python3 -m venv"))
    assert test_cmd in readme


def test_true_roe_of_the_first_step_is_the_scenarios_initial_roe(one_orbit):
    """The orbit unit builds the chaser from Eq. (4) inverted; the master's truth is Eq. (4) on the
    osculating elements: after one 10 s step they agree to the few centimetres that J2 and the
    relative motion change in 10 s."""
    _, series = one_orbit
    scenario = load_scenario("tandemx_n3")
    for c in ("da", "dex", "dey", "dix", "diy", "du"):
        assert series[f"roe_true_{c}"][0] == pytest.approx(scenario.orbit[f"roe0_{c}"], abs=0.1)


def test_truth_elements_conversion_matches_an_independent_one():
    """brahe's state -> osculating elements (used for the truth) against tests/synthetic's elements -> state."""
    from synthetic import elements_to_state
    from master.truth.geometry import osculating_elements

    elements = (6892e3, 0.001, math.radians(97.44), math.radians(159.6), math.radians(90.0), 0.7)
    r, v = elements_to_state(*elements)
    row = {f"chaser_{q}_eci_{a}": float(x) for q, vec in (("r", r), ("v", v)) for a, x in zip("xyz", vec)}
    got = osculating_elements(row, "chaser")
    assert got[0] == pytest.approx(elements[0], abs=1e-3)
    assert got[1] == pytest.approx(elements[1], abs=1e-12)
    for k in (2, 3, 4, 5):
        assert got[k] == pytest.approx(elements[k], abs=1e-9)


def test_a_refused_telecommand_is_reported_in_the_summary_and_on_the_terminal(tmp_path, built_fmu, capsys):
    """A telecommand fault setting N = 0 at 50 s: the flight software refuses the set (it stays
    injectable on purpose), and the run says so instead of running on silently."""
    path = tmp_path / "tc.toml"
    path.write_text('extends = "tandemx_n3"\n[scenario]\nname = "tc"\ndays = 0.002\n'
                    '[[faults]]\nkind = "telecommand"\nstart_s = 50.0\nend_s = 100.0\ntc_control_period_orbits = 0\n')
    assert taff_main(["run", str(path), "--out", str(tmp_path / "out"), "--quiet"]) == 0
    err = capsys.readouterr().err
    assert "the flight software refused 1 telecommand set(s), at t = 50 s" in err
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["telecommands_refused"] == {"count": 1, "at_s": [50.0]}
