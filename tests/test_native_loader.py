"""``taff build`` packs the native loader (master/fmutools/native_loader.py, master/fmutools/native/fmi2_loader.c).

Expected: each FMU's ``binaries/linux64/<modelIdentifier>.so`` is the loader, which needs no
Python symbols; pythonfmu's binary sits beside it byte for byte as pythonfmu 0.7 ships it (its
package's ``resources/binaries``), and the win64 binary is pythonfmu's, untouched; the build stamp
records the loader's source hash, compiler and recorded interpreter; a changed loader source
makes every FMU stale; no C compiler is a clear build error.  That the packed FMUs run in native
and Python hosts is tests/test_native_hosts.py's and the other FMU tests' business.
"""

from __future__ import annotations

import hashlib
import json
import zipfile
from pathlib import Path

import pytest

from master.fmutools import build

from master.fmutools import native_loader
from master.fmutools.build import BuildError, FmuSpec

pytestmark = pytest.mark.unit

PYTHONFMU_BINARIES = Path(__import__("pythonfmu").__file__).parent / "resources" / "binaries"
DATA = Path(__file__).parent / "data"
PROBE = FmuSpec("probe", "tbuild_probe_fmu", "tbuild_probe_slave", "TbuildProbe", source_root=DATA,
                self_contained=True, requirements=("numpy",))


@pytest.mark.fmu
@pytest.mark.parametrize("name", sorted(build.UNITS))
def test_fmu_binary_is_the_loader_with_pythonfmu_beside_it(built_fmu, name):
    fmu = built_fmu(name)
    ident = native_loader.model_identifier(fmu)
    with zipfile.ZipFile(fmu) as zf:
        loader = zf.read(f"binaries/linux64/{ident}.so")
        beside = zf.read(f"binaries/linux64/{native_loader.PYTHONFMU_BINARY}")
        win64 = zf.read(f"binaries/win64/{ident}.dll")
        linux64 = sorted(n for n in zf.namelist() if n.startswith("binaries/linux64/"))
    assert linux64 == sorted([f"binaries/linux64/{ident}.so", f"binaries/linux64/{native_loader.PYTHONFMU_BINARY}"])
    assert beside == (PYTHONFMU_BINARIES / "linux64" / "libpythonfmu-export.so").read_bytes()
    assert win64 == (PYTHONFMU_BINARIES / "win64" / "pythonfmu-export.dll").read_bytes()
    assert loader.startswith(b"\x7fELF") and loader != beside
    assert b"_Py_NoneStruct" in beside and b"_Py_NoneStruct" not in loader  # the loader links no Python
    for function in (b"fmi2Instantiate", b"fmi2DoStep", b"fmi2SerializeFMUstate", b"finalizePythonInterpreter"):
        assert function in loader


@pytest.mark.fmu
def test_stamp_records_the_loader(built_fmu):
    built_fmu("taff")
    stamp = json.loads(build.stamp_path("taff").read_text())["native_loader"]
    assert stamp["source"] == "master/fmutools/native/fmi2_loader.c"
    assert stamp["source_sha256"] == hashlib.sha256(native_loader.LOADER_SOURCE.read_bytes()).hexdigest()
    assert stamp["source_text"] == native_loader.LOADER_SOURCE.read_text()  # the issue: its source in the stamp
    assert stamp["recorded_python"] == native_loader.recorded_python()
    assert stamp["python_variable"] == "TAFF_PYTHON"
    assert stamp["required_modules"] == ["numpy"]  # taff_fmu: standard library and numpy only
    assert stamp["compiler"]


def test_required_modules_are_the_third_party_imports(tmp_path):
    pkg = tmp_path / "demo_fmu"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("import os, json\nfrom . import sub\n")
    (pkg / "sub" / "m.py").write_text("import numpy.linalg\nfrom scipy import optimize\nfrom demo_fmu import x\n"
                                      "from pythonfmu import Fmi2Slave\nimport dataclasses\n")
    assert native_loader.required_modules(pkg, "demo_fmu") == ("numpy", "scipy")


