"""Run a command on this machine as if it had no Python: the check that a frozen target needs none.

:func:`python_free_command` wraps a command in ``unshare --map-root-user --mount`` (an unprivileged
user and mount namespace, nothing leaks out of it) and, inside, hides every Python of the machine
before it runs the command: a tmpfs over each Python folder (pyenv's root, the virtualenvs,
``/usr/lib/python3*``, ``/usr/local/lib/python3*``, site-packages, ...) and ``/dev/null`` over
each Python file (every ``python*`` on PATH and beside the interpreters, every ``libpython*``).
``keep`` names the paths that must stay visible: the frozen bundle's folder (it holds a
libpython of its own), an FMU's unpack folder, a C host.

:func:`available` says whether such namespaces can be made here (tests skip elsewhere);
:func:`no_python_visible` looks from inside the namespace and lists what is still visible, so a
test can assert that the hiding worked::

    from hostless import available, no_python_visible, python_free_command
    if not available():
        pytest.skip("no unprivileged user namespaces (unshare -rm) on this machine")
    assert no_python_visible(keep=[bundle]) == []
    subprocess.run(python_free_command([str(bundle / "taff-target")], keep=[bundle]), check=True)
"""

from __future__ import annotations

import functools
import glob
import os
import shlex
import shutil
import site
import subprocess
import sys
from collections.abc import Iterable, Sequence
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
LIBRARY_DIRS = ("/lib", "/lib64", "/usr/lib", "/usr/lib64", "/usr/local/lib", "/usr/lib/x86_64-linux-gnu",
                "/usr/lib/aarch64-linux-gnu", "/lib/x86_64-linux-gnu", "/lib/aarch64-linux-gnu")
"""Where shared libraries (libpython) live on Linux systems."""
FOLDER_PATTERNS = ("/usr/lib/python[23]*", "/usr/lib64/python[23]*", "/usr/local/lib/python[23]*", "/usr/share/python*",
                   "/opt/python*", "/usr/local/python*", "/usr/include/python[23]*", "/usr/local/include/python[23]*")
"""Folders of Python libraries of the system."""


def _pyenv_root() -> Path:
    return Path(os.environ.get("PYENV_ROOT") or Path.home() / ".pyenv")


def _interpreter_folders() -> set[Path]:
    """The running interpreter's installation and virtualenv, the project's virtualenv, site-packages, user site."""
    folders = {Path(sys.prefix), REPO / ".venv", _pyenv_root()}
    for prefix in {sys.base_prefix, sys.exec_prefix, sys.base_exec_prefix}:
        folders.update(Path(p) for p in glob.glob(f"{prefix}/lib/python[23]*"))
        if "python" in prefix.lower() or "pyenv" in prefix.lower() or "conda" in prefix.lower():
            folders.add(Path(prefix))
    folders.update(Path(p) for p in site.getsitepackages())
    folders.update(Path(p) for p in glob.glob(str(Path.home() / ".local/lib/python[23]*")))
    return folders


def _python_files() -> set[Path]:
    """Every ``*python*`` program on PATH and beside the interpreter, every ``libpython*`` library."""
    bins = [d for d in os.environ.get("PATH", "").split(os.pathsep) if d] + [str(Path(sys.executable).parent), "/usr/bin",
                                                                           "/usr/local/bin", "/bin"]
    files = {Path(p) for d in bins for p in glob.glob(f"{d}/*python*")}
    files |= {Path(p) for d in LIBRARY_DIRS for p in glob.glob(f"{d}/libpython*")}
    return {p for p in files if p.is_file()}


def _ldconfig_libpython() -> set[Path]:
    """The libpython files the dynamic linker's cache names."""
    try:
        out = subprocess.run(["ldconfig", "-p"], capture_output=True, text=True).stdout
    except OSError:
        return set()
    return {Path(line.rsplit("=>", 1)[1].strip()) for line in out.splitlines() if "libpython" in line and "=>" in line}


def _inside(path: Path, folder: Path) -> bool:
    return path == folder or folder in path.parents


def hidden_paths(*, keep: Iterable[Path] = ()) -> tuple[list[Path], list[Path]]:
    """(folders, files) to hide: real paths, none inside another hidden folder, none holding or inside a ``keep`` path.

    A folder that holds a kept path is not hidden whole: its other entries are (one level at a time)."""
    keep = [Path(os.path.realpath(k)) for k in keep]
    folders = {Path(os.path.realpath(f)) for f in _interpreter_folders() | {Path(p) for pat in FOLDER_PATTERNS
                                                                            for p in glob.glob(pat)}}
    folders = {f for f in folders if f.is_dir() and f != Path("/") and f not in {Path("/usr"), Path("/usr/local")}}
    files = {Path(os.path.realpath(f)) for f in _python_files() | _ldconfig_libpython()}
    files = {f for f in files if f.is_file()}
    out_folders, out_files = [], []
    for folder in sorted(folders):
        _hide_folder(folder, keep, out_folders, out_files)
    out_folders = [f for f in out_folders if not any(o != f and _inside(f, o) for o in out_folders)]
    out_files += [f for f in sorted(files) if not any(_inside(f, o) for o in out_folders)
                  and not any(_inside(f, k) for k in keep)]
    return out_folders, sorted(set(out_files))


