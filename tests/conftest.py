"""Shared fixtures of the test suite.

``built_fmu(name) -> Path`` gives the up-to-date ``fmus/<name>.fmu`` (``name`` in
``master.fmutools.build.UNITS``: orbit, gnss, taff), building it on first use in the session
when its sources changed (``master.fmutools.build.ensure_built``).  Nothing is skipped: a
missing slave module or a failed build makes every test that asks for that FMU
fail with the build's message.

    def test_something(built_fmu):
        fmu = built_fmu("taff")

``hold_fmu -> Path``: the "hold" flight-software FMU of tests/foreign/hold_taff.py (estimates
nothing, never commands; not the project's), built once per session with pythonfmu
(tests/foreign_fmus.py).

``master_start_values(scenario, tmp_path) -> {unit: {name: value}}`` runs 9 steps of a scenario
through the fmpy master and records what it set on each unit before initialisation (an oracle
that does not read the run plan).

``recorded_taff_run -> (scenario, csv_path, rows)``: a short fmpy-master run (tandemx_n3, 0.1 day,
864 steps, with a ground maneuver and an ISL outage pulled into it so that the a-priori inputs
and the invalid-leader path are exercised) and its time series, the reference that the external
hosts replay into taff.fmu (tests/test_external_host.py, tests/test_native_hosts.py).

In the closed-loop tests of the state machines (:data:`RECORDED_MODULES`) every transition the
machines take is recorded (tests/transition_recorder.py); a module whose loops took one that
taff_fmu/transitions.py does not declare fails at its teardown, naming it.
"""

from __future__ import annotations

import csv
import dataclasses
from pathlib import Path

import pytest

from master.fmutools.build import BuildError, ensure_built, project_fmus
from master.engine.fmi import FmuUnit


@pytest.fixture(scope="session")
def built_fmu():
    """Factory ``name -> Path`` of a built, validated FMU; each FMU is checked/built once per session."""
    paths: dict[str, Path] = {}
    failures: dict[str, str] = {}

    def get(name: str) -> Path:
        if name in failures:
            pytest.fail(failures[name], pytrace=False)
        if name not in paths:
            try:
                paths[name] = ensure_built(name)
            except BuildError as e:
                failures[name] = f"cannot build fmus/{name}.fmu: {e}"
            if name in failures:
                pytest.fail(failures[name], pytrace=False)
        return paths[name]

    return get


@pytest.fixture(scope="session")
def hold_fmu(tmp_path_factory) -> Path:
    """A foreign flight-software FMU (tests/foreign/hold_taff.py), built once per session (a few seconds)."""
    from foreign_fmus import build_hold

    return build_hold(tmp_path_factory.mktemp("foreign") / "hold.fmu")


@pytest.fixture()
def master_start_values(built_fmu, monkeypatch):
    """Factory ``(scenario, out_dir) -> {unit: {name: value}}``: the values the master set on each
    unit in initialisation mode, recorded from its FMI calls in a 9-step run (the shortest a scenario may be)."""
    from master.engine.cosim import run_scenario

    def record(scenario, out_dir):
        seen: dict[str, dict] = {}
        original = FmuUnit.set_parameters

        def spy(self, values):
            if not self._initialized:
                seen.setdefault(self.name, {}).update(values)
            return original(self, values)

        monkeypatch.setattr(FmuUnit, "set_parameters", spy)
        try:
            paths = {name: built_fmu(name) for name in ("orbit", "gnss", "taff")}
            result = run_scenario(scenario.with_days(1e-3), out_dir, quiet=True, checkpoints=False, fmu_paths=paths)
        finally:
            monkeypatch.setattr(FmuUnit, "set_parameters", original)
        assert result.status == "completed", result.summary.get("message")
        return seen

    return record


RECORDED_GROUND_MAN_S = 3000.0  # a ground maneuver inside the short run: a-priori inputs change mid-run
RECORDED_ISL_OUTAGE = "4000-4300"  # leader's solution missing: NaN inputs, leader_nav_valid false


