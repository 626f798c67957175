"""The declarative interface of a unit: one :class:`Var` per FMU variable.

Each unit package declares its variables once, in ``<package>/interface.py``, as an
:class:`Interface`; everything else is generated from it:

- the slave's ``register_variable`` calls and the attributes' defaults
  (:func:`fmu_support.slave.register_interface`);
- the units, the output dependencies and ``min``/``max`` in modelDescription.xml
  (:meth:`Interface.units`, :meth:`Interface.dependencies`, :meth:`Interface.bounds`, read by
  the build);
- the unit's own range checks at initialisation (:meth:`Interface.problems`) and, with the
  same code, the scenario schema's ``[orbit]``/``[gnss]``/``[taff]``/``[telecommands]`` sections
  (:meth:`Interface.section`, ``master/experiment/schema.py``);
- the Monte Carlo defaults and clips (:attr:`Var.default`, :meth:`Range.clip`);
- the tables of docs/interfaces.md (``master/export/interface_doc.py``).

Standard library only: the package is bundled into every FMU.
"""

from __future__ import annotations

import datetime as _dt
import math
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any

REAL, INTEGER, BOOLEAN, STRING = "Real", "Integer", "Boolean", "String"
"""FMI 2.0 variable types (the names fmpy reports as ``ModelVariable.type``)."""
PARAMETER, INPUT, OUTPUT = "parameter", "input", "output"
"""FMI 2.0 causalities used by the units."""
FIXED, DISCRETE, CONTINUOUS = "fixed", "discrete", "continuous"
"""FMI 2.0 variabilities used by the units."""

WHO = ("leader", "chaser")
"""The two spacecraft, as the ``<who>_`` prefix of a name: the leader (TSX) and the chaser (TDX)."""
AXES = ("x", "y", "z")
"""Cartesian axes, as the ``_<axis>`` suffix of an ECI or ECEF name."""
RTN = ("r", "t", "n")
"""Axes of the chaser's Hill frame (radial, along-track, cross-track), as the ``_<axis>`` suffix."""
ROE = ("da", "dex", "dey", "dix", "diy", "du")
"""The relative orbit elements of Eq. (4), as the ``_<element>`` suffix (``roe_est_da``, ...)."""
PY_TYPE = {REAL: float, INTEGER: int, BOOLEAN: bool, STRING: str}
"""The Python type of each FMI type (a value of the variable, an event's argument)."""
_KIND_NAME = {REAL: "number", INTEGER: "integer", BOOLEAN: "true/false", STRING: "string"}


def _g(x: float, integer: bool = False) -> str:
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return str(int(x)) if integer else f"{x:g}"


@dataclass(frozen=True)
class Range:
    """An interval of allowed values; each end closed or open, possibly infinite."""

    lo: float = -math.inf
    hi: float = math.inf
    lo_open: bool = False
    hi_open: bool = False

    @classmethod
    def parse(cls, text: str) -> "Range":
        """``"[0, 1)"``, ``"(0, inf)"``, ``"[-360, 360]"``: brackets closed, parentheses open.

        >>> Range.parse("(0, 180)").contains(180.0)
        False
        """
        s = text.strip()
        if len(s) < 5 or s[0] not in "[(" or s[-1] not in "])" or s.count(",") != 1:
            raise ValueError(f"cannot parse range {text!r} (write e.g. '[0, 1)')")
        lo, hi = (float(p) for p in s[1:-1].split(","))
        if not lo <= hi:
            raise ValueError(f"range {text!r}: lower end above upper end")
        return cls(lo, hi, s[0] == "(" or lo == -math.inf, s[-1] == ")" or hi == math.inf)

    def contains(self, x: float) -> bool:
        """True when ``x`` lies in the interval (NaN never does)."""
        above = x > self.lo if self.lo_open else x >= self.lo
        below = x < self.hi if self.hi_open else x <= self.hi
        return bool(above and below)

    def describe(self, *, integer: bool = False) -> str:
        """``"in [0, 1)"``, ``"> 0"``, ``">= 0"``, ``"<= 5"`` (with the number format of messages;
        ``integer``: the ends written in full)."""
        lo_inf, hi_inf = self.lo == -math.inf, self.hi == math.inf
        lo, hi = _g(self.lo, integer), _g(self.hi, integer)
        if lo_inf and hi_inf:
            return ""
        if hi_inf:
            return f"{'>' if self.lo_open else '>='} {lo}"
        if lo_inf:
            return f"{'<' if self.hi_open else '<='} {hi}"
        return f"in {'(' if self.lo_open else '['}{lo}, {hi}{')' if self.hi_open else ']'}"

    def clip(self, x: float) -> float:
        """``x`` moved into the interval (to a closed end, or just inside an open one)."""
        if not self.contains(x):
            if x <= self.lo or math.isnan(x):
                x = math.nextafter(self.lo, math.inf) if self.lo_open else self.lo
            else:
                x = math.nextafter(self.hi, -math.inf) if self.hi_open else self.hi
        return float(x)


