"""The standalone TAFF FMU (master/fmutools/standalone.py, master/fmutools/native/taff_standalone.c).

Built here from ``fmus/taff.fmu`` into a temporary folder, twice: link-only (no target of its own:
it runs on a ``python -m taff_target`` subprocess through ``target_address``), and with a
"frozen" target that is a two-line script running this interpreter's ``taff_target`` (so that the
FMU's own start of its target, fork + exec with ``--fd``, is tested without PyInstaller).  Driven
by fmpy with the same synthetic inputs as ``fmus/taff.fmu``: 700 steps of navigation solutions of
a J2 truth with GPS-like noise and an outage of the leader's, control on, telecommands that raise
the safety alarm and one that is refused (every kind of output changes: checked):

- its outputs equal taff.fmu's bit for bit, step for step, on a target over TCP and on its own
  target; fmi2Reset gives a fresh instance; the flight software's log arrives as taff.fmu's;
- fmi2GetFMUstate / SetFMUstate and serialize / deserialize round trips give the same outputs
  bit for bit, and a state serialized by taff.fmu continues in the standalone FMU;
- a fake target (taff_target's own framing) checks what the real one cannot: a 200 kB state
  segmented both ways, every value of a SET_STATE reply, events before replies, a reply out of
  sequence;
- two instances in one process, stepped in turns or on two threads at once, are independent;
- a killed target, or one that stops answering, is fmi2Error within a few seconds with one log
  line naming the target, the call and the time, and every later call fails; a bad address or
  none fails initialisation with a message;
- its own target is reaped by fmi2FreeInstance, stopped when target_address is set, named with
  its signal when killed, and exits when the host is killed;
- a target with a token refuses the FMU without TAFF_TARGET_TOKEN_FILE (or with a wrong one) and
  accepts it with the right one; a target of another build is refused with both builds named;
- fmpy validate and fmutool -check pass; the binary needs libc only and exports only fmi2*;
- SHA-256 and HMAC-SHA256 of the shim equal Python's;
- the C example host (docs/examples/fmi2_c_host.c) runs it where no Python is visible
  (tests/hostless.py): link-only with the target outside, and (closedloop tier: PyInstaller)
  with its target frozen by master/fmutools/freeze.py; both give taff.fmu's outputs.

No timing is asserted but the bounds of a lost link (a few seconds).
"""

from __future__ import annotations

import ctypes
import hashlib
import hmac
import math
import os
import re
import signal
import socket
import struct
import subprocess
import sys
import textwrap
import threading
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import calloc, extract, free, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.logging import addLoggerProxy
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions,
                       fmi2CallbackLoggerTYPE)

from master.fmutools import native_loader
from master.fmutools.standalone import ADDRESS_VARIABLE, MODEL_IDENTIFIER, SOURCE, build_standalone
from master.fmutools.validation import validate_fmu
from taff_target.layout import INPUTS, INTERFACE, OUTPUTS

pytestmark = pytest.mark.fmu

REPO = Path(__file__).resolve().parents[1]
C_HOST_SOURCE = REPO / "docs" / "examples" / "fmi2_c_host.c"
STEPS = 700  # the filter converges at step 404, the first command comes at 587
OUTAGE = range(120, 131)  # steps without the leader's solution (NaN, invalid)
NAV = [f"{who}_nav_{q}_ecef_{a}" for who in ("leader", "chaser") for q in ("r", "v") for a in "xyz"]
TELECOMMANDS = ["tc_roe_nominal_dey", "tc_roe_nominal_diy", "tc_safety_threshold", "tc_cmd_lead_time"]
"""Telecommands fed every step: from step 620 (after the first command) a wider nominal formation
and a passive-safety threshold above the flown formation's separation (safety_alarm), from step
660 a lead time below its range (refused: tc_refused_count)."""
REALS = NAV + TELECOMMANDS
VALID = ["leader_nav_valid", "chaser_nav_valid"]
START = {"tc_inplane_enabled": True, "tc_outofplane_enabled": True}
"""Set in initialization mode (control on: the state machines move)."""
LOST_WITHIN_S = 5.0
OUTPUT_STRUCT = struct.Struct(OUTPUTS.format)


def decode(values: bytes) -> dict:
    """Unit.values() by output name."""
    return dict(zip(OUTPUTS.names, OUTPUT_STRUCT.unpack(values)))


# --------------------------------------------------------------------------- inputs, targets, a driver

def synthetic_inputs(seed: int, steps: int = STEPS) -> list[dict]:
    """Navigation solutions (ECEF) of a J2 truth, with noise on the leader's; the leader missing in OUTAGE."""
    if str(Path(__file__).parent) not in sys.path:
        sys.path.insert(0, str(Path(__file__).parent))
    from synthetic import TABLE2_GPS_SIGMA_RTN_M, cross3, default_formation, rtn_rows
    from taff_fmu.constants import OMEGA_EARTH_RAD_S

    truth, rng, rows = default_formation(), np.random.default_rng(seed), []
    for k in range(steps):
        truth.step_to(10.0 * (k + 1))
        (rl, vl), (rc, vc) = truth.ecef(0), truth.ecef(1)
        noise = rtn_rows(rc, vc + cross3((0.0, 0.0, OMEGA_EARTH_RAD_S), rc)).T @ (rng.standard_normal(3) * TABLE2_GPS_SIGMA_RTN_M)
        leader = [*(rl + noise), *vl]
        row = dict(zip(NAV, [float(x) for x in (*leader, *rc, *vc)]), leader_nav_valid=True, chaser_nav_valid=True,
                   tc_roe_nominal_dey=-259.0 if k < 620 else -600.0, tc_roe_nominal_diy=500.0 if k < 620 else 1000.0,
                   tc_safety_threshold=100.0 if k < 620 else 300.0, tc_cmd_lead_time=600.0 if k < 660 else 10.0)
        if k in OUTAGE:
            row.update({n: math.nan for n in NAV[:6]}, leader_nav_valid=False)
        rows.append(row)
    return rows