@pytest.fixture(scope="session")
def recorded_taff_run(tmp_path_factory):
    """(scenario, its time series exported as CSV, the CSV's rows) of a short fmpy-master run (module docstring)."""
    from master.engine.cosim import run_scenario
    from master.results.timeseries import CSV_NAME, write_csv
    from master.experiment.scenario import load_scenario

    base = load_scenario("tandemx_n3").with_days(0.1)
    scenario = dataclasses.replace(
        base,
        orbit={**base.orbit, "ground_man_first": RECORDED_GROUND_MAN_S},
        gnss={**base.gnss, "isl_outages": RECORDED_ISL_OUTAGE},
        # the a-priori inputs as the orbit unit reports them (after the fact): the recorded columns
        # the external hosts replay are then exactly what taff saw
        ground={**base.ground, "announce_lead_s": 0.0},
    )
    out = tmp_path_factory.mktemp("fmpy_run")
    result = run_scenario(scenario, out, quiet=True, fmu_paths=project_fmus())
    assert result.status == "completed", result.summary.get("message")
    csv_path = write_csv(out / CSV_NAME, out)  # what the external hosts read
    with open(csv_path, newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == scenario.steps
    return scenario, csv_path, rows


RECORDED_MODULES = ("test_taff_reaction", "test_taff_pairs", "test_taff_fsm", "test_taff_state")
"""The test modules whose closed loops have their state machines' transitions checked against the rows."""


@pytest.fixture(scope="module", autouse=True)
def _declared_transitions(request):
    """In :data:`RECORDED_MODULES`: record the machines' transitions over the module, check them at its end."""
    if request.module.__name__.rsplit(".", 1)[-1] not in RECORDED_MODULES:
        yield None
        return
    from transition_recorder import TransitionRecorder

    with TransitionRecorder() as recorder:
        yield recorder
    undeclared = recorder.undeclared()
    assert not undeclared, f"transitions taken in {request.module.__name__} that taff_fmu/transitions.py does not declare: {undeclared}"


# --------------------------------------------------------------------------- test tiers

TIERS = ("unit", "fmu", "closedloop")
"""The tiers, fastest first (pyproject.toml registers them): ``pytest -m unit`` runs the fast tier."""

FIXTURE_TIERS = {"built_fmu": "fmu", "hold_fmu": "fmu", "probe_fmu": "fmu", "master_start_values": "closedloop",
                 "recorded_taff_run": "closedloop", "inplane_run": "closedloop", "checkpointed_run": "closedloop",
                 "plan_and_paths": "closedloop"}
"""Fixtures that put a test in at least this tier."""


def _file_tiers(module) -> set[str]:
    """The tiers a test file declares in ``pytestmark``."""
    marks = getattr(module, "pytestmark", [])
    return {m.name for m in (marks if isinstance(marks, list) else [marks]) if m.name in TIERS}


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    """Give every test exactly one tier: the highest of its file's (``pytestmark``), its own marks and
    what its fixtures imply, so that ``-m unit`` selects the unit tier and nothing slower.  A test
    file without a tier is a usage error."""
    untiered = sorted({item.path.name for item in items if not _file_tiers(getattr(item, "module", None))})
    if untiered:
        raise pytest.UsageError(f"test files without a tier (pytestmark = pytest.mark.unit, fmu or closedloop): {', '.join(untiered)}")
    tiers = {}
    for item in items:
        marks = {m.name for m in item.iter_markers() if m.name in TIERS}
        marks |= {FIXTURE_TIERS[f] for f in getattr(item, "fixturenames", ()) if f in FIXTURE_TIERS}
        tiers[item] = max(marks, key=TIERS.index)
    for item in items:
        for node in item.listchain():
            node.own_markers[:] = [m for m in node.own_markers if m.name not in TIERS]
    for item, tier in tiers.items():
        item.add_marker(tier)
