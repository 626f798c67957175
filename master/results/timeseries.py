"""The time series of a run: the CSV written as it goes (with the values kept in memory for the
summary) and read back."""

from __future__ import annotations

import io
import struct
from pathlib import Path

import numpy as np

FLUSH_EVERY_ROWS = 360
"""Rows between flushes of the time series (one simulated hour)."""


class TimeSeriesWriter:
    """CSV time series, one row per communication step, flushed every simulated hour.

    Numbers only (Booleans as 0/1, missing as nan), so that numpy reads it back directly.  The
    writer also keeps every row as float64 (:meth:`series`): the values :func:`read_time_series`
    parses back from the file, without reading it.
    """

    def __init__(self, path: Path, columns: list[str], *, rows_expected: int = 0):
        self.path = Path(path)
        self.columns = columns
        self._fh = self.path.open("w", newline="", buffering=1 << 20)
        self._fh.write(",".join(columns) + "\n")
        self._fh.flush()
        self.rows = 0
        self._values = np.empty((max(rows_expected, 1), len(columns)))
        """Row k: the k-th row of the file as floats (the first ``rows`` are set)."""
        self._bytes = memoryview(self._values).cast("B")
        self._pack_row = struct.Struct(f"{len(columns)}d").pack_into
        """Writes a row's floats into ``_bytes`` at an offset (ints and floats as numpy would, faster than ``_values[k] = row``)."""
        self._row_bytes = self._values.itemsize * len(columns)

    def append_rows(self, csv_bytes: bytes, *, rows: int) -> None:
        """Copy ``rows`` rows of an earlier file (``csv_bytes``, header included) as they were."""
        header_end = csv_bytes.index(b"\n") + 1
        text = csv_bytes[header_end:].decode()
        kept = _rows_of(text.splitlines(), len(self.columns))
        if len(kept) != rows:
            raise ValueError(f"{rows} rows expected of the earlier file, {len(kept)} whole ones in it")
        self._fh.write(text)
        self._grow(rows)
        self._values[:rows] = kept
        self.rows = rows

    def flush(self) -> None:
        self._fh.flush()

    def write(self, values) -> None:
        """One row of floats and ints (shortest round-trip repr: the values are exact on reading)."""
        self._fh.write(",".join(map(repr, values)) + "\n")
        try:
            self._pack_row(self._bytes, self.rows * self._row_bytes, *values)
        except struct.error:
            if self.rows < len(self._values):  # not the rows expected being exceeded: a row of other values
                raise
            self._grow(self.rows + 1)
            self._pack_row(self._bytes, self.rows * self._row_bytes, *values)
        self.rows += 1
        if self.rows % FLUSH_EVERY_ROWS == 0:
            self._fh.flush()

    def _grow(self, rows: int) -> None:
        if rows > len(self._values):
            values = np.empty((max(rows, 2 * len(self._values)), len(self.columns)))
            values[:self.rows] = self._values[:self.rows]
            self._values = values
            self._bytes = memoryview(values).cast("B")

    def series(self) -> dict[str, np.ndarray]:
        """The rows written so far as columns of floats: what :func:`read_time_series` gives of the file
        (a value is the float its repr parses to; every nan the one numpy parses)."""
        data = self._values[:self.rows]
        np.copyto(data, np.nan, where=np.isnan(data))
        if not self.rows:
            return {h: np.zeros(0) for h in self.columns}
        return {h: data[:, k] for k, h in enumerate(self.columns)}

    def close(self) -> None:
        if not self._fh.closed:
            self._fh.flush()
            self._fh.close()


def _rows_of(lines: list[str], n_columns: int) -> np.ndarray:
    """CSV lines as a (rows, ``n_columns``) float array; a row cut short by a killed process is dropped."""
    body = [ln for ln in lines if ln.count(",") == n_columns - 1]
    if not body:
        return np.zeros((0, n_columns))
    return np.loadtxt(io.StringIO("\n".join(body)), delimiter=",", ndmin=2)


def read_time_series(path: Path) -> dict[str, np.ndarray]:
    """The CSV back as columns of floats (a row cut short by a killed process is dropped)."""
    lines = Path(path).read_text().splitlines()
    header = lines[0].split(",")
    data = _rows_of(lines[1:], len(header))
    if not data.shape[0]:
        return {h: np.zeros(0) for h in header}
    return {h: data[:, k] for k, h in enumerate(header)}


__all__ = ["FLUSH_EVERY_ROWS", "TimeSeriesWriter", "read_time_series"]
