"""What a run leaves: the time series (CSV, written as it goes), the truth-derived quantities,
and ``summary.json`` computed from the time series.

The true ROE and the errors are computed from the orbit unit's truth with the flight core's own
conventions (:mod:`taff_fmu.frames`, :mod:`taff_fmu.roe`): chaser Hill frame, Eqs. (45)-(47),
Eq. (23) with an orbit-averaged a.  Per row:

- ``roe_true_*``: Eq. (4) applied to the osculating Keplerian elements of the two true GCRF
  states (brahe's conversion), i.e. the ROE by their definition (m).  Eq. (23) on the true
  Cartesian relative state was tried first and is the worse reference: over the 10-day N = 3
  run it sits 1.6 m from the filter's Da on average and carries orbit-periodic terms of ~1 m
  (the Hill frame of an eccentric, J2-perturbed chaser rotates at |r x v| / r^2, not n), see
  docs/validation.md.  Under J2 these osculating ROE oscillate at the orbit frequency by about
  1 m themselves;
- ``roe_mean_true_*``: Eq. (4) applied to the first-order J2 mean elements of the two true
  states (:mod:`master.truth_elements`: Eckstein-Ustinov short-periodic terms removed, in the
  true-of-date frame of the ECEF axes), the reference of the Table 1 error budget (m);
- ``gps_err_{r,t,n}``: relative position of the two navigation solutions minus the true one (m);
- ``filt_err_{r,t,n}``: relative position of the estimated ROE (Eq. 8) minus the true one (m);
- ``ctrl_err_{r,t,n}``: true relative position minus the ideal elliptic motion of the nominal
  ROE (Eq. 8) at the chaser's true argument of latitude (m).
"""

from __future__ import annotations

import io
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from taff_fmu.frames import argument_of_latitude_rad, inclination_rad, mean_motion_rad_s, orbit_averaged_semimajor_axis_m, relative_state_hill, semimajor_axis_m, inertial_velocity_from_ecef
import brahe

from master.truth_elements import mean_roe_from_ecef
from taff_fmu.roe import ROE_NAMES, KeplerianElements, hill_state_from_roe, position_jacobian, roe_from_elements

RTN = ("r", "t", "n")
_AXIS = {"r": "radial", "t": "along-track", "n": "cross-track"}
DERIVED = {
    **{f"roe_true_{c}": ("m", f"true {c} (Eq. 4 on the osculating elements of the true states)") for c in ROE_NAMES},
    **{f"gps_err_{c}": ("m", f"relative position of the two navigation solutions minus the true one, chaser RTN {_AXIS[c]}") for c in RTN},
    **{f"filt_err_{c}": ("m", f"relative position of the estimated ROE (Eq. 8) minus the true one, {_AXIS[c]}") for c in RTN},
    **{f"ctrl_err_{c}": ("m", f"true relative position minus the nominal formation's (Eq. 8), {_AXIS[c]}") for c in RTN},
    "u_true": ("rad", "chaser's true argument of latitude"),
    **{f"roe_mean_true_{c}": ("m", f"true {c} (Eq. 4 on the first-order J2 mean elements of the true states, master/truth_elements.py)") for c in ROE_NAMES},
}
"""The columns of a time series the master derives from the truth: name -> (unit, meaning)."""
DERIVED_COLUMNS = tuple(DERIVED)
FLUSH_EVERY_ROWS = 360
"""Rows between flushes of the time series (one simulated hour)."""


def _osculating_elements(row: dict, who: str) -> KeplerianElements:
    """Osculating Keplerian elements of a satellite's true GCRF state (brahe's conversion)."""
    state = np.array([row[f"{who}_{q}_eci_{a}"] for q in ("r", "v") for a in ("x", "y", "z")])
    a, e, i, raan, argp, mean_anomaly = brahe.state_eci_to_koe(state, brahe.AngleFormat.RADIANS)
    return KeplerianElements(float(a), float(e), float(i), float(raan), float(argp), float(mean_anomaly))


def _vec(row: dict, prefix: str) -> np.ndarray:
    return np.array([row[f"{prefix}_x"], row[f"{prefix}_y"], row[f"{prefix}_z"]], dtype=float)


