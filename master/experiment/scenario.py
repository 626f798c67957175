"""Scenarios: TOML files in ``scenarios/``, validated on load before any FMU starts.

A scenario has the sections ``[scenario]`` (name, length, seed), ``[orbit]``, ``[gnss]`` and
``[taff]`` (parameters of the three FMUs, by their FMU variable names), ``[telecommands]``
(the ``tc_*`` inputs of the TAFF FMU, set at the start), ``[ground]`` (how the ground's
a-priori maneuver information reaches TAFF), optionally ``[montecarlo]`` (the dispersions
of a campaign, ``taff montecarlo``), ``[units]`` (an FMU to run in a unit's place, by unit name:
a path relative to the file, checked to exist here and as an FMU by master/experiment/foreign.py when
the run is planned) and ``[[faults]]`` (master/experiment/faults.py).  Every key is
checked against :data:`master.experiment.schema.SCHEMA` and each unit section as a whole by the unit's own
acceptance: an unknown key, a wrong type, a value out of range or a combination the unit would
refuse stops the load with one line naming the key and what is allowed (:class:`ScenarioError`).
Keys left out take the unit's default.

``extends = "<base>"`` (a scenario name, or a path relative to the file) at the top of a file
makes it the base's keys plus its own: each section key by key, the ``[[faults]]`` of the file
after the base's.  :meth:`Scenario.to_toml` writes a scenario back (resolved, without
``extends``) so that :func:`load_scenario` reads the same scenario.
"""

from __future__ import annotations

import dataclasses
import datetime
import json
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from master import REPO_ROOT
from master.experiment.faults import Fault, parse_faults
from fmu_support.interface import utc_epoch
from master.experiment.schema import INT_MAX, INTERFACES, SCHEMA, STEP_S, ScenarioError, check_section, check_value

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

SCENARIO_DIR = REPO_ROOT / "scenarios"
DEFAULT_SCENARIO = "tandemx_n3"
UNIT_SECTIONS = ("orbit", "gnss", "taff", "telecommands")
"""The sections holding values of the FMUs."""

__all__ = ["DEFAULT_SCENARIO", "INT_MAX", "SCENARIO_DIR", "STEP_S", "Scenario", "ScenarioError", "load_scenario",
           "scenario_path"]


