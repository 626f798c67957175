"""The events of a closed-loop run: events.parquet beside the time series, its counts agreeing with
summary.json, and what `taff events`, report.md and master.api make of it."""

import json

import pytest

from master.cli import main
from master.engine.cosim import run_scenario
from master.experiment.connections import UNIT_ORDER
from master.experiment.scenario import load_scenario
from master.results.events import EVENTS_FILE, read_events
from master.results.timeseries import read_time_series

pytestmark = pytest.mark.closedloop


@pytest.fixture(scope="module")
def refusing_run(built_fmu, tmp_path_factory):
    """0.35 days of the telecommand fault scenario: three telecommand sets refused, pairs commanded."""
    out = tmp_path_factory.mktemp("events")
    fmus = {name: built_fmu(name) for name in UNIT_ORDER}
    result = run_scenario(load_scenario("faults/telecommand_out_of_range").with_days(0.35), out, quiet=True, fmu_paths=fmus)
    assert result.status == "completed", result.summary["message"]
    return out, result.summary


def test_the_event_counts_agree_with_the_time_series_and_the_summary(refusing_run):
    out, summary = refusing_run
    events = read_events(out)
    series = read_time_series(out)
    assert (out / EVENTS_FILE).is_file() and events and all(e.id > 0 for e in events)
    commands = [e for e in events if e.name == "COMMAND_ISSUED"]
    assert [json.loads(e.arguments)["cmd_id"] for e in commands] == list(range(1, int(series["cmd_id"][-1]) + 1))
    due = [e for e in commands if json.loads(e.arguments)["epoch_s"] <= series["time"][-1]]  # the rest are pending at the end
    man = summary["maneuvers"]
    assert len(due) == man["count"] + man["refused"] >= 4
    refusals = [e for e in events if e.name == "TELECOMMANDS_REFUSED"]
    assert [e.t_s for e in refusals] == summary["telecommands_refused"]["at_s"] and len(refusals) == summary["telecommands_refused"]["count"] == 3
    assert all(e.severity == "WARNING_HI" and "refused" in e.text for e in refusals)
    assert events == sorted(events, key=lambda e: e.t_s)


def test_taff_events_prints_them_by_severity_and_the_report_counts_them(refusing_run, capsys):
    out, _ = refusing_run
    assert main(["events", str(out), "--severity", "warning_hi"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines and all("WARNING_HI" in ln or "FATAL" in ln for ln in lines) and sum("TELECOMMANDS_REFUSED" in ln for ln in lines) == 3
    assert main(["events", str(out), "--name", "command_issued"]) == 0
    assert all("COMMAND_ISSUED" in ln for ln in capsys.readouterr().out.splitlines())
    assert main(["events", str(out), "--severity", "loud"]) == 2 and "unknown severity" in capsys.readouterr().err
    assert main(["events", str(out / "timeseries")]) == 2
    from master.reports.run_report import write_report

    report = write_report(out).read_text()
    assert "## Flight software events" in report and "| TELECOMMANDS_REFUSED | WARNING_HI | 3 |" in report
    assert report.count("| WARNING_HI | TELECOMMANDS_REFUSED |") == 3


def test_master_api_gives_them_as_a_dataframe(refusing_run):
    from master import api

    out, _ = refusing_run
    frame = api.load(out).events("warning_hi")
    assert list(frame.columns) == ["time", "id", "name", "severity", "arguments", "text"]
    assert (frame["name"] == "TELECOMMANDS_REFUSED").sum() == 3 and len(api.load(out).events()) == len(read_events(out))


def test_taff_fmu_declares_the_event_log_category(built_fmu):
    import zipfile
    from xml.etree import ElementTree as ET

    from taff_fmu.events import LOG_CATEGORY

    with zipfile.ZipFile(built_fmu("taff")) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    categories = {c.get("name"): c.get("description") for c in root.find("LogCategories")}
    assert LOG_CATEGORY == "taffEvents" and "events" in categories[LOG_CATEGORY]


@pytest.mark.parametrize("categories, logged", [(None, True), (["taffEvents"], True), (["logStatusWarning"], False), ([], None)])
def test_a_host_selects_the_events_by_their_log_category(built_fmu, categories, logged):
    """Logging on and no selection, or taffEvents selected: the first update's events reach the host's
    logger; another category selected, or logging switched off (``[]``): none."""
    from master.engine.fmi import FmuUnit

    unit = FmuUnit("taff", built_fmu("taff"), event_category="taffEvents")
    try:
        unit.instantiate(start_time_s=0.0, stop_time_s=100.0)
        if categories is not None:
            unit.fmu.setDebugLogging(bool(categories), categories)
        unit.set_parameters({"tc_inplane_enabled": True})
        unit.exit_initialization()
        unit.do_step(0.0, 10.0)
    finally:
        unit.close()
    names = [line.split(" ", 4)[3] for line in unit.events]
    assert names == (["TELECOMMANDS_ACCEPTED:", "NAV_GAP_BEGAN:", "ISL_GAP_BEGAN:"] if logged else [])
