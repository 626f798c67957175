"""The repository stands alone and carries no dead code.

- no committed file cites a document that is not in the repository (the system brief, reading
  notes or a text file of the paper) or a path of the machine it was made on;
- every public top-level function, class and constant of the project's packages is used
  somewhere else in the project (code, tests, benchmarks, validation scripts): the review's dead
  ``safety.safety_alarm`` and ``build.build_all`` would each have failed this.
"""

from __future__ import annotations

import ast
import re
import subprocess
from pathlib import Path
import pytest

pytestmark = pytest.mark.unit

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("fmu_support", "orbit_fmu", "gnss_fmu", "taff_fmu", "master")


def _tracked() -> list[Path]:
    try:
        out = subprocess.run(["git", "ls-files"], cwd=REPO, capture_output=True, text=True, check=True).stdout.split()
    except (OSError, subprocess.CalledProcessError):  # not a git checkout: every file but the virtualenv
        return [p for p in REPO.rglob("*") if p.is_file() and ".venv" not in p.parts and ".git" not in p.parts]
    return [REPO / p for p in out]


FORBIDDEN = re.compile("|".join((
    "DESIGN" + r"\.md", "READING" + "-NOTES", "taff-gnc" + "-paper", "shared/" + "paper",
    r"(?<![\w.])/" + "work/", r"(?<![\w.])/" + "root/", r"(?<![\w.])/" + r"tmp/", r"(?<![\w.])/" + "home/",
)))


def test_no_file_cites_what_is_not_in_the_repository_nor_a_machine_path():
    hits = []
    for path in _tracked():
        if path.suffix in (".png", ".fmu", ".so", ".dll") or not path.is_file():
            continue
        try:
            text = path.read_text(encoding="utf-8")
        except UnicodeDecodeError:
            continue
        hits += [f"{path.relative_to(REPO)}:{n}: {m.group(0)}" for n, line in enumerate(text.splitlines(), 1)
                 for m in [FORBIDDEN.search(line)] if m]
    assert hits == []


def _definitions(tree: ast.Module) -> list[tuple[str, bool]]:
    """Public top-level names of a module: (name, is a function or class)."""
    out = []
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.ClassDef)):
            out.append((node.name, True))
        elif isinstance(node, ast.Assign):
            out += [(t.id, False) for t in node.targets if isinstance(t, ast.Name)]
    return [(n, f) for n, f in out if not n.startswith("_")]


def _uses(tree: ast.Module) -> tuple[set[str], set[str]]:
    """(names read, called or imported; attribute names read) anywhere in a module."""
    names, attrs = set(), set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Name) and isinstance(node.ctx, ast.Load):
            names.add(node.id)
        elif isinstance(node, ast.Attribute) and isinstance(node.ctx, ast.Load):
            attrs.add(node.attr)
        elif isinstance(node, ast.ImportFrom):
            names.update(a.name for a in node.names)
    return names, attrs


def test_every_public_name_is_used_somewhere():
    """A function or class must be read, called or imported somewhere (an attribute of the same
    name, e.g. an output field, does not count for it); a constant may also be read as an attribute."""
    from master.fmutools.build import UNITS

    entry_points = {spec.slave_class for spec in UNITS.values()}  # named by the registry, imported by pythonfmu
    files = [p for p in REPO.glob("*/**/*.py") if not p.relative_to(REPO).parts[0].startswith((".", "runs", "fmus"))]
    trees = {p: ast.parse(p.read_text(encoding="utf-8")) for p in files}
    uses = {p: _uses(t) for p, t in trees.items()}
    attribute_calls = {n.func.attr for t in trees.values() for n in ast.walk(t)
                       if isinstance(n, ast.Call) and isinstance(n.func, ast.Attribute)}
    unused = []
    for pkg in PACKAGES:
        for path in sorted((REPO / pkg).rglob("*.py")):
            for name, callable_ in _definitions(trees[path]):
                read = any(name in uses[p][0] or (not callable_ and name in uses[p][1]) for p in trees)
                called_as_attribute = callable_ and name in attribute_calls and any(
                    name in uses[p][1] for p in trees if p != path)
                if not (read or called_as_attribute or name in entry_points):
                    unused.append(f"{path.relative_to(REPO)}: {name}")
    assert unused == []