class Target:
    """``python -m taff_target --listen 127.0.0.1:0 ARGS`` in a subprocess (its log in a file)."""

    def __init__(self, log_dir: Path, *args: str):
        self.log = log_dir / f"target-{time.monotonic_ns()}.log"
        with open(self.log, "w") as err:
            self.proc = subprocess.Popen([sys.executable, "-m", "taff_target", "--listen", "127.0.0.1:0", *args], cwd=REPO,
                                         stdout=subprocess.DEVNULL, stderr=err)
        deadline = time.monotonic() + 30.0
        while time.monotonic() < deadline:
            m = re.search(r"serving tcp://([\d.]+:\d+)", self.log.read_text())
            if m:
                self.address = f"tcp://{m.group(1)}"
                return
            assert self.proc.poll() is None, f"the target exited: {self.log.read_text()}"
            time.sleep(0.02)
        raise AssertionError(f"the target did not start: {self.log.read_text()}")

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait(timeout=10)


@pytest.fixture()
def targets(tmp_path):
    """Factory ``(*args) -> Target``; every target is killed at the end of the test."""
    started: list[Target] = []

    def start(*args: str) -> Target:
        started.append(Target(tmp_path, *args))
        return started[-1]

    yield start
    for t in started:
        t.stop()


class Unit:
    """One fmpy instance of an FMU with a logger that keeps every message."""

    def __init__(self, fmu: Path, unzipped: Path, name: str = "taff", *, logging_on: bool = True):
        md = read_model_description(str(fmu))
        self.md = md
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.messages: list[tuple[int, str, str]] = []
        self._logger = fmi2CallbackLoggerTYPE(self._log)
        callbacks = fmi2CallbackFunctions()
        callbacks.logger = self._logger
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        addLoggerProxy(ctypes.byref(callbacks))  # formats the varargs of the message (fmpy's own)
        self.callbacks = callbacks
        self.slave = FMU2Slave(guid=md.guid, unzipDirectory=str(unzipped), modelIdentifier=md.coSimulation.modelIdentifier,
                               instanceName=name)
        self.slave.instantiate(callbacks=callbacks, loggingOn=logging_on)
        self.outputs = [(v.valueReference, v.type) for v in md.modelVariables if v.causality == "output"]
        assert [vr for vr, _ in self.outputs] == list(OUTPUTS.value_references)
        self._reals, self._integers, self._booleans = ([vr for vr, t in self.outputs if t == kind] for kind in ("Real", "Integer", "Boolean"))
        self.time = 0.0

    def _log(self, env, instance, status, category, message):
        self.messages.append((status, (category or b"").decode(), (message or b"").decode()))

    def text(self) -> str:
        return "\n".join(m for _, _, m in self.messages)

    def initialize(self, address: str | None = None, start: dict | None = None) -> None:
        s = self.slave
        if address is not None:
            s.setString([self.vr[ADDRESS_VARIABLE]], [address])
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        for name, value in {**START, **(start or {})}.items():
            (s.setBoolean if isinstance(value, bool) else s.setReal)([self.vr[name]], [value])
        s.exitInitializationMode()

    def values(self) -> bytes:
        """Every output, bit for bit, in OUTPUTS order (Real: binary64, Integer: int32, Boolean: a byte), as the link carries them."""
        s = self.slave
        got = dict(zip(self._reals, s.getReal(self._reals)))
        got.update(zip(self._integers, s.getInteger(self._integers)))
        got.update(zip(self._booleans, (int(bool(b)) for b in s.getBoolean(self._booleans))))
        return OUTPUT_STRUCT.pack(*(got[vr] for vr, _ in self.outputs))

    def step(self, k: int, row: dict) -> bytes:
        s = self.slave
        s.setReal([self.vr[n] for n in REALS], [row[n] for n in REALS])
        s.setBoolean([self.vr[n] for n in VALID], [row[n] for n in VALID])
        s.doStep(10.0 * k, 10.0)
        self.time = 10.0 * (k + 1)
        return self.values()

    def run(self, rows: list[dict], first: int = 0) -> list[bytes]:
        return [self.step(first + k, row) for k, row in enumerate(rows)]

    def free(self) -> None:
        try:
            self.slave.terminate()
        except FMICallException:
            pass
        self.slave.freeInstance()


def _target_script(folder: Path) -> Path:
    """A stand-in for the frozen target: ``taff-target`` running this interpreter's taff_target."""
    folder.mkdir(parents=True, exist_ok=True)
    script = folder / "taff-target"
    script.write_text(f'#!/bin/sh\nexec "{sys.executable}" -m taff_target "$@"\n', encoding="utf-8")
    script.chmod(0o755)
    return folder


@pytest.fixture(scope="module")
def fmus(built_fmu, tmp_path_factory):
    """{"taff", "link", "own"}: (fmu, unzipped folder) of taff.fmu, the link-only and the own-target standalone FMU."""
    root = tmp_path_factory.mktemp("standalone")
    taff = built_fmu("taff")
    link = build_standalone(taff_fmu=taff, out=root / "link.fmu", frozen_target=None, work_dir=root / "work_link", log=lambda m: None)
    own = build_standalone(taff_fmu=taff, out=root / "own.fmu", frozen_target=_target_script(root / "frozen"),
                           work_dir=root / "work_own", log=lambda m: None)
    return {name: (path, Path(extract(str(path), unzipdir=str(root / f"unzipped_{name}"))))
            for name, path in (("taff", taff), ("link", link), ("own", own))}


@pytest.fixture(scope="module")
def inputs():
    return synthetic_inputs(31)


