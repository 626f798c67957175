"""Fault injection: the ``[[faults]]`` entries of a scenario, validated, and applied to a run.

A fault is one table of the array ``[[faults]]`` with a ``kind``, a window ``start_s`` <= t <
``end_s`` (s since the scenario epoch, on the solution / update time t of a row) and the keys
of its kind.  Where each kind is injected (docs/faults.md has the expected behaviour):

| kind | keys | injected by |
|---|---|---|
| ``isl_outage`` | | gnss unit, parameter ``isl_outages`` |
| ``rx_outage`` | ``target`` leader/chaser | gnss unit, ``<target>_rx_outages`` |
| ``outlier`` | ``target``, ``jump_rtn_m`` [r, t, n] (default [1000, 0, 0]) | gnss unit, ``<target>_outlier_windows``, ``<target>_outlier_rtn_*`` |
| ``nan_solution`` | ``target``, ``value`` "nan"/"inf"/"-inf" | master, on the gnss -> taff wires: the six components, still flagged valid |
| ``stuck_solution`` | ``target`` leader/chaser/both | master, gnss -> taff: the last solution before ``start_s`` held, still valid |
| ``thruster_failure`` | | master, taff -> orbit: a command whose epoch is in the window never reaches the thrusters |
| ``thruster_scale`` | ``scale`` (0..2) | master, taff -> orbit: such a command is executed at ``scale`` times its size |
| ``unannounced_maneuver`` | ``target`` | master, orbit -> taff: the a-priori report of a ground maneuver whose epoch is in the window is never passed on |
| ``telecommand`` | any ``tc_*`` keys (checked for type only: a refused value is what such a fault tests), ``expect`` "refused" (default) / "accepted" | master, the ``ground`` source wired to the taff inputs: the set at ``start_s``, the previous values at ``end_s`` |
| ``exclusion_window`` | | telecommands ``tc_exclusion_start`` = ``start_s``, ``tc_exclusion_end`` = ``end_s`` from t = 0 |
| ``link_latency`` | ``delay_s`` (0..86400) | master, on the taff -> master link: each reply sent in the window reaches the master ``delay_s`` later (rounded up to whole steps); until then the master holds the newest reply it has |
| ``link_drop`` | | master, the taff -> master link: every reply sent in the window is lost; the master holds the last one it got |
| ``safety_alarm`` | | nothing: the window in which the scenario's formation is expected to fall below the passive-safety threshold (Eq. 56) |

The faults on the wires live in the master (the units stay unaware of the test); the ones the
sensor unit already models are its parameters (:func:`gnss_parameters`, used by the run plan).
This module is the spec only; the engine applies the faults on the wires through one hooks object
per unit (:mod:`master.engine.hooks`).  The recorded gnss columns are what TAFF saw.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from fmu_support.interface import RTN, WHO
from master.experiment.schema import SCHEMA, ScenarioError, check_type



@dataclass(frozen=True)
class KindSpec:
    """Keys of one fault kind: allowed targets (empty: no target) and extra keys with defaults."""

    targets: tuple[str, ...] = ()
    keys: tuple[str, ...] = ()


KINDS: dict[str, KindSpec] = {
    "isl_outage": KindSpec(),
    "rx_outage": KindSpec(targets=WHO),
    "outlier": KindSpec(targets=WHO, keys=("jump_rtn_m",)),
    "nan_solution": KindSpec(targets=WHO, keys=("value",)),
    "stuck_solution": KindSpec(targets=(*WHO, "both")),
    "thruster_failure": KindSpec(),
    "thruster_scale": KindSpec(keys=("scale",)),
    "unannounced_maneuver": KindSpec(targets=WHO),
    "telecommand": KindSpec(keys=("expect",)),  # plus tc_* keys, checked against the [telecommands] schema
    "exclusion_window": KindSpec(),
    "safety_alarm": KindSpec(),
    "link_latency": KindSpec(keys=("delay_s",)),
    "link_drop": KindSpec(),
}
COMMON_KEYS = ("kind", "start_s", "end_s", "target", "description")
NAN_VALUES = {"nan": math.nan, "inf": math.inf, "-inf": -math.inf}
TELECOMMAND_EXPECTATIONS = ("refused", "accepted")
"""What the flight software must do with a telecommand fault's set: refuse it whole, or take it."""
DEFAULT_JUMP_RTN_M = (1000.0, 0.0, 0.0)
"""The default jump: 1 km, radial (75 sigma of the radial GPS error)."""


