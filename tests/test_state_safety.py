"""Data never runs code: a pickle whose loading would create a marker file, put in place of any
file of a checkpoint or handed to any FMU's fmi2DeSerializeFMUstate, is refused without being
loaded; so are truncated, random and mutated states (a property test through the FMI calls of the
built FMUs): the call answers fmi2Error, the unit logs what is wrong, and the instance goes on
from the state it had."""

from __future__ import annotations

import pickle
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from master.cli import main as taff_main
from master.experiment.connections import UNIT_ORDER
from master.engine.cosim import CheckpointError, run_scenario
from master.fmutools.build import project_fmus
from master.engine.fmi import FmuUnit, UnitError
from master.experiment.scenario import load_scenario

pytestmark = pytest.mark.fmu

CHECKPOINT_FILES = ("master.json", *(f"{name}.fmustate" for name in UNIT_ORDER))


class _Marker:
    """Unpickling it opens (creates) ``path`` for writing: the proof that a file was loaded as a pickle."""

    def __init__(self, path: Path):
        self.path = path

    def __reduce__(self):
        return (open, (str(self.path), "w"))


@pytest.fixture
def marker(tmp_path) -> tuple[Path, bytes]:
    path = tmp_path / "MARKER"
    payload = pickle.dumps(_Marker(path))
    pickle.loads(payload).close()  # the payload works: loading it creates the marker
    assert path.exists()
    path.unlink()
    return path, payload


@pytest.fixture(scope="module")
def built(built_fmu):
    return {name: built_fmu(name) for name in UNIT_ORDER}


@pytest.fixture(scope="module")
def checkpointed_run(tmp_path_factory, built):
    """A 0.07-day run (one checkpoint, at the end of orbit 1) and its scenario."""
    scenario = load_scenario("tandemx_n3").with_days(0.07)
    out = tmp_path_factory.mktemp("ckpt") / "run"
    assert run_scenario(scenario, out, quiet=True, fmu_paths=project_fmus()).status == "completed"
    return scenario, out


def _files(run_dir: Path) -> dict[str, bytes]:
    return {str(p.relative_to(run_dir)): p.read_bytes() for p in sorted(run_dir.rglob("*")) if p.is_file()}


def _copy_run(src: Path, dst: Path) -> Path:
    for rel, data in _files(src).items():
        (dst / rel).parent.mkdir(parents=True, exist_ok=True)
        (dst / rel).write_bytes(data)
    return dst


def _resume_cli(capsys, run_dir: Path) -> tuple[int, list[str]]:
    capsys.readouterr()
    rc = taff_main(["run", "--days", "0.07", "--quiet", "--out", str(run_dir), "--resume", str(run_dir)])
    return rc, capsys.readouterr().err.splitlines()