@pytest.fixture(scope="module")
def reference(fmus, inputs):
    """taff.fmu's outputs after every step, for ``inputs``."""
    unit = Unit(*fmus["taff"])
    unit.initialize()
    out = unit.run(inputs)
    unit.free()
    return out


def _child_pid(unit: Unit) -> int:
    m = re.search(r"started the target .* \(pid (\d+)\)", unit.text())
    assert m, unit.text()
    return int(m.group(1))


def _gone(pid: int) -> bool:
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (FileNotFoundError, ProcessLookupError):
        return True
    return fields[0] in ("Z", "X")


# --------------------------------------------------------------------------- the outputs are taff.fmu's

def test_the_reference_is_not_trivial(reference, inputs):
    """The comparisons below compare something: every kind of output changes over the run (the
    filter converges, the state machines move, a command comes, the safety alarm rises, a
    telecommand is refused)."""
    assert len(reference) == len(inputs) == STEPS and len(set(reference)) > STEPS // 2
    rows = [decode(v) for v in reference]
    for name in ("roe_est_da", "cmd_epoch", "fsm_inplane_state", "fsm_outofplane_state", "cmd_id", "nav_flags", "tc_refused_count",
                 "filter_converged", "safety_alarm"):
        assert len({repr(r[name]) for r in rows}) > 1, f"{name} never changes"


def test_outputs_equal_taff_fmu_bit_for_bit_over_tcp(fmus, inputs, reference, targets):
    target = targets()
    unit = Unit(*fmus["link"])
    unit.initialize(target.address)
    got = unit.run(inputs)
    unit.free()
    differ = [k for k, (a, b) in enumerate(zip(got, reference)) if a != b]
    assert not differ, f"{len(differ)} steps differ, the first {differ[0]}"
    assert f"linked to the target {target.address}" in unit.text()


def test_outputs_equal_taff_fmu_on_its_own_target_and_free_reaps_it(fmus, inputs, reference):
    unit = Unit(*fmus["own"])
    pid = _child_pid(unit)
    assert not _gone(pid)
    unit.initialize()
    got = unit.run(inputs)
    assert got == reference
    unit.free()
    assert _gone(pid), "fmi2FreeInstance left its target running"


def test_reset_gives_a_fresh_instance_on_the_same_target(fmus, inputs, reference):
    unit = Unit(*fmus["own"])
    pid = _child_pid(unit)
    unit.initialize(start={"meas_sigma_r": 30.0})
    unit.run(inputs[:30])
    unit.slave.reset()
    start = next(float(v.default) for v in INTERFACE if v.name == "meas_sigma_r")
    assert start != 30.0 and unit.slave.getReal([unit.vr["meas_sigma_r"]]) == [start], "fmi2Reset kept a value set before it"
    unit.initialize()
    assert unit.run(inputs[:30]) == reference[:30]
    assert _child_pid(unit) == pid and not _gone(pid)
    unit.free()


def test_a_comparison_would_see_a_difference(fmus, inputs, reference, targets):
    """A changed input changes the outputs: the equality above is not blind."""
    target = targets()
    unit = Unit(*fmus["link"])
    unit.initialize(target.address)
    changed = [dict(r) for r in inputs[:40]]
    changed[30]["chaser_nav_r_ecef_x"] += 1.0
    got = unit.run(changed)
    unit.free()
    assert got[:30] == reference[:30] and got[30:] != reference[30:40]


def test_the_flight_softwares_log_reaches_the_host_as_taff_fmus_does(fmus, targets):
    """An out-of-range parameter: the unit's message, category and status, as taff.fmu gives them (EVENT packets)."""
    def messages(name, address=None):
        unit = Unit(*fmus[name])
        try:
            unit.initialize(address, start={"meas_sigma_r": -1.0})
        except FMICallException:
            pass
        unit.slave.freeInstance()
        return [m for m in unit.messages if m[1] != "taffLink"]

    want = messages("taff")
    assert any("meas_sigma_r" in text and status == 3 for status, _, text in want), want
    assert messages("link", targets().address) == want


def test_the_flight_softwares_events_reach_the_host_under_their_category_as_taff_fmus_do(fmus, inputs, targets):
    """The events of 700 steps (a pair's commands among them): the same lines, category taffEvents, as taff.fmu logs them."""
    def events(name, address=None):
        unit = Unit(*fmus[name])
        unit.initialize(address)
        unit.run(inputs[:700])
        unit.free()
        return [m for m in unit.messages if m[1] == "taffEvents"]

    want = events("taff")
    assert any(" COMMAND_ISSUED: " in text for _, _, text in want), want
    assert events("link", targets().address) == want


# --------------------------------------------------------------------------- FMU state across the link

def test_state_get_set_and_serialize_round_trip(fmus, inputs, reference, targets):
    target = targets()
    unit = Unit(*fmus["link"])
    unit.initialize(target.address)
    k0, n = 600, 60  # across the first command (587) and the alarm (620)
    assert unit.run(inputs[:k0]) == reference[:k0]
    s = unit.slave
    state = s.getFMUstate()
    blob = s.serializeFMUstate(state)
    first = unit.run(inputs[k0:k0 + n], k0)
    assert first == reference[k0:k0 + n]
    s.setFMUstate(state)
    assert unit.values() == reference[k0 - 1], "fmi2SetFMUstate did not bring the outputs back"
    assert unit.run(inputs[k0:k0 + n], k0) == first
    copy = s.deSerializeFMUstate(blob)
    s.setFMUstate(copy)
    assert unit.run(inputs[k0:k0 + n], k0) == first
    s.freeFMUstate(copy)
    s.freeFMUstate(state)
    unit.free()


