"""validation/equivalence.py: the numerical-equivalence rule's limits, each on the side it must fail."""

from __future__ import annotations

import copy
import json
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "validation"))

import equivalence as eq  # noqa: E402
from compare_timeseries import compare  # noqa: E402

pytestmark = pytest.mark.unit

SUMMARY = Path(__file__).resolve().parents[1] / "validation" / "tandemx_n3" / "summary.json"


@pytest.fixture()
def summary():
    return json.loads(SUMMARY.read_text())


def test_a_summary_is_equivalent_to_itself_and_timings_do_not_count(summary):
    other = copy.deepcopy(summary)
    other["wall_time_s"] *= 3.0
    other["unit_time_s"]["taff"] *= 2.0
    other["timing"]["round_trip_time_s"]["max"] *= 1.6  # the flight software's call times: measured, not results
    assert "timing" in summary and eq.summary_differences(summary, other) == []


def test_figures_within_half_a_percent_or_a_millimetre(summary):
    other = copy.deepcopy(summary)
    other["navigation_rms"]["da"] *= 1.0049  # 0.49 %: equivalent
    other["relative_position_error"]["control"]["r"][0] += 0.0009  # a mean of -0.012 m: within 1 mm
    assert eq.summary_differences(summary, other) == []
    other["navigation_rms"]["du"] *= 1.006
    other["relative_position_error"]["control"]["r"][0] += 0.0002
    other["maneuvers"]["dv_total"] *= 1.01
    out = eq.summary_differences(summary, other)
    assert [line.split(":")[0] for line in out] == ["maneuvers.dv_total", "navigation_rms.du", "relative_position_error.control.r[0]"]


def test_counts_are_exact(summary):
    other = copy.deepcopy(summary)
    other["maneuvers"]["count"] += 1
    assert eq.summary_differences(summary, other) == [f"maneuvers.count: {summary['maneuvers']['count']} != {summary['maneuvers']['count'] + 1}"]


def test_maneuver_epochs_within_one_step():
    series = {"chaser_cmd_exec_id": np.array([0, 0, 1, 1, 2, 2, 2, 3.0]),
              "chaser_cmd_exec_epoch": np.array([0, 0, 100.0, 100.0, 2000.0, 2000.0, 2000.0, 5000.0])}
    epochs = eq.maneuver_epochs(series)
    np.testing.assert_array_equal(epochs, [100.0, 2000.0, 5000.0])
    assert eq.epoch_differences(epochs, epochs + [0.0, 9.9, -10.0]) == []
    assert eq.epoch_differences(epochs, epochs + [0.0, 10.5, 0.0]) == ["maneuver 2: epoch 2000.0 s -> 2010.5 s"]
    assert eq.epoch_differences(epochs, epochs[:2]) == ["3 maneuvers executed, now 2"]


def test_the_replay_limits(tmp_path):
    header = "time,roe_est_da,cmd_dv_rtn_t,insm_state\n"
    base = tmp_path / "base.csv"
    base.write_text(header + "10.0,1.0,0.001,1\n20.0,2.0,0.002,2\n")

    def replay(est, dv, state):
        path = tmp_path / "replay.csv"
        path.write_text(header + f"10.0,1.0,0.001,1\n20.0,{est!r},{dv!r},{state}\n")
        return eq.replay_differences(compare(base, path))

    assert replay(2.0 + 5e-10, 0.002 + 5e-13, 2) == []
    assert replay(2.0 + 2e-9, 0.002, 2)[0].startswith("roe_est_da: estimate differs by 2e-09 m")
    assert replay(2.0, 0.002 + 2e-12, 2)[0].startswith("cmd_dv_rtn_t: command differs by")
    assert replay(2.0, 0.002, 3)[0].startswith("insm_state: discrete output changed in 1 rows")


@pytest.mark.closedloop
def test_the_replay_feeds_taff_the_ground_plan_as_announced_and_gives_the_runs_outputs(tmp_path, built_fmu):
    """validation/replay_taff.py on a run whose ground maneuver TAFF learnt 6 h ahead (the default):
    every taff output of the replay is the run's, bit for bit (the record holds the orbit unit's
    after-the-fact report; the replay gives taff the announcement, as the master did)."""
    import dataclasses
    import subprocess

    from master.engine.cosim import run_scenario
    from master.experiment.scenario import load_scenario
    from master.fmutools.build import project_fmus

    for name in ("orbit", "gnss", "taff"):
        built_fmu(name)
    base = load_scenario("tandemx_n3").with_days(0.1)
    scenario = dataclasses.replace(base, orbit={**base.orbit, "ground_man_first": 4000.0})
    assert scenario.announce_lead_s > 4000.0
    scenario_file = tmp_path / "announced.toml"
    run = run_scenario(scenario, tmp_path / "run", quiet=True, checkpoints=False, fmu_paths=project_fmus())
    assert run.status == "completed" and run.series["chaser_ground_man_count"][-1] == 1
    scenario_file.write_text(scenario.to_toml())
    replay = Path(__file__).resolve().parents[1] / "validation" / "replay_taff.py"
    proc = subprocess.run([sys.executable, str(replay), str(tmp_path / "run"), "--out", str(tmp_path / "replay.csv"),
                           "--scenario", str(scenario_file)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    columns = compare(tmp_path / "run", tmp_path / "replay.csv", common=True)
    assert len(columns) > 20 and all(c.max_abs == 0.0 for c in columns), [c.name for c in columns if c.max_abs]
