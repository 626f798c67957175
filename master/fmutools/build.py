"""Build the three FMUs of the testbed (``taff build``) and keep them up to date.

Each unit package holds one pythonfmu slave class with its interface (``INTERFACE``,
:mod:`fmu_support.interface`); this module turns it into ``fmus/<name>.fmu`` in four steps:

1. **build** with pythonfmu 0.7 in a subprocess of its own (pythonfmu imports the
   slave module and edits ``sys.path`` while it builds).  The same subprocess reads the
   slave class's interface: units, output dependencies and min/max of every variable.
   The unit's package and the neutral package ``fmu_support`` are bundled.
2. **post-process** ``modelDescription.xml`` (:mod:`master.fmutools.model_description`, pure): units,
   ``min``/``max``, ``ModelStructure`` per FMI 2.0 sec. 2.2.8.  Then the FMU's
   ``binaries/linux64/<modelIdentifier>.so`` becomes the project's native loader
   (``master/fmutools/native_loader.py``), with pythonfmu's binary packed unchanged beside it.
3. **validate** with ``fmpy validate`` and ``fmutool -check`` (:mod:`master.fmutools.validation`).
4. **install** into ``fmus/`` beside a stamp ``fmus/.build-<name>.json`` holding a
   content hash of what determines the FMU (the bundled packages, the post-processor, the
   build recipe :data:`RECIPE`, pythonfmu's version), so :func:`ensure_built` rebuilds only
   when stale, and not when this module's messages or command line change.

The registry :data:`UNITS` is the one place that says which package becomes which FMU.

Example::

    from master.fmutools.build import ensure_built
    from master.fmutools.validation import validate_fmu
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
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
import zipfile
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

from master import REPO_ROOT
from master.fmutools import model_description
from master.fmutools.validation import fmutool_available, validate_fmu
from master.fmutools import native_loader
from master.fmutools.model_description import ModelDescriptionError, postprocess_model_description

"""The repository root: parent of the unit packages and of ``fmus/``."""

FMU_DIR = REPO_ROOT / "fmus"
"""Where the built FMUs go (``*.fmu`` and the stamps are gitignored build products)."""

BUILD_TIMEOUT_S = 600.0
"""Upper bound on one pythonfmu build subprocess, s."""

PROJECT_PACKAGES = ("orbit_fmu", "gnss_fmu", "taff_fmu", "fmu_support", "master")
"""Top-level packages of this project (pyproject.toml)."""

SHARED_PACKAGE = "fmu_support"
"""The neutral package bundled into every FMU beside the unit's own (standard library only)."""

RECIPE = {"project_packages": [SHARED_PACKAGE], "canGetAndSetFMUstate": "true", "canSerializeFMUstate": "true"}
"""What the build subprocess does with a unit beyond its package: part of the build stamp's hash."""


@dataclass(frozen=True)
class FmuSpec:
    """What to build: one unit package and its pythonfmu slave class.

    ``package`` lives in ``source_root``; the slave is ``<package>/<slave_module>.py``.
    The whole package and :data:`SHARED_PACKAGE` are bundled into the FMU's ``resources/``
    (pythonfmu adds that folder to ``sys.path`` when the FMU is instantiated).  A
    ``self_contained`` unit must not import any other package of this project (checked at
    build time), and gets ``resources/requirements.txt`` listing ``requirements``.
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


def files_of(package_dir: Path) -> list[Path]:
    """The files under ``package_dir`` an FMU carries (sorted; no caches, no byte code, no FMUs)."""
    files = []
    for path in sorted(package_dir.rglob("*")):
        rel = path.relative_to(package_dir)
        if path.is_file() and not (_SKIP_DIRS & set(rel.parts)) and path.suffix not in _SKIP_SUFFIXES:
            files.append(path)
    return files


def package_files(spec: FmuSpec) -> list[Path]:
    """The files of ``spec``'s package that go into the FMU (sorted; no caches, no byte code)."""
    if not spec.package_dir.is_dir():
        raise BuildError(f"{spec.name}: package directory {spec.package_dir} does not exist")
    return files_of(spec.package_dir)


def shared_files() -> list[Path]:
    """The files of :data:`SHARED_PACKAGE` that go into every FMU."""
    return files_of(REPO_ROOT / SHARED_PACKAGE)


def sources_hash(spec: FmuSpec) -> str:
    """SHA-256 over what determines the FMU: the unit's and the shared package's files (names
    and contents), the modelDescription post-processor, :data:`RECIPE`, the spec and pythonfmu's
    version."""
    h = hashlib.sha256()
    h.update(json.dumps({**spec.to_json(), "source_root": "", "recipe": RECIPE}, sort_keys=True).encode())
    h.update(_pythonfmu_version().encode())
    for root, files in ((spec.package_dir, package_files(spec)), (REPO_ROOT / SHARED_PACKAGE, shared_files())):
        for path in files:
            h.update(f"{root.name}/{path.relative_to(root).as_posix()}".encode() + b"\0")
            h.update(hashlib.sha256(path.read_bytes()).digest())
    h.update(b"model_description.py\0" + hashlib.sha256(Path(model_description.__file__).read_bytes()).digest())
    h.update(b"native_loader\0" + native_loader.hash_inputs())  # the loader's source and its build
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
        return f"sources of {spec.package} (or {SHARED_PACKAGE}, master/fmutools/model_description.py, the native loader) changed"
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


