"""Tests of master/fmutools/build.py (``taff build``).

Two tiers:
- the machinery, on the probe unit ``tests/data/tbuild_probe_fmu`` (fast: the XML
  post-processing in-process, and one real pythonfmu build of the probe);
- the three real FMUs (parametrized): built, valid for ``fmpy validate`` and
  ``fmutool -check``, units, output dependencies and min/max exactly as their interfaces
  declare, and the TAFF FMU self-contained.
"""

from __future__ import annotations

import importlib
import json
import shutil
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import pytest

from master.fmutools import build

from master.fmutools import model_description
from master.fmutools.build import BuildError, FmuSpec, ensure_built
from master.cli import main as taff_main
from master.fmutools.validation import validate_fmu
from master.fmutools.model_description import ModelDescriptionError, postprocess_model_description, read_model_structure

pytestmark = pytest.mark.unit

DATA = Path(__file__).parent / "data"
PROBE = FmuSpec("probe", "tbuild_probe_fmu", "tbuild_probe_slave", "TbuildProbe", source_root=DATA,
                self_contained=True, requirements=("numpy",))


# --------------------------------------------------------------------------- probe: XML post-processing

@pytest.fixture()
def probe_class(monkeypatch):
    monkeypatch.syspath_prepend(str(DATA))
    return importlib.import_module("tbuild_probe_fmu.tbuild_probe_slave").TbuildProbe


@pytest.fixture()
def probe_raw_xml(probe_class) -> bytes:
    """modelDescription.xml exactly as pythonfmu 0.7 writes it for the probe."""
    slave = probe_class(instance_name="probe", resources=str(DATA))
    return ET.tostring(slave.to_xml(), encoding="UTF-8")


def _meta(probe_class) -> dict:
    """What the build reads from a slave class (units, dependencies, bounds of its interface)."""
    i = probe_class.INTERFACE
    return {"units": i.units(), "dependencies": i.dependencies(), "bounds": i.bounds()}


def _variables(xml: bytes) -> tuple[list[str], dict[str, ET.Element]]:
    root = ET.fromstring(xml)
    svs = root.find("ModelVariables").findall("ScalarVariable")
    return [sv.get("name") for sv in svs], {sv.get("name"): sv for sv in svs}


def _structure(xml: bytes, section: str) -> dict[str, list[str]]:
    names, _ = _variables(xml)
    root = ET.fromstring(xml)
    return {names[int(u.get("index")) - 1]: [names[int(i) - 1] for i in u.get("dependencies").split()]
            for u in root.find(f"ModelStructure/{section}").findall("Unknown")}


def _fmpy_problems(xml: bytes, tmp_path: Path) -> list[str]:
    from fmpy.validation import validate_fmu as fmpy_validate

    (tmp_path / "modelDescription.xml").write_bytes(xml)
    return fmpy_validate(str(tmp_path))


def test_raw_pythonfmu_xml_fails_fmpy_validate(probe_raw_xml, tmp_path):
    """The reason post-processing exists: pythonfmu 0.7 writes no InitialUnknowns (nor units)."""
    schema_valid = probe_raw_xml.replace(b'start="nan"', b'start="NaN"')  # else fmpy stops at the schema
    problems = _fmpy_problems(schema_valid, tmp_path)
    assert any("InitialUnknowns" in p for p in problems), problems


