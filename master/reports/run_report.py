"""``report.md`` of a run: the paper's figures beside this run's, computed from its time series."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from master.experiment.plan import orbit_steps
from master.reports.plots import plot_errors, plot_fig7, plot_fig8
from master.results.summary import RTN, RunInfo, summarize
from master.results.timeseries import read_time_series
from master.results.events import EVENTS_FILE, event_counts, event_time_text, read_events, severity_at_least
from master.results.timing import fig8_lines, read_timing, timing_summary
from master.experiment.schema import INTERFACES, STEP_S

PAPER = {
    "navigation_rms": {"da": 0.8, "de": 1.4, "di": 1.8, "du": 2.9},
    "gps": {"r": (0.0, 13.3), "t": (0.1, 5.6), "n": (0.1, 5.1)},
    "filtered": {"r": (0.0, 1.4), "t": (0.0, 3.5), "n": (0.0, 1.9)},
    "control": {3: {"r": (0.4, 1.8), "t": (1.1, 12.8)}, 15: {"r": (0.1, 4.0), "t": (30.0, 38.0)}},
    "typical_maneuver_mm_s": {3: 1.5, 15: 8.0},
}
"""The paper's Tables 1 and 2 and Sec. III.B, as printed there."""


def _ms(pair) -> str:
    if pair is None or any(v is None or (isinstance(v, float) and not math.isfinite(v)) for v in pair):
        return "n/a"
    return f"{pair[0]:.1f} ± {pair[1]:.1f}"


def _m(value) -> str:
    return "n/a" if value is None or not math.isfinite(value) else f"{value:.2f} m"


def _units_section(units: dict, checkpoints: str) -> list[str]:
    """Which FMU ran for each unit (summary.json ``units``), what a foreign one was not given."""
    if not units:
        return []
    lines = ["", "## Units", "", "| unit | FMU | GUID | sha256 | |", "|---|---|---|---|---|"]
    notes = []
    for name, u in units.items():
        kind = "**foreign** (in the unit's place)" if u.get("foreign") else "the project's"
        lines.append(f"| {name} | `{u.get('fmu', '')}` ({u.get('model_name', '')}) | `{u.get('guid', '')}` | `{u.get('sha256', '')}` | {kind} |")
        if u.get("inputs_not_fed"):
            notes.append(f"- {name}: inputs not fed (the FMU has none of that name): " + ", ".join(f"`{n}`" for n in u["inputs_not_fed"]))
        if u.get("parameters_not_set"):
            notes.append(f"- {name}: master-derived parameters not set (the FMU has none of that name): "
                         + ", ".join(f"`{n}`" for n in u["parameters_not_set"]))
        if u.get("defaults_set"):
            notes.append(f"- {name}: set to the interface's default (the FMU's start value differs): "
                         + ", ".join(f"`{k}` = {v!r}" for k, v in u["defaults_set"].items()))
    if checkpoints:
        notes.append(f"- checkpoints: {checkpoints}")
    return lines + ([""] + notes if notes else [])


def _ground_window_lines(after: dict) -> list[str]:
    """The along-track control error after each ground maneuver (summary ``after_ground_maneuvers``)."""
    if not after.get("epochs_s"):
        return []
    hours = after["window_s"] / 3600.0
    peaks = ", ".join(f"{p:.1f}" for p in after["peak_t"])
    return [
        f"## After the ground maneuvers ({hours:g} h windows)",
        "",
        "| figure | this run |",
        "|---|---|",
        f"| peak \\|along-track control error\\| after each (m) | {peaks} |",
        f"| along-track control std outside the windows (m) | {after['t_std_outside']:.2f} |",
        f"| share of the along-track variance inside the windows | {100 * after['t_variance_share']:.0f} % |",
        "",
    ]


