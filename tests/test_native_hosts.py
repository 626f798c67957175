"""Native (C) hosts run the project's FMUs as they are, in an empty environment.

The FMUs' linux64 binary is the project's loader (master/fmutools/native/fmi2_loader.c): in a process
without CPython it starts the interpreter named by TAFF_PYTHON, else the one recorded at build
time, else ``python3`` on PATH.  Here:

- the C example host (docs/examples/fmi2_c_host.c, compiled by the test) replays into
  ``fmus/taff.fmu`` the navigation time series of a short fmpy-master run (``recorded_taff_run``,
  tests/conftest.py; plan and comparison: master/export/native_replay.py) under ``env -i PATH=/usr/bin:/bin``, several times, with stderr piped or
  discarded: every run exits 0 and gives the master's ``roe_est_*`` exactly and its discrete
  outputs identically (expected values: the fmpy master's own outputs of the same run, written
  with repr(float); the run is deterministic, so equality is required);
- negative cases: TAFF_PYTHON naming a file that does not exist, or a Python without numpy (a
  fresh ``venv --without-pip``), and the fall-back to ``python3`` on PATH when the recorded
  interpreter is gone: fmi2Instantiate returns NULL with a message naming what is missing;
- libcosim's C library (libcosimc, from the libcosimpy wheel) loads the whole testbed exported
  by ``taff export-ssp`` from a C program in an empty environment, and its results equal the same
  SSP run by libcosimpy from Python (tests/libcosim_ssp_host.py), bit for bit.
"""

from __future__ import annotations

import importlib.util
import json
import math
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description

from master.fmutools import native_loader
from master.experiment.connections import UNIT_ORDER
from master.export.native_replay import OUTPUTS, compare, same_float, write_replay
from master.experiment.scenario import STEP_S
from master.experiment.plan import RunPlan
from master.export.ssp import export_ssp

pytestmark = pytest.mark.closedloop

REPO = Path(__file__).resolve().parents[1]
C_HOST_SOURCE = REPO / "docs" / "examples" / "fmi2_c_host.c"
SSP_HOST_SOURCE = Path(__file__).with_name("native") / "libcosim_ssp_host.c"
PY_SSP_HOST = Path(__file__).with_name("libcosim_ssp_host.py")
ARITHMETIC_VARIABLES = ("OPENBLAS_CORETYPE", "OPENBLAS_NUM_THREADS", "NPY_DISABLE_CPU_FEATURES")
"""What selects the FMU's kernels: the host passes them on, so that it computes with the arithmetic of the
run it is compared with bit for bit (the same FMU code on the same machine)."""
ARITHMETIC_ENV = {k: os.environ[k] for k in ARITHMETIC_VARIABLES if k in os.environ}
EMPTY_ENV = {"PATH": "/usr/bin:/bin", **ARITHMETIC_ENV}
"""env -i PATH=/usr/bin:/bin, but for the kernel-selecting variables."""
REPLAY_RUNS = 3
SSP_STEPS = int(os.environ.get("TAFF_TEST_SSP_STEPS", "100"))  # 1000 s in CI; longer by hand (docs/build.md)
HOST_TIMEOUT_S = 300


def _compile(source: Path, out: Path, *extra: str) -> Path:
    cc = native_loader.find_c_compiler()
    proc = subprocess.run([*cc, "-std=c11", "-O2", "-Wall", "-Wextra", "-o", str(out), str(source), *extra],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, f"compiling {source.name} failed:\n{proc.stderr}"
    return out


@pytest.fixture(scope="module")
def c_host(tmp_path_factory) -> Path:
    return _compile(C_HOST_SOURCE, tmp_path_factory.mktemp("c_host") / "fmi2_c_host", "-ldl")


@pytest.fixture(scope="module")
def taff_dir(built_fmu, tmp_path_factory) -> Path:
    """fmus/taff.fmu, unzipped (as a host does before loading it)."""
    target = tmp_path_factory.mktemp("taff_fmu")
    with zipfile.ZipFile(built_fmu("taff")) as zf:
        zf.extractall(target)
    return target


@pytest.fixture(scope="module")
def no_numpy_python(tmp_path_factory) -> Path:
    """A fresh virtualenv without pip: a working CPython that cannot import numpy."""
    target = tmp_path_factory.mktemp("venv_without_numpy") / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(target)], check=True, timeout=120)
    python = target / "bin" / "python"
    probe = subprocess.run([str(python), "-c", "import numpy"], capture_output=True, timeout=60)
    assert probe.returncode != 0, "the fresh venv imports numpy: the negative case would not be negative"
    return python


