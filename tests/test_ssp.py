"""``taff export-ssp``: the testbed as an SSP 1.0 file (master/export/ssp.py).

Reference for "readable": fmpy's SSP reader ``fmpy.ssp.ssd.read_ssd``, which validates
SystemStructure.ssd against the SSP 1.0 schema fmpy ships and every referenced .ssv against the
SSP 1.0 parameter-values schema.  Expected values: the connection table of master/experiment/connections.py
and the start values the fmpy master sets, recorded from its FMI calls in a short run (the
``master_start_values`` fixture, which does not read the run plan), compared exactly (the .ssv
holds repr(float)); for every shipped scenario, faults included, the bindings are the run plan's.
A second, independent importer (libcosim, the Open Simulation Platform's engine)
loads the file and must apply the parameter bindings: its orbit trajectory after 30 steps equals
the fmpy master's bit for bit (the orbit unit sees no command in that span, so the two masters'
stepping orders do not matter there).
"""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description
from fmpy.ssp.ssd import Component, read_ssd

from master.cli import main as taff_main
from master.experiment.connections import UNIT_ORDER, connections
from master.engine.cosim import run_scenario
from master.fmutools.build import project_fmus
from master.campaigns.fault_campaign import fault_scenarios
from master.experiment.plan import RunPlan
from master.experiment.scenario import SCENARIO_DIR, load_scenario
from master.results.timeseries import csv_records
from master.export.ssp import SspExportError, export_ssp, system_structure

pytestmark = pytest.mark.fmu

SSP_HOST = Path(__file__).with_name("libcosim_ssp_host.py")


@pytest.fixture(scope="module")
def fmu_paths(built_fmu):
    return {unit: built_fmu(unit) for unit in UNIT_ORDER}


@pytest.fixture(scope="module")
def exported(tmp_path_factory, fmu_paths):
    """(scenario, path, fmpy's reading) of the default scenario's SSP."""
    scenario = load_scenario("tandemx_n3")
    path = export_ssp(RunPlan.from_scenario(scenario), tmp_path_factory.mktemp("ssp") / "testbed.ssp", fmu_paths=fmu_paths)
    return scenario, path, read_ssd(str(path), validate=True)


def _components(ssd) -> dict[str, Component]:
    return {e.name: e for e in ssd.system.elements if isinstance(e, Component)}


def _typed(parameter):
    """An fmpy ssv Parameter as a Python value of its declared type."""
    kind, text = parameter.type, parameter.value
    if kind == "Real":
        return float(text)
    if kind == "Integer":
        return int(text)
    if kind == "Boolean":
        assert text in ("true", "false"), text
        return text == "true"
    if kind == "String":
        return text
    raise AssertionError(f"unexpected parameter type {kind}")


def _bound_values(component: Component) -> dict:
    values = {}
    for binding in component.parameterBindings:
        for parameter_set in binding.parameterValues:
            for p in parameter_set.parameters:
                values[p.name] = (p.type, _typed(p))
    return values


def test_three_components_with_their_fmus(exported, fmu_paths):
    _, path, ssd = exported
    assert ssd.version == "1.0"
    comps = _components(ssd)
    assert sorted(comps) == sorted(UNIT_ORDER)
    with zipfile.ZipFile(path) as zf:
        for unit, comp in comps.items():
            assert comp.source == f"resources/{unit}.fmu"
            assert zf.read(comp.source) == Path(fmu_paths[unit]).read_bytes(), unit


def test_every_connection_of_the_table(exported):
    scenario, _, ssd = exported
    table = connections(announce_leader=scenario.announces("leader"), announce_chaser=scenario.announces("chaser"))
    got = [(c.startElement, c.startConnector, c.endElement, c.endConnector) for c in ssd.system.connections]
    want = [(c.src_unit, c.src, c.dst_unit, c.dst) for c in table]
    assert sorted(got) == sorted(want)
    assert len(got) == len(set(got))


def test_connectors_are_the_fmus_ports(exported, fmu_paths):
    """Every input and output of each FMU is a connector of its kind; connections go output -> input."""
    _, _, ssd = exported
    comps = _components(ssd)
    for unit, comp in comps.items():
        md = read_model_description(str(fmu_paths[unit]))
        ports = {v.name: v.causality for v in md.modelVariables if v.causality in ("input", "output")}
        assert {c.name: c.kind for c in comp.connectors} == ports, unit
    kinds = {(u, c.name): c.kind for u, comp in comps.items() for c in comp.connectors}
    for c in ssd.system.connections:
        assert kinds[(c.startElement, c.startConnector)] == "output"
        assert kinds[(c.endElement, c.endConnector)] == "input"


def _assert_bindings_are(ssd, want: dict, fmu_paths) -> None:
    for unit, comp in _components(ssd).items():
        md = read_model_description(str(fmu_paths[unit]))
        types = {v.name: v.type for v in md.modelVariables}
        got = _bound_values(comp)
        assert set(got) == set(want[unit]), unit
        for name, value in want[unit].items():
            kind, bound = got[name]
            assert kind == types[name], (unit, name)
            expected = float(value) if kind == "Real" else value  # TOML may give an int for a Real
            assert bound == expected and type(bound) is type(expected), (unit, name, bound, value)


