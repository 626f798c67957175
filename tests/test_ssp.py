"""``taff export-ssp``: the testbed as an SSP 1.0 file (master/ssp.py).

Reference for "readable": fmpy's SSP reader ``fmpy.ssp.ssd.read_ssd``, which validates
SystemStructure.ssd against the SSP 1.0 schema fmpy ships and every referenced .ssv against the
SSP 1.0 parameter-values schema.  Expected values: the connection table of master/connections.py
and the start values the fmpy master sets from the scenario (master/cosim.py: each unit's
``Scenario.unit_parameters``, plus the telecommands on taff), compared exactly (the .ssv holds
repr(float)).  A second, independent importer (libcosim, the Open Simulation Platform's engine)
loads the file and must apply the parameter bindings: its orbit trajectory after 30 steps equals
the fmpy master's bit for bit (the orbit unit sees no command in that span, so the two masters'
stepping orders do not matter there).
"""

from __future__ import annotations

import csv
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
from master.connections import UNIT_ORDER, connections
from master.cosim import run_scenario
from master.scenario import load_scenario
from master.ssp import SspExportError, export_ssp

SSP_HOST = Path(__file__).with_name("libcosim_ssp_host.py")


@pytest.fixture(scope="module")
def fmu_paths(built_fmu):
    return {unit: built_fmu(unit) for unit in UNIT_ORDER}


@pytest.fixture(scope="module")
def exported(tmp_path_factory, fmu_paths):
    """(scenario, path, fmpy's reading) of the default scenario's SSP."""
    scenario = load_scenario("tandemx_n3")
    path = export_ssp(scenario, tmp_path_factory.mktemp("ssp") / "testbed.ssp", fmu_paths=fmu_paths)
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


def _master_start_values(scenario, unit: str) -> dict:
    """What master/cosim.py sets on the unit before initialisation."""
    values = scenario.unit_parameters(unit)
    return {**values, **scenario.telecommands} if unit == "taff" else values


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


def test_parameter_values_equal_the_scenario(exported, fmu_paths):
    scenario, _, ssd = exported
    for unit, comp in _components(ssd).items():
        md = read_model_description(str(fmu_paths[unit]))
        types = {v.name: v.type for v in md.modelVariables}
        got = _bound_values(comp)
        want = _master_start_values(scenario, unit)
        assert set(got) == set(want), unit
        for name, value in want.items():
            kind, bound = got[name]
            assert kind == types[name], (unit, name)
            expected = float(value) if kind == "Real" else value  # TOML may give an int for a Real
            assert bound == expected and type(bound) is type(expected), (unit, name, bound, value)
    # spot checks against the scenario file itself (scenarios/tandemx_n3.toml)
    comps = _components(ssd)
    assert _bound_values(comps["orbit"])["leader_a"] == ("Real", 6892000.0)
    assert _bound_values(comps["orbit"])["epoch_utc"] == ("String", "2012-06-01T00:00:00Z")
    assert _bound_values(comps["taff"])["tc_control_period_orbits"] == ("Integer", 3)
    assert _bound_values(comps["taff"])["tc_outofplane_enabled"] == ("Boolean", False)


def test_other_scenario_and_cut_apriori_rows(tmp_path, fmu_paths):
    base = load_scenario("tandemx_n15")
    scenario = dataclasses.replace(base, ground={"announce_maneuvers": True, "announce_chaser": False})
    ssd = read_ssd(str(export_ssp(scenario, tmp_path / "n15.ssp", fmu_paths=fmu_paths)))
    assert _bound_values(_components(ssd)["taff"])["tc_control_period_orbits"] == ("Integer", 15)
    ends = {c.endConnector for c in ssd.system.connections if c.endElement == "taff"}
    assert "apriori_leader_man_count" in ends and not any(e.startswith("apriori_chaser") for e in ends)


def test_a_value_no_fmu_has_is_refused(tmp_path, fmu_paths):
    scenario = dataclasses.replace(load_scenario("tandemx_n3"), taff={"no_such_variable": 1.0})
    with pytest.raises(SspExportError, match="taff.*no_such_variable"):
        export_ssp(scenario, tmp_path / "bad.ssp", fmu_paths=fmu_paths)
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
    run = run_scenario(scenario.with_days(steps * 10.0 / 86400.0), tmp_path / "fmpy", quiet=True)
    assert run.status == "completed"
    with open(tmp_path / "fmpy" / "timeseries.csv", newline="", encoding="utf-8") as f:
        last = list(csv.DictReader(f))[-1]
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
