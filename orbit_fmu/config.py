"""Typed, validated parameters of the orbit dynamics unit.

Names, defaults, units and allowed ranges of the FMU parameters are those of
:data:`orbit_fmu.interface.INTERFACE` (the one place they are written); this module gives them
types and checks them there, once, in :meth:`OrbitConfig.validate` (called by
:meth:`OrbitConfig.__post_init__`): every error names the unit and the field.  The scenario
loader calls :func:`parameter_problems`, i.e. the same code, so a scenario the loader accepts
is one this unit accepts.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from fmu_support.interface import utc_epoch

from .interface import INTERFACE, MAX_GRAVITY_DEGREE, SPACECRAFT_FIELDS, UNIT, WHO

_D = INTERFACE.defaults()
_SPACECRAFT_NAMES = frozenset(f"{who}_{f}" for who in WHO for f in SPACECRAFT_FIELDS)


class OrbitConfigError(ValueError):
    """A parameter of the orbit unit is invalid; the message names the field.

    ``field`` is the FMU parameter's name and ``reason`` the rest of the message.
    """

    def __init__(self, field_name: str, reason: str):
        self.field, self.reason = field_name, reason
        super().__init__(f"{UNIT}: parameter '{field_name}' {reason}")


def _fail(field_name: str, message: str) -> None:
    raise OrbitConfigError(field_name, message)


def parse_epoch_utc(text: str) -> _dt.datetime:
    """:func:`fmu_support.interface.utc_epoch`, raising :class:`OrbitConfigError` naming ``epoch_utc``."""
    try:
        return utc_epoch(text)
    except ValueError as exc:
        raise OrbitConfigError("epoch_utc", str(exc)) from None


@dataclass(frozen=True)
class SpacecraftConfig:
    """Physical properties of one satellite (constant over the run); the leader's defaults
    (``<who>_<field>`` in the interface: units, ranges and meaning there)."""

    mass: float = _D["leader_mass"]
    drag_area: float = _D["leader_drag_area"]
    cd: float = _D["leader_cd"]
    srp_area: float = _D["leader_srp_area"]
    cr: float = _D["leader_cr"]

    def validate(self, who: str) -> None:
        for name in SPACECRAFT_FIELDS:
            why = INTERFACE[f"{who}_{name}"].problem(getattr(self, name))
            if why:
                _fail(f"{who}_{name}", why)


def _default_chaser() -> SpacecraftConfig:
    return SpacecraftConfig(**{f: _D[f"chaser_{f}"] for f in SPACECRAFT_FIELDS})


@dataclass(frozen=True)
class OrbitConfig:
    """All parameters of the orbit unit (SI units; angles in degrees where named ``_deg``).

    The FMU parameters' meaning, units and ranges: :data:`orbit_fmu.interface.INTERFACE`
    (docs/interfaces.md); ``leader``/``chaser`` hold the ``<who>_*`` ones.  The integrator's
    settings at the end are not FMU variables.
    """

    epoch_utc: str = _D["epoch_utc"]
    leader_a: float = _D["leader_a"]
    leader_e: float = _D["leader_e"]
    leader_i_deg: float = _D["leader_i_deg"]
    leader_raan_deg: float = _D["leader_raan_deg"]
    leader_argp_deg: float = _D["leader_argp_deg"]
    leader_mean_anomaly_deg: float = _D["leader_mean_anomaly_deg"]
    roe0_da: float = _D["roe0_da"]
    roe0_dex: float = _D["roe0_dex"]
    roe0_dey: float = _D["roe0_dey"]
    roe0_dix: float = _D["roe0_dix"]
    roe0_diy: float = _D["roe0_diy"]
    roe0_du: float = _D["roe0_du"]
    gravity_degree: int = _D["gravity_degree"]
    drag_enabled: bool = _D["drag_enabled"]
    srp_enabled: bool = _D["srp_enabled"]
    third_body_enabled: bool = _D["third_body_enabled"]
    relativity_enabled: bool = _D["relativity_enabled"]
    leader: SpacecraftConfig = field(default_factory=SpacecraftConfig)
    chaser: SpacecraftConfig = field(default_factory=_default_chaser)
    seed: int = _D["seed"]
    thrust_n: float = _D["thrust_n"]
    thrust_mag_sigma: float = _D["thrust_mag_sigma"]
    thrust_dir_sigma_deg: float = _D["thrust_dir_sigma_deg"]
    max_dv: float = _D["max_dv"]
    ground_thrust_n: float = _D["ground_thrust_n"]
    ground_mag_sigma: float = _D["ground_mag_sigma"]
    ground_man_dv: float = _D["ground_man_dv"]
    ground_man_first: float = _D["ground_man_first"]
    ground_man_interval: float = _D["ground_man_interval"]
    abs_tol: float = 1.0e-12
    """Integrator absolute tolerance (brahe RKF78), m and m/s (not an FMU variable;
    justified by docs/orbit-convergence.md)."""
    rel_tol: float = 1.0e-15
    """Integrator relative tolerance, 1 (not an FMU variable; docs/orbit-convergence.md)."""
    lookahead_s: float = 600.0
    """How far beyond the current step end the integrator runs before the states are
    interpolated, s. About TAFF's command lead time (600 s), so a command seldom forces
    a cut-back of the integrated span, and when it does little work is redone."""

    def __post_init__(self) -> None:
        self.validate()

    @classmethod
    def from_fmu_values(cls, values: Mapping[str, Any], **non_fmu: Any) -> "OrbitConfig":
        """The config of FMU parameter values by name (missing ones take their defaults)."""
        values = {**_D, **values}
        kwargs = {n: values[n] for n in INTERFACE.names("parameter") if n not in _SPACECRAFT_NAMES}
        sc = {who: SpacecraftConfig(**{f: values[f"{who}_{f}"] for f in SPACECRAFT_FIELDS}) for who in WHO}
        return cls(**kwargs, **sc, **non_fmu)

    def fmu_values(self) -> dict[str, Any]:
        """The FMU parameter values of this config, by name (inverse of :meth:`from_fmu_values`)."""
        out = {}
        for name in INTERFACE.names("parameter"):
            who, _, rest = name.partition("_")
            out[name] = getattr(getattr(self, who), rest) if name in _SPACECRAFT_NAMES else getattr(self, name)
        return out

    def replace(self, **changes) -> "OrbitConfig":
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def validate(self) -> None:
        """Check every field; raise :class:`OrbitConfigError` naming the first bad one.

        The FMU parameters against their interface ranges, then what a range cannot say: the
        first ground maneuver must not start before t0 (its burn is centred on its epoch).
        (The initial ROE stay below 1 % of the chaser's a by their ranges alone.)
        """
        for sc, who in ((self.leader, "leader"), (self.chaser, "chaser")):
            if not isinstance(sc, SpacecraftConfig):
                _fail(f"{who}_mass", f"needs a SpacecraftConfig, got {sc!r}")
        for name, value in self.fmu_values().items():
            why = INTERFACE[name].problem(value)
            if why:
                _fail(name, why)
        for who in WHO:
            half = 0.5 * self.ground_man_dv * getattr(self, who).mass / self.ground_thrust_n
            if self.ground_man_interval > 0.0 and self.ground_man_dv > 0.0 and self.ground_man_first < half:
                _fail("ground_man_first", f"must be >= half the ground burn ({half:.1f} s for {who}), got {self.ground_man_first}")
        for name in ("abs_tol", "rel_tol", "lookahead_s"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0.0:
                _fail(name, f"must be a finite number > 0, got {value!r}")


def parameter_problems(values: Mapping[str, Any]) -> list[tuple[str, str]]:
    """What this unit refuses at initialisation in these FMU parameter values (the others at
    their defaults): ``[(name, reason)]``, empty when it accepts them."""
    try:
        OrbitConfig.from_fmu_values(values)
    except OrbitConfigError as exc:
        return [(exc.field, exc.reason)]
    return []


__all__ = ["MAX_GRAVITY_DEGREE", "OrbitConfig", "OrbitConfigError", "SpacecraftConfig", "parameter_problems", "parse_epoch_utc"]
