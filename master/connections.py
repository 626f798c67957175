"""The connection table: the one place that says who feeds whom (DESIGN.md data flow).

Each row is ``(source unit, source output, destination unit, destination input, group)``.
The master steps orbit -> gnss -> taff (Gauss-Seidel); an input takes the value its source
produced most recently: gnss and taff see this step's orbit and gnss outputs, the orbit unit
sees the command taff produced at the end of the previous step (its epoch is always in the
future, so there is no algebraic loop).  The ``apriori`` group carries the ground's planned
maneuvers to TAFF (Eq. 24) and can be cut per satellite by a scenario.
"""

from __future__ import annotations

from typing import NamedTuple

UNIT_ORDER = ("orbit", "gnss", "taff")
WHO = ("leader", "chaser")
AXES = ("x", "y", "z")
RTN = ("r", "t", "n")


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


CONNECTIONS: tuple[Connection, ...] = _table()


def connections(*, announce_leader: bool = True, announce_chaser: bool = True) -> tuple[Connection, ...]:
    """The table, without the a-priori rows of a satellite whose ground maneuvers are not announced."""
    cut = {g for g, keep in (("apriori_leader", announce_leader), ("apriori_chaser", announce_chaser)) if not keep}
    return tuple(c for c in CONNECTIONS if c.group not in cut)


def inputs_of(unit: str, table: tuple[Connection, ...]) -> tuple[Connection, ...]:
    """The connections that feed ``unit``, in table order."""
    return tuple(c for c in table if c.dst_unit == unit)