def _run(cmd: list, *, env: dict, stderr=subprocess.PIPE) -> subprocess.CompletedProcess:
    return subprocess.run([str(c) for c in cmd], env=env, stdout=subprocess.PIPE, stderr=stderr, text=True,
                          timeout=HOST_TIMEOUT_S)


def test_c_host_replays_the_fmpy_master_exactly_in_an_empty_environment(c_host, taff_dir, recorded_taff_run,
                                                                         tmp_path):
    scenario, _, rows = recorded_taff_run
    replay = write_replay(tmp_path, taff_dir, scenario, rows)
    results = []
    for run in range(REPLAY_RUNS):
        out = tmp_path / f"outputs{run}.txt"
        piped = run % 2 == 0  # stderr piped, then discarded: the heap layout must not decide the exit
        proc = _run([c_host, replay.plan, replay.inputs, out], env=EMPTY_ENV,
                    stderr=subprocess.PIPE if piped else subprocess.DEVNULL)
        assert proc.returncode == 0, f"run {run}: exit {proc.returncode}\n{(proc.stderr or '')[-3000:]}"
        results.append(out.read_text(encoding="utf-8"))
        assert compare(out, rows, replay.output_kinds) == [], f"run {run}"
    assert all(r == results[0] for r in results), "the runs differ"
    # the replay is not trivial: the filter converged, a command or a mode change is inside it
    assert any(r["filter_converged"] == "1" for r in rows)
    assert len({r["cmd_id"] for r in rows}) > 1 or len({r["fsm_inplane_state"] for r in rows}) > 1


def test_comparison_detects_a_changed_estimate(recorded_taff_run, tmp_path):
    """compare() is not blind: one last-digit change in one estimate of one step is reported."""
    _, _, rows = recorded_taff_run
    out = tmp_path / "outputs.txt"
    lines = [" ".join([r["time"], *(r[n] for n in OUTPUTS)]) for r in rows]
    out.write_text("\n".join(lines) + "\n")
    assert compare(out, rows) == []
    k = next(k for k, r in enumerate(rows) if not math.isnan(float(r["roe_est_du"])))
    changed = dict(rows[k], roe_est_du=repr(math.nextafter(float(rows[k]["roe_est_du"]), math.inf)))
    lines[k] = " ".join([changed["time"], *(changed[n] for n in OUTPUTS)])
    out.write_text("\n".join(lines) + "\n")
    problems = compare(out, rows)
    assert len(problems) == 1 and problems[0].startswith("roe_est_du differs at 1 steps"), problems
    assert compare(out, rows[:-1])[0].startswith(f"{len(rows)} output rows for {len(rows) - 1}")


def _expect_clean_failure(proc: subprocess.CompletedProcess, *fragments: str) -> None:
    assert proc.returncode == 2, f"expected fmi2Instantiate to return NULL (exit 2), got {proc.returncode}:\n{proc.stderr}"
    assert "fmi2Instantiate returned NULL" in proc.stderr
    for fragment in fragments:
        assert fragment in proc.stderr, f"{fragment!r} not in the logged message:\n{proc.stderr}"


def test_taff_python_naming_no_file_fails_cleanly(c_host, taff_dir, recorded_taff_run, tmp_path):
    scenario, _, rows = recorded_taff_run
    replay = write_replay(tmp_path, taff_dir, scenario, rows, 3)
    missing = tmp_path / "no" / "such" / "python3"
    proc = _run([c_host, replay.plan, replay.inputs, tmp_path / "out.txt"], env={**EMPTY_ENV, "TAFF_PYTHON": str(missing)})
    _expect_clean_failure(proc, f"TAFF_PYTHON={missing} is not an executable file (no such file)", "Set TAFF_PYTHON")
    assert (tmp_path / "out.txt").read_text() == ""


def test_taff_python_without_numpy_fails_cleanly(c_host, taff_dir, recorded_taff_run, no_numpy_python, tmp_path):
    scenario, _, rows = recorded_taff_run
    replay = write_replay(tmp_path, taff_dir, scenario, rows, 3)
    proc = _run([c_host, replay.plan, replay.inputs, tmp_path / "out.txt"],
                env={**EMPTY_ENV, "TAFF_PYTHON": str(no_numpy_python)})
    _expect_clean_failure(proc, f"{no_numpy_python} (Python", "cannot import numpy", "-m pip install numpy")


def _wrapper(directory: Path, python: Path) -> Path:
    """``directory/python3``: a script running ``python`` (a venv's interpreter stays in its venv)."""
    directory.mkdir(parents=True, exist_ok=True)
    script = directory / "python3"
    script.write_text(f'#!/bin/sh\nexec "{python}" "$@"\n', encoding="utf-8")
    script.chmod(0o755)
    return script


