"""The connection table: the one place that says who feeds whom (docs/design.md, data flow).

Each row is ``(source unit, source output, destination unit, destination input, group)``.
The master steps orbit -> gnss -> taff (Gauss-Seidel); an input takes the value its source
produced most recently: gnss and taff see this step's orbit and gnss outputs, the orbit unit
sees the command taff produced at the end of the previous step (its epoch is always in the
future, so there is no algebraic loop).  The ``apriori`` group carries the ground's planned
maneuvers to TAFF (Eq. 24) and can be cut per satellite by a scenario.  The ``telecommand``
group carries the ground's telecommands (the source :data:`GROUND`, no FMU: its outputs are the
``tc_*`` values in force, :class:`master.engine.hooks.TaffHooks`) into the taff unit's inputs
of the same names, for the telecommands a scenario's faults change during the run
(:func:`telecommand_rows`); the others are start values only.

Every row is checked against the units' interfaces when this module is imported: the source
an output, the destination an input, both of one type (:func:`check_table`).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import NamedTuple

from fmu_support.interface import AXES, INPUT, OUTPUT, RTN, WHO, Interface
from master.experiment.schema import INTERFACES

UNIT_ORDER = ("orbit", "gnss", "taff")
GROUND = "ground"
"""The source of the telecommands changed during a run: no FMU, its outputs are named as the
taff unit's ``tc_*`` inputs they feed."""


class Connection(NamedTuple):
    src_unit: str
    src: str
    dst_unit: str
    dst: str
    group: str


def _table() -> tuple[Connection, ...]:
    rows: list[Connection] = []
    for who in WHO:
        for q in ("r", "v"):
            for a in AXES:
                rows.append(Connection("orbit", f"{who}_{q}_ecef_{a}", "gnss", f"{who}_{q}_ecef_{a}", "truth"))
    for who in WHO:
        for q in ("r", "v"):
            for a in AXES:
                rows.append(Connection("gnss", f"{who}_nav_{q}_ecef_{a}", "taff", f"{who}_nav_{q}_ecef_{a}", "navigation"))
        rows.append(Connection("gnss", f"{who}_nav_valid", "taff", f"{who}_nav_valid", "navigation"))
    rows.append(Connection("taff", "cmd_id", "orbit", "cmd_id", "command"))
    rows.append(Connection("taff", "cmd_epoch", "orbit", "cmd_epoch", "command"))
    for c in RTN:
        rows.append(Connection("taff", f"cmd_dv_rtn_{c}", "orbit", f"cmd_dv_rtn_{c}", "command"))
    for who in WHO:
        rows.append(Connection("orbit", f"{who}_ground_man_count", "taff", f"apriori_{who}_man_count", f"apriori_{who}"))
        rows.append(Connection("orbit", f"{who}_ground_man_epoch", "taff", f"apriori_{who}_man_epoch", f"apriori_{who}"))
        for c in RTN:
            rows.append(Connection("orbit", f"{who}_ground_man_dv_cmd_rtn_{c}", "taff", f"apriori_{who}_man_dv_rtn_{c}", f"apriori_{who}"))
    return tuple(rows)


class ConnectionTableError(ValueError):
    """A row of the connection table does not fit the units' interfaces."""


def check_table(rows: Iterable[Connection], interfaces: Mapping[str, Interface]) -> None:
    """Raise :class:`ConnectionTableError` listing every row whose names are not an output of the
    source unit and an input of the destination unit of the same type."""
    problems = []
    for c in rows:
        dst = interfaces[c.dst_unit].get(c.dst) if c.dst_unit in interfaces else None
        if c.src_unit == GROUND:  # the ground's outputs are the telecommand inputs they feed, by name
            src = dst if c.src == c.dst and c.dst.startswith("tc_") else None
            if src is None:
                problems.append(f"{GROUND}.{c.src} is not a telecommand of {c.dst_unit} fed under its own name")
        else:
            src = interfaces[c.src_unit].get(c.src) if c.src_unit in interfaces else None
            if src is None or src.causality != OUTPUT:
                problems.append(f"{c.src_unit}.{c.src} is not an output of {c.src_unit}")
        if dst is None or dst.causality != INPUT:
            problems.append(f"{c.dst_unit}.{c.dst} is not an input of {c.dst_unit}")
        if src is not None and dst is not None and src.type != dst.type:
            problems.append(f"{c.src_unit}.{c.src} ({src.type}) feeds {c.dst_unit}.{c.dst} ({dst.type})")
    if problems:
        raise ConnectionTableError("connection table: " + "; ".join(problems))


CONNECTIONS: tuple[Connection, ...] = _table()
check_table(CONNECTIONS, INTERFACES)


def connections(*, announce_leader: bool = True, announce_chaser: bool = True) -> tuple[Connection, ...]:
    """The table, without the a-priori rows of a satellite whose ground maneuvers are not announced."""
    cut = {g for g, keep in (("apriori_leader", announce_leader), ("apriori_chaser", announce_chaser)) if not keep}
    return tuple(c for c in CONNECTIONS if c.group not in cut)


def telecommand_rows(names: Iterable[str]) -> tuple[Connection, ...]:
    """The rows from the ground into the taff unit's telecommand inputs ``names`` (checked)."""
    rows = tuple(Connection(GROUND, n, "taff", n, "telecommand") for n in names)
    check_table(rows, INTERFACES)
    return rows


def inputs_of(unit: str, table: tuple[Connection, ...]) -> tuple[Connection, ...]:
    """The connections that feed ``unit``, in table order."""
    return tuple(c for c in table if c.dst_unit == unit)
