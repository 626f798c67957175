"""Telecommands of the flight software and their validation.

A telecommand set is accepted whole or refused whole: a refused set leaves the previously
accepted one in force, and the refusal is reported in the outputs (never an exception).
Each field is one telecommand input ``tc_*`` of the FMU (:data:`taff_fmu.interface.TELECOMMANDS`:
defaults, units, allowed ranges); :meth:`Telecommands.from_inputs` and
:meth:`Telecommands.to_inputs` convert, and :func:`telecommand_problems` checks the ranges there.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from .interface import INTERFACE, ROE, TELECOMMANDS
from .safety import min_rn_separation_m

_D = {v.name: v.default for v in TELECOMMANDS}


@dataclass(frozen=True)
class Telecommands:
    """Ground telecommands (the ``tc_*`` inputs).  Lengths in metres, times in seconds."""

    inplane_enabled: bool = _D["tc_inplane_enabled"]
    outofplane_enabled: bool = _D["tc_outofplane_enabled"]
    roe_nominal_m: tuple[float, float, float, float, float, float] = tuple(_D[f"tc_roe_nominal_{c}"] for c in ROE)
    """Nominal ROE (Da, aDex, aDey, aDix, aDiy, aDu) (m); the default is the paper's TanDEM-X formation."""
    control_period_orbits: int = _D["tc_control_period_orbits"]
    """N of Eq. (31), integer number of orbits of one control period."""
    exclusion_start_s: float = math.nan
    """Start of the maneuver exclusion window (s since epoch); NaN: no window."""
    exclusion_end_s: float = math.nan
    """End of the maneuver exclusion window (s since epoch); NaN: no window."""
    cmd_lead_time_s: float = _D["tc_cmd_lead_time"]
    """A maneuver command is issued this long before its epoch (covers half the longest burn)."""
    oop_tolerance_m: float = _D["tc_oop_tolerance"]
    """Out-of-plane control: a |dDi| correction above this triggers a cross-track maneuver (m)."""
    safety_threshold_m: float = _D["tc_safety_threshold"]
    """Passive-safety alarm: predicted minimum R/N separation of Eq. (56) below this (m)."""
    drift_compensation: bool = _D["tc_drift_compensation"]
    """Put the differential-drag drift of Du (Eq. 36, estimated on board) into the control law (off in the paper)."""
    midcycle_trim: bool = _D["tc_midcycle_trim"]
    """Beyond the paper: one along-track trim burn in the middle of each period re-aims Du at its target."""
    ground_reaction: bool = _D["tc_ground_reaction"]
    """After an applied ground maneuver (announced) whose execution error moved Da beyond three of its
    1-sigma, or a start of the filter (the first, or a re-initialisation) that finds Da that far from
    the plan, a correction pair as soon as the estimate is usable, then the regular cycle (docs/taff.md, "Reaction to a ground maneuver");
    false: the next regular cycle corrects it, as without this telecommand."""
    paper_du_law: bool = _D["tc_paper_du_law"]
    """The paper's Du guidance: Eq. (34) as printed and, unless compensating, the J2 drift of Du in the
    window (Eq. 38) instead of in the control law (Eq. 43).  Default: J2 in Eq. (43), the window centred
    on the stationary excursion of the pair (docs/taff.md)."""

    def exclusion_windows_s(self) -> tuple[tuple[float, float], ...]:
        """The active exclusion windows as (start, end) pairs (s)."""
        if math.isnan(self.exclusion_start_s) or math.isnan(self.exclusion_end_s):
            return ()
        return ((self.exclusion_start_s, self.exclusion_end_s),)

    @classmethod
    def from_inputs(cls, values: Mapping[str, Any]) -> "Telecommands":
        """The set the ``tc_*`` input values stand for (missing ones at their defaults).

        An exclusion window with end < 0 s means none.  Values are passed on with their FMU
        type and not checked here (:func:`telecommand_problems` does).
        """
        v = {**_D, **values}
        kwargs: dict[str, Any] = {"roe_nominal_m": tuple(float(v[f"tc_roe_nominal_{c}"]) for c in ROE)}
        start, end = float(v["tc_exclusion_start"]), float(v["tc_exclusion_end"])
        kwargs["exclusion_start_s"], kwargs["exclusion_end_s"] = (math.nan, math.nan) if end < 0.0 else (start, end)
        for field_name, name in _SCALAR_INPUTS.items():
            kwargs[field_name] = INTERFACE[name].py_type(v[name])
        return cls(**kwargs)

    def to_inputs(self) -> dict[str, Any]:
        """The ``tc_*`` input values of this set (no window: both ends -1 s)."""
        out = {f"tc_roe_nominal_{c}": float(x) for c, x in zip(ROE, self.roe_nominal_m)}
        none = math.isnan(self.exclusion_start_s) or math.isnan(self.exclusion_end_s)
        out["tc_exclusion_start"] = -1.0 if none else self.exclusion_start_s
        out["tc_exclusion_end"] = -1.0 if none else self.exclusion_end_s
        out.update({name: getattr(self, field_name) for field_name, name in _SCALAR_INPUTS.items()})
        return out