def test_without_variable_and_record_python3_on_path_decides(c_host, taff_dir, recorded_taff_run, no_numpy_python,
                                                             tmp_path):
    """A loader whose recorded interpreter does not exist (an FMU built elsewhere) takes python3 on PATH."""
    scenario, _, rows = recorded_taff_run
    moved = tmp_path / "taff_elsewhere"
    shutil.copytree(taff_dir, moved)
    gone = "/nonexistent/build/machine/python3"
    native_loader.compile_loader(moved / "binaries" / "linux64" / "Taff.so", model_identifier="Taff",
                                 required_modules=("numpy",), recorded=gone)
    steps = 20
    replay = write_replay(tmp_path, moved, scenario, rows, steps)

    bad = _wrapper(tmp_path / "bin_without_numpy", no_numpy_python)
    proc = _run([c_host, replay.plan, replay.inputs, tmp_path / "out.txt"], env={"PATH": f"{bad.parent}:/usr/bin:/bin", **ARITHMETIC_ENV})
    _expect_clean_failure(proc, f"{bad} (Python", f"at {no_numpy_python}; python3 on PATH", f"({gone}) does not exist",
                          "cannot import numpy")

    good = _wrapper(tmp_path / "bin_with_numpy", Path(sys.executable))
    proc = _run([c_host, replay.plan, replay.inputs, tmp_path / "out.txt"], env={"PATH": f"{good.parent}:/usr/bin:/bin", **ARITHMETIC_ENV})
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert compare(tmp_path / "out.txt", rows[:steps], replay.output_kinds) == []


# --------------------------------------------------------------------------- the whole testbed in libcosimc

def _libcosimc() -> Path:
    spec = importlib.util.find_spec("libcosimpy")
    assert spec is not None and spec.origin, "libcosimpy (a test extra) is not installed"
    lib = Path(spec.origin).parent / "libcosimc" / "libcosimc.so"
    assert lib.is_file(), f"the libcosimpy wheel has no {lib}"
    return lib


@pytest.fixture(scope="module")
def ssp_host(tmp_path_factory) -> Path:
    lib = _libcosimc()
    return _compile(SSP_HOST_SOURCE, tmp_path_factory.mktemp("ssp_host") / "libcosim_ssp_host",
                    f"-L{lib.parent}", f"-l:{lib.name}", f"-Wl,-rpath,{lib.parent}", "-lm")


def _parse_json(text: str) -> dict:
    return json.loads(text.strip().splitlines()[-1])


def test_libcosimc_runs_the_exported_testbed_as_libcosimpy_does(ssp_host, built_fmu, tmp_path):
    from master.experiment.scenario import load_scenario

    scenario = load_scenario("tandemx_n3")
    fmus = {unit: built_fmu(unit) for unit in UNIT_ORDER}
    ssp = export_ssp(RunPlan.from_scenario(scenario), tmp_path / "testbed.ssp", fmu_paths=fmus)
    wanted = [f"{unit}:{v.name}" for unit in UNIT_ORDER for v in read_model_description(str(fmus[unit])).modelVariables
              if v.causality == "output" and v.type != "String"]
    native = _run([ssp_host, ssp, SSP_STEPS, *wanted], env=EMPTY_ENV)
    assert native.returncode == 0, native.stderr[-4000:]
    python = subprocess.run([sys.executable, str(PY_SSP_HOST), str(ssp), str(SSP_STEPS), *wanted], cwd=tmp_path,
                            capture_output=True, text=True, timeout=HOST_TIMEOUT_S,
                            env={k: v for k, v in os.environ.items() if k != "PYTHONPATH"})
    assert python.returncode == 0, python.stderr[-4000:]
    got, want = _parse_json(native.stdout), _parse_json(python.stdout)
    assert got["slaves"] == want["slaves"] == sorted(UNIT_ORDER)
    assert got["time_s"] == want["time_s"] == SSP_STEPS * STEP_S
    assert set(got["values"]) == set(want["values"]) == set(wanted)
    differ = [k for k in wanted if not (got["values"][k] == want["values"][k] or (
        isinstance(got["values"][k], float) and same_float(got["values"][k], want["values"][k])))]
    assert not differ, {k: (got["values"][k], want["values"][k]) for k in differ[:10]}
    # the closed loop ran: the taff unit estimated, the sensors delivered
    assert not math.isnan(got["values"]["taff:roe_est_da"])
    assert got["values"]["gnss:leader_nav_valid"] is True
