"""The timing record of a run: per step, what the flight software's call cost, apart from the time series.

Timings differ from run to run by nature, so they are kept out of the time series that the
byte-identity and equivalence checks compare: ``<run>/timing/`` holds them, written the way the
time series is (Parquet parts every simulated hour and at each checkpoint, compacted at the end,
:class:`master.results.timeseries.SeriesWriter`), so a stopped run keeps them too.  Columns:

- ``fsw_cpu_time``: the flight software's own execution time for the call, CPU time of the thread
  that ran it, measured where it runs (the target's process with ``--target``; the master's with the
  in-process FMU, where it includes the FMU's thin adapter);
- ``round_trip_time``: wall time of the call as the master saw it (with ``--target``: the link's
  round trip, request sent to reply read);
- ``lateness``: with ``--realtime``, when the step finished minus its deadline (negative: slack;
  positive: a deadline miss); NaN otherwise.

:func:`timing_summary` gives summary.json's ``timing`` entry: their statistics, the deadline
misses and the CPU load one call per 10 s implies, beside the paper's Fig. 8 (14 ms a call on a
24 MHz LEON-3, 0.14 %).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from master.results.timeseries import REAL, Column, SeriesWriter, TIME_COLUMN, parts_of, read_table, table_series

TIMING_DIR = "timing"
"""The timing record's directory inside a run directory."""
COLUMNS = (
    TIME_COLUMN,
    Column("fsw_cpu_time", REAL, "s", "the flight software's CPU time for the call, measured where it runs"),
    Column("round_trip_time", REAL, "s", "wall time of the call as the master saw it (with a target: the link's round trip)"),
    Column("lateness", REAL, "s", "real-time mode: end of the step minus its deadline (> 0: a deadline miss); NaN otherwise"),
)
PAPER_FSW_CALL_S = 0.014
"""The paper's Fig. 8: the flight software's execution time per call on the 24 MHz LEON-3 target (s)."""
PAPER_CPU_LOAD = 0.0014
"""The paper's Fig. 8: the CPU load at one call per 10 s (0.14 %)."""


class TimingRecorder:
    """The per-step timings of a run, in ``<run>/timing/``."""

    def __init__(self, run_dir: Path, *, rows_expected: int, metadata: dict[str, str] | None = None):
        self.directory = Path(run_dir) / TIMING_DIR
        self._writer = SeriesWriter(self.directory, COLUMNS, rows_expected=rows_expected, metadata=metadata)

    def open(self, *, keep_rows: int = 0, earlier: Path | None = None) -> None:
        """Start the record; on resumption with the first ``keep_rows`` rows of ``earlier``'s (a run directory), when it has them."""
        kept = None
        if keep_rows and earlier is not None and parts_of(Path(earlier) / TIMING_DIR):
            series = read_timing(earlier)
            if series["time"].size >= keep_rows:
                kept = np.column_stack([series[c.name][:keep_rows] for c in COLUMNS])
        self._writer.start(kept)

    def write(self, t_s: float, fsw_cpu_s: float, round_trip_s: float, lateness_s: float) -> None:
        self._writer.put((t_s, fsw_cpu_s, round_trip_s, lateness_s))

    def flush(self) -> None:
        self._writer.cut()

    def close(self) -> None:
        self._writer.compact()

    def series(self) -> dict[str, np.ndarray]:
        return self._writer.series()


def read_timing(run_dir: Path) -> dict[str, np.ndarray]:
    """A run's timing record as columns (empty columns when the run has none)."""
    directory = Path(run_dir) / TIMING_DIR
    if not parts_of(directory):
        return {c.name: np.empty(0) for c in COLUMNS}
    return table_series(read_table(directory))


def _stats(x: np.ndarray) -> dict[str, float] | None:
    x = x[np.isfinite(x)]
    if not x.size:
        return None
    return {"mean": float(x.mean()), "median": float(np.median(x)), "p99": float(np.percentile(x, 99)), "max": float(x.max())}


def timing_summary(series: dict[str, np.ndarray], *, step_s: float, realtime_factor: float | None, where: str) -> dict[str, Any]:
    """summary.json's ``timing``: statistics of each timing (s), the deadline misses, the CPU load.

    ``where``: where the flight software ran ("in-process" or the target's address)."""
    cpu = series["fsw_cpu_time"]
    stats = _stats(cpu)
    late = series["lateness"]
    out: dict[str, Any] = {
        "flight_software": where,
        "steps": int(cpu.size),
        "fsw_cpu_time_s": stats,
        "round_trip_time_s": _stats(series["round_trip_time"]),
        "cpu_load": (stats["mean"] / step_s) if stats else None,
        "realtime_factor": realtime_factor,
        "lateness_s": _stats(late),
        "deadline_misses": int(np.sum(late > 0.0)) if realtime_factor else 0,
        "paper": {"fsw_cpu_time_s": PAPER_FSW_CALL_S, "cpu_load": PAPER_CPU_LOAD, "processor": "24 MHz LEON-3 (Fig. 8)"},
    }
    return out


def fig8_lines(timing: dict[str, Any]) -> list[str]:
    """report.md's Fig. 8 section: the flight software's cost per call, beside the paper's."""
    s = timing.get("fsw_cpu_time_s")
    if not s:
        return []
    rt = timing.get("round_trip_time_s") or {}
    lines = ["## Flight software execution time (the paper's Fig. 8)", "",
             f"Flight software: {timing['flight_software']}; {timing['steps']} calls, one per {10:g} s step.", "",
             "| | paper (24 MHz LEON-3) | this run |", "|---|---|---|",
             f"| execution time per call, mean | 14 ms | {s['mean'] * 1e3:.3f} ms |",
             f"| execution time per call, max | | {s['max'] * 1e3:.3f} ms |",
             f"| CPU load at one call per 10 s | 0.14 % | {100 * timing['cpu_load']:.4f} % |"]
    if rt:
        lines.append(f"| call seen by the master (median / p99) | | {rt['median'] * 1e6:.0f} / {rt['p99'] * 1e6:.0f} us |")
    if timing.get("realtime_factor"):
        late = timing.get("lateness_s") or {}
        lines.append(f"| real time x{timing['realtime_factor']:g}: deadline misses, worst lateness | | {timing['deadline_misses']}, "
                     f"{late.get('max', math.nan) * 1e3:.2f} ms |")
    lines += ["", "![execution time per call](fig8.png)", "",
              "CPU time of the thread that ran the call (measured where the flight software runs); the paper's processor is a "
              "24 MHz LEON-3, this one a host CPU, so the ratio is the speed of the processors as much as of the code.", ""]
    return lines


__all__ = ["COLUMNS", "PAPER_CPU_LOAD", "PAPER_FSW_CALL_S", "TIMING_DIR", "TimingRecorder", "fig8_lines", "read_timing", "timing_summary"]
