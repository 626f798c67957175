"""The time series of a run: a columnar record (Parquet) written as the run goes, kept in memory for
the summary, read back here or by any Arrow reader; a CSV one call away.

A run's record is the directory ``<run>/timeseries/`` of Parquet files ("parts"), each holding
consecutive rows and named after its first row, ``part-0000000.parquet``:

- while the run goes, a part is written every simulated hour (:data:`PART_ROWS` rows) and at every
  checkpoint, each to a hidden temporary name first and then renamed, so that a part on disk is
  always whole: a process killed at any instant (SIGKILL) leaves a directory readable up to
  its last simulated hour;
- when the run ends (completed, failed or stopped), the parts are compacted into the single file
  ``part-0000000.parquet`` with a row group per simulated day (:data:`ROW_GROUP_ROWS`): the name
  first, then the later parts removed.

The same directory reads the same way at every stage: ``pyarrow.parquet.read_table(DIR)``,
``pandas.read_parquet(DIR)``, ``polars.read_parquet(DIR + "/*.parquet")``, DuckDB's
``SELECT * FROM 'DIR/*.parquet' ORDER BY time``.  Each column has its unit and description in its
field metadata (``unit``, ``description``: from the units' interfaces and the truth side), the
schema the scenario, the step and the format (:data:`FORMAT`).  Reals are float64 (byte-stream-split,
zstd), Integers int32, Booleans bool; the values are those the units gave, bit for bit.

Parquet, not an Arrow IPC stream: DuckDB reads Parquet without an extension, a part is whole or
absent (an IPC stream cut by a kill ends in a torn message every reader must be told to stop at),
and the compacted file carries per-column statistics that let a reader skip days.
"""

from __future__ import annotations

import os
import re
import struct
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

SERIES_DIR = "timeseries"
"""The record's directory inside a run directory."""
CSV_NAME = "timeseries.csv"
"""The CSV export's name inside a run directory (``taff export-csv``, ``taff run --csv``)."""
PART_ROWS = 360
"""Rows between parts while a run goes: one simulated hour of 10 s steps."""
ROW_GROUP_ROWS = 8640
"""Rows per row group of the compacted file: one simulated day."""
FORMAT = "taff-timeseries/1"
"""The ``format`` of the schema metadata: this layout (a time column, then the recorded columns)."""
REAL, INTEGER, BOOLEAN = "Real", "Integer", "Boolean"
"""Column kinds, as the units' interfaces name the FMI types."""

_PART = re.compile(r"part-(\d{7,})\.parquet")


class SeriesError(ValueError):
    """A time series cannot be read (no record, a part that is not this format's)."""


@dataclass(frozen=True)
class Column:
    """One column of the record: its name, kind (:data:`REAL`, :data:`INTEGER`, :data:`BOOLEAN`), unit and meaning."""

    name: str
    kind: str = REAL
    unit: str = ""
    description: str = ""


TIME_COLUMN = Column("time", REAL, "s", "end of the step, seconds since epoch_utc (the schema's metadata)")
"""The record's first column."""


def _pa():
    import pyarrow
    import pyarrow.parquet

    return pyarrow, pyarrow.parquet


def arrow_schema(columns: Sequence[Column], metadata: Mapping[str, str] | None = None):
    """The Arrow schema of the record: one field per column with its unit and description."""
    pa, _ = _pa()
    types = {REAL: pa.float64(), INTEGER: pa.int32(), BOOLEAN: pa.bool_()}
    fields = [pa.field(c.name, types[c.kind], nullable=False, metadata={"unit": c.unit, "description": c.description})
              for c in columns]
    return pa.schema(fields, metadata={"format": FORMAT, **dict(metadata or {})})


def _table(values: np.ndarray, columns: Sequence[Column], schema):
    """Rows of floats (``values``, one column per :class:`Column`) as an Arrow table of ``schema``."""
    pa, _ = _pa()
    n = len(values)
    arrays = []
    for k, (c, field) in enumerate(zip(columns, schema)):
        x = values[:, k]
        if c.kind == BOOLEAN:
            data = np.packbits(x != 0.0, bitorder="little")
        else:
            data = np.ascontiguousarray(x.astype(np.int32) if c.kind == INTEGER else x)
        # from the buffers, not pa.array: that would import pandas (a second per process) to ask whether x is one
        arrays.append(pa.Array.from_buffers(field.type, n, [None, pa.py_buffer(data)]))
    return pa.Table.from_arrays(arrays, schema=schema)


def _write_parquet(table, path: Path, *, row_group_rows: int) -> None:
    """``table`` into ``path`` whole or not at all (a hidden temporary file renamed into place)."""
    _, pq = _pa()
    tmp = path.with_name(f".{path.name}.tmp")
    reals = [f.name for f in table.schema if str(f.type) == "double"]
    pq.write_table(table, tmp, compression="zstd", row_group_size=row_group_rows, use_dictionary=False,
                   column_encoding={name: "BYTE_STREAM_SPLIT" for name in reals} or None)
    os.replace(tmp, path)


