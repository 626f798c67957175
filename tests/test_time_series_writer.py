"""The columnar record of a run (master/results/timeseries.py): what the writer keeps in memory (the
summary's input) is what every reader gets back from disk, bit for bit, at every stage (parts,
compacted, cut short by a compaction), with each column's unit and meaning in the schema; the CSV
export holds the same values."""

import math
import random

import numpy as np
import pyarrow.parquet as pq
import pytest

from master.results.timeseries import (BOOLEAN, INTEGER, PART_ROWS, REAL, ROW_GROUP_ROWS, Column, SeriesError, SeriesWriter,
                                       csv_rows, parts_of, read_table, read_time_series, series_digest, write_csv)

pytestmark = pytest.mark.unit

COLUMNS = [Column("time", REAL, "s", "end of the step"), Column("a", REAL, "m", "a length"), Column("b", REAL, "m/s", "a speed"),
           Column("count", INTEGER, "", "a counter"), Column("flag", BOOLEAN, "", "a flag")]
NAMES = [c.name for c in COLUMNS]


def _rows(n: int, seed: int = 3) -> np.ndarray:
    """Rows of the kinds a run writes: full-precision floats, -0.0, nan (either sign), +-inf, tiny
    subnormals, Integers (a large id), Booleans as 0/1."""
    rng = random.Random(seed)
    special = (0.0, -0.0, math.nan, -math.nan, math.inf, -math.inf, 5e-324, 1e300)
    return np.array([(10.0 * (k + 1), rng.uniform(-7e6, 7e6), rng.choice(special), rng.randrange(0, 2**31 - 1), rng.randrange(2))
                     for k in range(n)], dtype=float)


def _write(directory, rows: np.ndarray, *, cut_every: int = PART_ROWS, rows_expected: int = 7, kept=None) -> SeriesWriter:
    writer = SeriesWriter(directory, COLUMNS, rows_expected=rows_expected, metadata={"scenario": "test"})
    writer.start(kept)
    for row in rows:
        writer.put(row.tolist())
        if writer.rows - writer.cut_at >= cut_every:
            writer.cut()
    return writer


def _bits(x: np.ndarray) -> bytes:
    """The float64 bytes of ``x``, every NaN as numpy's (a reader need not keep a NaN's sign)."""
    x = np.array(x, dtype=float)
    x[np.isnan(x)] = np.nan
    return x.tobytes()


def _assert_same(kept: dict, read: dict) -> None:
    assert list(kept) == list(read)
    for name in read:
        assert kept[name].tobytes() == read[name].tobytes(), name


def test_parts_then_one_file_read_back_bit_for_bit_beyond_the_rows_expected(tmp_path):
    rows = _rows(1000)
    writer = _write(tmp_path / "ts", rows)  # the buffer grows past 7
    writer.cut()
    assert [first for first, _ in parts_of(tmp_path / "ts")] == [0, 360, 720]
    _assert_same(writer.series(), read_time_series(tmp_path / "ts"))
    writer.compact()
    assert [first for first, _ in parts_of(tmp_path / "ts")] == [0]
    read = read_time_series(tmp_path / "ts")
    assert read["time"].size == 1000
    _assert_same(writer.series(), read)
    assert np.array_equal(writer.series()["a"], rows[:, 1])


def test_the_schema_names_each_columns_type_unit_and_meaning(tmp_path):
    writer = _write(tmp_path / "ts", _rows(ROW_GROUP_ROWS + 5))
    writer.compact()
    f = pq.ParquetFile(tmp_path / "ts" / "part-0000000.parquet")
    assert f.metadata.num_row_groups == 2  # one per simulated day
    schema = f.schema_arrow
    assert [str(t) for t in schema.types] == ["double", "double", "double", "int32", "bool"]
    for c in COLUMNS:
        meta = schema.field(c.name).metadata
        assert meta[b"unit"].decode() == c.unit and meta[b"description"].decode() == c.description
    assert schema.metadata[b"format"] == b"taff-timeseries/1" and schema.metadata[b"scenario"] == b"test"


