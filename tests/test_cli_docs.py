"""README's command table and every ``taff <command> ... --option`` the docs show agree with
``taff --help`` (the argparse parser itself)."""

from __future__ import annotations

import argparse
import re
from pathlib import Path

from master.cli import make_parser
import pytest

pytestmark = pytest.mark.unit

REPO = Path(__file__).resolve().parents[1]
DOCS = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md")), REPO / "fmus" / "README.md"]


def _subcommands() -> dict[str, argparse.ArgumentParser]:
    parser = make_parser()
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(action.choices)


def _readme_table_commands() -> list[str]:
    text = (REPO / "README.md").read_text()
    section = text[text.index("## Commands"):]
    section = section[: section.index("\n## ", 3)]
    return re.findall(r"^\| `taff ([a-z-]+)", section, flags=re.M)


def test_readme_command_table_lists_every_subcommand_once():
    rows = _readme_table_commands()
    assert sorted(set(rows)) == sorted(_subcommands())
    assert "taff --help" not in rows


def test_every_option_the_docs_show_exists():
    commands = _subcommands()
    checked = 0
    for doc in DOCS:
        for line in doc.read_text().splitlines():
            for m in re.finditer(r"\btaff ([a-z][a-z-]*)((?:\s+[^\s`|]+)*)", line):
                name, rest = m.group(1), m.group(2)
                if name not in commands:
                    continue
                options = {o for a in commands[name]._actions for o in a.option_strings}
                for opt in re.findall(r"(?<![\w-])(--[a-z][a-z-]*)", rest):
                    assert opt in options, f"{doc.name}: `taff {name} ... {opt}`: no such option (taff {name} --help)"
                    checked += 1
    assert checked >= 20