def project_fmus(units: Iterable[str] | None = None, *, log=None) -> dict[str, Path]:
    """The up-to-date FMU of each of the project's ``units`` (default: all of :data:`UNITS`), built
    where stale: what the command layer hands to a run (:func:`master.engine.cosim.run_scenario`)."""
    return {name: ensure_built(name, log=log) for name in (UNITS if units is None else units)}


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
            new_xml = postprocess_model_description(xml, units=meta["units"], dependencies=meta["dependencies"],
                                                    bounds={k: tuple(v) for k, v in meta["bounds"].items()})
        except ModelDescriptionError as e:
            raise BuildError(f"{spec.name} ({spec.slave_file.relative_to(spec.source_root)}, "
                             f"class {spec.slave_class}): {e}") from None
        final_tmp = tmp / f"{spec.name}.fmu"
        _rewrite_zip(built, final_tmp, {"modelDescription.xml": new_xml})
        # the native loader (master/fmutools/native_loader.py) becomes binaries/linux64/<id>.so
        try:
            if native_loader.will_pack():
                loader_info = native_loader.install(final_tmp, package_dir=spec.package_dir, package=spec.package,
                                                    work_dir=tmp, bundled=(SHARED_PACKAGE,))
            else:
                loader_info = {"packed": False, "why": native_loader.NOT_PACKED}
                if log:
                    log(f"{spec.name}: {native_loader.NOT_PACKED}")
        except native_loader.LoaderBuildError as e:
            raise BuildError(f"{spec.name}: native loader: {e}") from None
        fmutool_ok = fmutool_available()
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


# --------------------------------------------------------------------------- build subprocess

def _run_worker(spec: FmuSpec, tmp: Path) -> dict:
    """Run pythonfmu in a fresh interpreter; return ``{"fmu", "units", "dependencies", "bounds"}``."""
    request, result = tmp / "request.json", tmp / "result.json"
    request.write_text(json.dumps({"spec": spec.to_json(), "out_dir": str(tmp / "out")}))
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(
        [str(spec.source_root), str(REPO_ROOT)] + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else []))
    env["PYTHONDONTWRITEBYTECODE"] = "1"
    cmd = [sys.executable, "-m", "master.fmutools.build", "--worker", str(request), str(result)]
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
    """Body of the build subprocess: read the slave's interface, stage the packages, run pythonfmu."""
    request = json.loads(Path(request_file).read_text())
    spec = FmuSpec.from_json(request["spec"])
    out_dir = Path(request["out_dir"])
    sys.path.insert(0, str(spec.source_root))
    metadata = read_slave_metadata(spec)

    from pythonfmu.builder import FmuBuilder

    stage = out_dir / "stage"
    project_files = []
    for package_dir, files in ((spec.package_dir, package_files(spec)), (REPO_ROOT / SHARED_PACKAGE, shared_files())):
        staged = stage / package_dir.name
        for src in files:
            dst = staged / src.relative_to(package_dir)
            dst.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dst)
        project_files.append(staged)
    if spec.requirements:
        req = stage / "requirements.txt"
        req.write_text("".join(f"{r}\n" for r in spec.requirements))
        project_files.append(req)
    # get/set and serialize FMU state: each slave saves its whole internal state (checkpoints)
    fmu = FmuBuilder.build_FMU(spec.slave_file, dest=out_dir / f"{spec.name}.fmu", project_files=project_files,
                               canGetAndSetFMUstate=RECIPE["canGetAndSetFMUstate"],
                               canSerializeFMUstate=RECIPE["canSerializeFMUstate"])
    Path(result_file).write_text(json.dumps({"fmu": str(fmu), **metadata}))


def read_slave_metadata(spec: FmuSpec) -> dict[str, dict]:
    """Import the slave class and return ``{"units", "dependencies", "bounds"}`` of its
    ``INTERFACE`` (:class:`fmu_support.interface.Interface`)."""
    from fmu_support.interface import Interface

    module_name = f"{spec.package}.{spec.slave_module}"
    module = importlib.import_module(module_name)
    cls = getattr(module, spec.slave_class, None)
    if cls is None:
        raise BuildError(f"{spec.name}: {module_name} has no class {spec.slave_class}")
    interface = getattr(cls, "INTERFACE", None)
    if not isinstance(interface, Interface):
        raise BuildError(f"{spec.name}: {module_name}.{spec.slave_class}.INTERFACE must be an "
                         f"fmu_support.interface.Interface, got {interface!r:.200}")
    return {"units": interface.units(), "dependencies": interface.dependencies(), "bounds": interface.bounds()}


def _check_self_contained(spec: FmuSpec) -> None:
    """Fail if a self-contained package imports a package of this project it does not carry."""
    others = set(PROJECT_PACKAGES) - {spec.package, SHARED_PACKAGE}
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
                         f"package and {SHARED_PACKAGE}) but:\n  " + "\n  ".join(offenders))


def _rewrite_zip(src: Path, dst: Path, replace: Mapping[str, bytes]) -> None:
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            data = replace.get(item.filename)
            zout.writestr(item.filename, data if data is not None else zin.read(item.filename),
                          compress_type=zipfile.ZIP_DEFLATED)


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
    parser = argparse.ArgumentParser(prog="python -m master.fmutools.build", description="Build the FMUs (= taff build).")
    add_arguments(parser)
    return run_from_args(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(_main())
