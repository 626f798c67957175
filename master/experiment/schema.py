"""Every key a scenario may hold, its type and its allowed range: a leaf module of the master.

The unit sections are generated from the units' interfaces (:mod:`fmu_support.interface`):
``[orbit]``, ``[gnss]`` and ``[taff]`` hold the parameters of the three FMUs and
``[telecommands]`` the taff ``tc_*`` inputs, with the ranges the units themselves enforce (the
same :class:`~fmu_support.interface.Var` objects).  What a range cannot say (a ground burn
starting before t0, a passively unsafe nominal formation, ...) is asked of the unit's own
acceptance function (:data:`UNIT_ACCEPTS`), so that a scenario the loader accepts is one the
units accept: bad scenarios stop before any FMU starts.  ``[scenario]``, ``[ground]`` and
``[montecarlo]`` are the master's own, and so is ``[units]``: per unit, an FMU to run in its place
(a path; :mod:`master.experiment.foreign` checks the FMU itself before the run starts).

Imports no other module of the master.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any

from fmu_support.interface import BOOLEAN, INTEGER, REAL, STRING, Interface, Var, parameter
from gnss_fmu.config import parameter_problems as gnss_problems
from gnss_fmu.interface import INTERFACE as GNSS
from orbit_fmu.config import parameter_problems as orbit_problems
from orbit_fmu.interface import INTERFACE as ORBIT
from taff_fmu.interface import INTERFACE as TAFF
from taff_fmu.telecommands import input_problems as telecommand_problems

STEP_S = 10.0
"""The fixed communication step h of the testbed, s."""
INT_MAX = 2**31 - 1
"""Largest fmi2Integer (seeds)."""
DEFAULT_ANNOUNCE_LEAD_S = 21600.0
"""Default ``[ground] announce_lead_s`` (s): 6 h, about four orbits -- the plan uploaded at a ground
contact hours before execution (master/engine/ground.py), well beyond the one orbit TAFF needs to keep its
pairs clear of the burn."""

INTERFACES: dict[str, Interface] = {"orbit": ORBIT, "gnss": GNSS, "taff": TAFF}
"""The units in stepping order, by name."""


class ScenarioError(ValueError):
    """A scenario file cannot be used; the message is one line naming the file and the key."""


def _key(section: str, name: str, type_: str, range_: str | None, description: str, *, unit: str = "1", default: Any = None) -> Var:
    return parameter(name, type_, unit, default if default is not None else {STRING: "", BOOLEAN: False}.get(type_, 0),
                     range_, description, section=section)


SCHEMA: dict[str, dict[str, Var]] = {
    "scenario": {v.name: v for v in (
        _key("scenario", "name", STRING, None, "name of the scenario (required)"),
        _key("scenario", "description", STRING, None, "one line on what it is"),
        _key("scenario", "days", REAL, "[1e-3, 30]", "simulated days (required)", unit="d", default=1.0),
        _key("scenario", "seed", INTEGER, f"[0, {INT_MAX}]", "seed of the run; the orbit and gnss seeds derive from it (default 1)", default=1),
        _key("scenario", "step_s", REAL, f"[{STEP_S:g}, {STEP_S:g}]", "communication step (fixed)", unit="s", default=STEP_S),
    )},
    "orbit": ORBIT.section("orbit"),
    "gnss": GNSS.section("gnss"),
    "taff": TAFF.section("taff"),
    "telecommands": TAFF.section("telecommands"),
    "ground": {v.name: v for v in (
        _key("ground", "announce_maneuvers", BOOLEAN, None, "the ground's maneuver plan reaches TAFF as a-priori information (Eq. 24; default true)", default=True),
        _key("ground", "announce_leader", BOOLEAN, None, "... for the leader's maneuvers (default true)", default=True),
        _key("ground", "announce_chaser", BOOLEAN, None, "... for the chaser's maneuvers (default true)", default=True),
        _key("ground", "announce_lead_s", REAL, "[0, 1e7]", "how long before its execution a ground maneuver reaches TAFF, with its commanded "
             f"impulse (master/engine/ground.py; default {DEFAULT_ANNOUNCE_LEAD_S:g} s, the plan uploaded hours ahead); 0: only after execution, "
             "from the orbit unit's report", unit="s", default=DEFAULT_ANNOUNCE_LEAD_S),
    )},
    "units": {unit: parameter(unit, STRING, "", "", None, f"an FMU to run in the {unit} unit's place instead of fmus/{unit}.fmu "
                              "(path, relative to the scenario file; checked by taff check-fmu)", section="units",
                              check=lambda text: None if text.strip() else "must be the path of an FMU")
              for unit in INTERFACES},
    "montecarlo": {v.name: v for v in (  # dispersions of a campaign (master/campaigns/dispersion.py); 0 or absent: not dispersed
        _key("montecarlo", "roe0_sigma_m", REAL, "[0, 1000]", "each initial ROE roe0_* + sigma z", unit="m", default=0.0),
        _key("montecarlo", "ballistic_sigma", REAL, "[0, 0.5]", "each satellite's cd x (1 + sigma z)", default=0.0),
        _key("montecarlo", "srp_sigma", REAL, "[0, 0.5]", "each satellite's cr x (1 + sigma z)", default=0.0),
        _key("montecarlo", "thrust_n_sigma", REAL, "[0, 0.5]", "thrust_n x (1 + sigma z)", default=0.0),
        _key("montecarlo", "thrust_error_scale_sigma", REAL, "[0, 1]", "thrust_mag_sigma, thrust_dir_sigma_deg x exp(sigma z)", default=0.0),
        _key("montecarlo", "gps_sigma_scale_sigma", REAL, "[0, 1]", "pos_sigma_rel_rtn_* x exp(sigma z)", default=0.0),
    )},
}
"""Every key a scenario may hold, by section."""

SECTION_UNIT = {"orbit": "orbit", "gnss": "gnss", "taff": "taff", "telecommands": "taff"}
"""The unit whose variables each unit section sets."""

UNIT_ACCEPTS: dict[str, Callable[[Mapping[str, Any]], list[tuple[str, str]]]] = {
    "orbit": orbit_problems,
    "gnss": gnss_problems,
    "telecommands": telecommand_problems,
}
"""Per unit section: the unit's own acceptance of a whole set of values (the others at their
defaults), ``[(key, reason)]``; ``[taff]`` parameters have ranges only."""


def _where(source: str, section: str, key: str) -> str:
    return f"{source}: [{section}] {key}"


def _spec(source: str, section: str, key: str) -> Var:
    spec = SCHEMA[section].get(key)
    if spec is None:
        allowed = ", ".join(sorted(SCHEMA[section]))
        raise ScenarioError(f"{_where(source, section, key)}: unknown key (allowed in [{section}]: {allowed})")
    return spec


def check_type(source: str, section: str, key: str, value: Any) -> Any:
    """The value of a known key if it has the key's type (an int is accepted for a Real and
    returned as a float; a Real or Integer must be finite and an Integer fit an fmi2Integer)."""
    spec = _spec(source, section, key)
    if not spec.accepts_type(value):
        raise ScenarioError(f"{_where(source, section, key)}: expected {spec.describe()}, got {type(value).__name__} {value!r}")
    if spec.type == REAL:
        value = float(value)
    if spec.type in (REAL, INTEGER) and not (math.isfinite(value) and abs(value) <= (INT_MAX if spec.type == INTEGER else math.inf)):
        raise ScenarioError(f"{_where(source, section, key)}: {value!r} out of range, expected {spec.describe()}")
    return value


def check_value(source: str, section: str, key: str, value: Any) -> Any:
    """One value checked against the schema (type, range, the key's own check); returns it."""
    value = check_type(source, section, key, value)
    spec = SCHEMA[section][key]
    if spec.type in (REAL, INTEGER) and spec.range is not None and not spec.range.contains(value):
        raise ScenarioError(f"{_where(source, section, key)}: {value!r} out of range, expected {spec.describe()}")
    if spec.choices and value not in spec.choices:
        raise ScenarioError(f"{_where(source, section, key)}: {value!r} not allowed, expected {spec.describe()}")
    if spec.check is not None:
        why = spec.check(value)
        if why:
            raise ScenarioError(f"{_where(source, section, key)}: {why}")
    return value


def check_section(source: str, section: str, values: Mapping[str, Any]) -> None:
    """A section's values together, as the unit receiving them accepts them (each value already
    checked by :func:`check_value`)."""
    accepts = UNIT_ACCEPTS.get(section)
    if accepts is None or not values:
        return
    refused = accepts(values)
    if refused:
        key, why = refused[0]
        raise ScenarioError(f"{_where(source, section, key)}: {why}")


__all__ = ["DEFAULT_ANNOUNCE_LEAD_S", "INTERFACES", "INT_MAX", "SCHEMA", "SECTION_UNIT", "STEP_S", "UNIT_ACCEPTS", "ScenarioError",
           "check_section", "check_type", "check_value"]