@dataclass(frozen=True)
class Var:
    """One FMU variable: everything any part of the project needs to know about it.

    ``section``: the scenario section that may set it (``""``: a scenario cannot: outputs,
    wired inputs, seeds derived from the scenario seed).  ``check``: a further test of the
    value (e.g. the syntax of a String), returning the reason to refuse it or None.
    ``depends``: for an output, the inputs it depends on directly within a step.
    ``required``: whether an FMU run in this unit's place must have it (``taff check-fmu``,
    :mod:`master.experiment.foreign`).  Every output is required (the testbed records and wires them);
    an input that is not is simply not fed by the testbed when a foreign FMU lacks it (an aid
    such as the a-priori maneuvers, or a telecommand); a parameter never is (a scenario that sets
    one the FMU lacks is refused instead).
    """

    name: str
    type: str
    causality: str
    variability: str
    unit: str = ""
    default: Any = None
    range: Range | None = None
    description: str = ""
    section: str = ""
    check: Callable[[Any], str | None] | None = field(default=None, compare=False)
    depends: tuple[str, ...] = ()
    choices: tuple[str, ...] = ()
    """For a String: the values allowed (empty: any)."""
    required: bool = True

    @property
    def py_type(self) -> type:
        return PY_TYPE[self.type]

    def describe(self) -> str:
        """What the value must be, for messages and docs: ``"number in [0, 1)"``."""
        text = _KIND_NAME[self.type]
        if self.choices:
            return f"{text}, one of {', '.join(repr(c) for c in self.choices)}"
        bounds = self.range.describe(integer=self.type == INTEGER) if self.range is not None else ""
        return f"{text} {bounds}" if bounds else text

    def accepts_type(self, value: Any) -> bool:
        """Whether ``value`` has this variable's type (an int is a Real; a bool is never a number)."""
        if self.type == BOOLEAN:
            return isinstance(value, bool)
        if isinstance(value, bool):
            return False
        if self.type == REAL:
            return isinstance(value, (int, float))
        return isinstance(value, self.py_type)

    def problem(self, value: Any) -> str | None:
        """Why ``value`` is refused (type, finiteness, range, :attr:`check`), or None."""
        if not self.accepts_type(value):
            text = self.describe()
            return f"must be {'an' if text[0] in 'aeiou' else 'a'} {text}, got {value!r}"
        if self.type in (REAL, INTEGER):
            if not math.isfinite(value):
                return f"must be a finite {self.describe()}, got {value!r}"
            if self.range is not None and not self.range.contains(value):
                return f"must be {self.range.describe(integer=self.type == INTEGER)}, got {value!r}"
        if self.choices and value not in self.choices:
            return f"must be one of {', '.join(repr(c) for c in self.choices)}, got {value!r}"
        if self.check is not None:
            return self.check(value)
        return None

    @property
    def fmi_bounds(self) -> tuple[float | None, float | None]:
        """``(min, max)`` for modelDescription.xml (FMI bounds are closed; None: not written)."""
        if self.range is None or self.type not in (REAL, INTEGER):
            return None, None
        lo = self.range.lo if math.isfinite(self.range.lo) else None
        hi = self.range.hi if math.isfinite(self.range.hi) else None
        if self.type == INTEGER:
            lo = None if lo is None else math.floor(lo) + (1 if self.range.lo_open and lo == math.floor(lo) else 0)
            hi = None if hi is None else math.ceil(hi) - (1 if self.range.hi_open and hi == math.ceil(hi) else 0)
        return lo, hi


