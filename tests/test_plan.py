"""One run plan between a scenario and the units (master/experiment/plan.py), scenario files that extend a
base, and no import circle anywhere.

- ``load(plan.to_toml()) == scenario`` for every shipped scenario, ``[[faults]]`` included;
- the master sets exactly the plan's start values (recorded from its FMI calls), faults included;
- the fingerprints of a run and of a campaign change with the faults;
- a Monte Carlo run's replay file keeps the faults;
- ``extends``: sections merged key by key, faults appended, circles and missing bases refused;
- the import graph of the project's packages, function-local imports included, has no circle.
"""

from __future__ import annotations

import ast
import dataclasses
import math
import textwrap
from pathlib import Path

import pytest

from master.campaigns.fault_campaign import fault_scenarios
from master.experiment.faults import parse_faults
from master.experiment.plan import RunPlan, gnss_seed
from master.experiment.scenario import SCENARIO_DIR, ScenarioError, load_scenario
from master.experiment.schema import INTERFACES

pytestmark = pytest.mark.unit

REPO = Path(__file__).resolve().parents[1]
SHIPPED = [*sorted(SCENARIO_DIR.glob("*.toml")), *fault_scenarios()]


def _same(a, b) -> bool:
    return dataclasses.replace(a, source="") == dataclasses.replace(b, source="")


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.stem)
def test_to_toml_round_trips_with_the_loader(path, tmp_path):
    scenario = load_scenario(path)
    again = tmp_path / "again.toml"
    again.write_text(RunPlan.from_scenario(scenario).to_toml(comment="round trip\nof a test"))
    back = load_scenario(again)
    assert _same(back, scenario)
    assert back.faults == scenario.faults and len(back.faults) == len(scenario.faults)


def test_start_values_of_a_fault_scenario():
    """Seeds derived from the scenario seed, the sensor faults as gnss parameters, the exclusion
    window as an initial telecommand (scenarios/faults/*.toml give the numbers)."""
    plan = RunPlan.from_scenario(load_scenario(SCENARIO_DIR / "faults" / "outlier.toml"))
    assert plan.start_values["orbit"]["seed"] == 1 and plan.start_values["gnss"]["seed"] == gnss_seed(1) == 7920
    assert plan.start_values["gnss"]["chaser_outlier_windows"] == "15000.0-15010.0"
    assert plan.start_values["gnss"]["leader_outlier_rtn_r"] == 1000.0
    excl = RunPlan.from_scenario(load_scenario(SCENARIO_DIR / "faults" / "exclusion_window.toml"))
    assert (excl.start_values["taff"]["tc_exclusion_start"], excl.start_values["taff"]["tc_exclusion_end"]) == (20000.0, 22500.0)
    assert excl.telecommands["tc_cmd_lead_time"] == INTERFACES["taff"]["tc_cmd_lead_time"].default  # not in the file: the default


@pytest.mark.parametrize("name", ["outlier", "exclusion_window", "stuck_solution"])
def test_the_master_sets_exactly_the_plans_start_values(tmp_path, master_start_values, name):
    scenario = load_scenario(SCENARIO_DIR / "faults" / f"{name}.toml")
    assert master_start_values(scenario, tmp_path / "run") == RunPlan.from_scenario(scenario).start_values


def test_nominal_formation_and_period_come_from_the_units_defaults():
    """A scenario without [telecommands]: the truth's nominal ROE and the control period are the
    flight software's defaults (one place: taff_fmu/interface.py), not copies in the master."""
    from taff_fmu.telecommands import Telecommands

    bare = dataclasses.replace(load_scenario("tandemx_n3"), telecommands={})
    plan = RunPlan.from_scenario(bare)
    assert plan.roe_nominal_m == Telecommands().roe_nominal_m
    assert plan.control_period_orbits == Telecommands().control_period_orbits


