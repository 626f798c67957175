"""Build the three FMUs of the testbed (``taff build``) and keep them up to date.

Each unit package holds one pythonfmu slave class; this module turns it into
``fmus/<name>.fmu`` in four steps:

1. **build** with pythonfmu 0.7 in a subprocess of its own (pythonfmu imports the
   slave module and edits ``sys.path`` while it builds).  The same subprocess
   reads the slave class's ``FMU_UNITS`` and ``FMU_DEPENDENCIES`` attributes.
2. **post-process** ``modelDescription.xml`` (pythonfmu writes neither units nor
   dependencies nor ``InitialUnknowns``, so its FMUs fail ``fmpy validate`` and
   look all-feedthrough to a master): add ``UnitDefinitions`` and ``unit=`` on
   every Real variable, and rewrite ``ModelStructure`` per FMI 2.0 sec. 2.2.8:
   ``Outputs`` with ``dependencies`` (1-based ``ScalarVariable`` indices of the
   inputs each output depends on directly) and ``InitialUnknowns``.
   Then the FMU's ``binaries/linux64/<modelIdentifier>.so`` becomes the project's native loader
   (``master/native_loader.py``), with pythonfmu's binary packed unchanged beside it.
3. **validate** with ``fmpy validate`` and ``fmutool -check``.
4. **install** into ``fmus/`` beside a stamp ``fmus/.build-<name>.json`` holding a
   content hash of the sources, so :func:`ensure_built` rebuilds only when stale.

The registry :data:`UNITS` is the one place that says which package becomes which FMU.

Example::

    from master.build import ensure_built, validate_fmu
    path = ensure_built("taff")          # builds only if a source changed
    assert validate_fmu(path) == []
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import fcntl
import hashlib
import importlib
import importlib.util
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
import zipfile
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from xml.etree import ElementTree as ET

from master import native_loader

REPO_ROOT = Path(__file__).resolve().parents[1]
"""The repository root: parent of the unit packages and of ``fmus/``."""

FMU_DIR = REPO_ROOT / "fmus"
"""Where the built FMUs go (``*.fmu`` and the stamps are gitignored build products)."""

BUILD_TIMEOUT_S = 600.0
"""Upper bound on one pythonfmu build subprocess, s."""

FMUTOOL_TIMEOUT_S = 120.0
"""Upper bound on one ``fmutool -check`` subprocess, s."""

PROJECT_PACKAGES = ("orbit_fmu", "gnss_fmu", "taff_fmu", "master")
"""Top-level packages of this project (pyproject.toml); a self-contained FMU bundles only its own."""


@dataclass(frozen=True)
class FmuSpec:
    """What to build: one unit package and its pythonfmu slave class.

    ``package`` lives in ``source_root``; the slave is ``<package>/<slave_module>.py``.
    The whole package is bundled into the FMU's ``resources/`` (pythonfmu puts that
    folder first on ``sys.path`` when the FMU is instantiated).  A ``self_contained``
    unit must not import any other package of this project (checked at build time),
    and gets ``resources/requirements.txt`` listing ``requirements``.
    """

    name: str
    package: str
    slave_module: str
    slave_class: str
    source_root: Path = REPO_ROOT
    self_contained: bool = False
    requirements: tuple[str, ...] = ()

    @property
    def package_dir(self) -> Path:
        return self.source_root / self.package

    @property
    def slave_file(self) -> Path:
        return self.package_dir / f"{self.slave_module}.py"

    def to_json(self) -> dict:
        d = dataclasses.asdict(self)
        d["source_root"] = str(self.source_root)
        d["requirements"] = list(self.requirements)
        return d

    @classmethod
    def from_json(cls, d: Mapping) -> FmuSpec:
        return cls(**{**d, "source_root": Path(d["source_root"]), "requirements": tuple(d["requirements"])})


UNITS: dict[str, FmuSpec] = {
    spec.name: spec
    for spec in (
        FmuSpec("orbit", "orbit_fmu", "orbit_slave", "Orbit"),
        FmuSpec("gnss", "gnss_fmu", "gnss_slave", "Gnss"),
        FmuSpec("taff", "taff_fmu", "taff_slave", "Taff", self_contained=True, requirements=("numpy>=1.24",)),
    )
}
"""The registry: FMU name -> what it is built from. ``fmus/<name>.fmu`` for each."""


class BuildError(RuntimeError):
    """An FMU could not be built; the message names the unit and what to fix."""


# --------------------------------------------------------------------------- sources and staleness

_SKIP_DIRS = {"__pycache__", ".pytest_cache", ".mypy_cache"}
_SKIP_SUFFIXES = {".pyc", ".pyo", ".fmu"}


def package_files(spec: FmuSpec) -> list[Path]:
    """The files of ``spec``'s package that go into the FMU (sorted; no caches, no byte code)."""
    if not spec.package_dir.is_dir():
        raise BuildError(f"{spec.name}: package directory {spec.package_dir} does not exist")
    files = []
    for path in sorted(spec.package_dir.rglob("*")):
        rel = path.relative_to(spec.package_dir)
        if path.is_file() and not (_SKIP_DIRS & set(rel.parts)) and path.suffix not in _SKIP_SUFFIXES:
            files.append(path)
    return files


