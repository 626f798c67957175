"""The testbed side: an exception inside a slave stops the run naming the unit and the
time with every instance freed and the rows kept; a run resumed from the checkpoint of its last
completed orbit gives the same time series, byte for byte, as an uninterrupted run."""

import dataclasses
import json

import numpy as np
import pytest

from master.experiment.connections import UNIT_ORDER
from master.engine.cosim import CheckpointError, run_scenario
from master.fmutools.build import project_fmus
from master.experiment.faults import parse_faults
from master.experiment.plan import RunPlan
from master.results.events import read_events
from master.results.timeseries import read_time_series
from master.experiment.scenario import load_scenario
from series_check import assert_same_records, assert_series_is_the_files

pytestmark = pytest.mark.closedloop


@pytest.fixture(scope="module")
def built(built_fmu):
    for name in UNIT_ORDER:
        built_fmu(name)


FAULTS = parse_faults("test", [
    {"kind": "thruster_scale", "scale": 0.5, "start_s": 5000.0, "end_s": 12000.0},
    {"kind": "stuck_solution", "target": "chaser", "start_s": 8000.0, "end_s": 8100.0},
    {"kind": "telecommand", "start_s": 7000.0, "end_s": 7500.0, "tc_control_period_orbits": 0},
])


def test_resume_from_the_last_completed_orbit_is_bit_for_bit(tmp_path, built):
    """0.15 days with faults on every wire; the run fails at t = 10000 s, the resumed run starts
    from the checkpoint at the end of orbit 1 (t = 5690 s: the maneuver at ~7740 s, executed at
    half its size, the stuck solution at 8000 s and the refused telecommand at 7000 s all come
    after it)."""
    scenario = dataclasses.replace(load_scenario("tandemx_n3").with_days(0.15), faults=FAULTS)
    assert RunPlan.from_scenario(scenario).orbit_steps == 569  # 2 pi sqrt(a^3 / GM) = 5693 s at a = 6892 km
    whole = run_scenario(scenario, tmp_path / "whole", quiet=True, fmu_paths=project_fmus())
    assert whole.status == "completed"
    failed = run_scenario(scenario, tmp_path / "run", quiet=True, fail_at_step=1000, fmu_paths=project_fmus())
    assert failed.status == "failed"
    master = json.loads((tmp_path / "run" / "checkpoint" / "master.json").read_text())
    assert master["k_next"] == 569
    resumed = run_scenario(scenario, tmp_path / "run", quiet=True, resume_from=tmp_path / "run", fmu_paths=project_fmus())
    assert resumed.status == "completed"
    assert_same_records(tmp_path / "whole", tmp_path / "run")
    # summary.json from the rows in memory, the resumed run's first 569 parsed from the checkpoint: as from the file
    assert_series_is_the_files(whole)
    assert_series_is_the_files(resumed)
    wall = ("wall_time_s", "unit_time_s", "timing")  # measured, different from run to run by nature
    assert {k: v for k, v in resumed.summary.items() if k not in wall} == {k: v for k, v in whole.summary.items() if k not in wall}
    assert resumed.summary["timing"]["steps"] == whole.summary["timing"]["steps"] == 1296  # the timing record continued too
    series = read_time_series(tmp_path / "run")
    # the faults were exercised after the checkpoint: maneuvers executed at half their size, a refusal
    assert series["tc_refused_count"][-1] == 1 and resumed.summary["telecommands_refused"]["at_s"] == [7000.0]
    commanded = {int(i): np.hypot.reduce([series[f"cmd_dv_rtn_{c}"][k] for c in "rtn"])
                 for k, i in enumerate(series["cmd_id"]) if i > 0 and (k == 0 or series["cmd_id"][k - 1] != i)}
    executed = {int(i): (series["chaser_cmd_exec_epoch"][k], np.hypot.reduce([series[f"chaser_cmd_exec_dv_rtn_{c}"][k] for c in "rtn"]))
                for k, i in enumerate(series["chaser_cmd_exec_id"]) if i > 0 and (k == 0 or series["chaser_cmd_exec_id"][k - 1] != i)}
    halved = [i for i, (epoch, _) in executed.items() if 5000.0 <= epoch < 12000.0]  # the thruster_scale window
    assert halved and all(executed[i][0] > 5690.0 for i in halved), executed  # after the checkpoint
    for i in halved:  # 0.5 x the command, within 5 sigma of the 2 % magnitude error of the orbit unit
        assert executed[i][1] / commanded[i] == pytest.approx(0.5, abs=5 * 0.02 * 0.5), i
    assert resumed.summary["maneuvers"] == whole.summary["maneuvers"]
    # the events too: the earlier run's up to the checkpoint, then the resumed run's, as the uninterrupted run's
    assert read_events(tmp_path / "run") == read_events(tmp_path / "whole") and any(e.name == "TELECOMMANDS_REFUSED" for e in read_events(tmp_path / "run"))


