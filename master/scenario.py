"""Scenarios: TOML files in ``scenarios/``, validated on load before any FMU starts.

A scenario has the sections ``[scenario]`` (name, length, seed), ``[orbit]``, ``[gnss]`` and
``[taff]`` (parameters of the three FMUs, by their FMU variable names), ``[telecommands]``
(the ``tc_*`` inputs of the TAFF FMU, set at the start), ``[ground]`` (how the ground's
a-priori maneuver information reaches TAFF) and, optionally, ``[montecarlo]`` (the dispersions
of a campaign, ``taff montecarlo``; see master/montecarlo.py).  Every key is checked against :data:`SCHEMA`:
an unknown key, a wrong type or a value out of range stops the load with one line naming the
key and the allowed range (:class:`ScenarioError`).  Keys left out take the unit's default.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

SCENARIO_DIR = Path(__file__).resolve().parents[1] / "scenarios"
DEFAULT_SCENARIO = "tandemx_n3"
STEP_S = 10.0
INT_MAX = 2**31 - 1


class ScenarioError(ValueError):
    """A scenario file cannot be used; the message is one line naming the file and the key."""


@dataclass(frozen=True)
class Key:
    """Allowed type and closed range (or, for a string, allowed values) of one scenario key."""

    kind: type
    lo: float | None = None
    hi: float | None = None
    choices: tuple[str, ...] = ()

    def describe(self) -> str:
        name = {float: "number", int: "integer", bool: "true/false", str: "string"}[self.kind]
        if self.choices:
            return f"{name}, one of {', '.join(repr(c) for c in self.choices)}"
        if self.lo is None and self.hi is None:
            return name
        return f"{name} in [{self.lo:g}, {self.hi:g}]"


def _keys(names, kind, lo=None, hi=None):
    return {n: Key(kind, lo, hi) for n in names}


def _measurement_model_keys() -> dict[str, Key]:
    """[gnss] keys of the measurement-level receiver model (issue 15), from gnss_fmu.measurement_config.

    ``epoch_utc`` is not among them: the gnss unit gets the [orbit] epoch (Scenario.unit_parameters).
    """
    from gnss_fmu.measurement_config import MODELS, measurement_parameters

    keys = {"model": Key(str, choices=MODELS)}
    for p in measurement_parameters():
        if p.name != "epoch_utc":
            keys[p.name] = Key(p.kind, p.lo, p.hi, p.choices)
    return keys


_WHO = ("leader", "chaser")
_RTN = ("r", "t", "n")
_ROE = ("da", "dex", "dey", "dix", "diy", "du")

SCHEMA: dict[str, dict[str, Key]] = {
    "scenario": {
        "name": Key(str),
        "description": Key(str),
        "days": Key(float, 1e-3, 30.0),
        "seed": Key(int, 0, INT_MAX),
        "step_s": Key(float, STEP_S, STEP_S),
    },
    "orbit": {
        "epoch_utc": Key(str),
        "leader_a": Key(float, 6.5e6, 8.0e6),
        "leader_e": Key(float, 0.0, 0.05),
        "leader_i_deg": Key(float, 0.0, 180.0),
        "leader_raan_deg": Key(float, -360.0, 360.0),
        "leader_argp_deg": Key(float, -360.0, 360.0),
        "leader_mean_anomaly_deg": Key(float, -360.0, 360.0),
        **_keys([f"roe0_{c}" for c in _ROE], float, -20_000.0, 20_000.0),
        "gravity_degree": Key(int, 0, 120),
        **_keys(["drag_enabled", "srp_enabled", "third_body_enabled", "relativity_enabled"], bool),
        **_keys([f"{w}_mass" for w in _WHO], float, 1.0, 1e5),
        **_keys([f"{w}_{q}" for w in _WHO for q in ("drag_area", "srp_area")], float, 0.0, 1e3),
        **_keys([f"{w}_{q}" for w in _WHO for q in ("cd", "cr")], float, 0.0, 5.0),
        "thrust_n": Key(float, 1e-4, 100.0),
        "thrust_mag_sigma": Key(float, 0.0, 0.5),
        "thrust_dir_sigma_deg": Key(float, 0.0, 30.0),
        "max_dv": Key(float, 0.0, 10.0),
        "ground_thrust_n": Key(float, 1e-3, 1e3),
        "ground_mag_sigma": Key(float, 0.0, 0.5),
        "ground_man_dv": Key(float, 0.0, 10.0),
        "ground_man_first": Key(float, 0.0, 1e8),
        "ground_man_interval": Key(float, 0.0, 1e8),
    },
    "gnss": {
        **_keys([f"pos_sigma_rel_rtn_{c}" for c in _RTN], float, 0.0, 1e3),
        **_keys([f"pos_bias_rel_rtn_{c}" for c in _RTN], float, -1e3, 1e3),
        **_keys([f"vel_sigma_rtn_{c}" for c in _RTN], float, 0.0, 10.0),
        "gm_tau": Key(float, 1.0, 1e5),
        "white_fraction": Key(float, 0.0, 1.0),
        "rx_correlation": Key(float, -0.99, 0.99),
        "isl_max_range": Key(float, 0.0, 1e7),
        **_keys(["isl_outages", "leader_rx_outages", "chaser_rx_outages", "leader_outlier_windows", "chaser_outlier_windows"], str),
        **_keys([f"{w}_outlier_rtn_{c}" for w in _WHO for c in _RTN], float, -1e6, 1e6),
        **_measurement_model_keys(),
    },
    "taff": {
        **_keys([f"meas_sigma_{c}" for c in _RTN], float, 1e-3, 1e3),
        **_keys([f"process_noise_{c}" for c in _ROE], float, 0.0, 1e3),
        "gate_sigma": Key(float, 1.0, 100.0),
        "max_dv": Key(float, 1e-4, 1.0),
    },
    "telecommands": {
        **_keys(["tc_inplane_enabled", "tc_outofplane_enabled", "tc_drift_compensation", "tc_midcycle_trim", "tc_paper_du_law"], bool),
        **_keys([f"tc_roe_nominal_{c}" for c in _ROE], float, -1e9, 1e9),
        "tc_control_period_orbits": Key(int, -1000, 1000),
        "tc_exclusion_start": Key(float, -1.0, 1e8),
        "tc_exclusion_end": Key(float, -1.0, 1e8),
        "tc_cmd_lead_time": Key(float, -1e6, 1e6),
        "tc_oop_tolerance": Key(float, -1e6, 1e6),
        "tc_safety_threshold": Key(float, -1e6, 1e6),
    },
    "ground": {
        "announce_maneuvers": Key(bool),
        "announce_leader": Key(bool),
        "announce_chaser": Key(bool),
    },
    "montecarlo": {  # dispersions of a campaign (master/montecarlo.py); 0 or absent: not dispersed
        "roe0_sigma_m": Key(float, 0.0, 1000.0),
        "ballistic_sigma": Key(float, 0.0, 0.5),
        "srp_sigma": Key(float, 0.0, 0.5),
        "thrust_n_sigma": Key(float, 0.0, 0.5),
        "thrust_error_scale_sigma": Key(float, 0.0, 1.0),
        "gps_sigma_scale_sigma": Key(float, 0.0, 1.0),
    },
}
"""Every key a scenario may hold.  The telecommands take any number: the flight software
validates them itself (a refused one is part of what a scenario may test)."""


@dataclass(frozen=True)
class Scenario:
    """A validated scenario.  ``orbit``, ``gnss``, ``taff`` and ``telecommands`` map FMU variable
    names to values; ``source`` is the file it came from."""

    name: str
    description: str
    days: float
    seed: int
    orbit: dict[str, Any] = field(default_factory=dict)
    gnss: dict[str, Any] = field(default_factory=dict)
    taff: dict[str, Any] = field(default_factory=dict)
    telecommands: dict[str, Any] = field(default_factory=dict)
    ground: dict[str, bool] = field(default_factory=dict)
    source: str = ""
    faults: tuple = ()
    """The validated ``[[faults]]`` entries (:class:`master.faults.Fault`)."""
    montecarlo: dict[str, float] = field(default_factory=dict)
    """Dispersions of a Monte Carlo campaign (``[montecarlo]``, see master/montecarlo.py); unused by one run."""

    @property
    def steps(self) -> int:
        """Number of 10 s communication steps."""
        return int(round(self.days * 86400.0 / STEP_S))

    @property
    def control_period_orbits(self) -> int:
        return int(self.telecommands.get("tc_control_period_orbits", 3))

    def announces(self, who: str) -> bool:
        """Whether the ground's a-priori information on ``who``'s maneuvers reaches TAFF."""
        return bool(self.ground.get("announce_maneuvers", True)) and bool(self.ground.get(f"announce_{who}", True))

    def unit_parameters(self, unit: str) -> dict[str, Any]:
        """Parameters of one FMU, with the seeds derived from the scenario seed unless given."""
        params = dict(getattr(self, unit)) if unit != "taff" else dict(self.taff)
        if unit == "orbit":
            params.setdefault("seed", self.seed)
        if unit == "gnss":
            params.setdefault("seed", (self.seed * 7919 + 1) % INT_MAX)
            if "epoch_utc" in self.orbit:  # the measurement model's constellation and Sun need the epoch
                params.setdefault("epoch_utc", self.orbit["epoch_utc"])
            if self.faults:
                from master.faults import gnss_parameters

                params = gnss_parameters(self.faults, params)
        return params

    def initial_telecommands(self) -> dict[str, Any]:
        """The telecommands set at the start: ``[telecommands]`` with an exclusion-window fault's window."""
        if not self.faults:
            return dict(self.telecommands)
        from master.faults import initial_telecommands

        return initial_telecommands(self.faults, self.telecommands)

    def with_days(self, days: float) -> "Scenario":
        check_value(self.source, "scenario", "days", days)
        return Scenario(**{**self.__dict__, "days": float(days)})


