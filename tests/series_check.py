"""The time series a run keeps in memory (``RunResult.series``, what summary.json and the report
are computed from) against its file read back."""

from master.results.timeseries import read_time_series


def assert_series_is_the_files(result) -> None:
    """``result.series`` is :func:`read_time_series` of ``result.out_dir``/timeseries.csv, bit for bit
    (same columns in the same order, same float64 bits in every row, nan included)."""
    from_file = read_time_series(result.out_dir / "timeseries.csv")
    assert list(result.series) == list(from_file)
    for name, column in from_file.items():
        assert result.series[name].tobytes() == column.tobytes(), name