@dataclass
class TruthGeometry:
    """Truth-side quantities of one row, with the orbit-averaged a carried from row to row."""

    roe_nominal_m: np.ndarray
    a_mean_m: float = math.nan
    t_prev_s: float = -math.inf

    def derive(self, t_s: float, row: dict) -> list[float]:
        r_c, v_c = _vec(row, "chaser_r_ecef"), _vec(row, "chaser_v_ecef")
        r_l, v_l = _vec(row, "leader_r_ecef"), _vec(row, "leader_v_ecef")
        dr, dv, rows, _ = relative_state_hill(chaser_r_ecef_m=r_c, chaser_v_ecef_m_s=v_c, leader_r_ecef_m=r_l, leader_v_ecef_m_s=v_l)
        self.a_mean_m = orbit_averaged_semimajor_axis_m(self.a_mean_m, semimajor_axis_m(r_c, inertial_velocity_from_ecef(r_c, v_c)), t_s - self.t_prev_s)
        self.t_prev_s = t_s
        n = mean_motion_rad_s(self.a_mean_m)
        u = argument_of_latitude_rad(r_c, rows[2])
        inc = inclination_rad(rows[2])
        roe_true = roe_from_elements(_osculating_elements(row, "chaser"), _osculating_elements(row, "leader"))
        if row.get("leader_nav_valid") and row.get("chaser_nav_valid"):
            gps = rows @ (_vec(row, "leader_nav_r_ecef") - _vec(row, "chaser_nav_r_ecef")) - dr
        else:
            gps = np.full(3, math.nan)
        est = np.array([row[f"roe_est_{c}"] for c in ROE_NAMES], dtype=float)
        filt = position_jacobian(u, inc) @ est - dr
        nominal_dr, _ = hill_state_from_roe(self.roe_nominal_m, u_rad=u, i_rad=inc, n_rad_s=n)
        ctrl = dr - nominal_dr
        roe_mean = mean_roe_from_ecef(chaser_r_ecef_m=r_c, chaser_v_ecef_m_s=v_c, leader_r_ecef_m=r_l, leader_v_ecef_m_s=v_l)
        return [*roe_true.tolist(), *gps.tolist(), *filt.tolist(), *ctrl.tolist(), u, *roe_mean.tolist()]


class TimeSeriesWriter:
    """CSV time series, one row per communication step, flushed every simulated hour.

    Numbers only (Booleans as 0/1, missing as nan), so that numpy reads it back directly.
    """

    def __init__(self, path: Path, columns: list[str]):
        self.path = Path(path)
        self.columns = columns
        self._fh = self.path.open("w", newline="", buffering=1 << 20)
        self._fh.write(",".join(columns) + "\n")
        self._fh.flush()
        self.rows = 0

    def append_rows(self, csv_bytes: bytes, *, rows: int) -> None:
        """Copy ``rows`` rows of an earlier file (``csv_bytes``, header included) as they were."""
        header_end = csv_bytes.index(b"\n") + 1
        self._fh.write(csv_bytes[header_end:].decode())
        self.rows = rows

    def flush(self) -> None:
        self._fh.flush()

    def write(self, values: list) -> None:
        """One row of floats and ints (shortest round-trip repr: the values are exact on reading)."""
        self._fh.write(",".join(map(repr, values)) + "\n")
        self.rows += 1
        if self.rows % FLUSH_EVERY_ROWS == 0:
            self._fh.flush()

    def close(self) -> None:
        if not self._fh.closed:
            self._fh.flush()
            self._fh.close()


def read_time_series(path: Path) -> dict[str, np.ndarray]:
    """The CSV back as columns of floats (a row cut short by a killed process is dropped)."""
    text = Path(path).read_text()
    lines = text.splitlines()
    header = lines[0].split(",")
    body = [ln for ln in lines[1:] if ln.count(",") == len(header) - 1]
    if not body:
        return {h: np.zeros(0) for h in header}
    data = np.loadtxt(io.StringIO("\n".join(body)), delimiter=",", ndmin=2)
    return {h: data[:, k] for k, h in enumerate(header)}


def _mean_std(x: np.ndarray) -> list[float]:
    x = x[np.isfinite(x)]
    return [float(np.mean(x)), float(np.std(x))] if x.size else [math.nan, math.nan]


def _rms(x: np.ndarray) -> float:
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x * x))) if x.size else math.nan


@dataclass
class RunInfo:
    """What the master knows about a run beside its time series."""

    scenario: str
    days_planned: float
    control_period_orbits: int
    orbit_s: float
    """One orbit of the scenario on the step grid (the run plan's), s."""
    wall_time_s: float
    status: str
    stopped_at_s: float
    seed: int
    unit_time_s: dict[str, float] = field(default_factory=dict)
    message: str = ""


SUMMARY_KEYS = {
    "scenario": "name of the scenario",
    "status": "completed, failed or interrupted",
    "message": "why the run stopped early (empty when completed)",
    "stopped_at_s": "time of the last row, s",
    "days": "simulated days",
    "days_planned": "the scenario's days",
    "control_period_orbits": "N of Eq. (31) at t = 0",
    "orbit_s": "one orbit on the step grid (control figures after it), s",
    "seed": "scenario seed",
    "wall_time_s": "wall time of the run, s",
    "unit_time_s": "wall time per unit and the master's own, s",
    "filter_convergence_time_s": "time of the first converged update, s",
    "navigation_rms": "Table 1: RMS of estimated minus true (osculating) ROE, da / de / di / du, m",
    "navigation_rms_mean_truth": "Table 1 against the mean-ROE truth (roe_mean_true_*), m",
    "relative_position_error": "Table 2: [mean, std] per axis r/t/n of the gps, filtered and control errors, m",
    "maneuvers": "count, dv_mean, dv_max, dv_total (m/s), dv_per_day (m/s/day), refused (by the orbit unit), ground",
    "telecommands_refused": "count and at_s (times) of the telecommand sets the flight software refused",
}
"""Every key of summary.json, with its meaning (docs/interfaces.md is generated from it)."""


