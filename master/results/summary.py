"""``summary.json``: the figures of a run (the paper's Tables 1 and 2, the maneuvers, the wall
time) computed from its time series (the values the writer kept, not the file read back)."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fmu_support.interface import ROE, RTN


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
    units: dict[str, dict] = field(default_factory=dict)
    """Per unit, which FMU ran (``units`` of summary.json)."""
    checkpoints: str = ""
    data_notes: tuple[str, ...] = ()
    timing: dict | None = None
    """The statistics of the run's timing record (:func:`master.results.timing.timing_summary`)."""
    """Where Earth orientation or space weather come from the bundled files' predictions."""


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
    "after_ground_maneuvers": "the control figures around the ground maneuvers: window_s (12 h after each), epochs_s (executed, the chaser's), "
                              "peak_t (max |along-track control error| in each window, m), t_std_outside (along-track control std outside "
                              "the windows, m), t_variance_share (share of the along-track control variance inside them)",
    "units": "per unit, the FMU that ran: fmu (path), guid, sha256, model_name, generation_tool, foreign (run in the unit's place, "
             "--fmu or [units]); for a foreign one inputs_not_fed, parameters_not_set (master-derived) and defaults_set "
             "(interface defaults its start values differ from)",
    "checkpoints": "whether checkpoints were written (at every completed orbit; off, and why, when a foreign FMU cannot get and set its state)",
    "data_notes": "where the run takes Earth orientation or space weather from the predictions of the files brahe ships (empty: all measured)",
    "timing": "the flight software's calls (timing/): flight_software (in-process or the target's address), steps, fsw_cpu_time_s and "
              "round_trip_time_s and lateness_s as {mean, median, p99, max} (s), cpu_load (mean CPU time / 10 s), realtime_factor, "
              "deadline_misses, and the paper's Fig. 8 figures beside them",
}
"""Every key of summary.json, with its meaning (docs/interfaces.md is generated from it)."""


def table1_rms(series: dict[str, np.ndarray], rows: np.ndarray, *, truth: str) -> dict[str, float]:
    """Table 1: RMS over ``rows`` of Da, a|De|, a|Di|, a Du of ``roe_est_*`` minus ``<truth>_*`` (m)."""
    err = {c: series[f"roe_est_{c}"] - series[f"{truth}_{c}"] for c in ROE}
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
        "after_ground_maneuvers": after_ground_maneuvers(series, ctl),
        "units": info.units,
        "checkpoints": info.checkpoints,
        "data_notes": list(info.data_notes),
        "timing": info.timing,
    }


GROUND_WINDOW_S = 43200.0
"""The window after a ground maneuver in which its execution error shows (12 h) (s)."""


def after_ground_maneuvers(series: dict[str, np.ndarray], ctl: np.ndarray, *, window_s: float = GROUND_WINDOW_S) -> dict:
    """summary.json's ``after_ground_maneuvers``: the along-track control error in the ``window_s``
    after each executed ground maneuver of the chaser against the rest (``ctl``: the control rows)."""
    t = series["time"]
    count = series["chaser_ground_man_count"]
    new = np.flatnonzero(np.diff(count, prepend=0) > 0)
    epochs = [float(series["chaser_ground_man_epoch"][k]) for k in new]
    err = series["ctrl_err_t"]
    inside = np.zeros(t.shape, dtype=bool)
    peaks = []
    for epoch in epochs:
        rows = (t >= epoch) & (t < epoch + window_s) & ctl & np.isfinite(err)
        inside |= rows
        peaks.append(float(np.max(np.abs(err[rows]))) if rows.any() else math.nan)
    outside = ctl & ~inside & np.isfinite(err)
    total = ctl & np.isfinite(err)
    sq = (err - np.mean(err[total])) ** 2 if total.any() else err
    share = float(np.sum(sq[inside & total]) / np.sum(sq[total])) if total.any() and np.sum(sq[total]) > 0 else math.nan
    return {"window_s": window_s, "epochs_s": epochs, "peak_t": peaks,
            "t_std_outside": float(np.std(err[outside])) if outside.any() else math.nan, "t_variance_share": share}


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