def test_postprocessed_probe_xml(probe_class, probe_raw_xml, tmp_path):
    meta = _meta(probe_class)
    xml = postprocess_model_description(probe_raw_xml, **meta)
    assert _fmpy_problems(xml, tmp_path) == []
    names, svs = _variables(xml)
    # units: every Real variable carries the declared one, and only Real variables carry one
    units = {n: next(iter(sv)).get("unit") for n, sv in svs.items()}
    assert units == {n: meta["units"].get(n) for n in names}
    # min/max: as the interface's ranges say (gain in [0, 10], cmd_id in [0, 100]), nothing else
    bounds = {n: (next(iter(sv)).get("min"), next(iter(sv)).get("max")) for n, sv in svs.items()}
    assert {n: b for n, b in bounds.items() if b != (None, None)} == {"gain": ("0.0", "10.0"), "cmd_id": ("0", "100")}
    root = ET.fromstring(xml)
    base = {u.get("name"): u.find("BaseUnit").attrib for u in root.find("UnitDefinitions")}
    assert base == {"1": {}, "m": {"m": "1"}, "m/s": {"m": "1", "s": "-1"}, "m/s2": {"m": "1", "s": "-2"},
                    "deg": {"rad": "1", "factor": repr(3.141592653589793 / 180)}}
    # Outputs: exactly the declared direct dependencies, by index (not valueReference)
    outputs = _structure(xml, "Outputs")
    assert outputs == {k: sorted(v, key=names.index) for k, v in meta["dependencies"].items()}
    # InitialUnknowns: every output (none has initial="exact"), on its inputs and all parameters
    parameters = ["gain", "offset_m", "label"]
    assert _structure(xml, "InitialUnknowns") == {
        k: sorted(v + parameters, key=names.index) for k, v in meta["dependencies"].items()}
    # the schema order of fmiModelDescription's children is kept
    assert [c.tag for c in root] == ["CoSimulation", "UnitDefinitions", "LogCategories", "ModelVariables",
                                     "ModelStructure"]


def test_indices_not_value_references(probe_raw_xml, probe_class):
    """dependencies are 1-based positions in ModelVariables, even when valueReferences differ."""
    root = ET.fromstring(probe_raw_xml)
    for sv in root.find("ModelVariables"):
        sv.set("valueReference", str(1000 - int(sv.get("valueReference"))))
    xml = postprocess_model_description(ET.tostring(root), **_meta(probe_class))
    assert _structure(xml, "Outputs")["y_m"] == ["u_m"]
    y = ET.fromstring(xml).find("ModelStructure/Outputs/Unknown[@index='8']")
    assert y is not None and y.get("dependencies") == "5"  # u_m is the 5th ScalarVariable


def test_nan_start_spelled_for_xml_schema(probe_raw_xml, probe_class, tmp_path):
    assert b'name="nav_m"' in probe_raw_xml and b'start="nan"' in probe_raw_xml  # pythonfmu's spelling
    xml = postprocess_model_description(probe_raw_xml, **_meta(probe_class))
    _, svs = _variables(xml)
    assert svs["nav_m"].find("Real").get("start") == "NaN"
    assert _fmpy_problems(xml, tmp_path) == []


def test_output_with_initial_exact_is_not_an_initial_unknown(probe_raw_xml, probe_class, tmp_path):
    root = ET.fromstring(probe_raw_xml)
    count = root.find("ModelVariables/ScalarVariable[@name='count']")
    count.set("initial", "exact")
    count.find("Integer").set("start", "0")
    xml = postprocess_model_description(ET.tostring(root), **_meta(probe_class))
    assert "count" not in _structure(xml, "InitialUnknowns")
    assert "count" in _structure(xml, "Outputs")
    assert _fmpy_problems(xml, tmp_path) == []