def table1_rms(series: dict[str, np.ndarray], rows: np.ndarray, *, truth: str) -> dict[str, float]:
    """Table 1: RMS over ``rows`` of Da, a|De|, a|Di|, a Du of ``roe_est_*`` minus ``<truth>_*`` (m)."""
    err = {c: series[f"roe_est_{c}"] - series[f"{truth}_{c}"] for c in ROE_NAMES}
    return {
        "da": _rms(err["da"][rows]),
        "de": _rms(np.hypot(err["dex"], err["dey"])[rows]),
        "di": _rms(np.hypot(err["dix"], err["diy"])[rows]),
        "du": _rms(err["du"][rows]),
    }


def summarize(series: dict[str, np.ndarray], info: RunInfo) -> dict:
    """summary.json from the time series: Tables 1 and 2, the maneuvers, the run (:data:`SUMMARY_KEYS`).

    Navigation figures are taken after the filter first converged; control figures after the
    first orbit (``info.orbit_s``; the paper's runs start converged on the nominal formation).
    """
    t = series["time"]
    converged = series.get("filter_converged", np.zeros_like(t)) > 0.5
    t_conv = float(t[np.argmax(converged)]) if converged.any() else math.nan
    nav = t >= (t_conv if math.isfinite(t_conv) else np.inf)
    ctl = t >= info.orbit_s
    navigation_rms = table1_rms(series, nav, truth="roe_true")
    navigation_rms_mean = table1_rms(series, nav, truth="roe_mean_true") if "roe_mean_true_da" in series else None
    rel = {
        "gps": {c: _mean_std(series[f"gps_err_{c}"]) for c in RTN},  # every row: the sensor, not the filter
        "filtered": {c: _mean_std(series[f"filt_err_{c}"][nav]) for c in RTN},
        "control": {c: _mean_std(series[f"ctrl_err_{c}"][ctl]) for c in RTN},
    }
    maneuvers = executed_maneuvers(series)
    dv = np.array([m["dv"] for m in maneuvers])
    days = float(t[-1] / 86400.0) if t.size else 0.0
    return {
        "scenario": info.scenario,
        "status": info.status,
        "message": info.message,
        "stopped_at_s": info.stopped_at_s,
        "days": days,
        "days_planned": info.days_planned,
        "control_period_orbits": info.control_period_orbits,
        "orbit_s": info.orbit_s,
        "seed": info.seed,
        "wall_time_s": info.wall_time_s,
        "unit_time_s": info.unit_time_s,
        "filter_convergence_time_s": t_conv,
        "navigation_rms": navigation_rms,
        **({"navigation_rms_mean_truth": navigation_rms_mean} if navigation_rms_mean is not None else {}),
        "relative_position_error": rel,
        "maneuvers": {
            "count": int(dv.size),
            "dv_mean": float(dv.mean()) if dv.size else 0.0,
            "dv_max": float(dv.max()) if dv.size else 0.0,
            "dv_total": float(dv.sum()),
            "dv_per_day": float(dv.sum() / days) if days > 0 else 0.0,
            "refused": int(series["cmd_refused_count"][-1]) if t.size else 0,
            "ground": int(series["leader_ground_man_count"][-1] + series["chaser_ground_man_count"][-1]) if t.size else 0,
        },
        "telecommands_refused": telecommand_refusals(series),
    }


def telecommand_refusals(series: dict[str, np.ndarray]) -> dict:
    """``{"count", "at_s"}``: the telecommand sets the flight software refused and when (s)."""
    count = series["tc_refused_count"]
    new = np.flatnonzero(np.diff(count, prepend=0.0) > 0)
    return {"count": int(count[-1]) if count.size else 0, "at_s": [float(series["time"][k]) for k in new]}


def executed_maneuvers(series: dict[str, np.ndarray]) -> list[dict]:
    """TAFF maneuvers the orbit unit executed: one entry per new ``chaser_cmd_exec_id``."""
    ids = series["chaser_cmd_exec_id"]
    out = []
    if ids.size == 0:
        return out
    change = np.flatnonzero(np.diff(ids, prepend=0.0) != 0)
    for k in change:
        if ids[k] <= 0:
            continue
        dv = np.array([series[f"chaser_cmd_exec_dv_rtn_{c}"][k] for c in RTN])
        out.append({"id": int(ids[k]), "epoch_s": float(series["chaser_cmd_exec_epoch"][k]), "dv_rtn": dv.tolist(), "dv": float(np.linalg.norm(dv))})
    return out


def write_summary(path: Path, summary: dict) -> None:
    def clean(x):
        if isinstance(x, float) and not math.isfinite(x):
            return None
        if isinstance(x, dict):
            return {k: clean(v) for k, v in x.items()}
        if isinstance(x, list):
            return [clean(v) for v in x]
        return x

    Path(path).write_text(json.dumps(clean(summary), indent=2) + "\n")