def test_the_orbit_period_uses_the_truths_gm():
    """One GM on the truth side: the orbit unit's interface states brahe's, the master derives the
    checkpoint interval and "one orbit" from it."""
    import brahe

    from orbit_fmu.interface import GM_EARTH_M3_S2

    assert GM_EARTH_M3_S2 == brahe.GM_EARTH
    plan = RunPlan.from_scenario(load_scenario("tandemx_n3"))
    assert plan.orbit_steps == int(2.0 * math.pi * math.sqrt(6892e3**3 / brahe.GM_EARTH) // 10.0) == 569
    assert plan.orbit_s == 5690.0


def test_fingerprints_change_with_the_faults():
    from master.campaigns.montecarlo import campaign_fingerprint

    base = load_scenario("tandemx_n3")
    faulty = dataclasses.replace(base, faults=parse_faults("t", [{"kind": "isl_outage", "start_s": 100.0, "end_s": 200.0}]))
    other = dataclasses.replace(base, faults=parse_faults("t", [{"kind": "isl_outage", "start_s": 100.0, "end_s": 300.0}]))
    prints = {RunPlan.from_scenario(s).fingerprint() for s in (base, faulty, other)}
    assert len(prints) == 3
    campaigns = [campaign_fingerprint(RunPlan.from_scenario(s)) for s in (base, faulty, other)]
    assert campaigns[0] != campaigns[1] != campaigns[2] != campaigns[0]
    assert RunPlan.from_scenario(base.with_days(2.0)).fingerprint() == RunPlan.from_scenario(base).fingerprint()  # a length may change


def test_a_monte_carlo_replay_file_keeps_the_faults(tmp_path):
    from master.campaigns.dispersion import disperse
    from master.campaigns.montecarlo import replay_file

    scenario = load_scenario(SCENARIO_DIR / "faults" / "outlier.toml")
    scenario = dataclasses.replace(scenario, montecarlo={"roe0_sigma_m": 5.0})
    run, _ = disperse(scenario, 3)
    path = tmp_path / "scenario.toml"
    path.write_text(replay_file(run, campaign_of="test", path=path))
    back = load_scenario(path)
    assert back.faults == scenario.faults and len(back.faults) == 2
    assert _same(back, dataclasses.replace(run, montecarlo={}))


# ---------------------------------------------------------------- extends

def test_extends_merges_sections_and_appends_faults(tmp_path):
    (tmp_path / "base.toml").write_text(textwrap.dedent("""\
        [scenario]
        name = "base"
        days = 1.0
        [gnss]
        gm_tau = 30.0
        isl_max_range = 3000.0
        [[faults]]
        kind = "isl_outage"
        start_s = 10.0
        end_s = 20.0
        """))
    (tmp_path / "child.toml").write_text(textwrap.dedent("""\
        extends = "base.toml"
        [scenario]
        name = "child"
        [gnss]
        gm_tau = 90.0
        [[faults]]
        kind = "rx_outage"
        target = "chaser"
        start_s = 30.0
        end_s = 40.0
        """))
    child = load_scenario(tmp_path / "child.toml")
    assert (child.name, child.days) == ("child", 1.0)
    assert child.gnss == {"gm_tau": 90.0, "isl_max_range": 3000.0}
    assert [f.kind for f in child.faults] == ["isl_outage", "rx_outage"]
    assert load_scenario(SCENARIO_DIR / "faults" / "isl_outage.toml").orbit == load_scenario("tandemx_n3").orbit


def test_extends_refuses_a_circle_and_a_missing_base(tmp_path):
    (tmp_path / "a.toml").write_text('extends = "b.toml"\n[scenario]\nname = "a"\ndays = 1.0\n')
    (tmp_path / "b.toml").write_text('extends = "a.toml"\n')
    with pytest.raises(ScenarioError, match="a circle"):
        load_scenario(tmp_path / "a.toml")
    (tmp_path / "c.toml").write_text('extends = "no_such_base"\n[scenario]\nname = "c"\ndays = 1.0\n')
    with pytest.raises(ScenarioError, match="no such scenario file"):
        load_scenario(tmp_path / "c.toml")


def test_fault_scenarios_hold_only_their_name_faults_and_what_they_change():
    """Every fault scenario extends tandemx_n3 and repeats none of its keys: beside its name and
    its faults, a file holds only the values it changes (a ground burn moved into the run, the
    formation of the passive-safety case)."""
    import tomllib

    base = tomllib.loads((SCENARIO_DIR / "tandemx_n3.toml").read_text())
    for path in fault_scenarios():
        raw = tomllib.loads(path.read_text())
        assert raw.pop("extends") == "tandemx_n3", path.stem
        assert set(raw.pop("scenario")) <= {"name", "description", "days", "seed"}
        assert raw.pop("faults")
        for section, body in raw.items():
            assert {k: v for k, v in body.items() if base.get(section, {}).get(k) == v} == {}, (path.stem, section)


# ---------------------------------------------------------------- no import circle

PACKAGES = ("fmu_support", "orbit_fmu", "gnss_fmu", "taff_fmu", "master")
SCRIPT_DIRS = ("bench", "validation", "tests", "docs")
"""Folders of scripts that import each other by bare name (their folder is the script's sys.path[0])."""


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(REPO).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def import_graph() -> dict[str, set[str]]:
    """Module -> the project modules it imports anywhere in its body (function-local imports too)."""
    modules = {_module_name(p): p for pkg in (*PACKAGES, *SCRIPT_DIRS) for p in (REPO / pkg).rglob("*.py")}
    graph: dict[str, set[str]] = {m: set() for m in modules}
    for name, path in modules.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                    base = ".".join([*anchor, *([base] if base else [])])
                targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base for a in node.names]
            if path.relative_to(REPO).parts[0] in SCRIPT_DIRS:  # a bare name: a script beside it
                folder = name.rpartition(".")[0]
                targets = [f"{folder}.{t}" if f"{folder}.{t.partition('.')[0]}" in modules else t for t in targets]
            for t in targets:
                while t and t not in modules:
                    t = t.rpartition(".")[0]
                if t and t != name:
                    graph[name].add(t)
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_no_import_circle_anywhere_function_local_imports_included():
    graph = import_graph()
    assert "master.experiment.schema" in graph["master.experiment.scenario"] and "master.experiment.faults" in graph["master.experiment.scenario"]
    assert _cycles(graph) == []


def test_the_circle_test_reads_the_scripts_too():
    """bench/, validation/ and tests/ are in the graph, their bare imports of each other resolved."""
    graph = import_graph()
    assert "bench.bench_orbit" in graph["bench.run_all"] and "bench.bench_flight_core" in graph["bench.profile_flight_core"]
    assert "validation.compare_timeseries" in graph["validation.same_timeseries"]


def test_the_circle_finder_finds_a_circle():
    """The old faults <-> scenario pair (hidden behind function-local imports) is a circle to it."""
    assert _cycles({"master.experiment.faults": {"master.experiment.scenario"}, "master.experiment.scenario": {"master.experiment.faults"}, "x": set()}) == [["master.experiment.faults", "master.experiment.scenario"]]


def test_the_schema_is_a_leaf_of_the_master():
    assert not {m for m in import_graph()["master.experiment.schema"] if m.startswith("master.")}