def test_resume_refuses_another_scenario_or_a_missing_checkpoint(tmp_path, built):
    scenario = load_scenario("tandemx_n3").with_days(0.07)
    run_scenario(scenario, tmp_path / "run", quiet=True, fmu_paths=project_fmus())
    other = dataclasses.replace(scenario, seed=2)
    with pytest.raises(CheckpointError, match="another scenario"):
        run_scenario(other, tmp_path / "x", quiet=True, resume_from=tmp_path / "run", fmu_paths=project_fmus())
    with pytest.raises(CheckpointError, match="no usable checkpoint"):
        run_scenario(scenario, tmp_path / "y", quiet=True, resume_from=tmp_path / "nothing", fmu_paths=project_fmus())


def test_an_exception_inside_a_slave_stops_the_run_naming_unit_and_time(tmp_path, built, monkeypatch):
    """A real exception in the orbit slave's model (the FMU runs this process's orbit_fmu code):
    the slave logs it and its do_step answers False (pythonfmu: fmi2Discard); the master stops
    naming the unit, the call and the time; the rows so far stay; every instance is freed (a
    second run in the same process works).  (The traceback the slave logs inside the failing
    call is not in the message: pythonfmu delivers a call's log queue after it returns.)"""
    from orbit_fmu import model

    original = model.OrbitModel.update

    def failing(self, t_start, t_end, cmd=model.Command()):
        if t_start >= 3000.0:
            raise FloatingPointError("injected: integrator blew up")
        return original(self, t_start, t_end, cmd)

    monkeypatch.setattr(model.OrbitModel, "update", failing)
    scenario = load_scenario("tandemx_n3").with_days(0.05)
    result = run_scenario(scenario, tmp_path / "failed", quiet=True, fmu_paths=project_fmus())
    assert result.status == "failed"
    message = result.summary["message"]
    assert "unit 'orbit' failed in fmi2DoStep at t = 3000.0 s: status Discard" in message
    series = read_time_series(tmp_path / "failed")
    assert series["time"].size == 300 and series["time"][-1] == 3000.0
    monkeypatch.setattr(model.OrbitModel, "update", original)
    assert run_scenario(scenario.with_days(0.01), tmp_path / "again", quiet=True, fmu_paths=project_fmus()).status == "completed"


def test_orbit_model_snapshot_restore_continues_bit_for_bit():
    """The orbit unit's hard part on its own: brahe's integrator cannot be copied, so its segments
    are replayed from their exact start states; a command and a ground maneuver after the
    snapshot. (A fresh integrator from the exact state vector instead differs by ~0.1 mm after
    an hour: measured, docs/faults.md.)"""
    from orbit_fmu.config import OrbitConfig
    from orbit_fmu.model import Command, OrbitModel

    cfg = OrbitConfig(ground_man_first=3000.0, gravity_degree=8)
    commands = {100: Command(1, 1700.0, (0.0, 1e-3, 0.0)), 300: Command(2, 4000.0, (0.0, -1e-3, 2e-4))}

    def run(m, k0, k1):
        cmd, outs = Command(), []
        for k in range(0, k1):
            cmd = commands.get(k, cmd)
            if k >= k0:
                outs.append(dict(m.update(10.0 * k, 10.0 * (k + 1), cmd)))
        return outs

    a = OrbitModel(cfg)
    run(a, 0, 200)
    b = OrbitModel(cfg)
    b.restore(a.snapshot())
    assert run(a, 200, 450) == run(b, 200, 450)