def _fig8_section(run_dir: Path, run_info: dict, title: str) -> list[str]:
    """The paper's Fig. 8 from the run's timing record (fig8.png and its table); nothing without one."""
    timing = read_timing(run_dir)
    if not timing["time"].size:
        return []
    known = run_info.get("timing") or {}
    summary = timing_summary(timing, step_s=STEP_S, realtime_factor=known.get("realtime_factor"),
                             where=known.get("flight_software", "in-process"))
    plot_fig8(timing, run_dir / "fig8.png", title=title)
    return fig8_lines(summary)


MAX_WARNINGS_LISTED = 40
"""report.md lists at most this many warnings (``taff events DIR --severity warning_lo`` prints them all)."""


def _events_section(run_dir: Path) -> list[str]:
    """The flight software's events: their counts by name, and the warnings (and worse) listed."""
    if not (run_dir / EVENTS_FILE).is_file():
        return []
    events = read_events(run_dir)
    severity = {e.name: e.severity for e in events}
    lines = ["## Flight software events", "", f"{len(events)} events (`taff events DIR` prints them; declared in docs/taff.md).", "",
             "| event | severity | count |", "|---|---|---|"]
    lines += [f"| {name or '(unreadable)'} | {severity[name]} | {n} |" for name, n in event_counts(events).items()]
    warnings = severity_at_least(events, "warning_lo")
    lines += ["", f"### Warnings ({len(warnings)})", ""]
    if warnings:
        lines += ["| time (day hh:mm:ss) | severity | event | text |", "|---|---|---|---|"]
        lines += [f"| {event_time_text(e.t_s)} | {e.severity} | {e.name} | {e.text} |" for e in warnings[:MAX_WARNINGS_LISTED]]
        if len(warnings) > MAX_WARNINGS_LISTED:
            lines += ["", f"... and {len(warnings) - MAX_WARNINGS_LISTED} more: `taff events DIR --severity warning_lo`."]
    else:
        lines.append("None.")
    return lines + [""]