@pytest.mark.parametrize("edit, message", [
    (lambda u, d, b: u.pop("z_m"), "Real variable 'z_m' (output) has no unit"),
    (lambda u, d, b: u.pop("gain"), "Real variable 'gain' (parameter) has no unit"),
    (lambda u, d, b: u.update(cmd_id="1"), "'cmd_id' a unit, but it is Integer"),
    (lambda u, d, b: u.update(nosuch="m"), "units name 'nosuch'"),
    (lambda u, d, b: u.update(y_m="furlong"), "unknown symbol 'furlong'"),
    (lambda u, d, b: d.update(y_m=["u_m", "w_m"]), "dependencies['y_m'] name unknown input 'w_m'"),
    (lambda u, d, b: d.update(y_m=["gain"]), "name 'gain', which is not an input (causality=parameter)"),
    (lambda u, d, b: d.pop("flag"), "output 'flag' has no entry in the dependencies"),
    (lambda u, d, b: d.update(u_m=[]), "name 'u_m', which is not an output"),
    (lambda u, d, b: b.update(label=(0.0, 1.0)), "bounds given for 'label', which is String"),
    (lambda u, d, b: b.update(gain=(5.0, 10.0)), "variable 'gain': start 2 outside [5.0, 10.0]"),
])
def test_postprocess_rejects_incomplete_metadata(probe_raw_xml, probe_class, edit, message):
    meta = _meta(probe_class)
    units, deps, bounds = dict(meta["units"]), {k: list(v) for k, v in meta["dependencies"].items()}, dict(meta["bounds"])
    edit(units, deps, bounds)
    with pytest.raises(ModelDescriptionError) as excinfo:
        postprocess_model_description(probe_raw_xml, units=units, dependencies=deps, bounds=bounds)
    assert message in str(excinfo.value)


@pytest.mark.parametrize("unit, expected", [
    ("m", ({"m": 1}, 1.0)),
    ("1", ({}, 1.0)),
    ("m2", ({"m": 2}, 1.0)),
    ("N", ({"kg": 1, "m": 1, "s": -2}, 1.0)),
    ("m3/s2", ({"m": 3, "s": -2}, 1.0)),
    ("kg.m2", ({"kg": 1, "m": 2}, 1.0)),
    ("deg/s", ({"rad": 1, "s": -1}, 3.141592653589793 / 180)),
    ("1/s", ({"s": -1}, 1.0)),
])
def test_parse_unit(unit, expected):
    assert model_description.parse_unit(unit) == expected


# --------------------------------------------------------------------------- probe: a real build

@pytest.fixture(scope="module")
def probe_copy(tmp_path_factory) -> FmuSpec:
    """The probe package copied to a scratch source root, so a test may edit it."""
    root = tmp_path_factory.mktemp("probe-src")
    shutil.copytree(DATA / PROBE.package, root / PROBE.package,
                    ignore=shutil.ignore_patterns("__pycache__"))
    return FmuSpec(**{**PROBE.__dict__, "source_root": root})


@pytest.fixture(scope="module")
def probe_fmu(probe_copy, tmp_path_factory) -> Path:
    return ensure_built(probe_copy, fmu_dir=tmp_path_factory.mktemp("probe-fmus"))


@pytest.mark.fmu
def test_probe_fmu_is_valid(probe_fmu):
    assert validate_fmu(probe_fmu) == []


def test_probe_fmu_contents(probe_fmu):
    with zipfile.ZipFile(probe_fmu) as zf:
        names = set(zf.namelist())
        assert zf.read("resources/requirements.txt").decode().split() == ["numpy"]
    bundled = {n for n in names if n.startswith("resources/tbuild_probe_fmu/")}
    assert bundled == {f"resources/tbuild_probe_fmu/{f}"
                       for f in ("__init__.py", "model.py", "tbuild_probe_slave.py")}
    shared = {n[len("resources/fmu_support/"):] for n in names if n.startswith("resources/fmu_support/")}
    assert shared == {p.name for p in build.shared_files()}
    assert not any("__pycache__" in n or n.endswith(".pyc") for n in names)


def test_probe_fmu_runs_bundled_code(probe_fmu, tmp_path):
    """Simulated through fmpy in a fresh interpreter that cannot see tests/data: y = gain*u + offset."""
    script = textwrap.dedent(f"""
        import json, sys
        from fmpy import simulate_fmu
        r = simulate_fmu({str(probe_fmu)!r}, stop_time=20.0, output_interval=10.0,
                         start_values={{"gain": 3.0, "offset_m": 0.5, "u_m": 2.0, "v_m_s": 0.25}},
                         output=["y_m", "z_m", "count"])
        print(json.dumps({{"y": r["y_m"].tolist(), "z": r["z_m"].tolist(), "count": r["count"].tolist(),
                          "module": sys.modules["tbuild_probe_fmu"].__file__}}))
    """)
    proc = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["y"][-1] == pytest.approx(3.0 * 2.0 + 0.5)     # model.step: gain*u + offset
    assert out["z"][-1] == pytest.approx(0.25 * 20.0)         # integral of v over 20 s
    assert out["count"][-1] == 2                               # two 10 s steps
    assert "/resources/tbuild_probe_fmu/" in out["module"], out["module"]