def test_a_state_serialized_by_taff_fmu_continues_in_the_standalone_fmu(fmus, inputs, reference, targets):
    """The serialized state is the unit's data-only format: the same bytes as taff.fmu's."""
    taff = Unit(*fmus["taff"])
    taff.initialize()
    k0 = 580
    taff.run(inputs[:k0])
    blob = taff.slave.serializeFMUstate(taff.slave.getFMUstate())
    taff.free()
    target = targets()
    unit = Unit(*fmus["link"])
    unit.initialize(target.address)
    unit.slave.setFMUstate(unit.slave.deSerializeFMUstate(blob))
    assert unit.run(inputs[k0:k0 + 30], k0) == reference[k0:k0 + 30]
    with pytest.raises(FMICallException):
        unit.slave.setFMUstate(unit.slave.deSerializeFMUstate(blob[:-7] + b"garbage"))
    assert "FMU state refused" in unit.text()
    assert unit.run(inputs[k0 + 30:k0 + 35], k0 + 30) == reference[k0 + 30:k0 + 35], "a refused state changed the instance"
    unit.free()


# --------------------------------------------------------------------------- two instances

def test_two_instances_in_one_process_are_independent(fmus, inputs, reference):
    other_inputs = synthetic_inputs(7, 120)
    solo = Unit(*fmus["taff"], name="solo")
    solo.initialize(start={"tc_inplane_enabled": False, "meas_sigma_r": 30.0})
    other_reference = solo.run(other_inputs)
    solo.free()
    a, b = Unit(*fmus["own"], name="a"), Unit(*fmus["own"], name="b")
    assert _child_pid(a) != _child_pid(b)
    a.initialize()
    b.initialize(start={"tc_inplane_enabled": False, "meas_sigma_r": 30.0})
    got_a, got_b = [], []
    for k, (ra, rb) in enumerate(zip(inputs, other_inputs)):
        got_a.append(a.step(k, ra))
        got_b.append(b.step(k, rb))
    assert got_a == reference[:len(got_a)]
    assert got_b == other_reference
    assert got_a != got_b
    a.free()
    b.free()


def test_two_instances_on_two_threads_at_once_are_independent(fmus, inputs, reference):
    """Instantiated, initialised and stepped concurrently (ctypes lets go of the GIL in every FMI call)."""
    other_inputs = synthetic_inputs(7, 120)
    solo = Unit(*fmus["taff"], name="solo")
    solo.initialize(start={"tc_inplane_enabled": False})
    other_reference = solo.run(other_inputs)
    solo.free()
    results: dict[str, list[bytes]] = {}
    errors: list[BaseException] = []
    barrier = threading.Barrier(2)

    def work(name, rows, start):
        try:
            barrier.wait(10)
            unit = Unit(*fmus["own"], name=name)
            unit.initialize(start=start)
            results[name] = unit.run(rows)
            unit.free()
        except BaseException as exc:  # noqa: BLE001 - reported below
            errors.append(exc)

    threads = [threading.Thread(target=work, args=("a", inputs[:120], None)),
               threading.Thread(target=work, args=("b", other_inputs, {"tc_inplane_enabled": False}))]
    for t in threads:
        t.start()
    for t in threads:
        t.join(120)
    assert not errors, errors
    assert results["a"] == reference[:120] and results["b"] == other_reference


# --------------------------------------------------------------------------- a lost link

def _assert_one_lost_line(unit: Unit, address: str, call: str, t: float, why: str) -> None:
    lines = [m for status, cat, m in unit.messages if status >= 3 and cat == "taffLink"]
    assert len(lines) == 1, lines
    line = lines[0]
    assert address in line and call in line and f"t = {t:.17g} s" in line and why in line, line


def test_a_killed_target_is_fmi2error_naming_the_address(fmus, inputs, reference, targets):
    target = targets()
    unit = Unit(*fmus["link"])
    unit.initialize(target.address)
    assert unit.run(inputs[:20]) == reference[:20]
    target.proc.kill()
    target.proc.wait()
    t0 = time.monotonic()
    with pytest.raises(FMICallException):
        unit.step(20, inputs[20])
    assert time.monotonic() - t0 < LOST_WITHIN_S
    _assert_one_lost_line(unit, target.address, "fmi2DoStep", 200.0, "")
    for call in (lambda: unit.step(21, inputs[21]), unit.slave.getFMUstate, lambda: unit.slave.getReal([0]), unit.slave.terminate,
                 unit.slave.reset):
        with pytest.raises(FMICallException):
            call()
    unit.slave.freeInstance()


def _wait_stopped(pid: int) -> None:
    """Until every thread of ``pid`` has stopped (SIGSTOP takes effect asynchronously, thread by thread)."""
    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline:
        states = {Path(f"/proc/{pid}/task/{t}/stat").read_text().rsplit(")", 1)[1].split()[0] for t in os.listdir(f"/proc/{pid}/task")}
        if states == {"T"}:
            return
        time.sleep(0.001)
    raise AssertionError(f"process {pid} did not stop")


def test_a_silent_target_is_fmi2error_after_the_link_timeout(fmus, inputs, targets, monkeypatch):
    monkeypatch.setenv("TAFF_LINK_TIMEOUT_S", "0.5")
    target = targets()
    unit = Unit(*fmus["link"])
    unit.initialize(target.address)
    unit.run(inputs[:5])
    os.kill(target.proc.pid, signal.SIGSTOP)
    try:
        _wait_stopped(target.proc.pid)
        t0 = time.monotonic()
        with pytest.raises(FMICallException):
            unit.step(5, inputs[5])
        assert 0.4 < time.monotonic() - t0 < LOST_WITHIN_S
    finally:
        os.kill(target.proc.pid, signal.SIGCONT)
    _assert_one_lost_line(unit, target.address, "fmi2DoStep", 50.0, "no answer within 0.5 s")
    unit.slave.freeInstance()


