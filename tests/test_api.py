"""The Python API (master/api.py): a run and a load from Python give the record, the summary and the
units the CLI writes; a bad scenario raises the error the CLI reports; the record of a real run
names every column's unit and meaning, and the CSV export holds its values."""

import json

import numpy as np
import pytest

from master import api
from master.cli import main as taff_main
from fmu_support.interface import OUTPUT
from master.experiment.schema import INTERFACES
from master.results.timeseries import CSV_NAME, read_time_series, series_digest
from master.truth.geometry import DERIVED
from series_check import assert_same_series

pytestmark = pytest.mark.closedloop

DAYS = 0.02  # 172 steps


@pytest.fixture(scope="module")
def api_run(tmp_path_factory, built_fmu):
    for name in ("orbit", "gnss", "taff"):
        built_fmu(name)
    out = tmp_path_factory.mktemp("api") / "run"
    return api.run("tandemx_n3", days=DAYS, out=out, quiet=True, csv=True)


def test_a_run_from_python_gives_its_record_summary_and_units(api_run):
    run = api_run
    assert run.status == "completed"
    assert run.summary == json.loads((run.out_dir / "summary.json").read_text())
    table = run.table()
    assert table.num_rows == round(DAYS * 8640) and table.column_names[0] == "time"
    assert_same_series(run.series(), read_time_series(run.out_dir))
    frame = run.to_pandas()
    assert list(frame.columns) == table.column_names and np.array_equal(frame["time"].to_numpy(), run.series()["time"])
    assert (run.out_dir / "report.md").is_file()
    loaded = api.load(run.out_dir)
    assert loaded.summary == run.summary and loaded.status == "completed"
    assert_same_series(loaded.series(), run.series())


def test_the_record_of_a_run_names_every_columns_unit_and_meaning(api_run):
    units = api_run.units()
    outputs = {v.name: v for interface in INTERFACES.values() for v in interface.of(OUTPUT)}
    for name, (unit, description) in units.items():
        assert description, name
        if name in outputs:
            assert (unit, description) == (outputs[name].unit, outputs[name].description), name
        elif name in DERIVED:
            assert (unit, description) == DERIVED[name], name
        else:
            assert name == "time" and unit == "s"
    table = api_run.table()
    kinds = {f.name: str(f.type) for f in table.schema}
    assert kinds["cmd_id"] == "int32" and kinds["filter_converged"] == "bool" and kinds["roe_est_da"] == "double"
    assert table.schema.metadata[b"scenario"] == b"tandemx_n3"


def test_the_csv_export_is_the_record(api_run, tmp_path, capsys):
    """``csv=True`` and ``taff export-csv`` write the same file, whose values are the record's."""
    written = api_run.out_dir / CSV_NAME
    assert taff_main(["export-csv", str(api_run.out_dir), "--out", str(tmp_path / "again.csv")]) == 0
    assert (tmp_path / "again.csv").read_bytes() == written.read_bytes()
    assert series_digest(read_time_series(written)) == series_digest(read_time_series(api_run.out_dir))
    assert taff_main(["export-csv", str(tmp_path / "nothing")]) == 2
    assert "no time series" in capsys.readouterr().err


def test_a_bad_scenario_raises_the_error_the_cli_reports(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text('[scenario]\nname = "bad"\ndays = 1.0\n[taff]\nmax_dv = "fast"\n')
    with pytest.raises(api.ScenarioError) as raised:
        api.run(bad, out=tmp_path / "out", quiet=True)
    assert taff_main(["run", str(bad), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    assert capsys.readouterr().err.strip() == f"taff run: {raised.value}"
    assert not (tmp_path / "out").exists()  # nothing started
    with pytest.raises(api.ScenarioError, match="days"):
        api.run("tandemx_n3", days=-1.0, out=tmp_path / "out", quiet=True)


def test_load_of_a_directory_that_is_no_run_says_so(tmp_path):
    with pytest.raises(api.SeriesError, match="not a run directory"):
        api.load(tmp_path)
