"""The events of a run: what the flight software decided, one row per event, in ``<run>/events.parquet``.

The flight software raises its events itself and logs each as one line under its FMI log category
(:mod:`fmu_support.events`; the taff unit's declarations: docs/taff.md, Events); the master takes the lines the taff unit logged at every step (in process,
or from the link's event packets with ``--target``) and keeps them here, read back into columns:

- ``time``: the update that raised it, s since the scenario's epoch;
- ``id``, ``name``, ``severity``: the event's declaration (docs/taff.md, Events);
- ``arguments``: its typed arguments as a JSON object (floats exact);
- ``text``: its format string filled in.

The file is rewritten whole (a temporary file renamed into place) whenever new events have come and
the time series writes a part (every simulated hour, at each checkpoint, at the end), so a run that
stops keeps its events up to its last part; a resumed run keeps the earlier run's events up to its
checkpoint.  A line that is not an event line is kept with id -1 and the line as its text.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping
from pathlib import Path

import numpy as np

from fmu_support.events import ParsedEvent, Severity, parse_event_line

EVENTS_FILE = "events.parquet"
"""The events' file inside a run directory."""
FORMAT = "taff-events/1"
COLUMNS = (("time", "s", "the update that raised the event, seconds since epoch_utc"),
           ("id", "", "the event's id (docs/taff.md, Events)"),
           ("name", "", "the event's name"),
           ("severity", "", "DIAGNOSTIC, ACTIVITY_LO, ACTIVITY_HI, WARNING_LO, WARNING_HI or FATAL"),
           ("arguments", "", "the event's arguments, a JSON object"),
           ("text", "", "the event's text"))

__all__ = ["COLUMNS", "EVENTS_FILE", "EventRecorder", "event_counts", "event_time_text", "events_frame", "read_events", "severity_at_least"]


def _row(line: str) -> ParsedEvent:
    parsed = parse_event_line(line)
    return parsed if parsed is not None else ParsedEvent(float("nan"), -1, "", "", "{}", line)


def _schema(metadata: Mapping[str, str] | None = None):
    import pyarrow as pa

    types = (pa.float64(), pa.int32(), pa.string(), pa.string(), pa.string(), pa.string())
    return pa.schema([pa.field(name, t, nullable=False, metadata={"unit": unit, "description": meaning})
                      for (name, unit, meaning), t in zip(COLUMNS, types)], metadata={"format": FORMAT, **dict(metadata or {})})


def _write(path: Path, rows: list[ParsedEvent], schema) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    columns = list(zip(*rows)) if rows else [()] * len(COLUMNS)
    table = pa.Table.from_arrays([pa.array(list(c), type=f.type) for c, f in zip(columns, schema)], schema=schema)
    tmp = path.with_name(f".{path.name}.tmp")
    pq.write_table(table, tmp, compression="zstd")
    os.replace(tmp, path)


class EventRecorder:
    """The events of one run, written to ``<run_dir>/events.parquet`` as the run goes."""

    def __init__(self, run_dir: Path, *, metadata: Mapping[str, str] | None = None):
        self.path = Path(run_dir) / EVENTS_FILE
        self.rows: list[ParsedEvent] = []
        self._schema = _schema(metadata)
        self._written = -1

    def open(self, *, keep_until_s: float | None = None, earlier: Path | None = None) -> None:
        """Start the record: empty, or (resuming) with ``earlier``'s events up to ``keep_until_s`` (s)."""
        self.rows = []
        if keep_until_s is not None and earlier is not None and (Path(earlier) / EVENTS_FILE).is_file():
            self.rows = [ParsedEvent(*r) for r in _table_rows(Path(earlier) / EVENTS_FILE) if not r[0] > keep_until_s]
        self._written = -1
        self.flush()

    def add(self, lines: Iterable[str]) -> None:
        """The lines the taff unit logged under the event category since the last call."""
        self.rows.extend(_row(line) for line in lines)

    def flush(self) -> None:
        """Rewrite the file when events came since it was last written."""
        if len(self.rows) != self._written:
            _write(self.path, self.rows, self._schema)
            self._written = len(self.rows)

    close = flush


def _table_rows(path: Path) -> list[tuple]:
    import pyarrow.parquet as pq

    table = pq.read_table(path)
    return list(zip(*(table.column(name).to_pylist() for name, _, _ in COLUMNS)))


def read_events(run_dir: Path) -> list[ParsedEvent]:
    """A run's events, in order (none when the run has no events file)."""
    path = Path(run_dir) / EVENTS_FILE
    return [ParsedEvent(*r) for r in _table_rows(path)] if path.is_file() else []


def severity_at_least(events: Iterable[ParsedEvent], severity: str | None) -> list[ParsedEvent]:
    """The events of ``severity`` or above (F Prime's order, :class:`taff_fmu.events.Severity`); all for None.
    ValueError for an unknown severity name."""
    events = list(events)
    if severity is None:
        return events
    key = severity.upper()
    if key not in Severity.__members__:
        raise ValueError(f"unknown severity {severity!r}: one of {', '.join(s.name.lower() for s in Severity)}")
    floor = Severity[key]
    return [e for e in events if e.severity in Severity.__members__ and Severity[e.severity] >= floor]


def event_counts(events: Iterable[ParsedEvent]) -> dict[str, int]:
    """How many events of each name, by id (unreadable lines last)."""
    counts: dict[tuple[int, str], int] = {}
    for e in events:
        key = (e.id if e.id >= 0 else 1 << 30, e.name)
        counts[key] = counts.get(key, 0) + 1
    return {name: n for (_, name), n in sorted(counts.items())}


def event_time_text(t_s: float) -> str:
    """An event's time as ``d<day> hh:mm:ss`` since the scenario's epoch (``t_s`` in s; NaN: ``?``)."""
    if not t_s == t_s:
        return "d? --:--:--"
    whole = int(t_s)
    day, rest = divmod(whole, 86400)
    return f"d{day} {rest // 3600:02d}:{rest % 3600 // 60:02d}:{rest % 60:02d}"


def events_frame(run_dir: Path, severity: str | None = None):
    """A run's events as a pandas DataFrame (columns: :data:`COLUMNS`), of ``severity`` and above."""
    import pandas as pd

    rows = severity_at_least(read_events(run_dir), severity)
    frame = pd.DataFrame(rows, columns=[c for c, _, _ in COLUMNS])
    return frame.astype({"time": np.float64, "id": np.int32})
