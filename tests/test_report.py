"""taff report: the figures of report.md are computed from the run's time series."""

import json
import re

import numpy as np
import pytest

from master.cli import main as taff_main
from master.engine.cosim import run_scenario
from master.fmutools.build import project_fmus
from master.results.timeseries import SERIES_DIR, read_table, read_time_series
from master.experiment.scenario import load_scenario

pytestmark = pytest.mark.closedloop


def _table2_cell(report: str, row: str, column: int) -> tuple[float, float]:
    line = next(ln for ln in report.splitlines() if ln.startswith(f"| {row}"))
    cell = [c.strip() for c in line.strip("|").split("|")][column]
    mean, std = re.match(r"(-?[\d.]+) ± ([\d.]+)", cell).groups()
    return float(mean), float(std)


@pytest.fixture(scope="module")
def short_run(tmp_path_factory, built_fmu):
    for name in ("orbit", "gnss", "taff"):
        built_fmu(name)
    out = tmp_path_factory.mktemp("report_run")
    run_scenario(load_scenario("tandemx_n3").with_days(3 * 5690.0 / 86400.0), out, quiet=True, fmu_paths=project_fmus())
    return out


def test_report_figures_are_the_time_series_statistics(short_run):
    assert taff_main(["report", str(short_run)]) == 0
    report = (short_run / "report.md").read_text()
    series = read_time_series(short_run)
    gps_r = series["gps_err_r"][np.isfinite(series["gps_err_r"])]
    assert _table2_cell(report, "GPS navigation", 2) == pytest.approx((round(gps_r.mean(), 1), round(gps_r.std(), 1)), abs=0.051)
    conv = series["time"][np.argmax(series["filter_converged"] > 0.5)]
    err = (series["roe_est_da"] - series["roe_true_da"])[series["time"] >= conv]
    line = next(ln for ln in report.splitlines() if ln.startswith("| Δa"))
    assert float(line.split("|")[3].split()[0]) == pytest.approx(np.sqrt(np.mean(err**2)), abs=0.006)
    err_mean = (series["roe_est_da"] - series["roe_mean_true_da"])[series["time"] >= conv]  # against the mean truth
    assert float(line.split("|")[4].split()[0]) == pytest.approx(np.sqrt(np.mean(err_mean**2)), abs=0.006)
    for name in ("fig7.png", "errors.png"):
        assert (short_run / name).stat().st_size > 10_000


def test_report_follows_an_edited_time_series_not_the_summary(short_run, tmp_path):
    """Double the radial GPS errors in the record: the report's GPS R std doubles; summary.json is untouched."""
    import pyarrow.compute as pc
    import pyarrow.parquet as pq

    edited = tmp_path / "edited"
    (edited / SERIES_DIR).mkdir(parents=True)
    (edited / "summary.json").write_text((short_run / "summary.json").read_text())
    table = read_table(short_run)
    k = table.column_names.index("gps_err_r")
    table = table.set_column(k, table.schema.field(k), pc.multiply(table.column(k), 2.0))
    pq.write_table(table, edited / SERIES_DIR / "part-0000000.parquet")
    assert taff_main(["report", str(edited)]) == 0
    before = _table2_cell((short_run / "report.md").read_text(), "GPS navigation", 2)
    after = _table2_cell((edited / "report.md").read_text(), "GPS navigation", 2)
    assert after[1] == pytest.approx(2.0 * before[1], abs=0.11)
    assert json.loads((edited / "summary.json").read_text()) == json.loads((short_run / "summary.json").read_text())


def test_report_of_a_missing_directory_is_a_clear_error(tmp_path, capsys):
    assert taff_main(["report", str(tmp_path / "nothing")]) == 2
    assert "not a run directory" in capsys.readouterr().err