def sources_hash(spec: FmuSpec) -> str:
    """SHA-256 over the package files (names and contents), this build script and the spec."""
    h = hashlib.sha256()
    h.update(json.dumps({**spec.to_json(), "source_root": ""}, sort_keys=True).encode())
    h.update(_pythonfmu_version().encode())
    for path in package_files(spec):
        h.update(path.relative_to(spec.package_dir).as_posix().encode() + b"\0")
        h.update(hashlib.sha256(path.read_bytes()).digest())
    h.update(b"build.py\0" + hashlib.sha256(Path(__file__).read_bytes()).digest())
    h.update(b"native_loader\0" + native_loader.hash_inputs())  # issue 12: the loader's source, its build
    return h.hexdigest()


def _pythonfmu_version() -> str:
    from importlib.metadata import version

    return version("pythonfmu")


def _file_sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def fmu_path(name: str, fmu_dir: Path = FMU_DIR) -> Path:
    return fmu_dir / f"{name}.fmu"


def stamp_path(name: str, fmu_dir: Path = FMU_DIR) -> Path:
    return fmu_dir / f".build-{name}.json"


def stale_reason(spec: FmuSpec, fmu_dir: Path = FMU_DIR) -> str | None:
    """Why ``spec``'s FMU must be rebuilt, or None when it is up to date."""
    fmu, stamp = fmu_path(spec.name, fmu_dir), stamp_path(spec.name, fmu_dir)
    if not fmu.is_file():
        return f"{fmu} does not exist"
    try:
        recorded = json.loads(stamp.read_text())
    except (OSError, ValueError):
        return f"no readable build stamp {stamp}"
    if recorded.get("fmu_sha256") != _file_sha256(fmu):
        return f"{fmu} was changed after it was built"
    if recorded.get("sources_sha256") != sources_hash(spec):
        return f"sources of {spec.package} (or master/build.py, the native loader) changed"
    return None


# --------------------------------------------------------------------------- public entry points

def resolve(unit: str | FmuSpec) -> FmuSpec:
    if isinstance(unit, FmuSpec):
        return unit
    try:
        return UNITS[unit]
    except KeyError:
        raise BuildError(f"unknown FMU {unit!r}; known: {', '.join(UNITS)}") from None


