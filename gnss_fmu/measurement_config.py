"""Parameters of the measurement-level receiver model (``[gnss] model = "measurement"``), in one place.

Each field of :class:`MeasurementConfig` carries its unit, its allowed closed range and a
one-line meaning in its metadata; the FMU registration (``gnss_fmu.gnss_slave``), the
scenario schema (``master.scenario.SCHEMA["gnss"]``) and the validation here are all
generated from those fields (:func:`measurement_parameters`).  Where every default comes
from, and which of them set the level of the relative navigation error: docs/gnss.md,
"Measurement model".
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any, NamedTuple

__all__ = ["MODELS", "SELECTION_RULES", "MeasurementConfig", "ParameterSpec", "measurement_parameters"]

MODELS = ("statistical", "measurement")
"""Values of the gnss parameter ``model``."""

SELECTION_RULES = ("elevation", "random")
"""How a free channel picks among the visible, untracked satellites: highest elevation first,
or at random (a receiver searching without an elevation-ranked list)."""


def _p(default, unit: str, lo=None, hi=None, doc: str = "", choices: tuple[str, ...] = ()):
    return field(default=default, metadata={"unit": unit, "lo": lo, "hi": hi, "doc": doc, "choices": choices})


@dataclass(frozen=True)
class MeasurementConfig:
    """Constellation, ionosphere and receiver parameters of the measurement model (SI, docs/gnss.md)."""

    epoch_utc: str = _p("2012-06-01T00:00:00Z", "", doc="scenario epoch, ISO 8601 UTC (the master copies [orbit] epoch_utc)")
    eph_sigma_r: float = _p(0.4, "m", 0.0, 100.0, "broadcast orbit error 1-sigma, radial")
    eph_sigma_t: float = _p(1.5, "m", 0.0, 100.0, "broadcast orbit error 1-sigma, along-track")
    eph_sigma_n: float = _p(0.8, "m", 0.0, 100.0, "broadcast orbit error 1-sigma, cross-track")
    sat_clock_sigma: float = _p(0.8, "m", 0.0, 100.0, "broadcast clock error 1-sigma, as a range")
    eph_tau: float = _p(7200.0, "s", 60.0, 1e6, "correlation time of the broadcast orbit and clock errors")
    iono_vtec_day: float = _p(8e16, "1/m2", 0.0, 1e18, "electron content above the receiver, Sun at the zenith")
    iono_vtec_night: float = _p(3e16, "1/m2", 0.0, 1e18, "electron content above the receiver, night side")
    iono_topside_scale_height: float = _p(200e3, "m", 10e3, 5e6, "scale height of the topside (O+) layer")
    iono_plasmasphere_scale_height: float = _p(4000e3, "m", 100e3, 2e7, "scale height of the plasmasphere (H+) layer")
    iono_plasmasphere_fraction: float = _p(0.3, "1", 0.0, 1.0, "share of the vertical content in the plasmasphere layer")
    mask_deg: float = _p(5.0, "deg", -20.0, 60.0, "elevation mask of the zenith-pointing antenna")
    channels: int = _p(8, "", 4, 64, "tracking channels per receiver")
    selection: str = _p("elevation", "", doc="channel assignment rule: 'elevation' or 'random'", choices=SELECTION_RULES)
    acq_time_max: float = _p(30.0, "s", 0.0, 600.0, "longest (re)acquisition time, uniform in [0, max], before ephemeris decoding")
    cn0_zenith_dbhz: float = _p(43.0, "1", 20.0, 60.0, "carrier-to-noise density at the zenith, dB-Hz")
    antenna_gain_horizon_db: float = _p(-12.0, "1", -40.0, 0.0, "antenna gain at the horizon relative to the zenith, dB")
    dll_bandwidth: float = _p(2.0, "Hz", 0.01, 20.0, "code tracking loop noise bandwidth")
    dll_spacing_chips: float = _p(1.0, "1", 0.05, 1.0, "early-late correlator spacing, C/A chips")
    dll_integration_time: float = _p(0.02, "s", 0.001, 0.02, "coherent integration time of the code loop")
    code_tau: float = _p(60.0, "s", 0.0, 1e4, "correlation time of the code errors reaching the solution (0: white)")
    mp_sigma_floor: float = _p(0.13, "m", 0.0, 20.0, "multipath 1-sigma at high elevation, a in a + b exp(-E/10 deg)")
    mp_sigma_low: float = _p(0.53, "m", 0.0, 20.0, "multipath 1-sigma growth at low elevation, b in a + b exp(-E/10 deg)")
    mp_tau: float = _p(100.0, "s", 1.0, 1e5, "correlation time of the multipath errors")
    range_rate_sigma: float = _p(0.005, "m/s", 0.0, 10.0, "range-rate (Doppler) noise 1-sigma")
    pdop_max: float = _p(6.0, "1", 1.0, 1000.0, "largest PDOP of a valid solution")

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        """Raise ``GnssConfigError`` naming the first field out of type or range."""
        from gnss_fmu.config import GnssConfigError
        from gnss_fmu.constellation import parse_epoch_utc

        for spec in measurement_parameters():
            value = getattr(self, spec.name)
            problem = spec.problem(value)
            if problem:
                raise GnssConfigError(f"gnss: parameter {spec.name!r} {problem}")
        try:
            parse_epoch_utc(self.epoch_utc)
        except (ValueError, AttributeError):
            raise GnssConfigError(f"gnss: parameter 'epoch_utc' must be an ISO 8601 UTC time, got {self.epoch_utc!r}") from None
        if self.iono_vtec_night > self.iono_vtec_day:
            raise GnssConfigError("gnss: parameter 'iono_vtec_night' must be <= 'iono_vtec_day'")


class ParameterSpec(NamedTuple):
    """One measurement-model parameter: name, Python type, unit, closed range or choices, meaning, default."""

    name: str
    kind: type
    unit: str
    lo: float | None
    hi: float | None
    choices: tuple[str, ...]
    doc: str
    default: Any

    def problem(self, value) -> str:
        """Why ``value`` is not allowed ("" if it is)."""
        if self.kind is str:
            if not isinstance(value, str):
                return f"must be a string, got {value!r}"
            if self.choices and value not in self.choices:
                return f"must be one of {', '.join(self.choices)}, got {value!r}"
            return ""
        if isinstance(value, bool) or not isinstance(value, (int, float)) or (self.kind is int and not isinstance(value, int)):
            return f"must be {'an integer' if self.kind is int else 'a real number'}, got {value!r}"
        if not math.isfinite(value) or (self.lo is not None and value < self.lo) or (self.hi is not None and value > self.hi):
            return f"must be in [{self.lo:g}, {self.hi:g}], got {value!r}"
        return ""


def measurement_parameters() -> tuple[ParameterSpec, ...]:
    """Every parameter of :class:`MeasurementConfig` with its unit, range and meaning (field order)."""
    kinds = {"float": float, "int": int, "str": str}
    return tuple(
        ParameterSpec(f.name, kinds[f.type] if isinstance(f.type, str) else f.type, f.metadata["unit"], f.metadata["lo"],
                      f.metadata["hi"], f.metadata["choices"], f.metadata["doc"], f.default)
        for f in fields(MeasurementConfig)
    )
