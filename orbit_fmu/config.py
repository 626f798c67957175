"""Typed, validated parameters of the orbit dynamics unit.

Every field carries its SI unit in its docstring; names match the FMU variables of
``docs/interfaces.md`` where the field is an FMU parameter. Validation happens once,
in :meth:`OrbitConfig.validate` (called by :meth:`OrbitConfig.__post_init__`), and every
error names the unit and the field.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import math
from dataclasses import dataclass, field

UNIT = "orbit"

MAX_GRAVITY_DEGREE = 120
"""Highest degree/order of the EGM2008 field shipped inside brahe (EGM2008_120)."""


class OrbitConfigError(ValueError):
    """A parameter of the orbit unit is invalid; the message names the field."""


def _fail(field_name: str, message: str) -> None:
    raise OrbitConfigError(f"{UNIT}: parameter '{field_name}' {message}")


def parse_epoch_utc(text: str) -> _dt.datetime:
    """Parse an ISO 8601 UTC string ('2012-06-01T00:00:00' or with 'Z' / '+00:00').

    Returns a timezone-aware UTC datetime; raises :class:`OrbitConfigError` naming
    ``epoch_utc`` on anything else (a non-UTC offset included).
    """
    s = str(text).strip()
    if s.endswith("Z") or s.endswith("z"):
        s = s[:-1] + "+00:00"
    try:
        t = _dt.datetime.fromisoformat(s)
    except ValueError:
        _fail("epoch_utc", f"must be an ISO 8601 UTC time, got {text!r}")
    if t.tzinfo is None:
        t = t.replace(tzinfo=_dt.timezone.utc)
    if t.utcoffset() != _dt.timedelta(0):
        _fail("epoch_utc", f"must be UTC (offset 0), got {text!r}")
    return t


@dataclass(frozen=True)
class SpacecraftConfig:
    """Physical properties of one satellite (constant over the run)."""

    mass: float = 1340.0
    """Mass, kg (held constant: the propellant used by the maneuvers is < 1 kg)."""
    drag_area: float = 3.2
    """Drag reference area, m2."""
    cd: float = 2.3
    """Drag coefficient, 1."""
    srp_area: float = 3.2
    """Solar radiation pressure area, m2."""
    cr: float = 1.3
    """Radiation pressure coefficient, 1."""

    def validate(self, who: str) -> None:
        for name in ("mass", "drag_area", "cd", "srp_area", "cr"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value)):
                _fail(f"{who}_{name}", f"must be a finite number, got {value!r}")
        if self.mass <= 0.0:
            _fail(f"{who}_mass", f"must be > 0 kg, got {self.mass}")
        for name in ("drag_area", "cd", "srp_area", "cr"):
            if getattr(self, name) < 0.0:
                _fail(f"{who}_{name}", f"must be >= 0, got {getattr(self, name)}")


def _default_chaser() -> SpacecraftConfig:
    # DESIGN.md default scenario: ballistic coefficients differing by 2 %.
    return SpacecraftConfig(drag_area=3.2 * 1.02, srp_area=3.2 * 1.02)


@dataclass(frozen=True)
class OrbitConfig:
    """All parameters of the orbit unit (SI units; angles in degrees where named ``_deg``)."""

    epoch_utc: str = "2012-06-01T00:00:00Z"
    """Scenario epoch t0, ISO 8601 UTC; ``time`` is seconds since it."""
    leader_a: float = 6892.0e3
    """Leader osculating semimajor axis, m (GCRF)."""
    leader_e: float = 0.001
    """Leader osculating eccentricity, 1."""
    leader_i_deg: float = 97.44
    """Leader osculating inclination, deg."""
    leader_raan_deg: float = 0.0
    """Leader right ascension of the ascending node, deg."""
    leader_argp_deg: float = 90.0
    """Leader argument of perigee, deg."""
    leader_mean_anomaly_deg: float = 0.0
    """Leader mean anomaly, deg."""
    roe0_da: float = 0.0
    """Initial relative semimajor axis a_l - a_c, m (Eq. 4)."""
    roe0_dex: float = -150.0
    """Initial a_c (e_l cos w_l - e_c cos w_c), m (Eq. 4)."""
    roe0_dey: float = -259.0
    """Initial a_c (e_l sin w_l - e_c sin w_c), m (Eq. 4)."""
    roe0_dix: float = 0.0
    """Initial a_c (i_l - i_c), m (Eq. 4)."""
    roe0_diy: float = 500.0
    """Initial a_c (Omega_l - Omega_c) sin i_c, m (Eq. 4)."""
    roe0_du: float = 65.0
    """Initial a_c (u_l - u_c), m (Eq. 4; u = mean argument of latitude)."""
    gravity_degree: int = 30
    """Degree = order of the EGM2008 field; 0 or 1 selects point-mass gravity."""
    drag_enabled: bool = True
    """NRLMSISE-00 drag with brahe's bundled space weather."""
    srp_enabled: bool = True
    """Solar radiation pressure with the conical Earth shadow."""
    third_body_enabled: bool = True
    """Sun and Moon point-mass perturbations."""
    relativity_enabled: bool = True
    """Post-Newtonian (Schwarzschild) correction."""
    leader: SpacecraftConfig = field(default_factory=SpacecraftConfig)
    chaser: SpacecraftConfig = field(default_factory=_default_chaser)
    seed: int = 1
    """Seed of every random draw of the unit (thruster errors)."""
    thrust_n: float = 0.040
    """Cold-gas thrust level for TAFF commands, N."""
    thrust_mag_sigma: float = 0.02
    """1-sigma relative magnitude error of a TAFF burn, 1."""
    thrust_dir_sigma_deg: float = 1.0
    """1-sigma direction error per axis perpendicular to the thrust, deg."""
    max_dv: float = 0.1
    """Largest accepted TAFF command |dv|, m/s."""
    ground_thrust_n: float = 1.0
    """Hydrazine thrust level of the ground (absolute) maneuvers, N."""
    ground_mag_sigma: float = 0.02
    """1-sigma relative magnitude error of a ground maneuver, 1."""
    ground_man_dv: float = 0.05
    """Along-track (+T) dv of each planned ground maneuver, m/s (both satellites)."""
    ground_man_first: float = 86400.0
    """Epoch (centre) of the first ground maneuver, s since epoch_utc."""
    ground_man_interval: float = 172800.0
    """Interval between ground maneuvers, s; 0 disables the plan."""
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

    def replace(self, **changes) -> "OrbitConfig":
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def validate(self) -> None:
        """Check every field; raise :class:`OrbitConfigError` naming the first bad one."""
        parse_epoch_utc(self.epoch_utc)
        reals = (
            "leader_a", "leader_e", "leader_i_deg", "leader_raan_deg", "leader_argp_deg",
            "leader_mean_anomaly_deg", "roe0_da", "roe0_dex", "roe0_dey", "roe0_dix",
            "roe0_diy", "roe0_du", "thrust_n", "thrust_mag_sigma", "thrust_dir_sigma_deg",
            "max_dv", "ground_thrust_n", "ground_mag_sigma", "ground_man_dv",
            "ground_man_first", "ground_man_interval", "abs_tol", "rel_tol", "lookahead_s",
        )
        for name in reals:
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                _fail(name, f"must be a finite number, got {value!r}")
        if self.leader_a <= 6378136.3 + 100.0e3:
            _fail("leader_a", f"must be above 100 km altitude (m), got {self.leader_a}")
        if not 0.0 <= self.leader_e < 0.9:
            _fail("leader_e", f"must be in [0, 0.9), got {self.leader_e}")
        if not 0.0 < self.leader_i_deg < 180.0:
            _fail("leader_i_deg", f"must be in (0, 180) deg, got {self.leader_i_deg}")
        for name in ("gravity_degree", "seed"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int):
                _fail(name, f"must be an integer, got {value!r}")
        if not 0 <= self.gravity_degree <= MAX_GRAVITY_DEGREE:
            _fail("gravity_degree", f"must be in [0, {MAX_GRAVITY_DEGREE}], got {self.gravity_degree}")
        if self.seed < 0:
            _fail("seed", f"must be >= 0, got {self.seed}")
        for name in ("drag_enabled", "srp_enabled", "third_body_enabled", "relativity_enabled"):
            if not isinstance(getattr(self, name), bool):
                _fail(name, f"must be a boolean, got {getattr(self, name)!r}")
        for name in ("thrust_n", "ground_thrust_n", "max_dv", "abs_tol", "rel_tol", "lookahead_s"):
            if getattr(self, name) <= 0.0:
                _fail(name, f"must be > 0, got {getattr(self, name)}")
        for name in ("thrust_mag_sigma", "thrust_dir_sigma_deg", "ground_mag_sigma",
                     "ground_man_interval", "ground_man_first"):
            if getattr(self, name) < 0.0:
                _fail(name, f"must be >= 0, got {getattr(self, name)}")
        if self.ground_man_dv < 0.0:
            _fail("ground_man_dv", f"must be >= 0 m/s, got {self.ground_man_dv}")
        self.leader.validate("leader")
        self.chaser.validate("chaser")
        a_chaser = self.leader_a - self.roe0_da
        if abs(self.roe0_da) > 0.01 * self.leader_a:
            _fail("roe0_da", f"must be small against leader_a (|da| < 1 %), got {self.roe0_da}")
        for name in ("roe0_dex", "roe0_dey", "roe0_dix", "roe0_diy", "roe0_du"):
            if abs(getattr(self, name)) > 0.01 * a_chaser:
                _fail(name, f"must be small against the chaser's a (< 1 %), got {getattr(self, name)}")