def _range(r: Range | str | None) -> Range | None:
    return Range.parse(r) if isinstance(r, str) else r


def parameter(name: str, type: str, unit: str, default: Any, range: Range | str | None, description: str, *,
              section: str = "", check: Callable[[Any], str | None] | None = None, choices: tuple[str, ...] = ()) -> Var:
    """A fixed parameter (set before initialisation)."""
    return Var(name, type, PARAMETER, FIXED, unit if type == REAL else "", default, _range(range), description, section, check,
               choices=tuple(choices), required=False)


def utc_epoch(text: str) -> _dt.datetime:
    """Parse an ISO 8601 UTC string ('2012-06-01T00:00:00' or with 'Z' / '+00:00').

    Returns a timezone-aware UTC datetime; raises ValueError on anything else (a non-UTC
    offset included).

    >>> utc_epoch("2012-06-01T00:00:00Z").isoformat()
    '2012-06-01T00:00:00+00:00'
    """
    s = str(text).strip()
    if s.endswith(("Z", "z")):
        s = s[:-1] + "+00:00"
    try:
        t = _dt.datetime.fromisoformat(s)
    except ValueError:
        raise ValueError(f"must be an ISO 8601 UTC time, got {text!r}") from None
    if t.tzinfo is None:
        t = t.replace(tzinfo=_dt.timezone.utc)
    if t.utcoffset() != _dt.timedelta(0):
        raise ValueError(f"must be UTC (offset 0), got {text!r}")
    return t


def epoch_problem(text: str) -> str | None:
    """Why ``text`` is not an ISO 8601 UTC time (:func:`utc_epoch`), or None: a :attr:`Var.check`."""
    try:
        utc_epoch(text)
    except ValueError as exc:
        return str(exc)
    return None


def inport(name: str, type: str, unit: str, default: Any, description: str, *, variability: str = DISCRETE,
          range: Range | str | None = None, section: str = "", required: bool = True) -> Var:
    """An input (wired from another unit, or a telecommand set by the master when ``section``);
    ``required=False``: a foreign FMU may lack it (:attr:`Var.required`)."""
    return Var(name, type, INPUT, variability, unit if type == REAL else "", default, _range(range), description, section,
               required=required)


def outport(name: str, type: str, unit: str, default: Any, description: str, *, variability: str = DISCRETE,
           depends: Iterable[str] = ()) -> Var:
    """An output; ``default`` is its value before the first computation."""
    return Var(name, type, OUTPUT, variability, unit if type == REAL else "", default, None, description, depends=tuple(depends))


class InterfaceError(ValueError):
    """An interface declaration is inconsistent (raised at import of the unit's interface module)."""