def check_value(source: str, section: str, key: str, value: Any) -> Any:
    """Check one value against the schema; returns it (ints accepted for numbers)."""
    spec = SCHEMA[section].get(key)
    where = f"{source}: [{section}] {key}"
    if spec is None:
        allowed = ", ".join(sorted(SCHEMA[section]))
        raise ScenarioError(f"{where}: unknown key (allowed in [{section}]: {allowed})")
    ok_type = isinstance(value, spec.kind) and not (spec.kind is not bool and isinstance(value, bool))
    if spec.kind is float and isinstance(value, int) and not isinstance(value, bool):
        value, ok_type = float(value), True
    if not ok_type:
        raise ScenarioError(f"{where}: expected {spec.describe()}, got {type(value).__name__} {value!r}")
    if spec.choices and value not in spec.choices:
        raise ScenarioError(f"{where}: {value!r} not allowed, expected {spec.describe()}")
    if spec.kind in (int, float):
        if not math.isfinite(value) or (spec.lo is not None and value < spec.lo) or (spec.hi is not None and value > spec.hi):
            raise ScenarioError(f"{where}: {value!r} out of range, expected {spec.describe()}")
    return value


def scenario_path(name_or_path: str | Path | None) -> Path:
    """A scenario by name (``tandemx_n3``) in scenarios/ or by path; None is the default scenario."""
    if name_or_path is None:
        name_or_path = DEFAULT_SCENARIO
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists():
        return p
    candidate = SCENARIO_DIR / f"{name_or_path}.toml"
    return candidate


