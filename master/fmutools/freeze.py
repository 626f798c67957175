"""Freeze the TAFF target (``python -m taff_target``) with its interpreter and numpy, for machines without Python.

:func:`freeze_target` runs PyInstaller on an entry script and returns the folder that holds the
executable and its ``_internal/`` (libpython, the extension modules, numpy's OpenBLAS, the
byte-compiled modules).  The folder runs on a machine that has no Python at all; an FMU carries it.

Why it is made this way:

* **Size.** The FMU that carries the bundle must be at most 40 MB zipped; numpy frozen as is comes
  to 46 MB.  The build leaves out what the target never imports (:data:`EXCLUSIONS`), then
  :func:`prune_bundle` removes the links PyInstaller adds to numpy's vendored libraries (a zip
  cannot hold a link, so it would carry OpenBLAS twice) and :func:`strip_debug_info` removes the
  debug sections of the Python runtime (libpython, ``lib-dynload/``).  The figures, before and
  after each step: ``bench/freeze-results.md``.
* **One folder, not one file.** A one-file executable unpacks itself into a temporary folder at
  every start; the folder is unpacked once (with the FMU).
* **No ``--strip``, no UPX.** PyInstaller's ``--strip`` strips every library, and breaks numpy's
  bundled OpenBLAS; numpy's libraries are never touched here.  UPX would slow every start.
* **glibc.** The bundle links against the build machine's glibc: it runs only where the glibc is
  at least as new (build on the oldest system that must run it).

Example (the command line does the same: ``python -m master.fmutools.freeze -m taff_target --out dist``)::

    from master.fmutools.freeze import freeze_target, launcher_script
    entry = launcher_script("taff_target", Path("build/freeze"))   # runs python -m taff_target
    folder = freeze_target(entry, Path("dist"), work_dir=Path("build/freeze"))
    subprocess.run([folder / "taff-target", "--help"])

PyInstaller is an optional dependency: ``pip install -e ".[standalone]"``.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import re
import shutil
import subprocess
import sys
import time
import zipfile
from collections.abc import Callable, Iterable
from pathlib import Path

from master import REPO_ROOT

PROJECT_PACKAGES = ("taff_target", "taff_fmu", "fmu_support")
"""The repository's packages the target runs, every submodule collected (one not in the repository is skipped)."""

THIRD_PARTY_PACKAGES = ("spacepackets",)
"""Packages whose every submodule is collected (the target may import any of its packet types)."""

HIDDEN_IMPORTS = ("numpy", "pythonfmu", "deprecation", "fastcrc", "socket", "struct", "hmac", "hashlib",
                  "secrets", "argparse", "selectors", "threading", "json", "logging")
"""Modules the target imports, named so that PyInstaller takes them whatever the entry script says.
pythonfmu is there for ``from pythonfmu import Fmi2Slave``; its ``__init__`` imports its builder,
which brings xml, zipfile and tempfile."""

COPY_METADATA = ("spacepackets",)
"""Distributions whose metadata goes into the bundle: spacepackets calls
``importlib.metadata.version("spacepackets")`` when it is imported."""

