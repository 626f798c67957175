"""External host: ``fmus/taff.fmu`` alone under libcosimpy (Open Simulation Platform) reproduces the
estimates of the fmpy master, fed with the navigation time series that master recorded.

A short closed loop (tandemx_n3, 0.1 day, with a ground maneuver and an ISL outage pulled into
it so that the a-priori inputs and the invalid-leader path are exercised; ``recorded_taff_run`` of
tests/conftest.py) runs through the fmpy master; its time series exported as CSV (repr(float), so
every value round-trips exactly) feeds taff.fmu in libcosimpy step by step at 10 s.  The inputs
are the ones the master connects into taff (master/experiment/connections.py), the initial values the ones
the master sets from the scenario.
The libcosim run is a separate process (tests/libcosim_taff_host.py): pythonfmu FMUs share the
interpreter of the process that loads them, and in this process ``taff_fmu`` is already imported
from the source tree, so an in-process run would not exercise the code the FMU carries.

Expected values: the fmpy master's own outputs of the same run; tolerance 1e-9 m (the brief's),
the run is deterministic so equality is expected.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("libcosimpy")

from master.fmutools.build import ensure_built  # noqa: E402
from master.experiment.connections import connections, inputs_of  # noqa: E402
from master.experiment.plan import RunPlan  # noqa: E402
from master.experiment.scenario import STEP_S  # noqa: E402

pytestmark = pytest.mark.closedloop

HOST = Path(__file__).with_name("libcosim_taff_host.py")
ROE = ("da", "dex", "dey", "dix", "diy", "du")
ESTIMATES = tuple(f"roe_est_{c}" for c in ROE)
DISCRETE = ("cmd_id", "fsm_inplane_state", "fsm_outofplane_state", "filter_converged", "nav_flags")
TOL_M = 1e-9


@pytest.fixture(scope="module")
def recorded(recorded_taff_run):
    """The scenario and the time series of its fmpy-master run (tests/conftest.py)."""
    return recorded_taff_run


def _host_spec(scenario, csv_path: Path) -> dict:
    table = connections(announce_leader=scenario.announces("leader"), announce_chaser=scenario.announces("chaser"))
    return {
        "fmu": str(ensure_built("taff")),
        "csv": str(csv_path),
        "step_s": STEP_S,
        "steps": scenario.steps,
        "initial": dict(RunPlan.from_scenario(scenario).start_values["taff"]),  # what the fmpy master sets
        "inputs": {c.dst: c.src for c in inputs_of("taff", table)},
        "outputs": [*ESTIMATES, *DISCRETE],
    }


def _run_host(spec: dict, tmp_path: Path) -> dict:
    spec_path, result_path = tmp_path / "spec.json", tmp_path / "result.json"
    spec_path.write_text(json.dumps(spec), encoding="utf-8")
    proc = subprocess.run([sys.executable, str(HOST), str(spec_path), str(result_path)], cwd=tmp_path,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, f"libcosim host failed:\n{proc.stdout[-2000:]}\n{proc.stderr[-4000:]}"
    return json.loads(result_path.read_text(encoding="utf-8"))


def _max_abs_diff(a, b) -> float:
    worst = 0.0
    for x, y in zip(a, b, strict=True):
        if math.isnan(x) or math.isnan(y):
            if not (math.isnan(x) and math.isnan(y)):
                return math.inf
            continue
        worst = max(worst, abs(x - y))
    return worst


def test_recorded_run_exercises_apriori_and_outage(recorded):
    """The feed is not trivial: a ground maneuver is announced and the leader's solution drops out."""
    _, _, rows = recorded
    assert {r["leader_ground_man_count"] for r in rows} >= {"0", "1"}
    assert "0" in {r["leader_nav_valid"] for r in rows}
    assert any(math.isnan(float(r["leader_nav_r_ecef_x"])) for r in rows)


def test_taff_fmu_alone_in_libcosim_matches_fmpy_master(recorded, tmp_path):
    scenario, csv_path, rows = recorded
    result = _run_host(_host_spec(scenario, csv_path), tmp_path)
    # the FMU ran the Python package it carries, not the source tree
    assert result["taff_fmu_file"] is not None and "resources" in Path(result["taff_fmu_file"]).parts
    assert result["fmu_support_file"] is not None and "resources" in Path(result["fmu_support_file"]).parts
    assert Path(result["taff_fmu_file"]).resolve().parents[1] != Path(__file__).resolve().parents[1]
    assert result["times"] == [float(r["time"]) for r in rows]
    diffs = {n: _max_abs_diff(result["outputs"][n], [float(r[n]) for r in rows]) for n in ESTIMATES}
    print("max |libcosim - fmpy| per estimate (m):", diffs)
    assert max(diffs.values()) <= TOL_M, diffs
    for n in DISCRETE:
        assert [int(v) for v in result["outputs"][n]] == [int(r[n]) for r in rows], n


def test_comparison_detects_a_one_step_timing_error(recorded, tmp_path):
    """Feeding each step the previous step's row (the classic off-by-one) must not pass the check."""
    scenario, csv_path, rows = recorded
    spec = _host_spec(scenario, csv_path)
    shifted = tmp_path / "shifted.csv"
    with open(csv_path, newline="", encoding="utf-8") as src, open(shifted, "w", newline="", encoding="utf-8") as dst:
        lines = src.readlines()
        dst.writelines([lines[0], lines[1], *lines[1:-1]])  # row k carries row k-1's values
    spec["csv"] = str(shifted)
    result = _run_host(spec, tmp_path)
    worst = max(_max_abs_diff(result["outputs"][n], [float(r[n]) for r in rows]) for n in ESTIMATES)
    assert worst > 1e-3, worst