@dataclass(frozen=True)
class Fault:
    """One validated fault: kind, window [start_s, end_s) (s), target and the kind's values."""

    kind: str
    start_s: float
    end_s: float
    target: str = ""
    description: str = ""
    jump_rtn_m: tuple[float, float, float] = DEFAULT_JUMP_RTN_M
    value: str = "nan"
    scale: float = 1.0
    telecommands: dict[str, Any] = field(default_factory=dict)
    expect: str = "refused"
    delay_s: float = 0.0

    def active(self, t_s: float) -> bool:
        return self.start_s <= t_s < self.end_s

    def to_table(self) -> dict[str, Any]:
        """The ``[[faults]]`` table this fault is read from (:func:`parse_fault` gives it back)."""
        table: dict[str, Any] = {"kind": self.kind, "start_s": self.start_s, "end_s": self.end_s}
        if self.target:
            table["target"] = self.target
        if self.description:
            table["description"] = self.description
        if self.kind == "outlier":
            table["jump_rtn_m"] = list(self.jump_rtn_m)
        elif self.kind == "nan_solution":
            table["value"] = self.value
        elif self.kind == "thruster_scale":
            table["scale"] = self.scale
        elif self.kind == "link_latency":
            table["delay_s"] = self.delay_s
        elif self.kind == "telecommand":
            table.update(self.telecommands)
            if self.expect != "refused":
                table["expect"] = self.expect
        return table

    @property
    def label(self) -> str:
        """Short name for tables: kind, target, values."""
        parts = [self.kind] + ([self.target] if self.target else [])
        if self.kind == "outlier":
            parts.append("jump RTN [" + ", ".join(f"{v:g}" for v in self.jump_rtn_m) + "] m")
        elif self.kind == "nan_solution":
            parts.append(self.value)
        elif self.kind == "thruster_scale":
            parts.append(f"x{self.scale:g}")
        elif self.kind == "link_latency":
            parts.append(f"{self.delay_s:g} s")
        elif self.kind == "telecommand":
            parts.append(", ".join(f"{k} = {v!r}" for k, v in self.telecommands.items()))
            if self.expect != "refused":
                parts.append(f"({self.expect})")
        return " ".join(parts)


def _number(where: str, key: str, value: Any, lo: float, hi: float) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or not lo <= value <= hi:
        raise _error(f"{where} {key}: expected a number in [{lo:g}, {hi:g}], got {value!r}")
    return float(value)


def _error(message: str) -> ScenarioError:
    return ScenarioError(message)


def parse_fault(source: str, index: int, raw: Any, *, t_max_s: float = 1e8) -> Fault:
    """One ``[[faults]]`` table, validated; raises ScenarioError naming the file, entry and key."""
    where = f"{source}: [[faults]] #{index + 1}"
    if not isinstance(raw, dict):
        raise _error(f"{where}: must be a table (write [[faults]]), got {type(raw).__name__}")
    kind = raw.get("kind")
    if kind not in KINDS:
        raise _error(f"{where} kind: expected one of {', '.join(KINDS)}, got {kind!r}")
    spec = KINDS[kind]
    for key in raw:
        if key in COMMON_KEYS or key in spec.keys or (kind == "telecommand" and key.startswith("tc_")):
            continue
        allowed = ", ".join((*COMMON_KEYS, *spec.keys, *(["tc_*"] if kind == "telecommand" else [])))
        raise _error(f"{where} ({kind}): unknown key {key!r} (allowed: {allowed})")
    for key in ("start_s", "end_s"):
        if key not in raw:
            raise _error(f"{where} ({kind}) {key}: missing (expected a number in [0, {t_max_s:g}] s)")
    start = _number(where, "start_s", raw["start_s"], 0.0, t_max_s)
    end = _number(where, "end_s", raw["end_s"], 0.0, t_max_s)
    if not end > start:
        raise _error(f"{where} ({kind}) end_s: must be after start_s ({start:g} s), got {end:g}")
    target = raw.get("target", "")
    if spec.targets:
        if target not in spec.targets:
            raise _error(f"{where} ({kind}) target: expected one of {', '.join(spec.targets)}, got {target!r}")
    elif "target" in raw:
        raise _error(f"{where} ({kind}) target: this kind has no target, got {target!r}")
    description = raw.get("description", "")
    if not isinstance(description, str):
        raise _error(f"{where} description: expected a string, got {description!r}")
    values: dict[str, Any] = {}
    if kind == "outlier":
        jump = raw.get("jump_rtn_m", list(DEFAULT_JUMP_RTN_M))
        if not isinstance(jump, list) or len(jump) != 3:
            raise _error(f"{where} (outlier) jump_rtn_m: expected [r, t, n] in m, got {jump!r}")
        values["jump_rtn_m"] = tuple(_number(where, "jump_rtn_m", v, -1e6, 1e6) for v in jump)
    elif kind == "nan_solution":
        value = raw.get("value", "nan")
        if value not in NAN_VALUES:
            raise _error(f"{where} (nan_solution) value: expected one of {', '.join(NAN_VALUES)}, got {value!r}")
        values["value"] = value
    elif kind == "thruster_scale":
        if "scale" not in raw:
            raise _error(f"{where} (thruster_scale) scale: missing (expected a number in [0, 2])")
        values["scale"] = _number(where, "scale", raw["scale"], 0.0, 2.0)
    elif kind == "thruster_failure":
        values["scale"] = 0.0
    elif kind == "link_latency":
        if "delay_s" not in raw:
            raise _error(f"{where} (link_latency) delay_s: missing (expected seconds in [0, 86400])")
        values["delay_s"] = _number(where, "delay_s", raw["delay_s"], 0.0, 86400.0)
    elif kind == "telecommand":
        tcs = {k: v for k, v in raw.items() if k.startswith("tc_")}
        if not tcs:
            raise _error(f"{where} (telecommand): needs at least one tc_* key (allowed: {', '.join(sorted(SCHEMA['telecommands']))})")
        values["telecommands"] = {k: check_type(f"{where} (telecommand)", "telecommands", k, v) for k, v in tcs.items()}
        expect = raw.get("expect", "refused")
        if expect not in TELECOMMAND_EXPECTATIONS:
            raise _error(f"{where} (telecommand) expect: expected one of {', '.join(TELECOMMAND_EXPECTATIONS)}, got {expect!r}")
        values["expect"] = expect
    return Fault(kind=kind, start_s=start, end_s=end, target=target, description=description, **values)