def test_a_bad_address_or_none_fails_at_initialization_with_a_message(fmus, tmp_path):
    with socket.socket() as s:  # a port nobody serves
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    unit = Unit(*fmus["link"])
    with pytest.raises(FMICallException):
        unit.initialize(f"127.0.0.1:{port}")
    assert f"target tcp://127.0.0.1:{port}: cannot connect: Connection refused" in unit.text()
    unit.slave.freeInstance()
    unit = Unit(*fmus["link"])
    with pytest.raises(FMICallException):
        unit.initialize()
    assert "carries no target of its own" in unit.text() and "target_address" in unit.text()
    unit.slave.freeInstance()


def test_its_own_target_killed_is_fmi2error_naming_it_and_the_signal(fmus, inputs, reference):
    unit = Unit(*fmus["own"])
    pid = _child_pid(unit)
    unit.initialize()
    assert unit.run(inputs[:10]) == reference[:10]
    os.kill(pid, signal.SIGKILL)
    t0 = time.monotonic()
    with pytest.raises(FMICallException):
        unit.step(10, inputs[10])
    assert time.monotonic() - t0 < LOST_WITHIN_S
    _assert_one_lost_line(unit, f"resources/target/taff-target (pid {pid}", "fmi2DoStep", 100.0, "(the target was killed by signal 9)")
    with pytest.raises(FMICallException):
        unit.step(11, inputs[11])
    unit.slave.freeInstance()


def test_target_address_set_stops_its_own_target_and_uses_the_address(fmus, inputs, reference, targets):
    target = targets()
    unit = Unit(*fmus["own"])
    pid = _child_pid(unit)
    unit.initialize(target.address)
    assert _gone(pid), "its own target still runs"
    assert f"linked to the target {target.address}" in unit.text()
    assert unit.run(inputs[:20]) == reference[:20]
    with pytest.raises(FMICallException):  # fixed once the values went to the target
        unit.slave.setString([unit.vr[ADDRESS_VARIABLE]], ["127.0.0.1:1"])
    unit.free()


def test_its_own_target_exits_when_the_host_is_killed(fmus, tmp_path):
    fmu, unzipped = fmus["own"]
    host = textwrap.dedent(f"""
        import sys, time
        sys.path.insert(0, {str(Path(__file__).parent)!r})
        from test_standalone_fmu import Unit, synthetic_inputs
        from pathlib import Path
        unit = Unit(Path({str(fmu)!r}), Path({str(unzipped)!r}))
        unit.initialize()
        unit.run(synthetic_inputs(3, 5))
        print(unit.text(), flush=True)
        print("ready", flush=True)
        time.sleep(60)
    """)
    proc = subprocess.Popen([sys.executable, "-c", host], cwd=REPO, stdout=subprocess.PIPE, text=True)
    try:
        out = ""
        for line in proc.stdout:
            out += line
            if line.strip() == "ready":
                break
        m = re.search(r"started the target .* \(pid (\d+)\)", out)
        assert m, out
        pid = int(m.group(1))
        assert not _gone(pid)
    finally:
        proc.kill()
        proc.wait()
    deadline = time.monotonic() + LOST_WITHIN_S
    while not _gone(pid) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert _gone(pid), "the FMU's target outlived its host"


# --------------------------------------------------------------------------- authentication, builds

def test_a_token_protected_target_needs_the_token(fmus, inputs, reference, targets, tmp_path, monkeypatch):
    token = tmp_path / "token"
    token.write_bytes(b"  correct horse battery staple\n")
    target = targets("--token-file", str(token))
    monkeypatch.delenv("TAFF_TARGET_TOKEN_FILE", raising=False)
    unit = Unit(*fmus["link"])
    with pytest.raises(FMICallException):
        unit.initialize(target.address)
    assert "requires a token" in unit.text() and "TAFF_TARGET_TOKEN_FILE" in unit.text()
    unit.slave.freeInstance()

    wrong = tmp_path / "wrong"
    wrong.write_bytes(b"correct horse battery stapler")
    monkeypatch.setenv("TAFF_TARGET_TOKEN_FILE", str(wrong))
    unit = Unit(*fmus["link"])
    with pytest.raises(FMICallException):
        unit.initialize(target.address)
    assert "refused the connection: not authenticated" in unit.text()
    unit.slave.freeInstance()

    monkeypatch.setenv("TAFF_TARGET_TOKEN_FILE", str(token))
    unit = Unit(*fmus["link"])
    unit.initialize(target.address)
    assert unit.run(inputs[:10]) == reference[:10]
    unit.free()


def test_a_target_of_another_build_is_refused_naming_both(fmus):
    """A fake target greeting with another interface digest (taff_target's own framing and encodings)."""
    from taff_target import messages as msg
    from taff_target.layout import APID_IN, APID_OUT, GREETING
    from taff_target.packets import PacketLink, PacketType

    server = socket.create_server(("127.0.0.1", 0))
    port = server.getsockname()[1]

    def serve():
        conn, _ = server.accept()
        link = PacketLink(conn, sends=PacketType.TM, apids_in=(APID_IN,))
        link.send(APID_OUT, msg.greeting(GREETING, bytes(range(32)), bytes(16), False, "taff-cosim 9.9, interface 000102030405"))
        time.sleep(1.0)
        link.close()

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    unit = Unit(*fmus["link"])
    with pytest.raises(FMICallException):
        unit.initialize(f"127.0.0.1:{port}")
    text = unit.text()
    assert "another build: target 'taff-cosim 9.9, interface 000102030405' (protocol 1, interface 000102030405)" in text, text
    assert f"this FMU '{MODEL_IDENTIFIER} FMU (taff-cosim" in text
    unit.slave.freeInstance()
    thread.join(5)
    server.close()


