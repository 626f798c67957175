"""The testbed from Python (a notebook, a script): run a scenario or load a finished run, and get
its time series and summary.  ``taff run`` and ``taff report`` are this module behind a command line.

    from master import api

    run = api.run("tandemx_n3", days=1, out="runs/day")   # the progress bar of `taff run`
    run.summary["maneuvers"]["count"]                     # summary.json, as a dict
    df = run.to_pandas()                                  # a row per 10 s step, a column per output
    table = run.table()                                   # pyarrow.Table; units in the field metadata
    run.units()["ctrl_err_t"]                             # ("m", "true relative position minus ...")
    run.events("warning_lo")                              # the flight software's warnings, a DataFrame
    again = api.load("runs/day")                          # a finished (or stopped) run directory

A bad scenario raises :class:`ScenarioError`, an FMU given for a unit that cannot run in its place
:class:`UnitRefused`, an unusable checkpoint :class:`CheckpointError`, an FMU that cannot be built
:class:`BuildError`: with the message ``taff`` prints.  A run that stops early (a unit fails,
Ctrl-C) returns normally: its :attr:`Run.status` says so and the rows up to there are in the record.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from master.engine.checkpoint import CheckpointError
from master.experiment.foreign import UnitRefused
from master.experiment.plan import RunPlan
from master.experiment.scenario import Scenario, ScenarioError, load_scenario
from master.fmutools.build import BuildError
from master.results.timeseries import CSV_NAME, SERIES_DIR, SeriesError, columns_of, read_table, table_series, write_csv


@dataclass
class Run:
    """A run directory: its summary (summary.json) and its time series (``timeseries/``), read when asked."""

    out_dir: Path
    summary: dict[str, Any]
    _series: dict[str, np.ndarray] | None = field(default=None, repr=False)

    @property
    def status(self) -> str:
        """``completed``, ``failed`` or ``interrupted`` (summary.json's)."""
        return self.summary.get("status", "")

    def table(self):
        """The time series as a pyarrow Table: ``time`` (s), then every output and truth-derived column."""
        return read_table(self.out_dir)

    def to_pandas(self):
        """The time series as a pandas DataFrame (pandas must be installed)."""
        return self.table().to_pandas()

    def series(self) -> dict[str, np.ndarray]:
        """The time series as columns of float64 by name (what the summary and the report are computed from)."""
        if self._series is None:
            self._series = table_series(self.table())
        return self._series

    def units(self) -> dict[str, tuple[str, str]]:
        """Each column's (unit, description), from the record's schema."""
        return {c.name: (c.unit, c.description) for c in columns_of(self.table().schema)}

    def events(self, severity: str | None = None):
        """The flight software's events (``events.parquet``) as a pandas DataFrame (pandas must be installed):
        time (s), id, name, severity, arguments (JSON), text; of ``severity`` and above when given
        (``warning_lo``, ...; ValueError for an unknown one)."""
        from master.results.events import events_frame

        return events_frame(self.out_dir, severity)

    def write_csv(self, path: Path | None = None) -> Path:
        """The time series as a CSV file (default: ``timeseries.csv`` in the run directory), as ``taff export-csv``."""
        return write_csv(Path(path) if path is not None else self.out_dir / CSV_NAME, self.out_dir)


def load(run_dir: Path | str) -> Run:
    """A run directory written by :func:`run` or ``taff run``; :class:`SeriesError` when it holds no run."""
    run_dir = Path(run_dir)
    summary_file = run_dir / "summary.json"
    if not summary_file.is_file():
        raise SeriesError(f"{run_dir}: not a run directory (no summary.json)")
    if not (run_dir / SERIES_DIR).is_dir() and not (run_dir / CSV_NAME).is_file():
        raise SeriesError(f"{run_dir}: not a run directory (no {SERIES_DIR}/)")
    return Run(run_dir, json.loads(summary_file.read_text(encoding="utf-8")))


def scenario_of(scenario: Scenario | str | Path | None = None, *, days: float | None = None,
                fmus: Mapping[str, str | Path] | None = None) -> Scenario:
    """The validated scenario: a :class:`Scenario`, a name in scenarios/ or a .toml path (None: tandemx_n3),
    with ``days`` and the FMUs ``fmus`` ({unit: path}) in their units' places; raises :class:`ScenarioError`."""
    s = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    s = s if days is None else s.with_days(days)
    return s.with_units({unit: str(path) for unit, path in fmus.items()}) if fmus else s


def _stderr(line: str) -> None:
    print(line, file=sys.stderr)


def run(scenario: Scenario | RunPlan | str | Path | None = None, *, out: Path | str | None = None, days: float | None = None,
        fmus: Mapping[str, str | Path] | None = None, resume: Path | str | None = None, quiet: bool = False, csv: bool = False,
        report: bool = True, command: str = "", log: Callable[[str], None] = _stderr,
        on_start: Callable[[RunPlan], None] | None = None, target: str | None = None, token_file: Path | str | None = None,
        link_timeout_s: float = 5.0, realtime: float | None = None, max_misses: int | None = None) -> Run:
    """Run a scenario (:func:`scenario_of`, or its :class:`RunPlan`) into ``out`` (default
    ``runs/<scenario name>``), the FMUs built where stale; returns the :class:`Run` (its summary as
    summary.json holds it, a figure that is no number as None; its series already in memory).

    ``resume``: a run directory to continue from its checkpoint.  ``quiet``: no progress bar.
    ``csv``: also write ``timeseries.csv``.  ``report``: write report.md and the plots (as ``taff
    run``; ``command`` is the command line the report names).  ``log``: where the build's lines go
    (default: stderr).  ``on_start(plan)``: called once the units are set up, before the first step.
    ``target``: ``HOST:PORT`` of a running ``taff target``: the flight software runs there (its
    ``token_file``, the shared secret; ``link_timeout_s``: how long a reply may take).  ``realtime``:
    pace the loop at that many times wall-clock speed; ``max_misses``: stop after more deadline misses.
    A target that cannot be reached is a failed run (its message names the address), like a failed unit.
    """
    from master.engine.cosim import Target, run_scenario
    from master.fmutools.build import project_fmus

    plan = scenario if isinstance(scenario, RunPlan) else RunPlan.from_scenario(scenario_of(scenario, days=days, fmus=fmus))
    out_dir = Path(out) if out is not None else Path("runs") / plan.name
    paths = project_fmus(plan.project_units(), log=log)
    link = Target(target, Path(token_file) if token_file else None, link_timeout_s) if target else None
    result = run_scenario(plan, out_dir, quiet=quiet, resume_from=Path(resume) if resume is not None else None,
                          fmu_paths=paths, on_start=(lambda: on_start(plan)) if on_start is not None else None,
                          target=link, realtime=realtime, max_misses=max_misses)
    if report:
        from master.reports.run_report import write_report

        write_report(result.out_dir, command=command, series=result.series)
    if csv and result.series is not None:
        write_csv(result.out_dir / CSV_NAME, result.out_dir)
    return Run(result.out_dir, json.loads((result.out_dir / "summary.json").read_text(encoding="utf-8")), result.series)


__all__ = ["BuildError", "CheckpointError", "Run", "ScenarioError", "SeriesError", "UnitRefused", "load", "run", "scenario_of"]