EXCLUSIONS = {
    "stdlib-dev": ("tkinter", "_tkinter", "turtle", "turtledemo", "idlelib", "pydoc", "pydoc_data", "doctest",
                   "unittest", "pdb", "cProfile", "profile", "pstats", "tracemalloc", "lib2to3", "distutils",
                   "setuptools", "pkg_resources", "_distutils_hack", "ensurepip", "venv", "test", "curses", "_curses",
                   "readline", "sqlite3", "_sqlite3", "dbm"),
    "stdlib-net": ("http", "xmlrpc", "wsgiref", "ftplib", "smtplib", "imaplib", "poplib", "nntplib", "telnetlib",
                   "mailbox", "asyncio", "multiprocessing", "concurrent", "ssl", "_ssl", "xml.sax"),
    "numpy-dev": ("numpy.f2py", "numpy.testing", "numpy.distutils", "numpy.conftest", "numpy._pyinstaller",
                  "pytest", "hypothesis", "scipy", "yaml", "psutil"),
    "numpy-unused": ("numpy.fft", "numpy.polynomial", "numpy.ma"),
    "stdlib-data": ("decimal", "_decimal", "_pydecimal", "fractions", "statistics", "_multibytecodec",
                    "_codecs_jp", "_codecs_kr", "_codecs_cn", "_codecs_tw", "_codecs_hk", "_codecs_iso2022"),
}
"""Modules left out of the bundle, by kind; the target imports none of them (checked by running the
frozen target).  What each kind saves: ``bench/freeze-results.md``.

* ``stdlib-dev``: GUI, documentation, test, debugging, profiling and packaging tools, databases.
  numpy imports ``unittest``, ``doctest`` and ``pydoc`` only in ``numpy.testing`` and its help
  functions; spacepackets imports ``doctest`` only under ``if __name__ == "__main__"``.
* ``stdlib-net``: network protocols and concurrency frameworks the target does not use (it serves
  TCP with ``socket`` and ``selectors``, without TLS: ``ssl`` would bring libssl).
* ``numpy-dev``: numpy's build and test code, and what only they import (``yaml`` for
  ``numpy.show_config``, ``psutil`` for ``numpy.testing``).
* ``numpy-unused``: numpy subpackages loaded only on first use, which the flight software never
  uses (``numpy.random`` stays: the state format reads generators).
* ``stdlib-data``: ``decimal`` (and ``fractions``, ``statistics``, which import it), the CJK codecs.

Not excluded, because the target's imports need them: ``email``, ``zipfile``, ``csv``
(``importlib.metadata``, for spacepackets' version), ``xml.etree`` and ``xml.dom`` (pythonfmu),
``urllib`` (``pathlib``), ``ctypes`` and ``pickle`` (numpy), ``unicodedata`` (``re``,
``traceback``), ``_hashlib`` with OpenSSL's libcrypto (``hashlib``, ``hmac``)."""

EXCLUDES = tuple(module for kind in EXCLUSIONS.values() for module in kind)
"""Every module of :data:`EXCLUSIONS`: what :func:`freeze_target` leaves out by default."""


class FreezeError(RuntimeError):
    """The target could not be frozen (PyInstaller missing or failed)."""


def require_pyinstaller() -> None:
    """Raise :class:`FreezeError` naming what to install when this interpreter has no PyInstaller."""
    if importlib.util.find_spec("PyInstaller") is None:
        raise FreezeError(f"PyInstaller is not installed for {sys.executable}: "
                          'run pip install -e ".[standalone]" in the repository')


def collected_packages(repo_root: Path = REPO_ROOT) -> list[str]:
    """The packages whose every submodule goes into the bundle: the project's that exist, and :data:`THIRD_PARTY_PACKAGES`."""
    present = [name for name in PROJECT_PACKAGES if (repo_root / name / "__init__.py").is_file()]
    return present + list(THIRD_PARTY_PACKAGES)


def pyinstaller_command(entry_script: Path, out_dir: Path, *, work_dir: Path, name: str,
                        excludes: Iterable[str] = EXCLUDES) -> list[str]:
    """The PyInstaller command line: one folder, no UPX, no strip, the repository on the module path."""
    cmd = [sys.executable, "-m", "PyInstaller", "--noconfirm", "--clean", "--onedir", "--noupx", "--console",
           "--log-level", "WARN", "--name", name, "--distpath", str(out_dir), "--workpath", str(work_dir / "build"),
           "--specpath", str(work_dir), "--paths", str(REPO_ROOT)]
    cmd += [arg for package in collected_packages() for arg in ("--collect-submodules", package)]
    cmd += [arg for module in HIDDEN_IMPORTS for arg in ("--hidden-import", module)]
    cmd += [arg for dist in COPY_METADATA for arg in ("--copy-metadata", dist)]
    cmd += [arg for module in excludes for arg in ("--exclude-module", module)]
    return cmd + [str(entry_script)]