class FakeTarget:
    """A target in a thread, speaking the link with taff_target's own framing and encodings, that
    answers GET_STATE with ``state`` (segmented when long), keeps what SET_STATE sends and answers
    it with distinct values, sends an EVENT before each reply; ``bad_count``: its GET_STATE reply
    carries a wrong sequence count."""

    def __init__(self, state: bytes, *, bad_count: bool = False):
        self.state, self.bad_count, self.received = state, bad_count, []
        self.server = socket.create_server(("127.0.0.1", 0))
        self.address = "127.0.0.1:%d" % self.server.getsockname()[1]
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    @staticmethod
    def values() -> list:
        """Every variable's value in block order (PARAMETERS, INPUTS, OUTPUTS): distinct, by value reference."""
        from taff_target.layout import BLOCKS

        return [float(vr) + 0.5 if v.type == "Real" else vr if v.type == "Integer" else vr % 2
                for b in BLOCKS for vr, v in zip(b.value_references, b.variables)]

    def _serve(self):
        from taff_target.packets import LinkLost

        try:
            self._session()
        except LinkLost:  # the FMU left (a test of a broken link)
            pass
        finally:
            self.server.close()

    def _session(self):
        from taff_target import messages as msg
        from taff_target.layout import (APID_EVENTS, APID_IN, APID_OUT, FREE, GET_STATE, GREETING, INSTANTIATE, INTERFACE_DIGEST,
                                        REPLY, SET_STATE, HELLO)
        from taff_target.packets import PacketLink, PacketType

        conn, _ = self.server.accept()
        link = PacketLink(conn, sends=PacketType.TM, apids_in=(APID_IN,))
        link.send(APID_OUT, msg.greeting(GREETING, INTERFACE_DIGEST, bytes(16), False, "fake"))
        replies = 1
        while True:
            _, data = link.receive()
            code = data[0]
            if code == FREE:
                break
            link.send(APID_EVENTS, msg.EVENT.pack(0x90, 1) + msg.text("logStatusWarning") + msg.text(f"fake target: request 0x{code:02X}"))
            if code == HELLO:
                reply = msg.status_reply(HELLO | REPLY, 0, msg.text(""))
            elif code == INSTANTIATE:
                reply = msg.status_reply(INSTANTIATE | REPLY, 0)
            elif code == GET_STATE:
                reply = msg.status_reply(GET_STATE | REPLY, 0, msg.blob(self.state))
            elif code == SET_STATE:
                self.received.append(msg.Reader(data).blob())
                reply = msg.ALL_VALUES.pack(SET_STATE | REPLY, 1, *self.values())
            if code == GET_STATE and self.bad_count:  # a well-formed packet with sequence count replies + 5
                link.send_raw(struct.pack(">HHH", APID_OUT, 0xC000 | (replies + 5), len(reply) - 1) + reply)
            else:
                link.send(APID_OUT, reply)
            replies += 1
        link.close()


