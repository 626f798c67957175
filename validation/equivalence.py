"""The numerical-equivalence rule: when a change that moves last bits still gives the same results.

A change that is not a pure refactor (an optimisation, another library version, another
arithmetic) passes when both hold (docs/design.md, "Numerical equivalence"):

(a) **open loop**: the flight software replayed on a run's recorded input stream
    (validation/replay_taff.py) gives estimates (``roe_est_*``) within :data:`ESTIMATE_M` and
    commands (``cmd_dv_rtn_*``) within :data:`COMMAND_M_S` of that run, and every discrete
    output (states, ids, flags, counts) identical;
(b) **closed loop**: 10 days of ``tandemx_n3`` and ``tandemx_n15`` give the same maneuver count,
    every executed maneuver's epoch within one step (:data:`EPOCH_S`), and every summary figure
    within :data:`RELATIVE` of itself or its absolute floor (:func:`figure_tolerance`), whichever
    is larger.

validation/same_timeseries.py ``--equivalence`` runs both against a base revision.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

ESTIMATE_M = 1e-9
"""(a) Largest difference of an estimated ROE, m: a thousandth of a micrometre, where the filter's
own resolution over a day is about 1e-2 m; any change of a model or a gain moves it by far more."""

COMMAND_M_S = 1e-12
"""(a) Largest difference of a commanded delta-v component, m/s (commands are ~1e-3 m/s: 1e-9 relative)."""

EPOCH_S = 10.0
"""(b) Largest difference of an executed maneuver's epoch: one communication step, s."""

RELATIVE = 0.005
"""(b) A summary figure within 0.5 % of itself ..."""

FLOOR_M = 1e-3
"""(b) ... or within 1 mm for a figure in metres, ..."""

FLOOR_M_S = 1e-6
"""(b) ... or within 1 um/s for a delta-v figure (m/s) ..."""

FLOOR_S = 10.0
"""(b) ... or within one step for a time (s)."""

NOT_FIGURES = ("wall_time_s", "unit_time_s", "units", "message", "checkpoints", "data_notes", "telecommands_refused.at_s", "timing")
"""summary.json keys that are not results of the simulation (timings, the flight software's call times, provenance)."""

EXACT = ("status", "scenario", "days", "days_planned", "control_period_orbits", "orbit_s", "seed", "stopped_at_s",
         "maneuvers.count", "maneuvers.refused", "maneuvers.ground", "telecommands_refused.count")
"""summary.json keys that must be identical: counts and the run's definition."""


def figure_tolerance(key: str, value: float) -> float:
    """The allowed difference of summary figure ``key`` (dotted path) of ``value``."""
    if key.startswith("maneuvers.dv"):
        floor = FLOOR_M_S
    elif key.endswith("_s"):
        floor = FLOOR_S
    else:
        floor = FLOOR_M  # navigation_rms*, relative_position_error: m
    return max(RELATIVE * abs(value), floor)


def _leaves(tree, prefix: str = ""):
    """(dotted key, value) of every leaf of a summary (list items as key[k])."""
    if isinstance(tree, dict):
        for k, v in tree.items():
            yield from _leaves(v, f"{prefix}.{k}" if prefix else k)
    elif isinstance(tree, list):
        for k, x in enumerate(tree):
            yield from _leaves(x, f"{prefix}[{k}]")
    else:
        yield prefix, tree


def summary_differences(base: dict, other: dict) -> list[str]:
    """(b) on two summary.json: one line per figure outside its tolerance ([] when equivalent)."""
    a, b = dict(_leaves(base)), dict(_leaves(other))
    out = []
    for key in sorted(set(a) | set(b)):
        if key.startswith(NOT_FIGURES):
            continue
        if key not in a or key not in b:
            out.append(f"{key}: only in {'the base' if key in a else 'the other'}")
            continue
        x, y = a[key], b[key]
        if key.startswith(EXACT) or not isinstance(x, float) or not isinstance(y, float):
            if x != y:
                out.append(f"{key}: {x!r} != {y!r}")
        elif not (math.isnan(x) and math.isnan(y)) and not abs(y - x) <= figure_tolerance(key, x):
            out.append(f"{key}: {x!r} -> {y!r} (allowed {figure_tolerance(key, x):.3g})")
    return out


def maneuver_epochs(series: dict[str, np.ndarray]) -> np.ndarray:
    """Epochs (s) of the chaser's executed maneuvers: where the orbit unit's executed-command id changes."""
    ids, epochs = series["chaser_cmd_exec_id"], series["chaser_cmd_exec_epoch"]
    new = np.flatnonzero(np.diff(ids, prepend=0.0) != 0.0)
    return epochs[new]


def epoch_differences(base: np.ndarray, other: np.ndarray) -> list[str]:
    """(b) the same maneuver count and every epoch within one step."""
    if base.size != other.size:
        return [f"{base.size} maneuvers executed, now {other.size}"]
    d = np.abs(other - base)
    return [f"maneuver {k + 1}: epoch {base[k]:.1f} s -> {other[k]:.1f} s" for k in np.flatnonzero(d > EPOCH_S)]


def replay_differences(columns) -> list[str]:
    """(a) on the column differences (validation/compare_timeseries.py) of a run against a replay of it."""
    out = []
    for c in columns:
        if c.discrete and c.changed_rows:
            out.append(f"{c.name}: discrete output changed in {c.changed_rows} rows (first at t = {c.first_changed_time:g} s)")
        elif c.name.startswith("roe_est_") and c.max_abs > ESTIMATE_M:
            out.append(f"{c.name}: estimate differs by {c.max_abs:.3g} m (> {ESTIMATE_M:g})")
        elif c.name.startswith("cmd_dv_rtn_") and c.max_abs > COMMAND_M_S:
            out.append(f"{c.name}: command differs by {c.max_abs:.3g} m/s (> {COMMAND_M_S:g})")
    return out


def read_summary(run_dir: Path) -> dict:
    return json.loads((Path(run_dir) / "summary.json").read_text())