def launcher_script(module: str, work_dir: Path) -> Path:
    """Write ``work_dir/<module>_launcher.py``, a script that runs ``python -m <module>`` (frozen, through runpy), and return it.

    A package's ``__main__.py`` cannot be the entry script when it imports relatively; ``sys.argv``
    is left as it is, so ``argparse`` names the executable."""
    path = Path(work_dir) / f"{module}_launcher.py"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(f"import runpy\n\nrunpy.run_module({module!r}, run_name=\"__main__\", alter_sys=False)\n")
    return path


def freeze_target(entry_script: Path, out_dir: Path, *, work_dir: Path, name: str = "taff-target",
                  log: Callable[[str], None] = print, excludes: Iterable[str] = EXCLUDES,
                  slim: bool = True) -> Path:
    """Freeze ``entry_script`` into ``out_dir/name/`` (one folder) and return that folder.

    ``work_dir`` holds PyInstaller's spec, build files and cache (``--clean`` empties the cache: two
    builds at once, test workers, must not share one).  The repository goes on PyInstaller's
    ``PYTHONPATH`` as well as ``--paths``: ``--collect-submodules`` looks only in the former, and
    would leave a package the editable install does not name (``taff_target``) out without a
    word.  A project module that imports an excluded one stops the build (:func:`project_imports_excluded`).
    ``excludes`` and ``slim`` (prune, strip the debug sections) exist to measure what each saves;
    the defaults make the shipped bundle.
    """
    require_pyinstaller()
    entry_script, out_dir, work_dir = Path(entry_script).resolve(), Path(out_dir).resolve(), Path(work_dir).resolve()
    work_dir.mkdir(parents=True, exist_ok=True)
    cmd = pyinstaller_command(entry_script, out_dir, work_dir=work_dir, name=name, excludes=excludes)
    log(f"freezing {entry_script.name} into {out_dir / name} with PyInstaller")
    started = time.perf_counter()
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO_ROOT), *filter(None, [os.environ.get("PYTHONPATH")])]),
           "PYINSTALLER_CONFIG_DIR": str(work_dir / "cache")}
    done = subprocess.run(cmd, cwd=work_dir, env=env, capture_output=True, text=True)
    if done.returncode != 0:
        raise FreezeError(f"PyInstaller failed (exit {done.returncode}):\n{done.stderr[-4000:]}")
    needed = project_imports_excluded(work_dir / "build" / name / f"warn-{name}.txt")
    if needed:
        raise FreezeError("the project imports modules EXCLUSIONS leaves out (take them out of it):\n" + "\n".join(needed))
    folder = out_dir / name
    if slim:
        prune_bundle(folder, log=log)
        strip_debug_info(folder, log=log)
    log(f"frozen in {time.perf_counter() - started:.1f} s: {folder} ({bundle_size(folder) / 1e6:.1f} MB)")
    return folder


def project_imports_excluded(warnings: Path) -> list[str]:
    """The lines of PyInstaller's warning file that say a module of :data:`PROJECT_PACKAGES` imports
    an excluded module (the frozen target would fail where it does); ``[]`` when none does."""
    found = []
    text = Path(warnings).read_text(encoding="utf-8") if Path(warnings).is_file() else ""
    for line in text.splitlines():
        m = re.match(r"excluded module named (\S+) - imported by (.*)", line)
        importers = re.findall(r"([\w.]+) \(", m.group(2)) if m else []
        found += [f"{importer} imports {m.group(1)}" for importer in importers
                  if importer.split(".")[0] in PROJECT_PACKAGES]
    return found


def vendored_library_links(folder: Path) -> list[Path]:
    """The links in ``_internal/`` to libraries a wheel vendors (``numpy.libs/``: auditwheel's folders).

    PyInstaller links each such library into ``_internal/`` too, but its users load it through
    their own RPATH (``$ORIGIN/../../numpy.libs``), never through the link.  A zip (an FMU) cannot
    hold a link: it would carry each of these libraries twice (OpenBLAS: 25 MB)."""
    internal = Path(folder) / "_internal"
    return sorted(path for path in internal.iterdir()
                  if path.is_symlink() and Path(os.readlink(path)).parts[0].endswith(".libs"))


