"""The flight software's events: declared once (taff_fmu/events.py), each line read back as it was
written, raised by the flight core at the decisions the declarations name, and the docs table current."""

import json
import math
import re
import string

import numpy as np
import pytest

from synthetic import default_formation, run_flight
from fmu_support.events import parse_event_line
from taff_fmu import events as ev
from taff_fmu.flight import AprioriManeuver, NavSolution, TaffFlightSoftware
from taff_fmu.telecommands import Telecommands

pytestmark = pytest.mark.unit

_SAMPLE = {"Real": -1234.5678, "Integer": 7, "Boolean": True, "String": "a reason (with [brackets]: 1 -> 2)"}


def _fields(fmt: str) -> list[str]:
    return [name for _, name, _, _ in string.Formatter().parse(fmt) if name is not None]


def test_every_event_type_is_declared_once_with_a_unique_id_and_name_and_a_format_of_its_arguments():
    assert len({e.id for e in ev.EVENT_TYPES}) == len({e.name for e in ev.EVENT_TYPES}) == len(ev.EVENT_TYPES) > 30
    for e in ev.EVENT_TYPES:
        assert re.fullmatch(r"[A-Z][A-Z0-9_]+", e.name) and e.id > 0 and isinstance(e.severity, ev.Severity)
        assert set(_fields(e.format)) <= {a.name for a in e.args}, e.name  # every placeholder is an argument
        assert len({a.name for a in e.args}) == len(e.args) and all(a.type in ("Real", "Integer", "Boolean", "String") for a in e.args)
        assert e.description and e.format


@pytest.mark.parametrize("kind", ev.EVENT_TYPES, ids=lambda e: e.name)
def test_an_event_line_reads_back_exactly_as_written(kind):
    args = tuple(_SAMPLE[a.type] for a in kind.args)
    line = ev.event_line(ev.Event(86410.25, kind, args))
    parsed = parse_event_line(line)
    assert parsed is not None, line
    assert (parsed.t_s, parsed.id, parsed.name, parsed.severity) == (86410.25, kind.id, kind.name, kind.severity.name)
    assert json.loads(parsed.arguments) == kind.values(args) and parsed.text == kind.text(args)
    assert "\n" not in line


def test_lines_that_are_no_event_lines_are_told_apart():
    for line in ("", "hello", "10.0 NOTASEVERITY 1 X: y {}", "10.0 WARNING_LO x X: y {}", "10.0 WARNING_LO 1 X: no arguments",
                 "10.0 WARNING_LO 1 X: broken {json"):
        assert parse_event_line(line) is None, line
    nan_time = parse_event_line(ev.event_line(ev.Event(math.nan, ev.TIME_INVALID, (math.nan,))))
    assert nan_time is not None and math.isnan(nan_time.t_s) and nan_time.name == "TIME_INVALID"


def test_a_gap_is_reported_once_when_it_begins_and_once_when_it_ends():
    raised = []
    emit = lambda kind, *args: raised.append((kind.name, args))  # noqa: E731
    since = math.nan
    for t, reason in ((10.0, ""), (20.0, "no valid solution"), (30.0, "implausible values"), (40.0, ""), (50.0, "")):
        since = ev.watch_gap(since, t, reason, ev.ISL_GAP_BEGAN, ev.ISL_GAP_ENDED, emit)
    assert raised == [("ISL_GAP_BEGAN", ("no valid solution",)), ("ISL_GAP_ENDED", (20.0,))] and math.isnan(since)


def _names(fsw) -> list[str]:
    return [e.type.name for e in fsw.events]


def test_the_flight_core_raises_the_events_of_its_decisions():
    """One orbit and a half of closed loop on the synthetic plant: the telecommands taken, the filter
    started, a pair planned and commanded (one COMMAND_ISSUED per cmd_id), an ISL gap begun and ended,
    a refused telecommand set, an announced ground maneuver, a refused one once only, a time refused."""
    tc = Telecommands(inplane_enabled=True)
    truth = default_formation(mean_anomaly_rad=0.2)
    fsw = TaffFlightSoftware()
    seen: list = []
    gap = range(100, 110)

    def corrupt(k, chaser, leader):
        seen.extend(fsw.events)
        return chaser, (NavSolution.missing() if k in gap else leader)

    run_flight(fsw, truth, steps=1000, rng=np.random.default_rng(3), tc=tc, corrupt=corrupt)
    seen.extend(fsw.events)
    names = [e.type.name for e in seen]
    assert names[:2] == ["TELECOMMANDS_ACCEPTED", "FILTER_STARTED"] and seen[0].args == ("inplane_enabled=True",)
    assert names.count("COMMAND_ISSUED") == fsw.out.cmd_id >= 2 and names.count("PAIR_PLANNED") >= 1
    assert [e.args[0] for e in seen if e.type is ev.COMMAND_ISSUED] == list(range(1, fsw.out.cmd_id + 1))
    began = [e for e in seen if e.type is ev.ISL_GAP_BEGAN]
    ended = [e for e in seen if e.type is ev.ISL_GAP_ENDED]
    assert [e.t_s for e in began] == [1000.0] and [(e.t_s, e.args) for e in ended] == [(1100.0, (100.0,))]
    assert all(e.t_s % 10.0 == 0.0 and 10.0 <= e.t_s <= 10000.0 for e in seen)  # stamped with their update's time

    t = 10.0 * 1001
    truth.step_to(t)
    (rl, vl), (rc, vc) = truth.ecef(0), truth.ecef(1)
    chaser, leader = NavSolution(tuple(rc), tuple(vc), True), NavSolution(tuple(rl), tuple(vl), True)
    bad = Telecommands(inplane_enabled=True, control_period_orbits=0)
    wrong = AprioriManeuver(by_leader=True, count=1, epoch_s=math.nan, dv_rtn_m_s=(0.0, 0.05, 0.0))
    fsw.step(t, chaser=chaser, leader=leader, tc=bad, apriori=(wrong,))
    assert _names(fsw)[:2] == ["TELECOMMANDS_REFUSED", "GROUND_MANEUVER_REFUSED"] and "control_period_orbits" in fsw.events[0].args[0]
    fsw.step(t + 10.0, chaser=chaser, leader=leader, tc=bad, apriori=(wrong,))
    assert "GROUND_MANEUVER_REFUSED" not in _names(fsw) and "TELECOMMANDS_REFUSED" not in _names(fsw)  # once each
    good = AprioriManeuver(by_leader=False, count=1, epoch_s=t + 5000.0, dv_rtn_m_s=(0.0, 0.05, 0.0))
    fsw.step(t + 20.0, chaser=chaser, leader=leader, tc=tc, apriori=(good,))
    assert ["TELECOMMANDS_ACCEPTED", "GROUND_MANEUVER_ANNOUNCED"] == _names(fsw)[:2]
    assert fsw.events[1].args[:3] == ("chaser", 1, t + 5000.0)
    fsw.step(t + 20.0, chaser=chaser, leader=leader)
    assert _names(fsw) == ["TIME_INVALID"]


def test_the_docs_event_table_is_generated_and_current():
    """docs/taff.md's event table is master/export/events_doc.py's output: regenerate with
    ``python -m master.export.events_doc --write`` after changing a declaration."""
    from master.export.events_doc import BEGIN, DOC_PATH, END, generate

    text = DOC_PATH.read_text(encoding="utf-8")
    assert text == generate(), "docs/taff.md is stale: python -m master.export.events_doc --write"
    section = text[text.index(BEGIN):text.index(END)]
    assert all(f"| `{e.name}` |" in section for e in ev.EVENT_TYPES)