@pytest.mark.fmu
def test_ensure_built_rebuilds_only_when_stale(probe_copy, probe_fmu):
    fmu_dir = probe_fmu.parent
    stamp = build.stamp_path("probe", fmu_dir)
    first = json.loads(stamp.read_text())
    assert build.stale_reason(probe_copy, fmu_dir) is None
    assert ensure_built(probe_copy, fmu_dir=fmu_dir) == probe_fmu
    assert json.loads(stamp.read_text()) == first                       # not rebuilt

    model = probe_copy.package_dir / "model.py"
    model.write_text(model.read_text() + "\n# edited\n")
    assert "changed" in build.stale_reason(probe_copy, fmu_dir)
    ensure_built(probe_copy, fmu_dir=fmu_dir)
    second = json.loads(stamp.read_text())
    assert second["sources_sha256"] != first["sources_sha256"]
    assert second["fmu_sha256"] == build._file_sha256(probe_fmu)
    with zipfile.ZipFile(probe_fmu) as zf:
        assert b"# edited" in zf.read("resources/tbuild_probe_fmu/model.py")

    probe_fmu.write_bytes(probe_fmu.read_bytes() + b"tampered")
    assert "changed after it was built" in build.stale_reason(probe_copy, fmu_dir)


def test_build_fails_clearly_without_slave(tmp_path):
    spec = FmuSpec("ghost", "ghost_fmu", "ghost_slave", "Ghost", source_root=tmp_path)
    (tmp_path / "ghost_fmu").mkdir()
    with pytest.raises(BuildError, match=r"ghost: slave module .*ghost_slave.py does not exist"):
        ensure_built(spec, fmu_dir=tmp_path / "fmus")


def test_self_contained_package_may_not_import_the_project(tmp_path, probe_copy):
    root = tmp_path / "src"
    shutil.copytree(probe_copy.package_dir, root / PROBE.package)
    (root / PROBE.package / "leak.py").write_text("from orbit_fmu import config\n")
    spec = FmuSpec(**{**PROBE.__dict__, "source_root": root})
    with pytest.raises(BuildError, match=r"leak.py:1 imports orbit_fmu"):
        build.build_fmu(spec, fmu_dir=tmp_path / "fmus")


def test_validate_fmu_reports_problems(probe_fmu, tmp_path):
    """validate_fmu is not a rubber stamp: an output missing from ModelStructure is caught by both tools."""
    with zipfile.ZipFile(probe_fmu) as zf:
        root = ET.fromstring(zf.read("modelDescription.xml"))
    outputs = root.find("ModelStructure/Outputs")
    outputs.remove(outputs[0])
    broken = tmp_path / "broken.fmu"
    build._rewrite_zip(probe_fmu, broken, {"modelDescription.xml": ET.tostring(root)})
    problems = validate_fmu(broken)
    assert any(p.startswith("fmpy validate:") for p in problems), problems
    assert any(p.startswith("fmutool -check:") and "y_m" in p for p in problems), problems


def test_cli(capsys):
    with pytest.raises(SystemExit) as excinfo:
        taff_main(["--help"])
    assert excinfo.value.code == 0
    assert "build" in capsys.readouterr().out
    assert taff_main(["build", "nosuch"]) == 2
    assert "unknown FMU 'nosuch'" in capsys.readouterr().err
    assert taff_main([]) == 2


# --------------------------------------------------------------------------- the three real FMUs