def parse_faults(source: str, raw: Any, *, telecommands: dict[str, Any] | None = None) -> tuple[Fault, ...]:
    """The whole ``[[faults]]`` array, each entry validated, then checked against each other."""
    if not isinstance(raw, list):
        raise _error(f"{source}: faults must be an array of tables (write [[faults]]), got {type(raw).__name__}")
    faults = tuple(parse_fault(source, k, r) for k, r in enumerate(raw))
    for who in WHO:
        jumps = {f.jump_rtn_m for f in faults if f.kind == "outlier" and f.target == who}
        if len(jumps) > 1:
            raise _error(f"{source}: [[faults]] outlier: the {who}'s outliers must share one jump_rtn_m (the gnss unit has one per satellite), got {sorted(jumps)}")
    exclusions = [f for f in faults if f.kind == "exclusion_window"]
    if len(exclusions) > 1:
        raise _error(f"{source}: [[faults]] exclusion_window: at most one (the flight software holds one window), got {len(exclusions)}")
    if exclusions and telecommands and ({"tc_exclusion_start", "tc_exclusion_end"} & set(telecommands)):
        raise _error(f"{source}: [[faults]] exclusion_window: [telecommands] already sets tc_exclusion_start/end")
    return faults


def _windows(faults, kind: str, target: str = "") -> str:
    return ",".join(f"{f.start_s!r}-{f.end_s!r}" for f in faults if f.kind == kind and (not target or f.target == target))


def gnss_parameters(faults: tuple[Fault, ...], base: dict[str, Any]) -> dict[str, Any]:
    """The gnss unit's parameters with the sensor faults added to any windows already given."""
    params = dict(base)

    def add(name: str, windows: str) -> None:
        if windows:
            params[name] = ",".join(w for w in (str(params.get(name, "")).strip(), windows) if w)

    add("isl_outages", _windows(faults, "isl_outage"))
    for who in WHO:
        add(f"{who}_rx_outages", _windows(faults, "rx_outage", who))
        outliers = [f for f in faults if f.kind == "outlier" and f.target == who]
        if outliers:
            add(f"{who}_outlier_windows", _windows(faults, "outlier", who))
            for c, v in zip(RTN, outliers[0].jump_rtn_m):
                params[f"{who}_outlier_rtn_{c}"] = v
    return params


def initial_telecommands(faults: tuple[Fault, ...], base: dict[str, Any]) -> dict[str, Any]:
    """The telecommands at t = 0, with an exclusion-window fault's window in them."""
    tcs = dict(base)
    for f in faults:
        if f.kind == "exclusion_window":
            tcs["tc_exclusion_start"], tcs["tc_exclusion_end"] = f.start_s, f.end_s
    return tcs