def _part_name(first_row: int) -> str:
    return f"part-{first_row:07d}.parquet"


def parts_of(directory: Path) -> list[tuple[int, Path]]:
    """The record's parts in ``directory``: (first row, path), in row order (hidden temporary files are not parts)."""
    found = []
    for p in Path(directory).iterdir() if Path(directory).is_dir() else ():
        m = _PART.fullmatch(p.name)
        if m:
            found.append((int(m.group(1)), p))
    return sorted(found)


class SeriesWriter:
    """Writes the record of one run into ``directory`` (:data:`SERIES_DIR` of the run) as its rows come.

    The rows are kept as float64 in a preallocated buffer (:attr:`values`, grown if the run goes
    past ``rows_expected``), which is also the summary's input (:meth:`series`).  A row is
    written in two steps, so that a caller can fill some of its columns later and for many rows at
    once: :meth:`put` a row's first values, fill the rest in :attr:`values`, then :meth:`cut` writes
    the rows since the last cut as a part.
    """

    def __init__(self, directory: Path, columns: Sequence[Column], *, rows_expected: int = 0,
                 metadata: Mapping[str, str] | None = None):
        self.directory = Path(directory)
        self.columns = list(columns)
        self.names = [c.name for c in self.columns]
        self.schema = arrow_schema(self.columns, metadata)
        self.values = np.empty((max(rows_expected, 1), len(self.columns)))
        """Row k: the k-th row as floats (the first :attr:`rows` are set)."""
        self.rows = 0
        self.cut_at = 0
        """Rows already on disk in parts."""
        self._bytes = memoryview(self.values).cast("B")
        self._row_bytes = self.values.itemsize * len(self.columns)
        self._pack: dict[int, object] = {}
        self.directory.mkdir(parents=True, exist_ok=True)

    def start(self, kept: np.ndarray | None = None) -> None:
        """Begin the record: with ``kept`` (an earlier record's first rows, as they were, written
        first as a part) or empty; the directory's other parts are removed after that."""
        earlier = parts_of(self.directory)
        if kept is not None and len(kept):
            self._grow(len(kept))
            self.values[:len(kept)] = kept
            self.rows = len(kept)
            self.cut()
        for first, p in reversed(earlier):
            if first or not self.rows:
                p.unlink()

    def put(self, values: Sequence[float]) -> None:
        """Append a row whose first ``len(values)`` columns are ``values`` (floats or ints; the rest to be filled)."""
        pack = self._pack.get(len(values))
        if pack is None:
            pack = self._pack[len(values)] = struct.Struct(f"{len(values)}d").pack_into
        if self.rows == len(self.values):
            self._grow(self.rows + 1)
        pack(self._bytes, self.rows * self._row_bytes, *values)
        self.rows += 1

    def cut(self) -> None:
        """Write the rows since the last cut as one part (nothing when there are none)."""
        if self.rows > self.cut_at:
            table = _table(self.values[self.cut_at:self.rows], self.columns, self.schema)
            _write_parquet(table, self.directory / _part_name(self.cut_at), row_group_rows=ROW_GROUP_ROWS)
            self.cut_at = self.rows

    def compact(self) -> None:
        """Cut, then replace the parts by one file of every row (a row group per simulated day)."""
        self.cut()
        parts = parts_of(self.directory)
        if len(parts) > 1:
            _write_parquet(_table(self.values[:self.rows], self.columns, self.schema), self.directory / _part_name(0),
                           row_group_rows=ROW_GROUP_ROWS)
            for first, p in reversed(parts):  # the newest first: a reader meanwhile sees rows twice at most, never a gap
                if first:
                    p.unlink()

    def _grow(self, rows: int) -> None:
        if rows > len(self.values):
            values = np.empty((max(rows, 2 * len(self.values)), len(self.columns)))
            values[:self.rows] = self.values[:self.rows]
            self.values = values
            self._bytes = memoryview(values).cast("B")

    def series(self) -> dict[str, np.ndarray]:
        """The rows so far as columns of floats: what :func:`read_time_series` gives of the record."""
        data = self.values[:self.rows]
        return {h: data[:, k] for k, h in enumerate(self.names)}


def series_path(path: Path) -> Path:
    """Where the time series of ``path`` is: a run directory's record, else ``path`` itself (a record
    directory, a Parquet file, a CSV file)."""
    path = Path(path)
    if path.is_dir() and (path / SERIES_DIR).is_dir():
        return path / SERIES_DIR
    if path.is_dir() and not parts_of(path) and (path / CSV_NAME).is_file():  # a run directory of an older layout
        return path / CSV_NAME
    return path