def _slave_class(name: str):
    spec = build.UNITS[name]
    return getattr(importlib.import_module(f"{spec.package}.{spec.slave_module}"), spec.slave_class)


@pytest.mark.fmu
@pytest.mark.parametrize("name", list(build.UNITS))
def test_fmu_validates(built_fmu, name):
    """fmpy validate and fmutool -check, as in docs/build.md."""
    assert validate_fmu(built_fmu(name)) == []


@pytest.mark.fmu
@pytest.mark.parametrize("name", list(build.UNITS))
def test_fmu_declares_units_dependencies_and_bounds(built_fmu, name):
    info = read_model_structure(built_fmu(name))
    interface = _slave_class(name).INTERFACE
    assert list(info) == [v.name for v in interface]
    units = interface.units()
    reals = {n for n, v in info.items() if v["type"] == "Real"}
    assert {n: v["unit"] for n, v in info.items() if n in reals} == {n: units[n] for n in reals}
    assert all(v["unit"] is None for n, v in info.items() if n not in reals)
    outputs = {n for n, v in info.items() if v["causality"] == "output"}
    assert outputs, f"{name} has no outputs"
    assert {n: set(info[n]["dependencies"]) for n in outputs} == {
        n: set(deps) for n, deps in interface.dependencies().items()}
    bounds = {n: (v["min"], v["max"]) for n, v in info.items() if (v["min"], v["max"]) != (None, None)}
    assert bounds == interface.bounds()
    assert all(info[n]["initial_dependencies"] is not None for n in outputs)  # exact-initial outputs aside


_TAFF_RESOURCES = {"taff_fmu", "fmu_support", "taff_slave.py", "pythonfmu", "slavemodule.txt", "requirements.txt"}


@pytest.mark.fmu
def test_taff_fmu_is_self_contained(built_fmu):
    with zipfile.ZipFile(built_fmu("taff")) as zf:
        names = zf.namelist()
        requirements = zf.read("resources/requirements.txt").decode().split()
    top = {n.split("/")[1] for n in names if n.startswith("resources/")}
    assert top == _TAFF_RESOURCES
    assert [r for r in requirements if r.split(">")[0].split("=")[0] == "numpy"], requirements
    bundled = {n[len("resources/taff_fmu/"):] for n in names if n.startswith("resources/taff_fmu/")}
    assert bundled == {p.relative_to(build.UNITS["taff"].package_dir).as_posix()
                       for p in build.package_files(build.UNITS["taff"])}


@pytest.mark.fmu
def test_taff_fmu_runs_without_the_project(built_fmu, tmp_path):
    """Instantiate and step taff.fmu in an interpreter that cannot import any project package."""
    script = textwrap.dedent(f"""
        import json, sys
        sys.meta_path[:] = [f for f in sys.meta_path if "__editable__" not in type(f).__module__
                            and "__editable__" not in getattr(f, "__name__", "")]
        # drop the source tree, but not a virtualenv that lives inside it (as in CI's clone)
        sys.path[:] = [p for p in sys.path if p and not (p.startswith({str(build.REPO_ROOT)!r}) and "site-packages" not in p)]
        class Block:
            def find_spec(self, name, path=None, target=None):
                if name.split(".")[0] in ("orbit_fmu", "gnss_fmu", "master"):
                    raise ImportError("project package " + name + " imported by taff.fmu")
        sys.meta_path.insert(0, Block())
        from fmpy import simulate_fmu
        r = simulate_fmu({str(built_fmu("taff"))!r}, stop_time=20.0, output_interval=10.0)
        print(json.dumps({{"module": sys.modules["taff_fmu"].__file__, "shared": sys.modules["fmu_support"].__file__, "rows": len(r)}}))
    """)
    proc = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, capture_output=True, text=True,
                          timeout=300, env={k: v for k, v in __import__("os").environ.items()
                                            if k != "PYTHONPATH"})
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert "/resources/taff_fmu/" in out["module"], out["module"]
    assert "/resources/fmu_support/" in out["shared"], out["shared"]
