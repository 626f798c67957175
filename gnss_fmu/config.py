"""Parameters of the GNSS receivers and inter-satellite link unit, validated once.

Names, defaults, units, ranges and meaning of the parameters are those of
:data:`gnss_fmu.interface.INTERFACE` (the one place they are written; docs/gnss.md says where
each number comes from).  :meth:`GnssConfig.validate` (called by ``__post_init__``) checks every
field there and raises :class:`GnssConfigError` naming it; the scenario loader calls
:func:`parameter_problems`, the same code.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any

from .interface import INTERFACE, MEASUREMENT_PARAMETERS, WINDOW_PARAMETERS
from .measurement_config import MeasurementConfig
from .windows import GnssConfigError, Window, parse_windows

__all__ = ["GnssConfigError", "Window", "parse_windows", "GnssConfig", "parameter_problems"]

_D = INTERFACE.defaults()


@dataclass(frozen=True)
class GnssConfig:
    """Configuration of both receivers, their error model and the ISL (SI units); one field per
    FMU parameter of the same name.

    Relative-position error = (leader error) - (chaser error), in the chaser's RTN frame;
    its per-axis standard deviations ``pos_sigma_rel_rtn_*`` and means ``pos_bias_rel_rtn_*``
    are the tuning targets.  Each receiver's own error standard deviation follows from
    them and the inter-receiver correlation ``rx_correlation`` (see :attr:`pos_sigma_rx_rtn`).
    """

    seed: int = _D["seed"]
    model: str = _D["model"]
    """Receiver model: "statistical" (the error generator of the fields below) or "measurement"
    (constellation, pseudoranges and a least-squares fix per receiver; :attr:`measurement`)."""
    measurement: MeasurementConfig = field(default_factory=MeasurementConfig)
    """Parameters of the measurement model (its own FMU parameters); unused by the statistical one."""
    pos_sigma_rel_rtn_r: float = _D["pos_sigma_rel_rtn_r"]
    pos_sigma_rel_rtn_t: float = _D["pos_sigma_rel_rtn_t"]
    pos_sigma_rel_rtn_n: float = _D["pos_sigma_rel_rtn_n"]
    pos_bias_rel_rtn_r: float = _D["pos_bias_rel_rtn_r"]
    pos_bias_rel_rtn_t: float = _D["pos_bias_rel_rtn_t"]
    pos_bias_rel_rtn_n: float = _D["pos_bias_rel_rtn_n"]
    vel_sigma_rtn_r: float = _D["vel_sigma_rtn_r"]
    vel_sigma_rtn_t: float = _D["vel_sigma_rtn_t"]
    vel_sigma_rtn_n: float = _D["vel_sigma_rtn_n"]
    gm_tau: float = _D["gm_tau"]
    white_fraction: float = _D["white_fraction"]
    rx_correlation: float = _D["rx_correlation"]
    isl_max_range: float = _D["isl_max_range"]
    isl_outages: str = _D["isl_outages"]
    leader_rx_outages: str = _D["leader_rx_outages"]
    chaser_rx_outages: str = _D["chaser_rx_outages"]
    leader_outlier_windows: str = _D["leader_outlier_windows"]
    chaser_outlier_windows: str = _D["chaser_outlier_windows"]
    leader_outlier_rtn_r: float = _D["leader_outlier_rtn_r"]
    leader_outlier_rtn_t: float = _D["leader_outlier_rtn_t"]
    leader_outlier_rtn_n: float = _D["leader_outlier_rtn_n"]
    chaser_outlier_rtn_r: float = _D["chaser_outlier_rtn_r"]
    chaser_outlier_rtn_t: float = _D["chaser_outlier_rtn_t"]
    chaser_outlier_rtn_n: float = _D["chaser_outlier_rtn_n"]

    def __post_init__(self) -> None:
        self.validate()

    # ----------------------------------------------------------------- validation
    @classmethod
    def from_fmu_values(cls, values: Mapping[str, Any]) -> "GnssConfig":
        """The config of FMU parameter values by name (missing ones take their defaults)."""
        meas = {v.name: values[v.name] for v in MEASUREMENT_PARAMETERS if v.name in values}
        rest = {k: v for k, v in values.items() if k not in meas}
        return cls(**rest, measurement=MeasurementConfig(**meas))

    def fmu_values(self) -> dict[str, Any]:
        """The FMU parameter values of this config, by name (inverse of :meth:`from_fmu_values`)."""
        return {v.name: getattr(self.measurement if v in MEASUREMENT_PARAMETERS else self, v.name) for v in INTERFACE.of("parameter")}

    def validate(self) -> None:
        """Raise :class:`GnssConfigError` naming the first field its interface range refuses."""
        if not isinstance(self.measurement, MeasurementConfig):
            raise GnssConfigError(f"gnss: 'measurement' must be a MeasurementConfig, got {type(self.measurement).__name__}")
        for f in fields(self):
            if f.name == "measurement":
                continue
            why = INTERFACE[f.name].problem(getattr(self, f.name))
            if why:
                raise GnssConfigError(why if f.name in WINDOW_PARAMETERS else f"gnss: parameter {f.name!r} {why}")

    # ----------------------------------------------------------------- derived values
    def windows(self, name: str) -> tuple[Window, ...]:
        """The parsed windows of the String parameter ``name``."""
        return parse_windows(getattr(self, name), name)

    @property
    def pos_sigma_rx_rtn(self) -> tuple[float, float, float]:
        """Each receiver's 1-sigma position error (R, T, N), m.

        With equal per-receiver standard deviations s and correlation rho between the two
        receivers, Var(e_L - e_C) = 2 s^2 (1 - rho), so s = sigma_rel / sqrt(2 (1 - rho)).
        """
        scale = 1.0 / math.sqrt(2.0 * (1.0 - self.rx_correlation))
        return (self.pos_sigma_rel_rtn_r * scale, self.pos_sigma_rel_rtn_t * scale,
                self.pos_sigma_rel_rtn_n * scale)

    @property
    def vel_sigma_rx_rtn(self) -> tuple[float, float, float]:
        """Each receiver's 1-sigma velocity error (R, T, N), m/s."""
        return (self.vel_sigma_rtn_r, self.vel_sigma_rtn_t, self.vel_sigma_rtn_n)

    @property
    def pos_bias_rel_rtn(self) -> tuple[float, float, float]:
        """Mean relative-position error (R, T, N), m, added to the leader's solution."""
        return (self.pos_bias_rel_rtn_r, self.pos_bias_rel_rtn_t, self.pos_bias_rel_rtn_n)

    def outlier_rtn(self, who: str) -> tuple[float, float, float]:
        """Outlier position jump (R, T, N) of ``who`` in {"leader", "chaser"}, m."""
        if who not in ("leader", "chaser"):
            raise ValueError(f"gnss: unknown satellite {who!r}")
        return tuple(getattr(self, f"{who}_outlier_rtn_{axis}") for axis in "rtn")


def parameter_problems(values: Mapping[str, Any]) -> list[tuple[str, str]]:
    """What this unit refuses at initialisation in these parameter values (the others at their
    defaults): ``[(name, reason)]``, empty when it accepts them."""
    out = []
    for name, value in values.items():
        var = INTERFACE.get(name)
        why = "is not a parameter of the gnss unit" if var is None or var.causality != "parameter" else var.problem(value)
        if why:
            out.append((name, why))
    if not out:
        try:
            GnssConfig.from_fmu_values(values)
        except GnssConfigError as exc:  # what a range cannot say (the night's electron content above the day's)
            name = next((k for k in values if f"'{k}'" in str(exc)), next(iter(values)))
            out.append((name, str(exc)))
    return out
