"""The native loader of every FMU (``master/fmutools/native/fmi2_loader.c``): compile it and pack it.

pythonfmu writes its own binary as ``binaries/linux64/<modelIdentifier>.so``.  :func:`install`
moves that binary, unchanged, to ``binaries/linux64/libpythonfmu-export.so`` and puts in its place
the project's loader, compiled here with the system C compiler.  The loader forwards every fmi2
function to pythonfmu's binary; in a process without CPython it starts one (``TAFF_PYTHON``, else
the interpreter recorded here at build time, else ``python3`` on PATH) and it makes the exit clean
in every host (see the C file's header and README, "Using the TAFF FMU in another simulator").

    from master.fmutools.native_loader import compile_loader
    compile_loader(Path("Taff.so"), model_identifier="Taff", required_modules=("numpy",))

Called from ``master/fmutools/build.py`` (``build_fmu``); the loader's source and this file are part of
every FMU's source hash (:func:`hash_inputs`), and :func:`install` returns the build stamp's
``native_loader`` entry.
"""

from __future__ import annotations

import ast
import hashlib
import importlib.util
import os
import shlex
import shutil
import subprocess
import sys
import zipfile
from collections.abc import Iterable, Sequence
from pathlib import Path
from xml.etree import ElementTree as ET

from master import REPO_ROOT

LOADER_SOURCE = Path(__file__).resolve().with_name("native") / "fmi2_loader.c"
"""The loader's C source (packaged with ``master``: pyproject.toml, package-data)."""

PYTHON_VARIABLE = "TAFF_PYTHON"
"""The one environment variable the loader reads: the Python interpreter to start (fmi2_loader.c)."""

PYTHONFMU_BINARY = "libpythonfmu-export.so"
"""Name of pythonfmu's unchanged binary beside the loader (pythonfmu's own file name)."""

PLATFORM_DIR = "binaries/linux64"

COMPILERS = ("cc", "gcc", "clang")
"""Looked for on PATH, in this order, when ``CC`` is not set."""

COMPILE_TIMEOUT_S = 120.0


class LoaderBuildError(RuntimeError):
    """The loader could not be compiled or packed; the message says what to install or fix."""


def hash_inputs() -> bytes:
    """What the loader of a build depends on: its source, this file, the recorded interpreter and
    whether a compiler is there (an FMU built without one is rebuilt with the loader once there is)."""
    h = hashlib.sha256()
    for path in (LOADER_SOURCE, Path(__file__)):
        h.update(path.name.encode() + b"\0" + hashlib.sha256(path.read_bytes()).digest())
    h.update(recorded_python().encode())
    h.update(b"packed" if will_pack() else b"no compiler: pythonfmu's binary alone")
    return h.digest()


def recorded_python() -> str:
    """The interpreter recorded in the loader: the one running this build (unresolved, so a venv stays a venv).

    One name per environment: a venv's ``python`` and ``python3`` are the same interpreter, and
    ``taff`` runs under one while Dask's worker processes (multiprocessing) run under the other;
    recorded as they come, each would see the other's FMUs as stale and rebuild them.  So the
    environment's ``bin/python3`` is recorded whenever it is the running interpreter's file.
    """
    running = os.path.abspath(sys.executable)
    canonical = os.path.join(sys.prefix, "bin", "python3")
    try:
        if canonical != running and os.path.samefile(canonical, running):
            return canonical
    except OSError:
        pass
    return running


def zig_cc() -> list[str] | None:
    """``python -m ziglang cc`` when the ``ziglang`` wheel is installed (``pip install -e '.[native]'``),
    else None: a complete C toolchain from PyPI, for a machine without a system compiler."""
    if importlib.util.find_spec("ziglang") is None:
        return None
    return [sys.executable, "-m", "ziglang", "cc"]


