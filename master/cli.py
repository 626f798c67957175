"""The ``taff`` command: one argparse subcommand per job of the testbed.

To add a subcommand, write a function ``_add_<name>(subparsers)`` that creates its
parser with ``help=`` (one line, shown by ``taff --help``) and ``description=``
(shown by ``taff <name> --help``), adds its arguments and sets
``handler=<function(args) -> int exit code>``; then list it in :data:`SUBCOMMANDS`.
Import heavy modules inside the handler, so that ``taff --help`` stays instant.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence


def _add_build(subparsers: argparse._SubParsersAction) -> None:
    from master import build  # light: pythonfmu and fmpy are imported only when building

    parser = subparsers.add_parser(
        "build",
        help="build fmus/{orbit,gnss,taff}.fmu (only those whose sources changed)",
        description=(
            "Build the FMUs with pythonfmu (each in its own subprocess), add units, output\n"
            "dependencies and InitialUnknowns to each modelDescription.xml, validate them with\n"
            "fmpy validate and fmutool -check, and install them in fmus/.  An FMU is rebuilt\n"
            "only when its package's sources or master/build.py changed, unless --force is given."),
        epilog="example: taff build            # all FMUs that are stale\n"
               "         taff build --force taff",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    build.add_arguments(parser)
    parser.set_defaults(handler=build.run_from_args)


SUBCOMMANDS: tuple[Callable[[argparse._SubParsersAction], None], ...] = (
    _add_build,
)
"""Each adds one subcommand to the ``taff`` parser; ``taff --help`` lists them in this order."""


def make_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="taff",
        description="TAFF co-simulation testbed: build the FMUs, run scenarios, report results.",
        epilog="run 'taff <command> --help' for the options of a command",
    )
    subparsers = parser.add_subparsers(title="commands", metavar="<command>", dest="command")
    for add in SUBCOMMANDS:
        add(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``taff`` console script; returns the exit code."""
    parser = make_parser()
    args = parser.parse_args(argv)
    if getattr(args, "handler", None) is None:
        parser.print_help(sys.stderr)
        return 2
    return int(args.handler(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