def test_a_compaction_cut_short_reads_each_row_once(tmp_path):
    writer = _write(tmp_path / "ts", _rows(900))
    writer.cut()
    kept = writer.series()
    parts = parts_of(tmp_path / "ts")
    # as if killed after the compacted file replaced the first part and before the others went
    table = read_table(tmp_path / "ts")
    pq.write_table(table, parts[0][1])
    _assert_same(kept, read_time_series(tmp_path / "ts"))
    # and a part that starts after a gap is refused, not read as if the rows followed
    parts[1][1].rename(tmp_path / "ts" / "part-0005000.parquet")
    (tmp_path / "ts" / "part-0000720.parquet").unlink()
    pq.write_table(table.slice(0, 100), parts[0][1])
    with pytest.raises(SeriesError, match="starts at row 5000"):
        read_time_series(tmp_path / "ts")


def test_a_resumed_record_keeps_the_earlier_rows_and_removes_the_rest(tmp_path):
    rows = _rows(1000)
    first = _write(tmp_path / "ts", rows[:700])
    first.cut()
    kept = np.column_stack(list(read_time_series(tmp_path / "ts").values()))[:500]  # a checkpoint at row 500
    second = _write(tmp_path / "ts", rows[500:], kept=kept, rows_expected=1000)
    second.compact()
    whole = _write(tmp_path / "whole", rows, rows_expected=1000)
    whole.compact()
    _assert_same(read_time_series(tmp_path / "whole"), read_time_series(tmp_path / "ts"))
    _assert_same(second.series(), read_time_series(tmp_path / "ts"))


def test_hidden_temporary_files_are_not_parts_and_an_empty_directory_is_no_series(tmp_path):
    (tmp_path / "ts").mkdir()
    (tmp_path / "ts" / ".part-0000000.parquet.tmp").write_bytes(b"torn")
    assert parts_of(tmp_path / "ts") == []
    with pytest.raises(SeriesError, match="no time series"):
        read_time_series(tmp_path / "ts")


def test_the_csv_export_holds_the_same_values(tmp_path):
    rows = _rows(400)
    _write(tmp_path / "ts", rows).compact()
    path = write_csv(tmp_path / "ts.csv", tmp_path / "ts")
    header, *body = path.read_text().splitlines()
    assert header.split(",") == NAMES
    assert body[0].split(",")[3:] == [str(int(rows[0, 3])), str(int(rows[0, 4]))]  # Integers and Booleans as ints
    from_csv, from_record = read_time_series(path), read_time_series(tmp_path / "ts")
    assert series_digest(from_csv) == series_digest(from_record)  # every value, NaN as NaN
    assert list(csv_rows(path))[1:] == [line.split(",") for line in body]  # a CSV of an older run reads as its own text


def test_the_digest_sees_one_bit(tmp_path):
    series = {n: _rows(50)[:, k] for k, n in enumerate(NAMES)}
    other = {n: v.copy() for n, v in series.items()}
    other["a"][7] = np.nextafter(other["a"][7], math.inf)
    assert series_digest(series) != series_digest(other)


@pytest.mark.parametrize("stage", ["parts", "compacted"])
def test_pyarrow_pandas_polars_and_duckdb_read_the_record_without_this_project(tmp_path, stage):
    """The directory as each library reads a folder of Parquet files, at both stages of a record."""
    import duckdb
    import pandas as pd
    import polars as pl

    rows = _rows(1000)
    writer = _write(tmp_path / "ts", rows)
    writer.cut()
    if stage == "compacted":
        writer.compact()
    assert len(parts_of(tmp_path / "ts")) == (3 if stage == "parts" else 1)
    directory = str(tmp_path / "ts")
    expected = writer.series()
    by_pyarrow = pq.read_table(directory).to_pandas()
    by_pandas = pd.read_parquet(directory).sort_values("time", ignore_index=True)
    by_polars = pl.read_parquet(directory + "/*.parquet").sort("time")
    by_duckdb = duckdb.sql(f"SELECT * FROM '{directory}/*.parquet' ORDER BY time").fetchnumpy()
    for got in (by_pyarrow, by_pandas, by_polars, by_duckdb):
        assert list(got.columns if hasattr(got, "columns") else got.keys()) == NAMES
        for name in NAMES:
            column = np.asarray(got[name].to_numpy() if hasattr(got[name], "to_numpy") else got[name], dtype=float)
            assert _bits(column) == _bits(expected[name]), name  # every value, -0.0 and inf included; a NaN as NaN
    assert pq.read_schema(parts_of(tmp_path / "ts")[0][1]).field("a").metadata[b"unit"] == b"m"