def test_long_states_travel_segmented_both_ways_and_set_state_brings_every_value(fmus):
    state = bytes((i * 7 + i // 251) % 256 for i in range(200_000))  # > 65536: three segments and a last
    fake = FakeTarget(state)
    unit = Unit(*fmus["link"])
    s = unit.slave
    s.setString([unit.vr[ADDRESS_VARIABLE]], [fake.address])
    got = s.getFMUstate()  # links first (before initialisation)
    assert bytes(s.serializeFMUstate(got)) == state
    other = state[::-1]
    status = s.fmi2SetFMUstate(s.component, s.deSerializeFMUstate(other))
    assert status == 1, "the reply's status (Warning) is the call's"
    assert fake.received == [other]
    from taff_target.layout import BLOCKS

    vrs = [vr for b in BLOCKS for vr in b.value_references]
    kinds = {vr: v.type for vr, v in enumerate(INTERFACE)}
    read = [s.getReal([vr])[0] if kinds[vr] == "Real" else s.getInteger([vr])[0] if kinds[vr] == "Integer" else int(s.getBoolean([vr])[0])
            for vr in vrs]
    assert read == FakeTarget.values()
    events = [m for st, cat, m in unit.messages if cat == "logStatusWarning"]
    assert events == [f"fake target: request 0x{c:02X}" for c in (1, 2, 7, 8)], unit.messages
    s.freeInstance()
    fake.thread.join(5)
    assert not fake.thread.is_alive()


def test_a_reply_out_of_sequence_breaks_the_link_with_a_message(fmus):
    fake = FakeTarget(b"state", bad_count=True)
    unit = Unit(*fmus["link"])
    unit.slave.setString([unit.vr[ADDRESS_VARIABLE]], [fake.address])
    with pytest.raises(FMICallException):
        unit.slave.getFMUstate()
    _assert_one_lost_line(unit, f"tcp://{fake.address}", "fmi2GetFMUstate", 0.0, "unreadable reply: sequence count 8 on APID 0x101, expected 3")
    unit.slave.freeInstance()


# --------------------------------------------------------------------------- the FMU as a file

def test_the_fmu_validates_and_has_taff_fmus_variables(fmus):
    taff, link, own = (fmus[n][0] for n in ("taff", "link", "own"))
    assert validate_fmu(link) == [] and validate_fmu(own) == []
    base, md = read_model_description(str(taff)), read_model_description(str(link))
    assert md.coSimulation.modelIdentifier == MODEL_IDENTIFIER and md.guid != base.guid
    assert not md.coSimulation.needsExecutionTool and md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
    same = lambda v: (v.name, v.valueReference, v.type, v.causality, v.variability, v.initial, v.start, v.unit, v.min, v.max)
    assert [same(v) for v in md.modelVariables[:-1]] == [same(v) for v in base.modelVariables]
    last = md.modelVariables[-1]
    assert (last.name, last.valueReference, last.type, last.causality, last.start) == (ADDRESS_VARIABLE, len(INTERFACE), "String", "parameter", "")
    deps = lambda m: [(u.variable.name, [d.name for d in (u.dependencies or [])]) for u in m.initialUnknowns]
    assert deps(md) == deps(base) and [o.variable.name for o in md.outputs] == [o.variable.name for o in base.outputs]
    assert "taffLink" in zipfile.ZipFile(link).read("modelDescription.xml").decode()
    with zipfile.ZipFile(own) as zf:
        assert "resources/target/taff-target" in zf.namelist()
    with zipfile.ZipFile(link) as zf:
        assert not any(n.startswith("resources/target/") for n in zf.namelist())


def test_the_binary_links_libc_only_and_exports_only_fmi2(fmus, tmp_path):
    binary = fmus["link"][1] / "binaries" / "linux64" / f"{MODEL_IDENTIFIER}.so"
    readelf = subprocess.run(["readelf", "-d", str(binary)], capture_output=True, text=True, check=True).stdout
    needed = re.findall(r"\(NEEDED\).*\[(.+)\]", readelf)
    assert needed == ["libc.so.6"], needed
    nm = subprocess.run(["nm", "-D", "--defined-only", str(binary)], capture_output=True, text=True, check=True).stdout
    exported = {line.split()[-1] for line in nm.splitlines() if line.split()[1] in "TDBRW"}
    assert exported and all(name.startswith("fmi2") for name in exported), sorted(exported)
    assert {"fmi2Instantiate", "fmi2DoStep", "fmi2GetFMUstate", "fmi2DeSerializeFMUstate", "fmi2FreeInstance"} <= exported
    assert b"libpython" not in binary.read_bytes()


def test_sha256_and_hmac_equal_pythons(tmp_path):
    program = tmp_path / "sha.c"
    program.write_text(textwrap.dedent("""
        #include <stdio.h>
        #include "taff_sha256.c"
        static unsigned char key[300], msg[300];
        int main(void) {
            unsigned char mac[32], digest[32];
            for (int kn = 0; kn < 300; kn += 13) for (int mn = 0; mn < 300; mn += 7) {
                for (int i = 0; i < kn; i++) key[i] = (unsigned char)(i * 31 + kn);
                for (int i = 0; i < mn; i++) msg[i] = (unsigned char)(i * 17 + mn + 1);
                taff_hmac_sha256(key, (size_t)kn, msg, (size_t)mn, mac);
                taff_sha256(msg, (size_t)mn, digest);
                printf("%d %d ", kn, mn);
                for (int i = 0; i < 32; i++) printf("%02x", mac[i]);
                printf(" ");
                for (int i = 0; i < 32; i++) printf("%02x", digest[i]);
                printf("\\n");
            }
            return 0;
        }
    """))
    exe = tmp_path / "sha"
    cc = native_loader.find_c_compiler()
    subprocess.run([*cc, "-std=c11", "-O2", "-Wall", "-Wextra", "-Wno-unused-function", f"-I{SOURCE.parent}", "-o", str(exe), str(program)],
                   check=True, capture_output=True)
    lines = subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout.splitlines()
    assert len(lines) == len(range(0, 300, 13)) * len(range(0, 300, 7))
    for line in lines:
        kn, mn, mac, digest = line.split()
        key = bytes((i * 31 + int(kn)) % 256 for i in range(int(kn)))
        msg = bytes((i * 17 + int(mn) + 1) % 256 for i in range(int(mn)))
        assert mac == hmac.new(key, msg, hashlib.sha256).hexdigest(), (kn, mn)
        assert digest == hashlib.sha256(msg).hexdigest(), (kn, mn)


# --------------------------------------------------------------------------- the C example host, without Python

def _c_host_outputs(fmu: Path, unzipped: Path, inputs: list[dict], work: Path, *, address: str | None = None,
                    hidden: bool) -> list[list[str]]:
    """The C example host's outputs (one row of text per step) driving ``fmu`` with ``inputs``, its
    start values as in :meth:`Unit.initialize` (set in initialization mode); run where no Python is
    visible when ``hidden`` (tests/hostless.py), else in an empty environment."""
    import hostless

    md = read_model_description(str(fmu))
    host = work / "fmi2_c_host"
    subprocess.run([*native_loader.find_c_compiler(), "-std=c11", "-O2", "-o", str(host), str(C_HOST_SOURCE), "-ldl"], check=True,
                   capture_output=True)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    kinds = {v.name: v.type.lower() for v in md.modelVariables}
    plan = [f"fmu {unzipped} {MODEL_IDENTIFIER} {md.guid}", f"step 10.0 {len(inputs)}",
            *([f"set string {vr[ADDRESS_VARIABLE]} {address}"] if address else []), *(f"set boolean {vr[n]} 1" for n in START),
            *(f"input real {vr[n]}" for n in REALS), *(f"input boolean {vr[n]}" for n in VALID),
            *(f"output {kinds[n]} {vr[n]}" for n in OUTPUTS.names)]
    (work / "plan.txt").write_text("\n".join(plan) + "\n")
    (work / "inputs.txt").write_text("".join(" ".join([*(repr(r[n]) for n in REALS), *(str(int(r[n])) for n in VALID)]) + "\n"
                                             for r in inputs))
    argv = [str(host), str(work / "plan.txt"), str(work / "inputs.txt"), str(work / "outputs.txt")]
    if hidden:
        assert hostless.no_python_visible(keep=[work, unzipped]) == []
        argv = hostless.python_free_command(argv, keep=[work, unzipped])
    proc = subprocess.run(argv, env={"PATH": "/usr/bin:/bin"}, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return [line.split()[1:] for line in (work / "outputs.txt").read_text().splitlines()]


def _assert_rows_equal(rows: list[list[str]], reference: list[bytes]) -> None:
    """The C host's text rows (reals as %.17g: exact) against Unit.values() bytes."""
    assert len(rows) == len(reference)
    for k, (row, want) in enumerate(zip(rows, reference)):
        for (name, expected), text in zip(decode(want).items(), row, strict=True):
            got = float(text) if isinstance(expected, float) else int(text)
            assert got == expected or (math.isnan(got) and math.isnan(expected)), (k, name, text, expected)


def test_the_c_example_host_runs_it_where_no_python_is_visible(fmus, inputs, reference, targets, tmp_path):
    """The link-only FMU in the C host, Python hidden; the target (Python) outside, over TCP."""
    import hostless

    target = targets()
    steps = 60
    rows = _c_host_outputs(*fmus["link"], inputs[:steps], tmp_path, address=target.address, hidden=hostless.available())
    _assert_rows_equal(rows, reference[:steps])
    if not hostless.available():
        pytest.skip("ran with an empty environment only: no unprivileged user namespaces (unshare -rm) here to hide Python")


@pytest.fixture(scope="module")
def frozen_fmu(built_fmu, tmp_path_factory):
    """The standalone FMU with the target frozen by master/fmutools/freeze.py (PyInstaller), unzipped."""
    import importlib.util

    if importlib.util.find_spec("PyInstaller") is None:
        pytest.fail('no PyInstaller: pip install -e ".[test]" (or ".[standalone]") installs it', pytrace=False)
    from master.fmutools.freeze import freeze_target, launcher_script

    root = tmp_path_factory.mktemp("frozen")
    folder = freeze_target(launcher_script("taff_target", root / "work"), root / "dist", work_dir=root / "work", log=lambda m: None)
    fmu = build_standalone(taff_fmu=built_fmu("taff"), out=root / "frozen.fmu", frozen_target=folder, work_dir=root / "build",
                           log=lambda m: None)
    return fmu, Path(extract(str(fmu), unzipdir=str(root / "unzipped")))


@pytest.mark.closedloop  # the slower tier: PyInstaller freezes the target (15 to 25 s)
def test_with_its_frozen_target_it_runs_in_the_c_host_where_no_python_is_visible(frozen_fmu, inputs, reference, tmp_path):
    """The whole standalone FMU, target included, with no Python of the machine visible: taff.fmu's outputs."""
    import hostless

    if not hostless.available():
        pytest.skip("no unprivileged user namespaces (unshare -rm) here to hide Python")
    _assert_rows_equal(_c_host_outputs(*frozen_fmu, inputs, tmp_path, hidden=True), reference)


@pytest.mark.closedloop  # PyInstaller freezes the target; libcosim runs 200 steps of the three units
def test_libcosimc_and_libcosimpy_run_the_ssp_export_with_it_in_taffs_place_as_with_taff_fmu(frozen_fmu, built_fmu, tmp_path):
    """libcosim's C library, and libcosimpy, run the testbed exported by taff export-ssp with the
    standalone FMU (its own frozen target) in taff's place: after 200 steps every taff output equals
    that of the same SSP with fmus/taff.fmu in libcosimc, bit for bit, and no target process is left
    behind.  (The orbit and gnss FMUs of the SSP are pythonfmu's: the host needs Python for them,
    so this runs in an empty environment rather than with Python hidden; the standalone FMU alone
    runs with Python hidden in the C host, above.)"""
    import importlib.util
    import json

    from master.experiment.connections import UNIT_ORDER
    from master.experiment.plan import RunPlan
    from master.experiment.scenario import load_scenario
    from master.export.ssp import export_ssp

    spec = importlib.util.find_spec("libcosimpy")
    lib = Path(spec.origin).parent / "libcosimc" / "libcosimc.so"
    host = tmp_path / "ssp_host"
    subprocess.run(["cc", "-O2", "-o", str(host), str(Path(__file__).with_name("native") / "libcosim_ssp_host.c"), f"-L{lib.parent}",
                    f"-l:{lib.name}", f"-Wl,-rpath,{lib.parent}", "-lm"], check=True)
    plan = RunPlan.from_scenario(load_scenario("tandemx_n3"))
    wanted = [f"taff:{v.name}" for v in OUTPUTS.variables]
    values = {}
    for kind, taff in (("standalone", frozen_fmu[0]), ("taff.fmu", built_fmu("taff"))):
        paths = {**{u: built_fmu(u) for u in UNIT_ORDER}, "taff": taff}
        ssp = export_ssp(plan, tmp_path / f"{kind}.ssp", fmu_paths=paths)
        run = subprocess.run([str(host), str(ssp), "200", *wanted], capture_output=True, text=True, timeout=600,
                             env={"PATH": "/usr/bin:/bin", **{k: os.environ[k] for k in ("OPENBLAS_CORETYPE",) if k in os.environ}})
        assert run.returncode == 0, run.stderr[-3000:]
        values[kind] = json.loads(run.stdout.strip().splitlines()[-1])["values"]
    assert values["standalone"] == values["taff.fmu"]
    assert not math.isnan(values["standalone"]["taff:roe_est_da"])
    # and libcosimpy (Python) on the same SSP
    py = subprocess.run([sys.executable, str(Path(__file__).with_name("libcosim_ssp_host.py")), str(tmp_path / "standalone.ssp"), "200",
                         *wanted], cwd=tmp_path, capture_output=True, text=True, timeout=600,
                        env={k: v for k, v in os.environ.items() if k != "PYTHONPATH"})
    assert py.returncode == 0, py.stderr[-3000:]
    assert json.loads(py.stdout.strip().splitlines()[-1])["values"] == values["taff.fmu"]
    left = subprocess.run(["pgrep", "-a", "-x", "taff-target"], capture_output=True, text=True).stdout
    assert not left.strip(), left
