"""The rows TimeSeriesWriter keeps in memory (summary.json and the report are computed from them)
are what read_time_series parses back from the file it wrote, bit for bit."""

import math
import random
import struct

import numpy as np
import pytest

from master.results.timeseries import TimeSeriesWriter, read_time_series

pytestmark = pytest.mark.unit

COLUMNS = ["time", "a", "b", "count", "flag"]


def _rows(n: int, seed: int = 3) -> list[tuple]:
    """Rows of the kinds a run writes: full-precision floats, -0.0, nan (either sign), +-inf, tiny
    subnormals, ints (counters, flags as 0/1, a large id)."""
    rng = random.Random(seed)
    special = (0.0, -0.0, math.nan, -math.nan, math.inf, -math.inf, 5e-324, 1e300)
    return [(10.0 * (k + 1), rng.uniform(-7e6, 7e6), rng.choice(special), rng.randrange(0, 2**60), rng.randrange(2))
            for k in range(n)]


def _assert_same(kept: dict, read: dict) -> None:
    assert list(kept) == list(read)
    for name in read:
        assert kept[name].tobytes() == read[name].tobytes(), name


def test_kept_rows_are_the_files_beyond_the_rows_expected(tmp_path):
    writer = TimeSeriesWriter(tmp_path / "ts.csv", COLUMNS, rows_expected=7)  # the buffer grows past 7
    for row in _rows(1000):
        writer.write(row)
    writer.close()
    read = read_time_series(tmp_path / "ts.csv")
    assert read["time"].size == 1000
    _assert_same(writer.series(), read)


def test_resumed_rows_are_parsed_once_and_kept(tmp_path):
    first = TimeSeriesWriter(tmp_path / "first.csv", COLUMNS)
    for row in _rows(400):
        first.write(row)
    first.close()
    writer = TimeSeriesWriter(tmp_path / "ts.csv", COLUMNS, rows_expected=10)
    writer.append_rows((tmp_path / "first.csv").read_bytes(), rows=400)
    for row in _rows(50, seed=4):
        writer.write(row)
    writer.close()
    _assert_same(writer.series(), read_time_series(tmp_path / "ts.csv"))
    with pytest.raises(ValueError, match="401 rows expected"):  # a checkpoint whose rows are not all whole
        TimeSeriesWriter(tmp_path / "bad.csv", COLUMNS).append_rows((tmp_path / "first.csv").read_bytes(), rows=401)


def test_no_rows_and_a_row_of_another_width(tmp_path):
    writer = TimeSeriesWriter(tmp_path / "ts.csv", COLUMNS, rows_expected=5)
    assert all(column.size == 0 for column in writer.series().values())
    with pytest.raises(struct.error):  # not kept (its line in the file is dropped on reading: too few commas)
        writer.write((1.0, 2.0))
    writer.close()
    assert np.array_equal(read_time_series(tmp_path / "ts.csv")["time"], np.zeros(0))