def read_table(path: Path):
    """The time series of ``path`` (a run directory, its record, a Parquet file) as a pyarrow Table,
    rows in order; where a compaction was cut short, the rows a part repeats are read once."""
    pa, pq = _pa()
    where = series_path(path)
    if where.suffix == ".csv":
        raise SeriesError(f"{where}: a CSV file, not a columnar record (read_time_series reads it)")
    if where.is_file():
        return pq.read_table(where)
    parts = parts_of(where)
    if not parts:
        raise SeriesError(f"{path}: no time series ({where} holds no part-*.parquet)")
    tables, rows = [], 0
    for first, p in parts:
        t = pq.read_table(p)
        if first > rows:
            raise SeriesError(f"{p}: starts at row {first}, the parts before it end at row {rows}")
        if first + t.num_rows > rows:
            tables.append(t.slice(rows - first))
            rows = first + t.num_rows
    return pa.concat_tables(tables) if len(tables) > 1 else tables[0]


def columns_of(schema) -> list[Column]:
    """The :class:`Column` of each field of a record's Arrow schema."""
    kinds = {"double": REAL, "int32": INTEGER, "bool": BOOLEAN}
    out = []
    for f in schema:
        meta = {k.decode(): v.decode() for k, v in (f.metadata or {}).items()}
        out.append(Column(f.name, kinds.get(str(f.type), REAL), meta.get("unit", ""), meta.get("description", "")))
    return out


def table_series(table) -> dict[str, np.ndarray]:
    """An Arrow table of the record as columns of float64 (Integers and Booleans as their values)."""
    return {name: np.asarray(table.column(name).to_numpy(), dtype=float) for name in table.column_names}


def read_time_series(path: Path) -> dict[str, np.ndarray]:
    """The time series of ``path`` (a run directory, its record, a Parquet or CSV file) as columns of
    floats.  A CSV row cut short by a killed process is dropped."""
    where = series_path(path)
    if where.suffix == ".csv":
        return _read_csv(where)
    return table_series(read_table(where))


def _read_csv(path: Path) -> dict[str, np.ndarray]:
    import io

    lines = Path(path).read_text().splitlines()
    header = lines[0].split(",")
    body = [ln for ln in lines[1:] if ln.count(",") == len(header) - 1]
    if not body:
        return {h: np.zeros(0) for h in header}
    data = np.loadtxt(io.StringIO("\n".join(body)), delimiter=",", ndmin=2)
    return {h: data[:, k] for k, h in enumerate(header)}


def _csv_text(x: float, kind: str) -> str:
    """One value as the CSV holds it: an Integer or Boolean as an int, a Real as its shortest round-trip repr."""
    return repr(int(x)) if kind != REAL else repr(float(x))


def csv_rows(source: Path) -> Iterator[list[str]]:
    """The record of ``source`` (a run directory, a record directory or a Parquet file) as CSV text:
    first the column names, then a row per step, Reals as their shortest round-trip text (exact on
    reading), Integers and Booleans as ints, missing as ``nan``.  A CSV (a run of an older layout) as its own text."""
    where = series_path(source)
    if where.suffix == ".csv":
        import csv

        with where.open(newline="", encoding="utf-8") as fh:
            yield from csv.reader(fh)
        return
    table = read_table(where)
    yield list(table.column_names)
    kinds = [c.kind for c in columns_of(table.schema)]
    for batch in table.to_batches(max_chunksize=ROW_GROUP_ROWS):
        cols = [batch.column(k).to_pylist() for k in range(batch.num_columns)]
        for row in zip(*cols):
            yield [_csv_text(x, kind) for x, kind in zip(row, kinds)]


def csv_records(source: Path) -> Iterator[dict[str, str]]:
    """:func:`csv_rows` as one dict per step, column name -> text (what csv.DictReader gives of the export)."""
    rows = csv_rows(source)
    header = next(rows)
    return (dict(zip(header, row)) for row in rows)


def write_csv(path: Path, source: Path) -> Path:
    """The record of ``source`` as a CSV file (:func:`csv_rows`), written beside and renamed: ``path`` is whole or absent."""
    path = Path(path)
    rows = csv_rows(source)
    header = next(rows)  # the record read (or refused) before anything is written
    tmp = path.with_name(f".{path.name}.tmp")
    with tmp.open("w", newline="", buffering=1 << 20) as fh:
        fh.write(",".join(header) + "\n")
        for row in rows:
            fh.write(",".join(row) + "\n")
    os.replace(tmp, path)
    return path


def series_digest(series: Mapping[str, np.ndarray]) -> str:
    """SHA-256 of a time series' column names and float64 bytes, in order: equal exactly when every
    value of every column is the same bit for bit, every NaN taken as one (a CSV keeps no NaN's sign
    or payload), which is what comparing two runs byte for byte means."""
    import hashlib

    h = hashlib.sha256()
    for name, column in series.items():
        x = np.array(column, dtype=float)
        x[np.isnan(x)] = np.nan
        h.update(name.encode() + b"\0")
        h.update(x.tobytes())
    return h.hexdigest()


__all__ = ["BOOLEAN", "CSV_NAME", "Column", "FORMAT", "INTEGER", "PART_ROWS", "REAL", "ROW_GROUP_ROWS", "SERIES_DIR", "SeriesError", "TIME_COLUMN",
           "SeriesWriter", "arrow_schema", "columns_of", "csv_records", "csv_rows", "parts_of", "read_table", "read_time_series", "series_digest", "series_path",
           "table_series", "write_csv"]
