"""Events, as a unit's flight software reports them (F Prime's event model): the declaration of an
event type, one raised event, and the one line it is logged as through the FMI logger.

A unit declares its event types once (an id, a name, a :class:`Severity`, typed arguments, a format
string: :class:`EventType`) and raises :class:`Event` values; its FMU adapter logs each as one line
(:func:`event_line`) under the unit's log category (:attr:`fmu_support.interface.Interface.event_category`),
and a master reads the lines back (:func:`parse_event_line`) without the declarations.

Standard library only: the package is bundled into every FMU.
"""

from __future__ import annotations

import enum
import json
from dataclasses import dataclass
from typing import Any, NamedTuple

from fmu_support.interface import PY_TYPE


class Severity(enum.IntEnum):
    """How much an event matters, lowest first (F Prime's event severities)."""

    DIAGNOSTIC = 0
    """Detail for the developer."""
    ACTIVITY_LO = 1
    """A routine step of the flight software."""
    ACTIVITY_HI = 2
    """A step an operator follows: a command, a telecommand set, the filter's start."""
    WARNING_LO = 3
    """Something did not go as planned and the flight software worked around it."""
    WARNING_HI = 4
    """Something an operator must look at: a refusal, a lost filter, a safety alarm."""
    FATAL = 5
    """The flight software failed at an update (and commanded nothing)."""


FMI_STATUS = {Severity.DIAGNOSTIC: 0, Severity.ACTIVITY_LO: 0, Severity.ACTIVITY_HI: 0, Severity.WARNING_LO: 1, Severity.WARNING_HI: 1,
              Severity.FATAL: 3}
"""The fmi2Status an event is logged with (OK, Warning; Error for a fatal one)."""


class Arg(NamedTuple):
    """One typed argument of an event type."""

    name: str
    type: str
    """REAL, INTEGER, BOOLEAN or STRING."""
    unit: str = ""
    description: str = ""


@dataclass(frozen=True)
class EventType:
    """A declared event: id, name, severity, arguments, and the format string of its text."""

    id: int
    name: str
    severity: Severity
    args: tuple[Arg, ...]
    format: str
    """``str.format`` template over the arguments' names."""
    description: str

    def values(self, args: tuple) -> dict[str, Any]:
        """The arguments by name, each of its declared type."""
        return {a.name: PY_TYPE[a.type](v) for a, v in zip(self.args, args)}

    def text(self, args: tuple) -> str:
        """The event's text: the format string filled with the arguments."""
        return self.format.format(**self.values(args))


class Event(NamedTuple):
    """One event raised: the update's time (s), its type, its arguments' values (in the type's order)."""

    t_s: float
    type: EventType
    args: tuple


def event_line(event: Event) -> str:
    """The line an event is logged as: ``<t s> <SEVERITY> <id> <NAME>: <text> <arguments as JSON>``
    (floats as their shortest round-trip text; :func:`parse_event_line` reads it back)."""
    kind = event.type
    values = kind.values(event.args)
    return f"{event.t_s!r} {kind.severity.name} {kind.id} {kind.name}: {kind.format.format(**values)} {json.dumps(values)}"


class ParsedEvent(NamedTuple):
    """An event line read back: what ``events.parquet`` holds of it."""

    t_s: float
    id: int
    name: str
    severity: str
    arguments: str
    """The arguments as a JSON object."""
    text: str


def parse_event_line(line: str) -> ParsedEvent | None:
    """An :func:`event_line` read back, or None when ``line`` is not one."""
    head = line.split(" ", 4)
    if len(head) != 5 or not head[3].endswith(":") or head[1] not in Severity.__members__ or not head[2].isdigit():
        return None
    try:
        t_s = float(head[0])
    except ValueError:
        return None
    rest = head[4]
    at = rest.find(" {")  # the arguments: the first " {" from which the rest reads as JSON (the text holds no braces)
    while at >= 0:
        try:
            json.loads(rest[at + 1:])
        except ValueError:
            at = rest.find(" {", at + 1)
            continue
        return ParsedEvent(t_s, int(head[2]), head[3][:-1], head[1], rest[at + 1:], rest[:at])
    return None


__all__ = ["Arg", "Event", "EventType", "FMI_STATUS", "ParsedEvent", "Severity", "event_line", "parse_event_line"]