def test_parameter_values_are_what_the_master_sets(exported, fmu_paths, master_start_values, tmp_path):
    scenario, _, ssd = exported
    _assert_bindings_are(ssd, master_start_values(scenario, tmp_path / "run"), fmu_paths)
    # spot checks against the scenario file itself (scenarios/tandemx_n3.toml)
    comps = _components(ssd)
    assert _bound_values(comps["orbit"])["leader_a"] == ("Real", 6892000.0)
    assert _bound_values(comps["orbit"])["epoch_utc"] == ("String", "2012-06-01T00:00:00Z")
    assert _bound_values(comps["taff"])["tc_control_period_orbits"] == ("Integer", 3)
    assert _bound_values(comps["taff"])["tc_outofplane_enabled"] == ("Boolean", False)


def test_an_exclusion_window_fault_is_bound_as_the_master_sets_it(tmp_path, fmu_paths, master_start_values):
    """The defect this test was missing: the window of an exclusion_window fault is a start value of
    taff (the master sets it at t = 0), so the SSP must bind it too."""
    scenario = load_scenario(SCENARIO_DIR / "faults" / "exclusion_window.toml")
    ssd = read_ssd(str(export_ssp(RunPlan.from_scenario(scenario), tmp_path / "x.ssp", fmu_paths=fmu_paths)))
    taff = _bound_values(_components(ssd)["taff"])
    assert (taff["tc_exclusion_start"], taff["tc_exclusion_end"]) == (("Real", 20000.0), ("Real", 22500.0))  # the file's window
    _assert_bindings_are(ssd, master_start_values(scenario, tmp_path / "run"), fmu_paths)


@pytest.mark.parametrize("path", [*sorted(SCENARIO_DIR.glob("*.toml")), *fault_scenarios()], ids=lambda p: p.stem)
def test_every_shipped_scenario_binds_the_plans_start_values(path, fmu_paths):
    plan = RunPlan.from_scenario(load_scenario(path))
    mds = {unit: read_model_description(str(fmu_paths[unit])) for unit in UNIT_ORDER}
    _, parameter_sets = system_structure(plan, mds)
    for unit in UNIT_ORDER:
        bound = {p.get("name") for p in parameter_sets[unit].iter("{*}Parameter")}
        assert bound == set(plan.start_values[unit]), unit


def test_other_scenario_and_cut_apriori_rows(tmp_path, fmu_paths):
    base = load_scenario("tandemx_n15")
    scenario = dataclasses.replace(base, ground={"announce_maneuvers": True, "announce_chaser": False})
    ssd = read_ssd(str(export_ssp(RunPlan.from_scenario(scenario), tmp_path / "n15.ssp", fmu_paths=fmu_paths)))
    assert _bound_values(_components(ssd)["taff"])["tc_control_period_orbits"] == ("Integer", 15)
    ends = {c.endConnector for c in ssd.system.connections if c.endElement == "taff"}
    assert "apriori_leader_man_count" in ends and not any(e.startswith("apriori_chaser") for e in ends)


def test_a_value_no_fmu_has_is_refused(tmp_path, fmu_paths):
    scenario = dataclasses.replace(load_scenario("tandemx_n3"), taff={"no_such_variable": 1.0})
    with pytest.raises(SspExportError, match="taff.*no_such_variable"):
        export_ssp(RunPlan.from_scenario(scenario), tmp_path / "bad.ssp", fmu_paths=fmu_paths)
    assert not (tmp_path / "bad.ssp").exists()


def test_cli_export_ssp(tmp_path, fmu_paths, capsys):
    out = tmp_path / "cli.ssp"
    assert taff_main(["export-ssp", "tandemx_n3", "--out", str(out)]) == 0
    assert len(_components(read_ssd(str(out)))) == 3
    assert taff_main(["export-ssp", "no_such_scenario", "--out", str(tmp_path / "x.ssp")]) == 2
    assert "no such scenario" in capsys.readouterr().err


def test_libcosim_imports_the_ssp_and_applies_the_bindings(exported, tmp_path):
    """An independent SSP importer: libcosim runs the file; its orbit equals the fmpy master's."""
    scenario, path, _ = exported
    steps = 30
    run = run_scenario(scenario.with_days(steps * 10.0 / 86400.0), tmp_path / "fmpy", quiet=True, fmu_paths=project_fmus())
    assert run.status == "completed"
    last = list(csv_records(tmp_path / "fmpy"))[-1]
    names = [f"{w}_r_eci_{a}" for w in ("leader", "chaser") for a in "xyz"]
    proc = subprocess.run([sys.executable, str(SSP_HOST), str(path), str(steps), *(f"orbit:{n}" for n in names)],
                          cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-4000:]
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    assert result["slaves"] == sorted(UNIT_ORDER)
    assert result["time_s"] == float(last["time"]) == steps * 10.0
    assert int(last["cmd_id"]) == 0  # no command reached the orbit unit: stepping order is irrelevant here
    for n in names:
        assert result["values"][f"orbit:{n}"] == float(last[n]), n