def find_c_compiler() -> list[str]:
    """The compiler command: ``$CC`` if set, else the first of :data:`COMPILERS` on PATH, else :func:`zig_cc`."""
    if os.environ.get("CC"):
        cmd = shlex.split(os.environ["CC"])
        if shutil.which(cmd[0]):
            return cmd
        raise LoaderBuildError(f"CC={os.environ['CC']!r} is not an executable on PATH")
    for name in COMPILERS:
        path = shutil.which(name)
        if path:
            return [path]
    zig = zig_cc()
    if zig:
        return zig
    raise LoaderBuildError(
        "no C compiler found (CC is not set, none of " + ", ".join(COMPILERS) + " is on PATH and the ziglang "
        "wheel is not installed); the FMUs' native loader is compiled at build time: install one (Debian/Ubuntu: "
        "apt-get install gcc; or pip install -e '.[native]') or set CC")


def compiler_or_none() -> list[str] | None:
    """:func:`find_c_compiler`, or None when there is none (a ``CC`` that is not executable stays an error)."""
    try:
        return find_c_compiler()
    except LoaderBuildError:
        if os.environ.get("CC"):
            raise
        return None


def will_pack() -> bool:
    """Whether a build here packs the loader: ``CC`` is set (checked when compiling) or a compiler is found."""
    return bool(os.environ.get("CC")) or compiler_or_none() is not None


NOT_PACKED = ("no C compiler: built without the native loader (pythonfmu's binary alone); the FMU runs in "
              "Python hosts (taff, fmpy) but not in native hosts (docs/build.md); install gcc or "
              "pip install -e '.[native]' and the next build packs it")
"""Said once per build made without a compiler, and recorded in its stamp."""


def is_packed(fmu: Path) -> bool:
    """Whether ``fmu`` carries the loader (pythonfmu's binary moved beside it)."""
    with zipfile.ZipFile(fmu) as zf:
        return f"{PLATFORM_DIR}/{PYTHONFMU_BINARY}" in zf.namelist()


def compiler_version(cc: Sequence[str]) -> str:
    proc = subprocess.run([*cc, "--version"], capture_output=True, text=True, timeout=COMPILE_TIMEOUT_S)
    return (proc.stdout.strip().splitlines() or ["unknown"])[0]


def _c_string(text: str) -> str:
    """``text`` as a C string literal (octal escapes for everything but plain printable ASCII)."""
    out = []
    for byte in text.encode():
        ch = chr(byte)
        out.append(ch if 32 <= byte < 127 and ch not in '"\\?' else f"\\{byte:03o}")
    return '"' + "".join(out) + '"'


def compile_loader(out: Path, *, model_identifier: str, required_modules: Iterable[str] = (),
                   recorded: str | None = None, cc: Sequence[str] | None = None) -> Path:
    """Compile the loader into the shared object ``out`` (``recorded`` defaults to :func:`recorded_python`)."""
    cc = list(cc) if cc is not None else find_c_compiler()
    modules = " ".join(required_modules)
    cmd = [*cc, "-shared", "-fPIC", "-O2", "-std=c11", "-Wall", "-Wextra", "-fvisibility=hidden",
           f"-DLOADER_MODEL_IDENTIFIER={_c_string(model_identifier)}",
           f"-DLOADER_RECORDED_PYTHON={_c_string(recorded_python() if recorded is None else recorded)}",
           f"-DLOADER_REQUIRED_MODULES={_c_string(modules)}",
           f"-DPYTHONFMU_BINARY={_c_string(PYTHONFMU_BINARY)}",
           "-o", str(out), str(LOADER_SOURCE), "-ldl", "-pthread"]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=COMPILE_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        raise LoaderBuildError(f"compiling {LOADER_SOURCE.name} took longer than {COMPILE_TIMEOUT_S:.0f} s") from None
    if proc.returncode != 0 or not Path(out).is_file():
        raise LoaderBuildError(f"compiling {LOADER_SOURCE} failed (exit {proc.returncode}):\n    "
                               + "\n    ".join((proc.stderr or proc.stdout).strip().splitlines()[-20:]))
    return Path(out)


