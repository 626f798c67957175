"""Telecommands of the flight software and their validation.

A telecommand set is accepted whole or refused whole: a refused set leaves the previously
accepted one in force, and the refusal is reported in the outputs (never an exception).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from .safety import min_rn_separation_m

MAX_CONTROL_PERIOD_ORBITS = 50
MAX_NOMINAL_ROE_M = 20_000.0


@dataclass(frozen=True)
class Telecommands:
    """Ground telecommands (DESIGN.md `tc_*` inputs).  Lengths in metres, times in seconds."""

    inplane_enabled: bool = False
    outofplane_enabled: bool = False
    roe_nominal_m: tuple[float, float, float, float, float, float] = (0.0, -150.0, -259.0, 0.0, 500.0, 65.0)
    """Nominal ROE (Da, aDex, aDey, aDix, aDiy, aDu) (m); the default is the paper's TanDEM-X formation."""
    control_period_orbits: int = 3
    """N of Eq. (31), integer number of orbits of one control period."""
    exclusion_start_s: float = math.nan
    """Start of the maneuver exclusion window (s since epoch); NaN: no window."""
    exclusion_end_s: float = math.nan
    """End of the maneuver exclusion window (s since epoch); NaN: no window."""
    cmd_lead_time_s: float = 600.0
    """A maneuver command is issued this long before its epoch (covers half the longest burn)."""
    oop_tolerance_m: float = 10.0
    """Out-of-plane control: a |dDi| correction above this triggers a cross-track maneuver (m)."""
    safety_threshold_m: float = 100.0
    """Passive-safety alarm: predicted minimum R/N separation of Eq. (56) below this (m)."""
    drift_compensation: bool = False
    """Put the differential-drag drift of Du (Eq. 36, estimated on board) into the control law (off in the paper)."""
    midcycle_trim: bool = False
    """Beyond the paper: one along-track trim burn in the middle of each period re-aims Du at its target."""
    paper_du_law: bool = False
    """The paper's Du guidance: Eq. (34) as printed and, unless compensating, the J2 drift of Du in the
    window (Eq. 38) instead of in the control law (Eq. 43).  Default: J2 in Eq. (43), the window centred
    on the stationary excursion of the pair (docs/taff.md)."""

    def exclusion_windows_s(self) -> tuple[tuple[float, float], ...]:
        """The active exclusion windows as (start, end) pairs (s)."""
        if math.isnan(self.exclusion_start_s) or math.isnan(self.exclusion_end_s):
            return ()
        return ((self.exclusion_start_s, self.exclusion_end_s),)


def telecommand_problems(tc: Telecommands) -> list[str]:
    """Every reason to refuse ``tc``, one message per field; empty when it is acceptable."""
    problems: list[str] = []
    for f in fields(tc):
        value = getattr(tc, f.name)
        if f.name == "roe_nominal_m":
            if len(value) != 6 or not all(isinstance(v, (int, float)) and math.isfinite(v) for v in value):
                problems.append("roe_nominal_m: six finite values required")
            elif max(abs(v) for v in value) > MAX_NOMINAL_ROE_M:
                problems.append(f"roe_nominal_m: each component within +-{MAX_NOMINAL_ROE_M:.0f} m")
    if not isinstance(tc.control_period_orbits, int) or not 1 <= tc.control_period_orbits <= MAX_CONTROL_PERIOD_ORBITS:
        problems.append(f"control_period_orbits: integer in [1, {MAX_CONTROL_PERIOD_ORBITS}], got {tc.control_period_orbits}")
    start, end = tc.exclusion_start_s, tc.exclusion_end_s
    if math.isnan(start) != math.isnan(end):
        problems.append("exclusion window: start and end both set or both NaN")
    elif not math.isnan(start) and not (math.isfinite(start) and math.isfinite(end) and end >= start):
        problems.append(f"exclusion window: finite, end >= start required, got [{start}, {end}]")
    if not (math.isfinite(tc.cmd_lead_time_s) and 30.0 <= tc.cmd_lead_time_s <= 3000.0):
        problems.append(f"cmd_lead_time_s: in [30, 3000] s, got {tc.cmd_lead_time_s}")
    if not (math.isfinite(tc.oop_tolerance_m) and tc.oop_tolerance_m > 0.0):
        problems.append(f"oop_tolerance_m: > 0, got {tc.oop_tolerance_m}")
    if not (math.isfinite(tc.safety_threshold_m) and tc.safety_threshold_m >= 0.0):
        problems.append(f"safety_threshold_m: >= 0, got {tc.safety_threshold_m}")
    if not problems:
        separation = min_rn_separation_m(np.asarray(tc.roe_nominal_m, dtype=float))
        if separation < tc.safety_threshold_m:
            problems.append(
                f"roe_nominal_m: violates passive safety, Eq. (56) minimum R/N separation {separation:.1f} m"
                f" < threshold {tc.safety_threshold_m:.1f} m"
            )
    return problems