def write_report(run_dir: Path, *, command: str = "", series: dict[str, np.ndarray] | None = None) -> Path:
    """Write report.md and the plots (fig7.png, errors.png, and fig8.png from the timing record) of a run directory; returns the report path.

    ``series``: the run's time series if the caller has it (:attr:`master.engine.cosim.RunResult.series`),
    else read from the record of ``run_dir`` (``timeseries/``).
    """
    run_dir = Path(run_dir)
    run_info = json.loads((run_dir / "summary.json").read_text())
    if series is None:
        series = read_time_series(run_dir)
    # every figure is recomputed from the time series; summary.json gives only the run's facts
    summary = summarize(series, RunInfo(
        scenario=run_info.get("scenario", ""),
        days_planned=run_info.get("days_planned", 0.0),
        control_period_orbits=run_info.get("control_period_orbits"),
        # a run of an earlier version says no orbit: the default leader's
        orbit_s=run_info.get("orbit_s") or orbit_steps(INTERFACES["orbit"]["leader_a"].default) * STEP_S,
        wall_time_s=run_info.get("wall_time_s", 0.0),
        status=run_info.get("status", ""),
        stopped_at_s=run_info.get("stopped_at_s", 0.0),
        seed=run_info.get("seed", 0),
        unit_time_s=run_info.get("unit_time_s", {}),
        message=run_info.get("message", ""),
        units=run_info.get("units", {}),
        checkpoints=run_info.get("checkpoints", ""),
    ))
    title = f"{summary.get('scenario', '')} (N = {summary.get('control_period_orbits')})"
    plot_fig7(series, run_dir / "fig7.png", title=title)
    plot_errors(series, run_dir / "errors.png", title=title)
    n_orbits = summary.get("control_period_orbits")
    nav = summary["navigation_rms"]
    rel = summary["relative_position_error"]
    man = summary["maneuvers"]
    lines = [
        f"# Run report: {summary.get('scenario')}",
        "",
        f"Status: **{summary.get('status')}** — {summary.get('days', 0):.2f} of {summary.get('days_planned', 0):.2f} days simulated"
        f" in {summary.get('wall_time_s', 0):.1f} s wall time; control period N = {n_orbits}; seed {summary.get('seed')}.",
    ]
    if summary.get("message"):
        lines += ["", f"> {summary['message']}"]
    if command:
        lines += ["", f"Command: `{command}`"]
    lines += _units_section(summary.get("units", {}), summary.get("checkpoints", ""))
    lines += [
        "",
        "All figures below are computed from the time series (`timeseries/`) by `taff report` (navigation after the filter's",
        "first convergence, control after the first orbit).",
        "",
        "## Table 1: observer performance (RMS of the ROE error)",
        "",
        "Against two truths: Eq. (4) on the osculating elements (`roe_true_*`, `navigation_rms`) and on the",
        "first-order J2 mean elements (`roe_mean_true_*`, `navigation_rms_mean_truth`); the osculating ROE",
        "themselves oscillate by about 1 m at the orbit frequency under J2 (docs/validation.md).",
        "",
        "| element | paper | this run, osculating truth | this run, mean truth |",
        "|---|---|---|---|",
    ]
    nav_mean = summary.get("navigation_rms_mean_truth", {})
    for key, label in (("da", "Δa"), ("de", "a\\|Δe\\|"), ("di", "a\\|Δi\\|"), ("du", "aΔu")):
        cells = [_m(nav.get(key)), _m(nav_mean.get(key))]
        lines.append(f"| {label} | {PAPER['navigation_rms'][key]} m | " + " | ".join(cells) + " |")
    conv = summary.get("filter_convergence_time_s")
    conv_cell = f"{conv / summary['orbit_s']:.2f} orbits ({conv:.0f} s)" if conv is not None and math.isfinite(conv) else "never"
    lines.append(f"| filter convergence | within 1 orbit | {conv_cell} | {conv_cell} |")
    lines += ["", "## Table 2: relative-position errors (mean ± std, m)", "", "| | paper R | run R | paper T | run T | paper N | run N |", "|---|---|---|---|---|---|---|"]
    control_paper = PAPER["control"].get(n_orbits, {})
    for key, label, paper in (("gps", "GPS navigation", PAPER["gps"]), ("filtered", "Filtered navigation", PAPER["filtered"]), ("control", f"Relative control N = {n_orbits}", control_paper)):
        cells = []
        for c in RTN:
            cells += [_ms(paper.get(c)) if paper.get(c) else "—", _ms(rel[key][c])]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    typical = PAPER["typical_maneuver_mm_s"].get(n_orbits)
    days = summary.get("days") or 0.0
    lines += [
        "",
        "## Maneuvers",
        "",
        "| | paper | this run |",
        "|---|---|---|",
        f"| typical size | ~{typical} mm/s | mean {1000 * man['dv_mean']:.2f} mm/s, max {1000 * man['dv_max']:.2f} mm/s |" if typical else f"| typical size | — | mean {1000 * man['dv_mean']:.2f} mm/s |",
        f"| count | — | {man['count']} ({man['count'] / days:.1f} per day) |" if days else f"| count | — | {man['count']} |",
        f"| total dv | — | {1000 * man['dv_total']:.1f} mm/s ({1000 * man.get('dv_per_day', 0):.2f} mm/s per day) |",
        f"| refused by the orbit unit | — | {man.get('refused', 0)} |",
        f"| ground maneuvers (both satellites) | 5 cm/s every 2 days | {man.get('ground', 0)} |",
        "",
        *_ground_window_lines(summary.get("after_ground_maneuvers", {})),
        *_events_section(run_dir),
        *_fig8_section(run_dir, run_info, title),
        "## Plots",
        "",
        "![Fig. 7 style](fig7.png)",
        "",
        "![errors](errors.png)",
        "",
    ]
    path = run_dir / "report.md"
    path.write_text("\n".join(lines))
    return path