def prune_bundle(folder: Path, *, log: Callable[[str], None] = print) -> int:
    """Delete from a frozen folder what is never loaded (:func:`vendored_library_links`); return the bytes a zip saves."""
    links = vendored_library_links(folder)
    saved = sum(path.stat().st_size for path in links)
    for path in links:
        path.unlink()
    log(f"removed {len(links)} links to vendored libraries ({saved / 1e6:.1f} MB a zip would carry twice)")
    return saved


def runtime_libraries(folder: Path) -> list[Path]:
    """The Python runtime's own shared objects in a frozen folder: libpython and ``lib-dynload/``
    (never numpy's, whose OpenBLAS a strip breaks)."""
    internal = Path(folder) / "_internal"
    found = [*internal.glob("libpython3*.so*"), *internal.glob("python3*/lib-dynload/*.so")]
    return sorted(path for path in found if not path.is_symlink())


def strip_debug_info(folder: Path, *, log: Callable[[str], None] = print) -> int:
    """Remove the debug sections (``strip --strip-debug``) of :func:`runtime_libraries`; return the
    bytes freed (0 and a message when ``strip`` is not on PATH).  Debug sections are never loaded:
    the symbol tables stay, and the code and data are unchanged."""
    strip = shutil.which("strip")
    libraries = runtime_libraries(folder)
    if strip is None or not libraries:
        log("strip not found: the Python runtime keeps its debug sections" if strip is None else "no runtime library to strip")
        return 0
    before = sum(path.stat().st_size for path in libraries)
    subprocess.run([strip, "--strip-debug", *map(str, libraries)], check=True)
    freed = before - sum(path.stat().st_size for path in libraries)
    log(f"stripped {freed / 1e6:.1f} MB of debug sections from libpython and lib-dynload")
    return freed


def bundle_size(folder: Path) -> int:
    """Bytes of the files of a frozen folder (a link counts as what it points to, as a zip would store it)."""
    return sum(path.stat().st_size for path in Path(folder).rglob("*") if path.is_file())


def zip_bundle(folder: Path, archive: Path) -> int:
    """Zip ``folder`` as an FMU would (ZIP_DEFLATED, level 9; a link as the file it points to) into ``archive``; return its size in bytes."""
    folder = Path(folder)
    with zipfile.ZipFile(archive, "w", zipfile.ZIP_DEFLATED, compresslevel=9) as zf:
        for path in sorted(folder.rglob("*")):
            if path.is_file():
                zf.write(path, path.relative_to(folder.parent))
    return Path(archive).stat().st_size


def main(argv: list[str] | None = None) -> int:
    """``python -m master.fmutools.freeze (-m MODULE | SCRIPT) --out DIR``: freeze, print the folder and its sizes."""
    parser = argparse.ArgumentParser(prog="python -m master.fmutools.freeze", description=main.__doc__)
    entry = parser.add_mutually_exclusive_group(required=True)
    entry.add_argument("script", nargs="?", type=Path, help="the entry script")
    entry.add_argument("-m", dest="module", help="the module to run, as python -m MODULE (taff_target)")
    parser.add_argument("--out", type=Path, required=True, help="the folder to put NAME/ in")
    parser.add_argument("--work", type=Path, default=Path("build/freeze"), help="PyInstaller's spec and build files")
    parser.add_argument("--name", default="taff-target", help="the executable's and its folder's name")
    parser.add_argument("--zip", type=Path, help="also zip the folder here as an FMU would (ZIP_DEFLATED, level 9)")
    parser.add_argument("--as-is", action="store_true", help="no exclusions, no pruning (to measure what they save)")
    args = parser.parse_args(argv)
    script = launcher_script(args.module, args.work) if args.module else args.script
    try:
        folder = freeze_target(script, args.out, work_dir=args.work, name=args.name,
                               excludes=() if args.as_is else EXCLUDES, slim=not args.as_is)
    except FreezeError as e:
        print(e, file=sys.stderr)
        return 1
    print(f"{folder}: {bundle_size(folder) / 1e6:.1f} MB on disk")
    if args.zip:
        print(f"{args.zip}: {zip_bundle(folder, args.zip) / 1e6:.1f} MB zipped")
    return 0


if __name__ == "__main__":
    sys.exit(main())