def test_a_changed_loader_source_makes_the_fmus_stale(tmp_path, monkeypatch):
    before = build.sources_hash(build.UNITS["taff"])
    edited = tmp_path / "fmi2_loader.c"
    edited.write_bytes(native_loader.LOADER_SOURCE.read_bytes() + b"\n/* edited */\n")
    monkeypatch.setattr(native_loader, "LOADER_SOURCE", edited)
    assert build.sources_hash(build.UNITS["taff"]) != before


def _no_compiler(monkeypatch):
    monkeypatch.delenv("CC", raising=False)
    monkeypatch.setenv("PATH", "")
    monkeypatch.setattr(native_loader, "zig_cc", lambda: None)


def test_no_c_compiler_is_a_clear_error(monkeypatch):
    _no_compiler(monkeypatch)
    assert native_loader.compiler_or_none() is None and not native_loader.will_pack()
    with pytest.raises(native_loader.LoaderBuildError, match="no C compiler found .*apt-get install gcc"):
        native_loader.find_c_compiler()
    monkeypatch.setenv("CC", "/no/such/cc -O2")
    with pytest.raises(native_loader.LoaderBuildError, match="CC='/no/such/cc -O2' is not an executable"):
        native_loader.find_c_compiler()


def test_the_ziglang_wheel_is_the_last_compiler_looked_for(monkeypatch):
    monkeypatch.delenv("CC", raising=False)
    monkeypatch.setenv("PATH", "")
    monkeypatch.setattr(native_loader, "zig_cc", lambda: ["python3", "-m", "ziglang", "cc"])
    assert native_loader.find_c_compiler() == ["python3", "-m", "ziglang", "cc"]


@pytest.mark.fmu
def test_without_a_compiler_the_fmu_is_built_without_the_loader_and_runs_in_fmpy(tmp_path, monkeypatch):
    """The testbed is a Python host: it needs no loader, so a machine without a compiler still builds and runs."""
    from fmpy import simulate_fmu

    _no_compiler(monkeypatch)
    said = []
    fmu = build.build_fmu(PROBE, fmu_dir=tmp_path, log=said.append)
    assert not native_loader.is_packed(fmu)
    assert any(native_loader.NOT_PACKED in line for line in said)
    stamp = json.loads(build.stamp_path("probe", tmp_path).read_text())["native_loader"]
    assert stamp == {"packed": False, "why": native_loader.NOT_PACKED}
    assert build.stale_reason(PROBE, tmp_path) is None  # still no compiler: up to date
    monkeypatch.undo()
    if native_loader.will_pack():  # a compiler came: the next build packs the loader
        assert "native loader" in build.stale_reason(PROBE, tmp_path)
    result = simulate_fmu(str(fmu), stop_time=1.0, step_size=0.5, start_values={"gain": 3.0}, output=["y_m"])
    assert result["y_m"][-1] == 1.0  # y = gain * u + offset with u = 0 (exact by construction)


def test_a_bad_cc_names_the_unit(tmp_path, monkeypatch):
    monkeypatch.setenv("CC", "/no/such/cc")
    with pytest.raises(BuildError, match="^probe: native loader: CC='/no/such/cc' is not an executable"):
        build.build_fmu(PROBE, fmu_dir=tmp_path)
    assert not (tmp_path / "probe.fmu").exists()


def test_recorded_path_survives_any_characters(tmp_path):
    odd = '/opt/my "py" dir/ünï\\cöde?/bin/python3'
    out = native_loader.compile_loader(tmp_path / "X.so", model_identifier="X", recorded=odd)
    assert odd.encode() + b"\0" in out.read_bytes()


def test_recorded_python_is_one_name_per_environment(monkeypatch):
    """python and python3 of one venv record the same interpreter (else `taff` and Dask's workers,
    started under the other name, rebuild each other's FMUs)."""
    import os
    import sys

    names = [os.path.join(sys.prefix, "bin", n) for n in ("python", "python3")]
    names = [n for n in names if os.path.exists(n)]
    if len(names) < 2 or not os.path.samefile(*names):
        pytest.skip("this environment has no python / python3 pair of one interpreter")
    recorded = set()
    for name in names:
        monkeypatch.setattr(sys, "executable", name)
        recorded.add(native_loader.recorded_python())
    assert recorded == {os.path.join(sys.prefix, "bin", "python3")}
