"""The master with the flight software on a target process (``taff run --target``, docs/hil.md).

- on one machine, with the same code, the time series is bit-identical to the in-process run's;
- a link cut mid-run stops the run with a message naming the target, the step and what was kept,
  the record up to there stays, and ``--resume`` on a target that is back ends bit-identical to an
  uninterrupted run;
- ``--realtime`` paces the loop (lateness recorded, misses counted) and ``--max-misses`` stops it,
  the timing record kept.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from master.engine.cosim import Target, run_scenario
from master.experiment.scenario import load_scenario
from master.results.events import read_events
from master.results.timeseries import read_time_series, series_digest
from master.results.timing import read_timing
from targets import CuttingProxy, running_target

pytestmark = pytest.mark.closedloop

STEP_REQUEST_BYTES = 6 + 1 + 16 + 268
"""One STEP packet on the wire: header, code, times, the INPUTS block (taff_target.layout)."""


@pytest.fixture(scope="module")
def fmus(built_fmu):
    return {name: built_fmu(name) for name in ("orbit", "gnss", "taff")}


@pytest.fixture(scope="module")
def in_process(fmus, tmp_path_factory):
    out = tmp_path_factory.mktemp("in_process")
    result = run_scenario(load_scenario("tandemx_n3").with_days(0.15), out, quiet=True, fmu_paths=fmus)
    assert result.status == "completed"
    return out


def test_a_run_on_a_target_is_bit_identical_to_the_in_process_run(fmus, in_process, tmp_path):
    with running_target() as address:
        result = run_scenario(load_scenario("tandemx_n3").with_days(0.15), tmp_path, quiet=True, fmu_paths=fmus, target=Target(address))
    assert result.status == "completed", result.summary["message"]
    assert series_digest(read_time_series(tmp_path)) == series_digest(read_time_series(in_process))
    assert read_events(tmp_path) == read_events(in_process) and read_events(tmp_path)  # the event packets of the link
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["units"]["taff"]["target"] == address and "interface" in summary["units"]["taff"]["target_build"]
    timing = summary["timing"]
    assert timing["flight_software"] == address and timing["steps"] == 1296
    assert 0 < timing["fsw_cpu_time_s"]["median"] < timing["round_trip_time_s"]["median"]
    assert timing["cpu_load"] == pytest.approx(timing["fsw_cpu_time_s"]["mean"] / 10.0)
    in_timing = json.loads((in_process / "summary.json").read_text())["timing"]
    assert in_timing["flight_software"] == "in-process" and in_timing["deadline_misses"] == 0
    from master.reports.run_report import write_report

    report = write_report(tmp_path).read_text()
    assert "execution time (the paper's Fig. 8)" in report and "| execution time per call, mean | 14 ms |" in report
    assert f"Flight software: {address}; 1296 calls" in report and (tmp_path / "fig8.png").stat().st_size > 10_000


def test_a_lost_target_stops_the_run_keeping_the_record_and_resume_continues_it(fmus, in_process, tmp_path):
    out = tmp_path / "run"
    with running_target() as address:
        proxy = CuttingProxy(address, cut_after=900 * STEP_REQUEST_BYTES)
        result = run_scenario(load_scenario("tandemx_n3").with_days(0.15), out, quiet=True, fmu_paths=fmus,
                              target=Target(proxy.address, timeout_s=2.0))
        assert result.status == "failed"
        message = result.summary["message"]
        assert f"target tcp://{proxy.address}" in message and "link lost at step" in message
        assert "rows up to there are in" in message and f"--resume {out}" in message
        kept = read_time_series(out)
        assert 850 < kept["time"].size < 900 and read_timing(out)["time"].size == kept["time"].size
        resumed = run_scenario(load_scenario("tandemx_n3").with_days(0.15), out, quiet=True, fmu_paths=fmus,
                               resume_from=out, target=Target(address))
    assert resumed.status == "completed", resumed.summary["message"]
    assert series_digest(read_time_series(out)) == series_digest(read_time_series(in_process))
    assert read_timing(out)["time"].size == 1296
    assert read_events(out) == read_events(in_process)


def test_realtime_paces_the_loop_and_max_misses_stops_it(fmus, tmp_path):
    scenario = load_scenario("tandemx_n3").with_days(100 * 10.0 / 86400)
    result = run_scenario(scenario, tmp_path / "paced", quiet=True, fmu_paths=fmus, realtime=1000.0)
    timing = read_timing(tmp_path / "paced")
    assert result.status == "completed" and timing["time"].size == 100
    assert result.summary["wall_time_s"] >= 1.0  # 100 steps of 10 ms
    assert np.all(np.isfinite(timing["lateness"]))
    assert result.summary["timing"]["deadline_misses"] == int(np.sum(timing["lateness"] > 0))
    assert result.summary["timing"]["realtime_factor"] == 1000.0
    result = run_scenario(scenario, tmp_path / "too_fast", quiet=True, fmu_paths=fmus, realtime=1e6, max_misses=3)
    assert result.status == "failed" and "4 deadline misses at x1e+06 real time (--max-misses 3)" in result.summary["message"]
    assert read_timing(tmp_path / "too_fast")["time"].size == read_time_series(tmp_path / "too_fast")["time"].size >= 4