def _input_of(field_name: str) -> str:
    """The ``tc_*`` input of a scalar field: ``tc_<field>``, or without the field's unit suffix."""
    for name in (f"tc_{field_name}", f"tc_{field_name.rsplit('_', 1)[0]}"):
        if name in _D:
            return name
    raise KeyError(f"Telecommands.{field_name} has no tc_* input in taff_fmu.interface")


_SCALAR_INPUTS = {f.name: _input_of(f.name) for f in fields(Telecommands) if f.name not in ("roe_nominal_m", "exclusion_start_s", "exclusion_end_s")}
"""Telecommands field -> its ``tc_*`` input, for every field that is one scalar input."""


def telecommand_problems(tc: Telecommands) -> list[str]:
    """Every reason to refuse ``tc``, one message per field; empty when it is acceptable.

    The range of each field is its input's (:data:`taff_fmu.interface.TELECOMMANDS`); beyond
    ranges: a window needs both ends and end >= start, and the nominal formation must be
    passively safe (Eq. 56 at least the alarm threshold).
    """
    problems: list[str] = []
    value = tc.roe_nominal_m
    if len(value) != 6 or not all(isinstance(v, (int, float)) and math.isfinite(v) for v in value):
        return ["roe_nominal_m: six finite values required"]
    start, end = tc.exclusion_start_s, tc.exclusion_end_s
    if math.isnan(start) != math.isnan(end):
        problems.append("exclusion window: start and end both set or both NaN")
    elif not math.isnan(start) and not (math.isfinite(start) and math.isfinite(end) and end >= start):
        problems.append(f"exclusion window: finite, end >= start required, got [{start}, {end}]")
    field_of = {name: f for f, name in _SCALAR_INPUTS.items()} | {f"tc_roe_nominal_{c}": "roe_nominal_m" for c in ROE}
    for name, why in INTERFACE.problems({k: v for k, v in tc.to_inputs().items() if k in field_of}):
        problems.append(f"{field_of[name]} ({name}): {why}")
    if not problems:
        separation = min_rn_separation_m(np.asarray(tc.roe_nominal_m, dtype=float))
        if separation < tc.safety_threshold_m:
            problems.append(
                f"roe_nominal_m: violates passive safety, Eq. (56) minimum R/N separation {separation:.1f} m"
                f" < threshold {tc.safety_threshold_m:.1f} m"
            )
    return problems


def input_problems(values: Mapping[str, Any]) -> list[tuple[str, str]]:
    """What the flight software refuses in these ``tc_*`` input values (the others at their
    defaults), by input name: ``[(name, reason)]``, empty when it accepts the set.  A reason
    that concerns several inputs (the window, passive safety) is given under the first of them
    in ``values``."""
    refused = INTERFACE.problems(values)
    if refused:
        return refused
    out = []
    for problem in telecommand_problems(Telecommands.from_inputs(values)):
        related = ("tc_exclusion",) if problem.startswith("exclusion") else ("tc_roe_nominal", "tc_safety_threshold")
        out.append((next((k for k in values if k.startswith(related)), related[0]), problem))
    return out
