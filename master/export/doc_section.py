"""A part of a document generated from declarations, between two markers, and its command line
(``--write`` it, ``--check`` it, or print it): what master/export/fsm_doc.py and events_doc.py share."""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Callable


@dataclass(frozen=True)
class DocSection:
    """The text between ``begin`` and ``end`` in ``path``, made by ``make`` (markers included)."""

    path: Path
    begin: str
    end: str
    make: Callable[[], str]
    prog: str
    """The module's ``python -m`` command."""

    def generate(self, text: str | None = None) -> str:
        """The document (or ``text``) with the part between the markers generated anew."""
        text = self.path.read_text(encoding="utf-8") if text is None else text
        start, end = text.find(self.begin), text.find(self.end)
        if start < 0 or end < start:
            raise ValueError(f"{self.path}: the markers {self.begin!r} ... {self.end!r} are missing")
        return text[:start] + self.make() + text[end + len(self.end):]

    def main(self, argv: list[str] | None = None, *, description: str = "") -> int:
        parser = argparse.ArgumentParser(prog=f"python -m {self.prog}", description=description)
        group = parser.add_mutually_exclusive_group()
        group.add_argument("--write", action="store_true", help=f"write {self.path.name}")
        group.add_argument("--check", action="store_true", help=f"exit 1 when {self.path.name} differs from the generated text")
        args = parser.parse_args(argv)
        if args.write:
            self.path.write_text(self.generate(), encoding="utf-8")
            return 0
        if args.check:
            stale = self.path.read_text(encoding="utf-8") != self.generate()
            if stale:
                print(f"{self.path} is stale: run python -m {self.prog} --write", file=sys.stderr)
            return int(stale)
        sys.stdout.write(self.make() + "\n")
        return 0