def _hide_folder(folder: Path, keep: Sequence[Path], folders: list[Path], files: list[Path]) -> None:
    if any(_inside(folder, k) for k in keep):
        return
    if not any(_inside(k, folder) for k in keep):
        folders.append(folder)
        return
    for entry in folder.iterdir():
        if entry.is_symlink():
            continue
        if entry.is_dir():
            _hide_folder(entry, keep, folders, files)
        elif not any(_inside(entry, k) for k in keep):
            files.append(entry)


def _hiding_script(*, keep: Iterable[Path]) -> str:
    folders, files = hidden_paths(keep=keep)
    lines = ["set -e"]
    lines += [f"mount -t tmpfs -o size=16k,mode=0755 hostless {shlex.quote(str(f))}" for f in folders]
    lines += [f"mount --bind /dev/null {shlex.quote(str(f))}" for f in files]
    return "\n".join(lines)


def python_free_command(argv: Sequence[str], *, keep: Iterable[Path] = ()) -> list[str]:
    """``argv`` wrapped to run where no Python of the machine can be found (``keep`` stays visible)."""
    script = _hiding_script(keep=keep) + '\nexec "$@"'
    return ["unshare", "--map-root-user", "--mount", "sh", "-c", script, "hostless", *map(str, argv)]


@functools.lru_cache(maxsize=1)
def available() -> bool:
    """Whether unprivileged user and mount namespaces (``unshare -rm``, a tmpfs and a bind mount in it) work here."""
    if shutil.which("unshare") is None or not sys.platform.startswith("linux"):
        return False
    probe = "mount -t tmpfs hostless /mnt && : >/mnt/f && mount --bind /dev/null /mnt/f && test -c /mnt/f"
    try:
        done = subprocess.run(["unshare", "--map-root-user", "--mount", "sh", "-c", probe],
                              capture_output=True, timeout=30)
    except (OSError, subprocess.TimeoutExpired):
        return False
    return done.returncode == 0


def visibility_check(*, keep: Iterable[Path] = ()) -> str:
    """The shell script of :func:`no_python_visible`: one line for each Python thing it can see.

    Run outside the namespace it lists the machine's Pythons (the check's own check)."""
    folders, files = hidden_paths(keep=keep)
    interpreters = sorted({str(f) for f in files if "libpython" not in f.name and f.name.startswith("python")}
                          | {str(Path(sys.executable)), str(Path(sys.executable).resolve())})
    libs = sorted({str(f) for f in files if f.name.startswith("libpython")} | {str(p) for p in _ldconfig_libpython()})
    q = shlex.quote
    return "\n".join([
        "for n in python3 python python2 " + " ".join(f"python3.{m}" for m in range(6, 16)) + "; do",
        '  p=$(command -v "$n" 2>/dev/null) && echo "on PATH: $n -> $p"',
        "done",
        f"for p in {' '.join(q(p) for p in interpreters)}; do",
        '  "$p" -c 1 >/dev/null 2>&1 && echo "runs: $p -c 1"',
        "done",
        f"ls -A {q(str(_pyenv_root() / 'versions'))} 2>/dev/null | sed 's/^/pyenv version: /'",
        f"for d in {' '.join(q(str(f)) for f in folders)}; do",
        '  [ -z "$(ls -A "$d" 2>/dev/null)" ] || echo "folder not empty: $d"',
        "done",
        f"for l in {' '.join(q(p) for p in libs)} " + " ".join(f"{d}/libpython*" for d in LIBRARY_DIRS) + "; do",
        '  [ -s "$l" ] && [ -f "$l" ] && echo "library: $l"',
        "done",
        "ldconfig -p 2>/dev/null | grep libpython | sed 's/.*=> //' | while read -r l; do",
        '  [ -s "$l" ] && [ -f "$l" ] && echo "library in the linker cache: $l"',
        "done",
        "true",
    ])


def no_python_visible(*, keep: Iterable[Path] = ()) -> list[str]:
    """What a command run by :func:`python_free_command` still sees of the machine's Pythons (``[]``: nothing).

    Inside the namespace: ``python3``, ``python`` and ``pythonX.Y`` are not on PATH, no interpreter
    found outside runs (by its full path either), pyenv has no version, every hidden folder is
    empty, and no libpython named by ``ldconfig -p`` or found in the library folders is a
    non-empty file (:func:`visibility_check`)."""
    keep = list(keep)
    done = subprocess.run(python_free_command(["sh", "-c", visibility_check(keep=keep)], keep=keep),
                          capture_output=True, text=True, timeout=60)
    problems = sorted(set(done.stdout.splitlines()))
    if done.returncode != 0:
        problems.append(f"the namespace failed (exit {done.returncode}): {done.stderr.strip()}")
    return problems