def _bad_files(payload: bytes, good: bytes) -> dict[str, bytes]:
    return {"marker pickle": payload, "truncated": good[: len(good) // 2], "empty": b"", "random": bytes(range(256)) * 3}


@pytest.mark.parametrize("name", CHECKPOINT_FILES)
def test_resume_refuses_a_crafted_checkpoint_file_in_one_line_leaving_the_run_dir(capsys, tmp_path, checkpointed_run, marker, name):
    """Each of the checkpoint's files in turn replaced by the marker pickle, a truncated copy,
    nothing, or random bytes: exit 2, one line naming the file, the marker never created, every
    file of the run directory as it was."""
    _, run = checkpointed_run
    path, payload = marker
    good = (run / "checkpoint" / name).read_bytes()
    for what, data in _bad_files(payload, good).items():
        run_dir = _copy_run(run, tmp_path / f"{name}-{what.replace(' ', '-')}")
        (run_dir / "checkpoint" / name).write_bytes(data)
        before = _files(run_dir)
        rc, err = _resume_cli(capsys, run_dir)
        assert rc == 2, (what, err)
        assert len(err) == 1 and err[0].startswith("taff run: cannot resume: "), (what, err)
        assert ("master.json" in err[0]) if name == "master.json" else (name in err[0] and "refused" in err[0]), (what, err)
        assert _files(run_dir) == before, what
        assert not path.exists(), what


def test_an_old_pickled_master_file_is_never_read(capsys, tmp_path, checkpointed_run, marker):
    """A checkpoint of the pickle era (master.pkl, no master.json) holding the payload: refused unread."""
    _, run = checkpointed_run
    path, payload = marker
    run_dir = _copy_run(run, tmp_path / "old")
    (run_dir / "checkpoint" / "master.json").unlink()
    (run_dir / "checkpoint" / "master.pkl").write_bytes(payload)
    rc, err = _resume_cli(capsys, run_dir)
    assert rc == 2 and len(err) == 1 and "no usable checkpoint" in err[0]
    assert not path.exists()


def test_a_checkpoint_of_another_version_or_a_bad_field_is_refused(tmp_path, checkpointed_run):
    import json

    scenario, run = checkpointed_run
    master = json.loads((run / "checkpoint" / "master.json").read_text())
    cases = {"version": ({**master, "version": 3}, "checkpoint version 3"),
             "k_next": ({**master, "k_next": "569"}, "'master.k_next' holds str, declared int"),
             "extra": ({**master, "code": "os.system"}, "not declared ['code']"),
             "latest": ({**master, "latest": {**master["latest"], "taff": {"cmd_id": [1]}}}, "'master.latest.taff.cmd_id' holds list")}
    for what, (state, expected) in cases.items():
        run_dir = _copy_run(run, tmp_path / what)
        (run_dir / "checkpoint" / "master.json").write_text(json.dumps(state))
        with pytest.raises(CheckpointError, match=expected.replace("[", r"\[").replace("]", r"\]")):
            run_scenario(scenario, run_dir, quiet=True, resume_from=run_dir, fmu_paths=project_fmus())


# --------------------------------------------------------------------------- the FMUs themselves
def _unit(name: str, path: Path, steps: int = 6) -> FmuUnit:
    """An initialised instance of ``name`` stepped ``steps`` times from its default inputs."""
    unit = FmuUnit(name, path)
    unit.instantiate(start_time_s=0.0, stop_time_s=1e6)
    if name == "orbit":
        unit.set_parameters({"gravity_degree": 4})
    unit.exit_initialization()
    for k in range(steps):
        unit.do_step(10.0 * k, 10.0)
    return unit


def _outputs(unit: FmuUnit) -> list:
    names = {kind: [v.name for v in unit.md.modelVariables if v.causality == "output" and v.type == kind]
             for kind in ("Real", "Integer", "Boolean")}
    return [unit.get(unit.port(ns)) for ns in names.values() if ns]


def _continue(unit: FmuUnit, k0: int, n: int) -> list:
    rows = []
    for k in range(k0, k0 + n):
        unit.do_step(10.0 * k, 10.0)
        rows.append(_outputs(unit))
    return rows


@pytest.mark.parametrize("name", UNIT_ORDER)
def test_fmu_refuses_the_marker_pickle_with_error_and_goes_on_from_its_state(built, marker, name):
    """fmi2DeSerializeFMUstate of the payload (and of a truncated state) through fmpy: status Error,
    not Fatal; the unit's log names what is wrong; the marker is never created; the instance then
    continues exactly as a twin that was never handed the bad state, and is freed."""
    path, payload = marker
    unit, twin = _unit(name, built[name]), _unit(name, built[name])
    try:
        good = unit.get_state_bytes()
        for bad, expected in ((payload, f"not an FMU state of the {name} unit"), (good[:-7], "truncated")):
            with pytest.raises(UnitError) as refused:
                unit.set_state_bytes(bad)
            assert refused.value.call == "fmi2DeSerializeFMUstate" and refused.value.status == "Error"
            assert any(f"{name}: FMU state refused: " in m and expected in m for m in refused.value.messages), refused.value.messages
        assert not path.exists()
        assert repr(_continue(unit, 6, 20)) == repr(_continue(twin, 6, 20))  # repr: NaN outputs compare equal, floats by all their digits
    finally:
        unit.close()
        twin.close()


@pytest.fixture(scope="module")
def fuzz_units(built):
    """One instance of each unit and the bytes of its state (freed at the end of the module)."""
    units = {name: _unit(name, built[name], steps=3) for name in UNIT_ORDER}
    states = {name: unit.get_state_bytes() for name, unit in units.items()}
    yield units, states
    for unit in units.values():
        unit.close()


def _mutations(good: bytes):
    """Random bytes, or the unit's own state truncated, extended, or with bytes overwritten."""
    position = st.integers(0, len(good) - 1)
    overwrite = st.tuples(st.lists(st.tuples(position, st.integers(0, 255)), min_size=1, max_size=8)).map(
        lambda t: bytes(_overwritten(good, t[0])))
    return st.one_of(st.binary(max_size=2 * len(good)),
                     position.map(lambda n: good[:n]),
                     st.binary(min_size=1, max_size=64).map(lambda tail: good + tail),
                     overwrite)


def _overwritten(good: bytes, changes) -> bytearray:
    data = bytearray(good)
    for at, value in changes:
        data[at] = value
    return data


@pytest.mark.parametrize("name", UNIT_ORDER)
def test_the_state_loader_of_every_fmu_never_lets_an_exception_out(fuzz_units, name):
    """Whatever the bytes, fmi2DeSerializeFMUstate and fmi2SetFMUstate answer OK or Error (never
    Fatal, never an exception through the FMI call, never a crashed host), and the instance still
    answers: its own good state is set back after every example."""
    units, states = fuzz_units
    unit, good = units[name], states[name]

    @settings(max_examples=60 if name == "orbit" else 150, deadline=None, derandomize=True,
              suppress_health_check=list(HealthCheck))
    @given(data=_mutations(good))
    def check(data):
        try:
            unit.set_state_bytes(data)
        except UnitError as exc:
            assert exc.status == "Error", exc
            assert exc.call in ("fmi2DeSerializeFMUstate", "fmi2SetFMUstate")
        unit.set_state_bytes(good)
        assert unit.get_state_bytes() == good

    check()
