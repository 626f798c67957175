"""What a run leaves on disk and reading it back: the time series, summary.json and where a record comes from."""
