"""Parameters of the GNSS receivers and inter-satellite link unit, validated once.

Every field carries its unit in its docstring; :meth:`GnssConfig.validate` (called by
``__post_init__``) raises :class:`GnssConfigError` naming the offending field, which is
also the FMI parameter of the same name in ``fmus/gnss.fmu``.

Where the defaults come from (details in ``docs/gnss.md``):

- ``pos_sigma_rel_rtn_{r,t,n}``, ``pos_bias_rel_rtn_{r,t,n}``: Table 2 of the paper, row
  "GPS navigation" (mean +- standard deviation of the relative-position error, chaser RTN):
  R 0.0 +- 13.3, T 0.1 +- 5.6, N 0.1 +- 5.1 m.
- ``gm_tau``: Sec. II.E, the receivers' own Kalman filter "smooths the receiver kinematic
  fixes over a short time scale, typically 1 min" -> 60 s.
- ``vel_sigma_rtn_{r,t,n}``: a receiver meeting 0.01 m/s (1 sigma) per axis.
- ``isl_max_range``: Sec. I, the S-band ISL "can work at a distance of up to 4 km".
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

from gnss_fmu.measurement_config import MODELS, MeasurementConfig

__all__ = ["GnssConfigError", "Window", "parse_windows", "GnssConfig"]


class GnssConfigError(ValueError):
    """A parameter of the gnss unit is invalid; the message names the parameter."""


@dataclass(frozen=True)
class Window:
    """A scripted time window ``[start_s, end_s)`` in seconds since the scenario epoch."""

    start_s: float
    end_s: float

    def contains(self, t_s: float) -> bool:
        """True when ``start_s <= t_s < end_s`` (closed at the start, open at the end)."""
        return self.start_s <= t_s < self.end_s


def parse_windows(text: str, name: str) -> tuple[Window, ...]:
    """Parse ``"t0-t1,t2-t3"`` (s since epoch) into windows; ``""`` gives none.

    Whitespace is ignored.  Each window needs finite ``t0 < t1``, ``t0 >= 0`` (times are
    seconds since the scenario epoch, never negative); overlapping windows are allowed.
    Raises :class:`GnssConfigError` naming the parameter ``name`` on any malformed entry.

    >>> parse_windows("100-200, 3600-3660.5", "isl_outages")
    (Window(start_s=100.0, end_s=200.0), Window(start_s=3600.0, end_s=3660.5))
    """
    if not isinstance(text, str):
        raise GnssConfigError(f"gnss: parameter {name!r} must be a string like 't0-t1,t2-t3', got {text!r}")
    windows = []
    stripped = "".join(text.split())
    if not stripped:
        return ()
    for item in stripped.split(","):
        parts = item.split("-")
        if len(parts) != 2 or not parts[0] or not parts[1]:
            raise GnssConfigError(
                f"gnss: parameter {name!r}: window {item!r} is not 't0-t1' "
                f"(seconds since epoch, non-negative, e.g. '3600-3900')")
        try:
            start_s, end_s = float(parts[0]), float(parts[1])
        except ValueError:
            raise GnssConfigError(
                f"gnss: parameter {name!r}: window {item!r} has a non-numeric bound") from None
        if not (math.isfinite(start_s) and math.isfinite(end_s)):
            raise GnssConfigError(f"gnss: parameter {name!r}: window {item!r} has a non-finite bound")
        if not start_s < end_s:
            raise GnssConfigError(f"gnss: parameter {name!r}: window {item!r} needs t0 < t1")
        windows.append(Window(start_s, end_s))
    return tuple(windows)


def _windows_field(doc: str):
    return field(default="", metadata={"doc": doc})


@dataclass(frozen=True)
class GnssConfig:
    """Configuration of both receivers, their error model and the ISL (SI units).

    Relative-position error = (leader error) - (chaser error), in the chaser's RTN frame;
    its per-axis standard deviations ``pos_sigma_rel_rtn_*`` and means ``pos_bias_rel_rtn_*``
    are the tuning targets.  Each receiver's own error standard deviation follows from
    them and the inter-receiver correlation ``rx_correlation`` (see :attr:`pos_sigma_rx_rtn`).
    """

    seed: int = 1
    """Seed of the random streams (Integer); same seed and inputs give the same bits."""
    model: str = "statistical"
    """Receiver model (String): "statistical" (the error generator below) or "measurement"
    (constellation, pseudoranges and a least-squares fix per receiver; :attr:`measurement`)."""
    measurement: MeasurementConfig = field(default_factory=MeasurementConfig)
    """Parameters of the measurement model (gnss_fmu.measurement_config); unused by the statistical one."""
    pos_sigma_rel_rtn_r: float = 13.3
    """1-sigma relative-position error, radial, m (Table 2, GPS navigation)."""
    pos_sigma_rel_rtn_t: float = 5.6
    """1-sigma relative-position error, along-track, m (Table 2)."""
    pos_sigma_rel_rtn_n: float = 5.1
    """1-sigma relative-position error, cross-track, m (Table 2)."""
    pos_bias_rel_rtn_r: float = 0.0
    """Mean relative-position error, radial, m (Table 2); carried by the leader's receiver."""
    pos_bias_rel_rtn_t: float = 0.1
    """Mean relative-position error, along-track, m (Table 2)."""
    pos_bias_rel_rtn_n: float = 0.1
    """Mean relative-position error, cross-track, m (Table 2)."""
    vel_sigma_rtn_r: float = 0.01
    """1-sigma velocity error of each receiver, radial, m/s."""
    vel_sigma_rtn_t: float = 0.01
    """1-sigma velocity error of each receiver, along-track, m/s."""
    vel_sigma_rtn_n: float = 0.01
    """1-sigma velocity error of each receiver, cross-track, m/s."""
    gm_tau: float = 60.0
    """Correlation time of the first-order Gauss-Markov error, s (Sec. II.E, ~1 min)."""
    white_fraction: float = 0.1
    """Share (0..1) of each error variance that is white noise; the rest is Gauss-Markov."""
    rx_correlation: float = 0.0
    """Correlation coefficient (0 <= rho < 1) between the two receivers' errors, same axis."""
    isl_max_range: float = 4000.0
    """Maximum separation at which the ISL delivers the leader's solution, m (Sec. I)."""
    isl_outages: str = _windows_field("ISL outage windows 't0-t1,...' (s since epoch)")
    """ISL outage windows ``"t0-t1,t2-t3"`` (s since epoch): leader's solution not delivered."""
    leader_rx_outages: str = _windows_field("leader receiver outage windows")
    """Leader receiver outage windows (s since epoch): no leader solution."""
    chaser_rx_outages: str = _windows_field("chaser receiver outage windows")
    """Chaser receiver outage windows (s since epoch): no chaser solution."""
    leader_outlier_windows: str = _windows_field("leader outlier windows")
    """Windows (s since epoch) in which the leader's position carries the outlier jump."""
    chaser_outlier_windows: str = _windows_field("chaser outlier windows")
    """Windows (s since epoch) in which the chaser's position carries the outlier jump."""
    leader_outlier_rtn_r: float = 0.0
    """Leader outlier position jump, radial (leader RTN), m."""
    leader_outlier_rtn_t: float = 0.0
    """Leader outlier position jump, along-track, m."""
    leader_outlier_rtn_n: float = 0.0
    """Leader outlier position jump, cross-track, m."""
    chaser_outlier_rtn_r: float = 0.0
    """Chaser outlier position jump, radial (chaser RTN), m."""
    chaser_outlier_rtn_t: float = 0.0
    """Chaser outlier position jump, along-track, m."""
    chaser_outlier_rtn_n: float = 0.0
    """Chaser outlier position jump, cross-track, m."""

    def __post_init__(self) -> None:
        self.validate()

    # ----------------------------------------------------------------- validation
    def validate(self) -> None:
        """Raise :class:`GnssConfigError` naming the first invalid field."""
        for f in fields(self):
            value = getattr(self, f.name)
            if f.type in ("float", float):
                if isinstance(value, bool) or not isinstance(value, (int, float)):
                    raise GnssConfigError(f"gnss: parameter {f.name!r} must be a real number, got {value!r}")
                if not math.isfinite(value):
                    raise GnssConfigError(f"gnss: parameter {f.name!r} must be finite, got {value!r}")
        if self.model not in MODELS:
            raise GnssConfigError(f"gnss: parameter 'model' must be one of {', '.join(MODELS)}, got {self.model!r}")
        if not isinstance(self.measurement, MeasurementConfig):
            raise GnssConfigError(f"gnss: 'measurement' must be a MeasurementConfig, got {type(self.measurement).__name__}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise GnssConfigError(f"gnss: parameter 'seed' must be a non-negative integer, got {self.seed!r}")
        for name in ("pos_sigma_rel_rtn_r", "pos_sigma_rel_rtn_t", "pos_sigma_rel_rtn_n",
                     "vel_sigma_rtn_r", "vel_sigma_rtn_t", "vel_sigma_rtn_n"):
            if getattr(self, name) < 0.0:
                raise GnssConfigError(f"gnss: parameter {name!r} must be >= 0, got {getattr(self, name)!r}")
        if not self.gm_tau > 0.0:
            raise GnssConfigError(f"gnss: parameter 'gm_tau' must be > 0 s, got {self.gm_tau!r}")
        if not 0.0 <= self.white_fraction <= 1.0:
            raise GnssConfigError(
                f"gnss: parameter 'white_fraction' must be in [0, 1], got {self.white_fraction!r}")
        if not 0.0 <= self.rx_correlation < 1.0:
            raise GnssConfigError(
                f"gnss: parameter 'rx_correlation' must be in [0, 1), got {self.rx_correlation!r}")
        if not self.isl_max_range > 0.0:
            raise GnssConfigError(f"gnss: parameter 'isl_max_range' must be > 0 m, got {self.isl_max_range!r}")
        for name in ("isl_outages", "leader_rx_outages", "chaser_rx_outages",
                     "leader_outlier_windows", "chaser_outlier_windows"):
            parse_windows(getattr(self, name), name)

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