def required_modules(package_dir: Path, package: str, *, bundled: Iterable[str] = ()) -> tuple[str, ...]:
    """Top-level modules imported anywhere in ``package`` that are neither the standard library, the
    package itself, the other packages ``bundled`` with it nor pythonfmu (the FMU carries those): what
    the loader checks the interpreter has."""
    found = set()
    for path in sorted(Path(package_dir).rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_bytes(), filename=str(path))):
            if isinstance(node, ast.Import):
                found.update(alias.name.split(".")[0] for alias in node.names)
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                found.add(node.module.split(".")[0])
    return tuple(sorted(found - set(sys.stdlib_module_names) - {package, "pythonfmu", *bundled}))


def model_identifier(fmu: Path) -> str:
    with zipfile.ZipFile(fmu) as zf:
        root = ET.fromstring(zf.read("modelDescription.xml"))
    cs = root.find("CoSimulation")
    if cs is None or not cs.get("modelIdentifier"):
        raise LoaderBuildError(f"{fmu}: modelDescription.xml has no CoSimulation modelIdentifier")
    return cs.get("modelIdentifier")


def pack(fmu: Path, loader: Path) -> None:
    """Rewrite ``fmu`` in place: the loader as ``<id>.so``, pythonfmu's binary beside it, unchanged."""
    ident = model_identifier(fmu)
    main, beside = f"{PLATFORM_DIR}/{ident}.so", f"{PLATFORM_DIR}/{PYTHONFMU_BINARY}"
    tmp = fmu.with_suffix(".packing")
    with zipfile.ZipFile(fmu) as zin, zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zout:
        names = zin.namelist()
        if main not in names:
            raise LoaderBuildError(f"{fmu}: pythonfmu wrote no {main}")
        if beside in names:
            raise LoaderBuildError(f"{fmu}: {beside} exists already (packed twice?)")
        for item in zin.infolist():
            if item.filename == main:
                zout.writestr(beside, zin.read(main), compress_type=zipfile.ZIP_DEFLATED)
                zout.writestr(main, Path(loader).read_bytes(), compress_type=zipfile.ZIP_DEFLATED)
            else:
                zout.writestr(item, zin.read(item.filename), compress_type=zipfile.ZIP_DEFLATED)
    os.replace(tmp, fmu)


def unpack(fmu: Path, out: Path) -> Path:
    """A copy of a loader-packed ``fmu`` with pythonfmu's binary back as ``<id>.so`` (bench, tests)."""
    ident = model_identifier(fmu)
    main, beside = f"{PLATFORM_DIR}/{ident}.so", f"{PLATFORM_DIR}/{PYTHONFMU_BINARY}"
    with zipfile.ZipFile(fmu) as zin, zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            if item.filename == main:
                continue
            data = zin.read(item.filename)
            zout.writestr(main if item.filename == beside else item, data, compress_type=zipfile.ZIP_DEFLATED)
    return Path(out)


def install(fmu: Path, *, package_dir: Path, package: str, work_dir: Path, bundled: Iterable[str] = ()) -> dict:
    """Compile the loader for ``fmu`` (built from ``package``, with the packages ``bundled``) and pack
    it; return the stamp entry."""
    cc = find_c_compiler()
    ident = model_identifier(fmu)
    modules = required_modules(package_dir, package, bundled=bundled)
    loader = compile_loader(Path(work_dir) / f"{ident}.so", model_identifier=ident, required_modules=modules, cc=cc)
    pack(fmu, loader)
    return {
        "packed": True,
        "source": LOADER_SOURCE.relative_to(REPO_ROOT).as_posix(),
        "source_sha256": hashlib.sha256(LOADER_SOURCE.read_bytes()).hexdigest(),
        "source_text": LOADER_SOURCE.read_text(),
        "compiler": compiler_version(cc),
        "recorded_python": recorded_python(),
        "python_variable": PYTHON_VARIABLE,
        "required_modules": list(modules),
        "pythonfmu_binary": f"{PLATFORM_DIR}/{PYTHONFMU_BINARY}",
    }