def load_scenario(name_or_path: str | Path | None = None) -> Scenario:
    """Read and validate a scenario; raises :class:`ScenarioError` with a one-line message."""
    path = scenario_path(name_or_path)
    source = str(path)
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        known = ", ".join(sorted(p.stem for p in SCENARIO_DIR.glob("*.toml")))
        raise ScenarioError(f"{source}: no such scenario file (known scenarios: {known})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{source}: not valid TOML: {exc}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"{source}: cannot read: {exc}") from None
    sections: dict[str, dict[str, Any]] = {}
    faults_raw = raw.pop("faults", None)
    for section, body in raw.items():
        if section not in SCHEMA:
            raise ScenarioError(f"{source}: unknown section [{section}] (allowed: {', '.join(SCHEMA)}, [[faults]])")
        if not isinstance(body, dict):
            raise ScenarioError(f"{source}: {section} must be a [section] table, got {type(body).__name__}")
        sections[section] = {key: check_value(source, section, key, value) for key, value in body.items()}
    head = sections.get("scenario", {})
    for required in ("name", "days"):
        if required not in head:
            raise ScenarioError(f"{source}: [scenario] {required}: missing (expected {SCHEMA['scenario'][required].describe()})")
    faults: tuple = ()
    if faults_raw is not None:
        from master.faults import parse_faults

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
    )