@dataclass(frozen=True)
class Scenario:
    """A validated scenario.  ``orbit``, ``gnss``, ``taff`` and ``telecommands`` map FMU variable
    names to values; ``source`` is the file it came from.  What the units receive from it is the
    run plan's job (:class:`master.experiment.plan.RunPlan`)."""

    name: str
    description: str
    days: float
    seed: int
    orbit: dict[str, Any] = field(default_factory=dict)
    gnss: dict[str, Any] = field(default_factory=dict)
    taff: dict[str, Any] = field(default_factory=dict)
    telecommands: dict[str, Any] = field(default_factory=dict)
    ground: dict[str, Any] = field(default_factory=dict)
    source: str = ""
    faults: tuple[Fault, ...] = ()
    """The validated ``[[faults]]`` entries (:class:`master.experiment.faults.Fault`)."""
    montecarlo: dict[str, float] = field(default_factory=dict)
    """Dispersions of a Monte Carlo campaign (``[montecarlo]``, master/campaigns/dispersion.py); unused by one run."""
    units: dict[str, str] = field(default_factory=dict)
    """Per unit, the path of an FMU to run in its place (``[units]``, ``taff run --fmu``), absolute."""

    @property
    def steps(self) -> int:
        """Number of 10 s communication steps."""
        return int(round(self.days * 86400.0 / STEP_S))

    def announces(self, who: str) -> bool:
        """Whether the ground's a-priori information on ``who``'s maneuvers reaches TAFF."""
        return bool(self.ground.get("announce_maneuvers", True)) and bool(self.ground.get(f"announce_{who}", True))

    @property
    def announce_lead_s(self) -> float:
        """How long before its execution a ground maneuver reaches TAFF (``[ground] announce_lead_s``), s."""
        return float(self.ground.get("announce_lead_s", SCHEMA["ground"]["announce_lead_s"].default))

    def with_days(self, days: float) -> "Scenario":
        check_value(self.source, "scenario", "days", days)
        _check_data_span(self.source, self.orbit, float(days))
        return dataclasses.replace(self, days=float(days))

    def data_notes(self) -> tuple[str, ...]:
        """Where the run takes Earth orientation or space weather from the bundled files' predictions."""
        from orbit_fmu.forces import bundled_data_span

        return bundled_data_span().notes(*_run_span(self.orbit, self.days))

    def with_units(self, units: dict[str, str], *, source: str = "--fmu") -> "Scenario":
        """The scenario with these FMUs in the units' places (added to, or replacing, its ``[units]``);
        relative paths are taken from the working directory."""
        checked = _units(source, {unit: str(Path(path).resolve()) for unit, path in units.items()})
        return dataclasses.replace(self, units={**self.units, **checked})

    def to_toml(self, *, comment: str = "") -> str:
        """The scenario as a TOML file :func:`load_scenario` reads back as this scenario
        (every section, ``[[faults]]`` included; ``comment`` as leading ``#`` lines)."""
        lines = [f"# {line}" for line in comment.splitlines()] + ["[scenario]"]
        lines += [f"name = {_toml_value(self.name)}", f"description = {_toml_value(self.description)}",
                  f"days = {_toml_value(float(self.days))}", f"seed = {self.seed}"]
        for section in (*UNIT_SECTIONS, "ground", "montecarlo", "units"):
            body = getattr(self, section)
            if body:
                lines += ["", f"[{section}]", *(f"{k} = {_toml_value(v)}" for k, v in body.items())]
        for fault in self.faults:
            lines += ["", "[[faults]]", *(f"{k} = {_toml_value(v)}" for k, v in fault.to_table().items())]
        return "\n".join(lines) + "\n"


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ("nan" if math.isnan(v) else ("inf" if v > 0 else "-inf"))
    if isinstance(v, int):
        return repr(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return json.dumps(str(v))


def scenario_path(name_or_path: str | Path | None, *, relative_to: Path | None = None) -> Path:
    """A scenario by name (``tandemx_n3``) in scenarios/ or by path (relative to ``relative_to``
    when given); None is the default scenario."""
    if name_or_path is None:
        name_or_path = DEFAULT_SCENARIO
    p = Path(name_or_path)
    if relative_to is not None and not p.is_absolute() and (relative_to / p).exists():
        return relative_to / p
    if p.suffix == ".toml" or p.exists():
        return p
    return SCENARIO_DIR / f"{name_or_path}.toml"


def _read_raw(path: Path, chain: tuple[Path, ...] = ()) -> dict[str, Any]:
    """The TOML tables of ``path`` with its ``extends`` chain resolved (sections merged key by
    key, the base's ``faults`` first)."""
    source = str(path)
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        known = ", ".join(sorted(p.stem for p in SCENARIO_DIR.glob("*.toml")))
        where = f" (extended by {chain[-1]})" if chain else ""
        raise ScenarioError(f"{source}{where}: no such scenario file (known scenarios: {known})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{source}: not valid TOML: {exc}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"{source}: cannot read: {exc}") from None
    if isinstance(raw.get("units"), dict):  # FMU paths are relative to the file that names them
        raw["units"] = {k: str((path.parent / v).resolve()) if isinstance(v, str) and v.strip() else v for k, v in raw["units"].items()}
    base_name = raw.pop("extends", None)
    if base_name is None:
        return raw
    if not isinstance(base_name, str):
        raise ScenarioError(f"{source}: extends: expected the name or path of a scenario, got {base_name!r}")
    base_path = scenario_path(base_name, relative_to=path.parent)
    if base_path.resolve() in {p.resolve() for p in (*chain, path)}:
        raise ScenarioError(f"{source}: extends {base_name!r}, which extends it back (a circle)")
    base = _read_raw(base_path, (*chain, path))
    merged = dict(base)
    for section, body in raw.items():
        if section == "faults" and isinstance(body, list) and isinstance(base.get("faults", []), list):
            merged["faults"] = [*base.get("faults", []), *body]
        elif isinstance(body, dict) and isinstance(base.get(section), dict):
            merged[section] = {**base[section], **body}
        else:
            merged[section] = body
    return merged


def _units(source: str, units: dict[str, Any]) -> dict[str, str]:
    """``[units]`` checked: known units, each an existing file."""
    checked = {unit: check_value(source, "units", unit, path) for unit, path in units.items()}
    for unit, path in checked.items():
        if not Path(path).is_file():
            raise ScenarioError(f"{source}: [units] {unit}: no such file {path}")
    return checked


def _run_span(orbit: dict[str, Any], days: float) -> tuple[datetime.datetime, datetime.datetime]:
    """First and last UTC instant of a run of ``days`` from the scenario's (or the unit's default) epoch."""
    start = utc_epoch(orbit.get("epoch_utc", INTERFACES["orbit"]["epoch_utc"].default))
    return start, start + datetime.timedelta(days=days)


def _check_data_span(source: str, orbit: dict[str, Any], days: float) -> None:
    """Refuse a run outside the Earth-orientation and space-weather data brahe ships."""
    from orbit_fmu.forces import bundled_data_span

    problem = bundled_data_span().problem(*_run_span(orbit, days))
    if problem:
        raise ScenarioError(f"{source}: [orbit] epoch_utc: the run {problem}")


def load_scenario(name_or_path: str | Path | None = None) -> Scenario:
    """Read and validate a scenario; raises :class:`ScenarioError` with a one-line message."""
    path = scenario_path(name_or_path)
    source = str(path)
    raw = _read_raw(path)
    sections: dict[str, dict[str, Any]] = {}
    faults_raw = raw.pop("faults", None)
    for section, body in raw.items():
        if section not in SCHEMA:
            raise ScenarioError(f"{source}: unknown section [{section}] (allowed: {', '.join(SCHEMA)}, [[faults]], extends)")
        if not isinstance(body, dict):
            raise ScenarioError(f"{source}: {section} must be a [section] table, got {type(body).__name__}")
        sections[section] = {key: check_value(source, section, key, value) for key, value in body.items()}
    for section in UNIT_SECTIONS:
        check_section(source, section, sections.get(section, {}))
    head = sections.get("scenario", {})
    for required in ("name", "days"):
        if required not in head:
            raise ScenarioError(f"{source}: [scenario] {required}: missing (expected {SCHEMA['scenario'][required].describe()})")
    _check_data_span(source, sections.get("orbit", {}), float(head["days"]))
    faults: tuple[Fault, ...] = ()
    if faults_raw is not None:
        faults = parse_faults(source, faults_raw, telecommands=sections.get("telecommands", {}))
    return Scenario(
        name=head["name"],
        description=head.get("description", ""),
        days=float(head["days"]),
        seed=int(head.get("seed", 1)),
        orbit=sections.get("orbit", {}),
        gnss=sections.get("gnss", {}),
        taff=sections.get("taff", {}),
        telecommands=sections.get("telecommands", {}),
        ground=sections.get("ground", {}),
        source=source,
        montecarlo=sections.get("montecarlo", {}),
        faults=faults,
        units=_units(source, sections.get("units", {})),
    )