def ensure_built(unit: str | FmuSpec, *, force: bool = False, fmu_dir: Path | None = None,
                 log=None) -> Path:
    """Path of the up-to-date FMU of ``unit`` (a name of :data:`UNITS` or a spec), building it if stale.

    Safe against concurrent callers (a lock file per FMU in ``fmu_dir``).  Raises
    :class:`BuildError` when the slave is missing, pythonfmu fails, the metadata is
    incomplete or the result does not validate.
    """
    spec = resolve(unit)
    fmu_dir = Path(fmu_dir) if fmu_dir is not None else FMU_DIR
    fmu_dir.mkdir(parents=True, exist_ok=True)
    with open(fmu_dir / f".build-{spec.name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        reason = "forced" if force else stale_reason(spec, fmu_dir)
        if reason is None:
            return fmu_path(spec.name, fmu_dir)
        if log:
            log(f"building {fmu_path(spec.name, fmu_dir)}: {reason}")
        return build_fmu(spec, fmu_dir=fmu_dir, log=log)


def build_fmu(spec: FmuSpec, *, fmu_dir: Path = FMU_DIR, log=None) -> Path:
    """Build, post-process, validate and install ``spec``'s FMU unconditionally; return its path."""
    if not spec.slave_file.is_file():
        raise BuildError(f"{spec.name}: slave module {spec.slave_file} does not exist (yet)")
    t0 = time.monotonic()
    digest = sources_hash(spec)
    if spec.self_contained:
        _check_self_contained(spec)
    with tempfile.TemporaryDirectory(prefix=f"taff-build-{spec.name}-") as tmp:
        tmp = Path(tmp)
        meta = _run_worker(spec, tmp)
        built = Path(meta["fmu"])
        with zipfile.ZipFile(built) as zf:
            xml = zf.read("modelDescription.xml")
        try:
            new_xml = postprocess_model_description(xml, units=meta["units"], dependencies=meta["dependencies"])
        except BuildError as e:
            raise BuildError(f"{spec.name} ({spec.slave_file.relative_to(spec.source_root)}, "
                             f"class {spec.slave_class}): {e}") from None
        final_tmp = tmp / f"{spec.name}.fmu"
        _rewrite_zip(built, final_tmp, {"modelDescription.xml": new_xml})
        # --- issue 12: the native loader (master/native_loader.py) becomes binaries/linux64/<id>.so
        try:
            loader_info = native_loader.install(final_tmp, package_dir=spec.package_dir, package=spec.package,
                                                work_dir=tmp)
        except native_loader.LoaderBuildError as e:
            raise BuildError(f"{spec.name}: native loader: {e}") from None
        # ---
        fmutool_ok = _fmutool_available()
        problems = validate_fmu(final_tmp, require_fmutool=False)
        if problems:
            raise BuildError(f"{spec.name}: the built FMU does not validate:\n  " + "\n  ".join(problems))
        if log and not fmutool_ok:
            log(f"{spec.name}: fmutool -check not run (fmu-manipulation-toolbox is not installed; "
                "pip install -e '.[test]')")
        fmu_dir.mkdir(parents=True, exist_ok=True)
        target = fmu_path(spec.name, fmu_dir)
        stamp = stamp_path(spec.name, fmu_dir)
        stamp.unlink(missing_ok=True)
        shutil.copyfile(final_tmp, target.with_suffix(".fmu.part"))
        os.replace(target.with_suffix(".fmu.part"), target)
    stamp.write_text(json.dumps({
        "name": spec.name,
        "package": spec.package,
        "slave": f"{spec.package}/{spec.slave_module}.py:{spec.slave_class}",
        "sources_sha256": digest,
        "fmu_sha256": _file_sha256(target),
        "pythonfmu": _pythonfmu_version(),
        "fmutool_checked": fmutool_ok,
        "native_loader": loader_info,
        "built_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }, indent=2) + "\n")
    if log:
        checks = "fmpy validate and fmutool -check" if fmutool_ok else "fmpy validate"
        log(f"built {target} in {time.monotonic() - t0:.1f} s; passes {checks}")
    return target


def build_all(names: Sequence[str] = (), *, force: bool = False, log=None) -> dict[str, Path]:
    """``taff build``: ensure each named FMU (all of :data:`UNITS` when none) is built."""
    return {name: ensure_built(name, force=force, log=log) for name in (names or tuple(UNITS))}


# --------------------------------------------------------------------------- build subprocess

def _run_worker(spec: FmuSpec, tmp: Path) -> dict:
    """Run pythonfmu in a fresh interpreter; return ``{"fmu", "units", "dependencies"}``."""
    request, result = tmp / "request.json", tmp / "result.json"
    request.write_text(json.dumps({"spec": spec.to_json(), "out_dir": str(tmp / "out")}))
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(
        [str(spec.source_root), str(REPO_ROOT)] + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else []))
    env["PYTHONDONTWRITEBYTECODE"] = "1"
    cmd = [sys.executable, "-m", "master.build", "--worker", str(request), str(result)]
    try:
        proc = subprocess.run(cmd, cwd=tmp, env=env, capture_output=True, text=True, timeout=BUILD_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        raise BuildError(f"{spec.name}: pythonfmu build took longer than {BUILD_TIMEOUT_S:.0f} s") from None
    if proc.returncode != 0 or not result.is_file():
        lines = (proc.stderr or proc.stdout).strip().splitlines() or ["(no output)"]
        tail = "\n    ".join(lines[-20:])
        raise BuildError(f"{spec.name}: building {spec.slave_file} with pythonfmu failed "
                         f"(exit {proc.returncode}): {lines[-1]}\n  last lines of its output:\n    {tail}")
    return json.loads(result.read_text())


def _worker(request_file: Path, result_file: Path) -> None:
    """Body of the build subprocess: read the slave's metadata, stage the package, run pythonfmu."""
    request = json.loads(Path(request_file).read_text())
    spec = FmuSpec.from_json(request["spec"])
    out_dir = Path(request["out_dir"])
    sys.path.insert(0, str(spec.source_root))
    units, dependencies = read_slave_metadata(spec)

    from pythonfmu.builder import FmuBuilder

    stage = out_dir / "stage"
    staged_pkg = stage / spec.package
    for src in package_files(spec):
        dst = staged_pkg / src.relative_to(spec.package_dir)
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(src, dst)
    project_files = [staged_pkg]
    if spec.requirements:
        req = stage / "requirements.txt"
        req.write_text("".join(f"{r}\n" for r in spec.requirements))
        project_files.append(req)
    # get/set and serialize FMU state: each slave saves its whole internal state (issue 7, checkpoints)
    fmu = FmuBuilder.build_FMU(spec.slave_file, dest=out_dir / f"{spec.name}.fmu", project_files=project_files,
                               canGetAndSetFMUstate="true", canSerializeFMUstate="true")
    Path(result_file).write_text(json.dumps({"fmu": str(fmu), "units": units, "dependencies": dependencies}))


def read_slave_metadata(spec: FmuSpec) -> tuple[dict[str, str], dict[str, list[str]]]:
    """Import the slave class and return its ``(FMU_UNITS, FMU_DEPENDENCIES)``, type-checked."""
    module_name = f"{spec.package}.{spec.slave_module}"
    module = importlib.import_module(module_name)
    cls = getattr(module, spec.slave_class, None)
    if cls is None:
        raise BuildError(f"{spec.name}: {module_name} has no class {spec.slave_class}")
    where = f"{spec.name}: {module_name}.{spec.slave_class}"
    units = getattr(cls, "FMU_UNITS", None)
    deps = getattr(cls, "FMU_DEPENDENCIES", None)
    if not isinstance(units, Mapping) or not all(isinstance(k, str) and isinstance(v, str) for k, v in units.items()):
        raise BuildError(f"{where}.FMU_UNITS must be a dict {{variable name: unit string}}, got {units!r:.200}")
    if not isinstance(deps, Mapping) or not all(
            isinstance(k, str) and isinstance(v, (list, tuple)) and all(isinstance(i, str) for i in v)
            for k, v in deps.items()):
        raise BuildError(f"{where}.FMU_DEPENDENCIES must be a dict {{output name: [input names]}}, "
                         f"got {deps!r:.200}")
    return dict(units), {k: list(v) for k, v in deps.items()}


def _check_self_contained(spec: FmuSpec) -> None:
    """Fail if a self-contained package imports another package of this project."""
    others = set(PROJECT_PACKAGES) - {spec.package}
    offenders = []
    for path in package_files(spec):
        if path.suffix != ".py":
            continue
        tree = ast.parse(path.read_bytes(), filename=str(path))
        for node in ast.walk(tree):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            for name in names:
                if name.split(".")[0] in others:
                    offenders.append(f"{path.relative_to(spec.source_root)}:{node.lineno} imports {name}")
    if offenders:
        raise BuildError(f"{spec.name}: {spec.package} must be self-contained (its FMU carries only its own "
                         "package) but:\n  " + "\n  ".join(offenders))


def _rewrite_zip(src: Path, dst: Path, replace: Mapping[str, bytes]) -> None:
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            data = replace.get(item.filename)
            zout.writestr(item.filename, data if data is not None else zin.read(item.filename),
                          compress_type=zipfile.ZIP_DEFLATED)


# --------------------------------------------------------------------------- units

_BASE_UNITS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
"""The exponents of an FMI 2.0 ``BaseUnit`` (fmi2Unit.xsd), in schema order."""

_UNIT_SYMBOLS: dict[str, tuple[dict[str, int], float]] = {
    **{b: ({b: 1}, 1.0) for b in _BASE_UNITS},
    "g": ({"kg": 1}, 1e-3),
    "km": ({"m": 1}, 1e3),
    "N": ({"kg": 1, "m": 1, "s": -2}, 1.0),
    "J": ({"kg": 1, "m": 2, "s": -2}, 1.0),
    "W": ({"kg": 1, "m": 2, "s": -3}, 1.0),
    "Pa": ({"kg": 1, "m": -1, "s": -2}, 1.0),
    "Hz": ({"s": -1}, 1.0),
    "deg": ({"rad": 1}, 0.017453292519943295),
}
"""Unit symbols a unit string may be built from: base-unit exponents and factor to SI."""

_TOKEN = re.compile(r"^([A-Za-z]+)(-?\d+)?$")


def parse_unit(unit: str) -> tuple[dict[str, int], float]:
    """Base-unit exponents and factor of a unit string like ``"m/s2"``, ``"kg.m2"``, ``"deg"`` or ``"1"``.

    Grammar: ``numerator[/denominator]``, each a ``.``- or ``*``-separated product of
    symbols with optional integer exponents (``m2``, ``s-1``); ``"1"`` is dimensionless.

    >>> parse_unit("m/s2")
    ({'m': 1, 's': -2}, 1.0)
    """
    parts = unit.split("/")
    if not unit or len(parts) > 2:
        raise ValueError(f"cannot parse unit {unit!r}")
    exps: dict[str, int] = {}
    factor = 1.0
    for sign, part in zip((1, -1), parts):
        if part == "1":
            continue
        for token in re.split(r"[.*]", part):
            m = _TOKEN.match(token)
            if not m or m.group(1) not in _UNIT_SYMBOLS:
                raise ValueError(f"cannot parse unit {unit!r}: unknown symbol {token!r} "
                                 f"(known: {', '.join(_UNIT_SYMBOLS)}, or '1')")
            power = sign * int(m.group(2) or 1)
            base, f = _UNIT_SYMBOLS[m.group(1)]
            factor *= f ** power
            for b, e in base.items():
                exps[b] = exps.get(b, 0) + e * power
    return {b: exps[b] for b in _BASE_UNITS if exps.get(b)}, factor


# --------------------------------------------------------------------------- modelDescription.xml

_DEFAULT_VARIABILITY = "continuous"

_XS_DOUBLE_SPECIALS = {"nan": "NaN", "inf": "INF", "+inf": "INF", "-inf": "-INF"}
"""pythonfmu writes Python's ``nan``/``inf``; XML Schema's xs:double spells them ``NaN``/``INF``/``-INF``."""


def _effective_initial(causality: str, variability: str, initial: str | None) -> str | None:
    """FMI 2.0 sec. 2.2.7: the ``initial`` a variable has when the attribute is absent."""
    if initial is not None:
        return initial
    if causality in ("parameter",) or variability == "constant":
        return "exact"
    if causality in ("calculatedParameter", "output", "local"):
        return "calculated"
    return None  # input, independent


def postprocess_model_description(xml: bytes, *, units: Mapping[str, str],
                                  dependencies: Mapping[str, Sequence[str]]) -> bytes:
    """Add units, output dependencies and InitialUnknowns to a pythonfmu ``modelDescription.xml``.

    - Real ``start``/``min``/``max``/``nominal`` written by Python as ``nan``/``inf``/``-inf``
      are respelled ``NaN``/``INF``/``-INF`` (xs:double; pythonfmu 0.7 writes ``f"{x:.16g}"``);
    - every Real variable gets ``unit=`` from ``units`` (one ``UnitDefinitions/Unit`` per
      distinct unit, with its ``BaseUnit``); a Real variable without a unit, a unit for a
      variable that does not exist or is not Real, or an unparsable unit is an error;
    - ``ModelStructure/Outputs`` lists every output (index order) with ``dependencies`` =
      the sorted 1-based ``ScalarVariable`` indices of ``dependencies[output]`` (FMI 2.0
      sec. 2.2.8: at communication points the knowns of a co-simulation FMU are its
      inputs); every output needs an entry and every entry must name inputs;
    - ``ModelStructure/InitialUnknowns`` lists, in index order, the outputs whose
      ``initial`` is ``approx``/``calculated`` and the calculated parameters.  Their
      knowns in Initialization Mode are inputs and variables with ``initial="exact"``:
      an output is declared to depend on its direct inputs and (conservatively) on
      every parameter; a calculated parameter on every parameter.

    All problems are collected and raised together as one :class:`BuildError`.
    """
    root = ET.fromstring(xml)
    if root.get("fmiVersion") != "2.0":
        raise BuildError(f"expected an FMI 2.0 modelDescription.xml, got fmiVersion={root.get('fmiVersion')!r}")
    model_variables = root.find("ModelVariables")
    svs = model_variables.findall("ScalarVariable") if model_variables is not None else []
    index = {sv.get("name"): i + 1 for i, sv in enumerate(svs)}
    by_name = {sv.get("name"): sv for sv in svs}

    def type_elem(sv):
        return next(iter(sv))

    def causality(sv):
        return sv.get("causality", "local")

    problems: list[str] = []

    # units
    for name, unit in units.items():
        if name not in by_name:
            problems.append(f"FMU_UNITS names {name!r}, which is not a variable of the FMU")
        elif type_elem(by_name[name]).tag != "Real":
            problems.append(f"FMU_UNITS gives {name!r} a unit, but it is {type_elem(by_name[name]).tag} "
                            "(only Real variables carry a unit in FMI 2.0)")
    unit_defs: dict[str, tuple[dict[str, int], float]] = {}
    for sv in svs:
        name = sv.get("name")
        if type_elem(sv).tag != "Real":
            continue
        if name not in units:
            problems.append(f"Real variable {name!r} ({causality(sv)}) has no unit in FMU_UNITS "
                            "(use '1' for a dimensionless quantity)")
            continue
        try:
            unit_defs[units[name]] = parse_unit(units[name])
        except ValueError as e:
            problems.append(f"variable {name!r}: {e}")

    # dependencies
    outputs = [sv for sv in svs if causality(sv) == "output"]
    for name, deps in dependencies.items():
        if name not in by_name:
            problems.append(f"FMU_DEPENDENCIES names {name!r}, which is not a variable of the FMU")
        elif causality(by_name[name]) != "output":
            problems.append(f"FMU_DEPENDENCIES names {name!r}, which is not an output "
                            f"(causality={causality(by_name[name])})")
        for dep in deps:
            if dep not in by_name:
                problems.append(f"FMU_DEPENDENCIES[{name!r}] names unknown input {dep!r}")
            elif causality(by_name[dep]) != "input":
                problems.append(f"FMU_DEPENDENCIES[{name!r}] names {dep!r}, which is not an input "
                                f"(causality={causality(by_name[dep])})")
    for sv in outputs:
        if sv.get("name") not in dependencies:
            problems.append(f"output {sv.get('name')!r} has no entry in FMU_DEPENDENCIES "
                            "(use [] for an output that depends on no input directly)")
    if problems:
        raise BuildError("modelDescription.xml post-processing failed:\n  " + "\n  ".join(problems))

    # apply: unit attributes, xs:double spellings, UnitDefinitions (after ModelExchange/CoSimulation)
    for sv in svs:
        if type_elem(sv).tag == "Real":
            real = type_elem(sv)
            real.set("unit", units[sv.get("name")])
            for attr in ("start", "min", "max", "nominal"):
                if real.get(attr) is not None:
                    real.set(attr, _XS_DOUBLE_SPECIALS.get(real.get(attr).lower(), real.get(attr)))
    for old in root.findall("UnitDefinitions"):
        root.remove(old)
    if unit_defs:
        unit_defs_elem = ET.Element("UnitDefinitions")
        for unit in sorted(unit_defs):
            exps, factor = unit_defs[unit]
            attrib = {b: str(e) for b, e in exps.items()}
            if factor != 1.0:
                attrib["factor"] = repr(factor)
            ET.SubElement(ET.SubElement(unit_defs_elem, "Unit", name=unit), "BaseUnit", attrib)
        position = max((i + 1 for i, child in enumerate(root) if child.tag in ("ModelExchange", "CoSimulation")),
                       default=0)
        root.insert(position, unit_defs_elem)

    # ModelStructure
    parameters = [index[sv.get("name")] for sv in svs if causality(sv) == "parameter"]
    for old in root.findall("ModelStructure"):
        root.remove(old)
    structure = ET.SubElement(root, "ModelStructure")
    if outputs:
        outputs_elem = ET.SubElement(structure, "Outputs")
        for sv in outputs:
            deps = sorted({index[d] for d in dependencies[sv.get("name")]})
            ET.SubElement(outputs_elem, "Unknown", index=str(index[sv.get("name")]),
                          dependencies=" ".join(map(str, deps)))
    initial_unknowns = []
    for sv in svs:
        cz = causality(sv)
        init = _effective_initial(cz, sv.get("variability", _DEFAULT_VARIABILITY), sv.get("initial"))
        if cz == "output" and init in ("approx", "calculated"):
            deps = sorted({index[d] for d in dependencies[sv.get("name")]} | set(parameters))
        elif cz == "calculatedParameter":
            deps = sorted(parameters)
        else:
            continue
        initial_unknowns.append((index[sv.get("name")], deps))
    if initial_unknowns:
        iu_elem = ET.SubElement(structure, "InitialUnknowns")
        for i, deps in initial_unknowns:
            ET.SubElement(iu_elem, "Unknown", index=str(i), dependencies=" ".join(map(str, deps)))

    for elem in root.iter():  # re-indent from scratch
        if elem.text is not None and not elem.text.strip():
            elem.text = None
        if elem.tail is not None and not elem.tail.strip():
            elem.tail = None
    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True) + b"\n"


def read_model_structure(fmu: Path) -> dict[str, dict]:
    """Per variable name: ``{"unit", "causality", "dependencies": [names] | None}`` of a built FMU.

    Read straight from ``modelDescription.xml`` (dependencies resolved from indices to
    names), for tests and reports.
    """
    with zipfile.ZipFile(fmu) as zf:
        root = ET.fromstring(zf.read("modelDescription.xml"))
    svs = root.find("ModelVariables").findall("ScalarVariable")
    info = {sv.get("name"): {"unit": next(iter(sv)).get("unit"), "type": next(iter(sv)).tag,
                             "causality": sv.get("causality", "local"), "dependencies": None,
                             "initial_dependencies": None}
            for sv in svs}
    names = [sv.get("name") for sv in svs]
    structure = root.find("ModelStructure")
    for section, key in (("Outputs", "dependencies"), ("InitialUnknowns", "initial_dependencies")):
        for unknown in structure.findall(f"{section}/Unknown"):
            deps = unknown.get("dependencies")
            info[names[int(unknown.get("index")) - 1]][key] = (
                None if deps is None else [names[int(i) - 1] for i in deps.split()])
    return info


# --------------------------------------------------------------------------- validation

def _fmutool_available() -> bool:
    return importlib.util.find_spec("fmu_manipulation_toolbox") is not None


def validate_fmu(path: Path | str, *, require_fmutool: bool = True) -> list[str]:
    """Problems found in the FMU at ``path`` by ``fmpy validate`` and ``fmutool -check``; [] if none.

    ``fmpy validate`` checks the schema, variable names, start values, causality /
    variability / initial combinations, units and the ModelStructure (including
    InitialUnknowns).  ``fmutool -check`` (fmu-manipulation-toolbox) validates against
    the FMI 2.0 XSD and checks the standard's semantic rules.  Without the toolbox
    installed, that is itself a problem unless ``require_fmutool`` is False.
    """
    from fmpy.validation import validate_fmu as fmpy_validate

    path = Path(path)
    problems = [f"fmpy validate: {p}" for p in fmpy_validate(str(path))]
    if not _fmutool_available():
        if require_fmutool:
            problems.append("fmutool -check: fmu-manipulation-toolbox is not installed (pip install -e '.[test]')")
        return problems
    cmd = [sys.executable, "-m", "fmu_manipulation_toolbox.cli.fmutool", "-input", str(path), "-check"]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=FMUTOOL_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        return problems + [f"fmutool -check: no answer within {FMUTOOL_TIMEOUT_S:.0f} s"]
    output = (proc.stdout + proc.stderr).splitlines()
    errors = [line.strip() for line in output if re.match(r"^\s*(ERROR|FATAL|CRITICAL)", line)]
    if proc.returncode != 0:
        problems += [f"fmutool -check: {e}" for e in errors] or [
            f"fmutool -check: exit {proc.returncode}: " + " | ".join(output[-5:])]
    elif errors:
        problems += [f"fmutool -check: {e}" for e in errors]
    return problems


# --------------------------------------------------------------------------- command line

def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``taff build`` (see master/cli.py)."""
    parser.add_argument("names", nargs="*", metavar="NAME",
                        help=f"FMUs to build: {', '.join(UNITS)} (default: all)")
    parser.add_argument("--force", action="store_true", help="rebuild even if up to date")


def run_from_args(args: argparse.Namespace) -> int:
    """``taff build [--force] [NAME...]``: returns the process exit code."""
    unknown = [n for n in args.names if n not in UNITS]
    if unknown:
        print(f"taff build: unknown FMU {', '.join(map(repr, unknown))}; known: {', '.join(UNITS)}",
              file=sys.stderr)
        return 2
    log = lambda msg: print(f"taff build: {msg}", flush=True)  # noqa: E731
    failed = []
    for name in args.names or tuple(UNITS):
        try:
            path = ensure_built(name, force=args.force, log=log)
        except BuildError as e:
            print(f"taff build: FAILED {e}", file=sys.stderr, flush=True)
            failed.append(name)
            continue
        log(f"{name}: {path.relative_to(REPO_ROOT) if path.is_relative_to(REPO_ROOT) else path} up to date")
    if failed:
        print(f"taff build: {len(failed)} FMU(s) failed: {', '.join(failed)}", file=sys.stderr)
        return 1
    return 0


def _main(argv: Iterable[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["--worker"] and len(argv) == 3:
        try:
            _worker(Path(argv[1]), Path(argv[2]))
        except BuildError as e:
            print(str(e), file=sys.stderr)
            return 1
        return 0
    parser = argparse.ArgumentParser(prog="python -m master.build", description="Build the FMUs (= taff build).")
    add_arguments(parser)
    return run_from_args(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(_main())
