"""Time series compared bit for bit: a run's in memory (``RunResult.series``, what summary.json and
the report are computed from) against its record read back, and two runs' records."""

from pathlib import Path

from master.results.timeseries import read_time_series


def assert_same_series(a: dict, b: dict) -> None:
    """Same columns in the same order, same float64 bits in every row (nan included)."""
    assert list(a) == list(b)
    for name, column in b.items():
        assert a[name].tobytes() == column.tobytes(), name


def assert_series_is_the_files(result) -> None:
    """``result.series`` is :func:`read_time_series` of ``result.out_dir``, bit for bit."""
    assert_same_series(result.series, read_time_series(result.out_dir))


def assert_same_records(a: Path, b: Path) -> None:
    """The records of two run directories hold the same values bit for bit."""
    assert_same_series(read_time_series(a), read_time_series(b))
