"""Parameters of the measurement-level receiver model (``[gnss] model = "measurement"``), typed.

Names, units, defaults, allowed ranges and meaning are declared once, in
:data:`gnss_fmu.interface.MEASUREMENT_PARAMETERS` (the FMU registration, the scenario schema and
docs/interfaces.md are generated from there); this module gives them types and checks them, once,
in :meth:`MeasurementConfig.validate`.  Where every default comes from, and which of them set the
level of the relative navigation error: docs/gnss.md, "Measurement model".
"""

from __future__ import annotations

from dataclasses import dataclass

from fmu_support.interface import Var
from gnss_fmu.interface import MEASUREMENT_PARAMETERS, MODELS, SELECTION_RULES
from gnss_fmu.windows import GnssConfigError

__all__ = ["MODELS", "SELECTION_RULES", "MeasurementConfig", "measurement_parameters"]

_D = {v.name: v.default for v in MEASUREMENT_PARAMETERS}


@dataclass(frozen=True)
class MeasurementConfig:
    """Constellation, ionosphere and receiver parameters of the measurement model (SI; meaning,
    units and ranges: :data:`gnss_fmu.interface.MEASUREMENT_PARAMETERS`, docs/gnss.md)."""

    epoch_utc: str = _D["epoch_utc"]
    eph_sigma_r: float = _D["eph_sigma_r"]
    eph_sigma_t: float = _D["eph_sigma_t"]
    eph_sigma_n: float = _D["eph_sigma_n"]
    sat_clock_sigma: float = _D["sat_clock_sigma"]
    eph_tau: float = _D["eph_tau"]
    iono_vtec_day: float = _D["iono_vtec_day"]
    iono_vtec_night: float = _D["iono_vtec_night"]
    iono_topside_scale_height: float = _D["iono_topside_scale_height"]
    iono_plasmasphere_scale_height: float = _D["iono_plasmasphere_scale_height"]
    iono_plasmasphere_fraction: float = _D["iono_plasmasphere_fraction"]
    mask_deg: float = _D["mask_deg"]
    channels: int = _D["channels"]
    selection: str = _D["selection"]
    acq_time_max: float = _D["acq_time_max"]
    cn0_zenith_dbhz: float = _D["cn0_zenith_dbhz"]
    antenna_gain_horizon_db: float = _D["antenna_gain_horizon_db"]
    dll_bandwidth: float = _D["dll_bandwidth"]
    dll_spacing_chips: float = _D["dll_spacing_chips"]
    dll_integration_time: float = _D["dll_integration_time"]
    code_tau: float = _D["code_tau"]
    mp_sigma_floor: float = _D["mp_sigma_floor"]
    mp_sigma_low: float = _D["mp_sigma_low"]
    mp_tau: float = _D["mp_tau"]
    range_rate_sigma: float = _D["range_rate_sigma"]
    pdop_max: float = _D["pdop_max"]

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        """Raise ``GnssConfigError`` naming the first field out of type, range or choices, or a night
        electron content above the day's."""
        for spec in MEASUREMENT_PARAMETERS:
            problem = spec.problem(getattr(self, spec.name))
            if problem:
                raise GnssConfigError(f"gnss: parameter {spec.name!r} {problem}")
        if self.iono_vtec_night > self.iono_vtec_day:
            raise GnssConfigError("gnss: parameter 'iono_vtec_night' must be <= 'iono_vtec_day'")


def measurement_parameters() -> tuple[Var, ...]:
    """Every parameter of :class:`MeasurementConfig`, in field order (the interface's variables)."""
    return MEASUREMENT_PARAMETERS