class Interface:
    """The ordered variables of one unit; the order is the FMU's (registration, value references)."""

    def __init__(self, unit: str, variables: Iterable[Var], *, events: tuple = (), event_category: str = ""):
        self.unit = unit
        self.variables: tuple[Var, ...] = tuple(variables)
        self.events = tuple(events)
        """The unit's event types (:class:`fmu_support.events.EventType`), if it raises events."""
        self.event_category = event_category
        """The FMI log category its events are logged under ("" when it raises none)."""
        self._by_name = {v.name: v for v in self.variables}
        self._validate()

    def _validate(self) -> None:
        problems = []
        if len(self._by_name) != len(self.variables):
            seen: set[str] = set()
            problems += [f"{v.name} declared twice" for v in self.variables if v.name in seen or seen.add(v.name)]
        for v in self.variables:
            if v.type not in PY_TYPE:
                problems.append(f"{v.name}: unknown type {v.type!r}")
                continue
            if v.type == REAL and not v.unit:
                problems.append(f"{v.name}: a Real needs a unit ('1' when dimensionless)")
            if v.causality != OUTPUT:
                why = v.problem(v.default) if v.type != REAL or math.isfinite(v.default) else None
                if why:
                    problems.append(f"{v.name}: default {v.default!r} refused by its own range: {why}")
            for dep in v.depends:
                if self._by_name.get(dep) is None or self._by_name[dep].causality != INPUT:
                    problems.append(f"{v.name}: depends on {dep!r}, which is not an input")
        if problems:
            raise InterfaceError(f"{self.unit} interface: " + "; ".join(problems))

    # -- lookup ---------------------------------------------------------------------------
    def __iter__(self) -> Iterator[Var]:
        return iter(self.variables)

    def __len__(self) -> int:
        return len(self.variables)

    def __contains__(self, name: object) -> bool:
        return name in self._by_name

    def __getitem__(self, name: str) -> Var:
        return self._by_name[name]

    def get(self, name: str) -> Var | None:
        return self._by_name.get(name)

    def of(self, causality: str, *types: str) -> tuple[Var, ...]:
        """The variables of one causality (and of the given types, when any), in order."""
        return tuple(v for v in self.variables if v.causality == causality and (not types or v.type in types))

    def names(self, causality: str, *types: str) -> tuple[str, ...]:
        return tuple(v.name for v in self.of(causality, *types))

    def section(self, name: str) -> dict[str, Var]:
        """The variables a scenario section ``name`` may set, by name, in order."""
        return {v.name: v for v in self.variables if v.section == name}

    def sections(self) -> tuple[str, ...]:
        """The scenario sections this unit's variables belong to, in order of first appearance."""
        return tuple(dict.fromkeys(v.section for v in self.variables if v.section))

    # -- generated metadata -----------------------------------------------------------------
    def defaults(self, causality: str | None = None) -> dict[str, Any]:
        """Name -> default (start value) of every variable (of one causality, when given)."""
        return {v.name: v.default for v in self.variables if causality is None or v.causality == causality}

    def units(self) -> dict[str, str]:
        """Name -> unit of every Real variable (modelDescription ``unit=``)."""
        return {v.name: v.unit for v in self.variables if v.type == REAL}

    def dependencies(self) -> dict[str, list[str]]:
        """Output -> the inputs it depends on directly (modelDescription ``Outputs``)."""
        return {v.name: list(v.depends) for v in self.variables if v.causality == OUTPUT}

    def bounds(self) -> dict[str, tuple[float | None, float | None]]:
        """Name -> (min, max) of every bounded Real or Integer variable (modelDescription)."""
        return {v.name: v.fmi_bounds for v in self.variables if v.fmi_bounds != (None, None)}

    # -- checking values ----------------------------------------------------------------------
    def problems(self, values: Mapping[str, Any]) -> list[tuple[str, str]]:
        """``(name, reason)`` for each given value this interface refuses (unknown names included)."""
        out = []
        for name, value in values.items():
            var = self._by_name.get(name)
            if var is None:
                out.append((name, f"is not a variable of the {self.unit} unit"))
                continue
            why = var.problem(value)
            if why:
                out.append((name, why))
        return out


__all__ = ["BOOLEAN", "CONTINUOUS", "DISCRETE", "FIXED", "INPUT", "INTEGER", "OUTPUT", "PARAMETER", "PY_TYPE", "REAL", "STRING",
           "Interface", "InterfaceError", "Range", "Var", "epoch_problem", "inport", "outport", "parameter", "utc_epoch"]
