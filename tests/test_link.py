"""The hardware-in-the-loop link in this process: layouts, CCSDS framing, the target's session and
handshake, real-time pacing and the link faults (docs/hil.md).

- the payload layouts cover the taff interface, variable by variable in value-reference order;
- what this end sends is a Space Packet that spacepackets parses back field by field; segmented
  messages join; a packet that breaks the framing is refused with its reason;
- the target refuses another build naming both, a client without the token or with a wrong one,
  malformed requests (answered REFUSED while the session goes on), and survives a garbage client;
- outputs and FMU state through the target equal the in-process slave's bit for bit;
- pacing: absolute deadlines on the clock given, misses counted, the stop policy;
- the link faults: late replies held back by whole steps, lost replies, their checkpoint state.
"""

from __future__ import annotations

import json
import math
import re
import socket
import struct
import threading
import time

import numpy as np
import pytest
from spacepackets.ccsds.spacepacket import PacketType, SequenceFlags, SpacePacketHeader

from master.engine.hooks import HOOKS_STATE, TaffHooks, unit_hooks
from master.engine.realtime import DeadlinesMissed, Pacer
from master.experiment.faults import Fault
from taff_fmu.interface import INTERFACE
from taff_fmu.taff_slave import Taff
from taff_target import layout, messages as msg
from taff_target.client import LinkLost, TargetClient, TargetRefused
from taff_target.packets import PacketLink, PacketRefused
from taff_target import server

pytestmark = pytest.mark.unit


def _pair():
    a, b = socket.socketpair()
    client = PacketLink(a, sends=PacketType.TC, apids_in=(layout.APID_OUT, layout.APID_EVENTS))
    target = PacketLink(b, sends=PacketType.TM, apids_in=(layout.APID_IN,))
    return client, target


# -- layouts ---------------------------------------------------------------------------------------
def test_blocks_hold_every_variable_once_in_value_reference_order():
    listed = sorted((vr, v.name) for b in layout.BLOCKS for vr, v in zip(b.value_references, b.variables))
    assert listed == [(vr, v.name) for vr, v in enumerate(INTERFACE)]
    for b in layout.BLOCKS:
        assert list(b.value_references) == sorted(b.value_references)
        assert b.size == sum({"Real": 8, "Integer": 4, "Boolean": 1}[v.type] for v in b.variables)
    assert layout.request_size(layout.STEP) == 1 + 16 + layout.INPUTS.size


def test_c_header_and_packet_table_name_every_variable_and_the_digest():
    header, table = layout.c_header(), layout.packet_table()
    for v in INTERFACE:
        assert f'"{v.name}"' in header and f"`{v.name}`" in table
    assert ", ".join(f"0x{b:02x}" for b in layout.INTERFACE_DIGEST) in header
    assert layout.INTERFACE_DIGEST.hex() in table


# -- framing ---------------------------------------------------------------------------------------
def test_packets_are_space_packets_spacepackets_reads_back():
    client, _ = _pair()
    wire = client.packets(layout.APID_IN, b"\x04" + bytes(99)) + client.packets(layout.APID_IN, b"\x05")
    first, second = SpacePacketHeader.unpack(wire[:6]), SpacePacketHeader.unpack(wire[106:112])
    assert (first.packet_type, first.apid, first.seq_count, first.seq_flags, first.data_len, first.sec_header_flag) == (
        PacketType.TC, layout.APID_IN, 0, SequenceFlags.UNSEGMENTED, 99, False)
    assert (second.seq_count, second.data_len) == (1, 0)


def test_a_long_message_travels_segmented_and_joins():
    client, target = _pair()
    message = bytes(range(256)) * 600  # 153600 bytes: three packets
    wire = client.packets(layout.APID_IN, message)
    flags = []
    at = 0
    while at < len(wire):
        h = SpacePacketHeader.unpack(wire[at:at + 6])
        flags.append(h.seq_flags)
        at += 6 + h.data_len + 1
    assert flags == [SequenceFlags.FIRST_SEGMENT, SequenceFlags.CONTINUATION_SEGMENT, SequenceFlags.LAST_SEGMENT]
    threading.Thread(target=client.send_raw, args=(wire,), daemon=True).start()
    assert target.receive() == (layout.APID_IN, message)


def _raw_header(version=0, ptype=1, sec=0, apid=layout.APID_IN, flags=3, count=0, length=1):
    return struct.pack(">HHH", (version << 13) | (ptype << 12) | (sec << 11) | apid, (flags << 14) | count, length - 1)


@pytest.mark.parametrize("header, reason", [
    (_raw_header(version=1), "packet version 1"),
    (_raw_header(ptype=0), "packet type TM"),
    (_raw_header(sec=1), "secondary header"),
    (_raw_header(apid=0x7FF), "APID 0x7FF"),
    (_raw_header(count=5), "sequence count 5"),
    (_raw_header(flags=0), "without a first segment"),
], ids=["version", "type", "secondary-header", "apid", "sequence-count", "segment"])
def test_a_packet_that_breaks_the_framing_is_refused_with_its_reason(header, reason):
    client, target = _pair()
    client.send_raw(header + b"\x01")
    with pytest.raises(PacketRefused, match=reason):
        target.receive()


def test_an_oversized_message_is_refused_and_a_cut_packet_is_a_lost_link():
    client, target = _pair()
    target.max_message = 70000
    threading.Thread(target=client.send, args=(layout.APID_IN, bytes(140000)), daemon=True).start()
    with pytest.raises(PacketRefused, match="oversized"):
        target.receive()
    client, target = _pair()
    client.send_raw(_raw_header(length=100) + bytes(10))
    client.close()
    with pytest.raises(LinkLost, match="mid-packet"):
        target.receive()


# -- the target's session ----------------------------------------------------------------------------
@pytest.fixture()
def target_address():
    """A target serving in a thread of this process, on a free loopback port (token: ``secret``)."""
    def start(token=None):
        srv = server.listen("127.0.0.1", 0)
        threading.Thread(target=server.serve_forever, args=(srv, token), kwargs={"idle_timeout_s": 30.0}, daemon=True).start()
        host, port = srv.getsockname()
        return f"{host}:{port}"
    return start


def _defaults(block):
    return [v.py_type(v.default) for v in block.variables]


def _inputs_at(k: int) -> list:
    """Plausible inputs of step k: a leader and a chaser 200 m apart on a circular 7000 km orbit."""
    values = dict(zip(layout.INPUTS.names, _defaults(layout.INPUTS)))
    n = math.sqrt(3.986004418e14 / 7.0e6 ** 3)
    for who, shift in (("leader", 0.0), ("chaser", 200.0 / 7.0e6)):
        u = n * 10.0 * k + shift
        r = (7.0e6 * math.cos(u), 7.0e6 * math.sin(u) * 0.1, 7.0e6 * math.sin(u))
        v = (-7.0e6 * n * math.sin(u), 7.0e6 * n * math.cos(u) * 0.1, 7.0e6 * n * math.cos(u))
        for axis, x, dx in zip("xyz", r, v):
            values[f"{who}_nav_r_ecef_{axis}"], values[f"{who}_nav_v_ecef_{axis}"] = x, dx
        values[f"{who}_nav_valid"] = True
    values["tc_inplane_enabled"] = True
    return [values[n] for n in layout.INPUTS.names]


def test_outputs_and_state_through_the_target_equal_the_in_process_slave_bit_for_bit(target_address):
    local = Taff(instance_name="taff")
    local.setup_experiment(0.0, None, None)
    local.enter_initialization_mode()
    server._INPUTS.set(local, _inputs_at(0))
    local.exit_initialization_mode()
    client = TargetClient(target_address())
    assert client.instantiate("taff") == 0
    status, outputs = client.initialize(0.0, None, _defaults(layout.PARAMETERS), _inputs_at(0))
    assert status == 0 and struct.pack(layout.OUTPUTS.format, *outputs) == struct.pack(layout.OUTPUTS.format, *server._OUTPUTS.get(local))
    saved, after = None, []
    for k in range(120):
        if k == 60:
            status, saved = client.get_state()
            assert status == 0 and saved == local._fmu_state_to_bytes(local._get_fmu_state())
        server._INPUTS.set(local, _inputs_at(k + 1))
        assert local.do_step(10.0 * k, 10.0)
        status, cpu_ns, outputs = client.step(10.0 * k, 10.0, _inputs_at(k + 1))
        assert status == 0 and cpu_ns > 0
        assert struct.pack(layout.OUTPUTS.format, *outputs) == struct.pack(layout.OUTPUTS.format, *server._OUTPUTS.get(local)), k
        if 60 <= k < 80:
            after.append(outputs)
    status, _params, _inputs, _outputs = client.set_state(saved)
    assert status == 0
    again = [client.step(10.0 * k, 10.0, _inputs_at(k + 1))[2] for k in range(60, 80)]
    assert struct.pack(">" + layout.OUTPUTS.format[1:] * 20, *sum(again, ())) == \
        struct.pack(">" + layout.OUTPUTS.format[1:] * 20, *sum(after, ()))
    assert client.set_state(b"not a state")[0] == 3 and "refused" in client.events[-1][2]
    client.free()


def test_another_build_is_refused_naming_both(target_address, monkeypatch):
    address = target_address()
    monkeypatch.setattr("taff_target.client.INTERFACE_DIGEST", bytes(32))
    with pytest.raises(TargetRefused, match=r"another build: target 'taff-cosim .*this client 'taff-cosim .* interface 000000000000\)"):
        TargetClient(address)


def test_a_token_target_refuses_a_client_without_it_or_with_another(target_address, tmp_path):
    address = target_address(token=b"secret")
    with pytest.raises(TargetRefused, match="requires a token"):
        TargetClient(address)
    wrong, right = tmp_path / "wrong", tmp_path / "right"
    wrong.write_text("guess\n")
    right.write_text("secret\n")
    with pytest.raises(TargetRefused, match="not authenticated"):
        _connect_when_free(address, token_file=wrong)
    client = _connect_when_free(address, token_file=right)
    assert client.instantiate("taff") == 0
    client.free()


def test_malformed_requests_are_refused_and_the_session_goes_on(target_address):
    client = TargetClient(target_address())
    with pytest.raises(TargetRefused, match="before INSTANTIATE"):
        client.request(msg.STEP_REQUEST.pack(layout.STEP, 0.0, 10.0, *_inputs_at(0)))
    client.instantiate("taff")
    with pytest.raises(TargetRefused, match="its layout has"):
        client.request(bytes((layout.STEP,)) + bytes(10))
    with pytest.raises(TargetRefused, match="unknown request code 0x42"):
        client.request(bytes((0x42,)))
    status, _ = client.initialize(0.0, None, _defaults(layout.PARAMETERS), _inputs_at(0))
    assert status == 0 and client.step(0.0, 10.0, _inputs_at(1))[0] == 0
    client.free()


def test_a_garbage_client_is_dropped_and_the_next_one_served(target_address):
    address = target_address()
    host, port = address.split(":")
    with socket.create_connection((host, int(port)), timeout=5) as raw:
        raw.recv(256)  # the greeting
        raw.sendall(b"\xff" * 64)  # no Space Packet
        data = raw.recv(512)
        assert b"APID" in data or b"packet" in data  # the REFUSED message, then the close
    client = _connect_when_free(address)
    assert client.instantiate("taff") == 0
    client.free()


def test_a_remote_address_needs_allow_remote_and_a_token(tmp_path, capsys):
    args = server.build_parser().parse_args(["--listen", "10.255.255.1:7300"])
    assert server.run(args) == 2
    assert "--allow-remote and --token-file" in capsys.readouterr().err


def test_address_forms():
    assert server.parse_address("tcp://10.0.0.5:7300") == ("10.0.0.5", 7300)
    assert server.parse_address(":7301") == ("127.0.0.1", 7301)
    assert server.parse_address("localhost") == ("localhost", server.DEFAULT_PORT)
    with pytest.raises(ValueError, match="port must be a number"):
        server.parse_address("host:x")


# -- real time ---------------------------------------------------------------------------------------
class FakeClock:
    def __init__(self):
        self.now = 100.0
        self.slept = []

    def __call__(self):
        return self.now

    def sleep(self, s):
        self.slept.append(s)
        self.now += s


def test_pacer_deadlines_are_absolute_and_misses_counted():
    clock = FakeClock()
    pacer = Pacer(100.0, 10.0, clock=clock, sleep=clock.sleep)
    pacer.start()
    clock.now += 0.03  # step 0 took 30 ms of its 100
    assert pacer.finish(0) == pytest.approx(-0.07)
    clock.now += 0.25  # step 1 started at its release, T0 + 0.1 s, took 250 ms: 150 ms past its deadline T0 + 0.2 s
    assert pacer.finish(1) == pytest.approx(0.15) and pacer.misses == 1
    clock.now += 0.01  # step 2 started at once, late, and took 10 ms: its deadline stays T0 + 0.3 s
    assert pacer.finish(2) == pytest.approx(0.06) and pacer.misses == 2
    assert clock.slept == [pytest.approx(0.07)]
    assert math.isnan(Pacer(None, 10.0).finish(0))


def test_pacer_stops_past_max_misses_and_refuses_bad_settings():
    clock = FakeClock()
    pacer = Pacer(1000.0, 10.0, max_misses=1, clock=clock, sleep=clock.sleep)
    pacer.start()
    for k in range(2):
        clock.now += 1.0
        lateness = pacer.finish(k)
        if k == 0:
            pacer.check(lateness)
    with pytest.raises(DeadlinesMissed, match="2 deadline misses at x1000 real time"):
        pacer.check(lateness)
    for bad in (0.0, -1.0, math.inf, math.nan):
        with pytest.raises(ValueError, match="real-time factor"):
            Pacer(bad, 10.0)


# -- link faults ---------------------------------------------------------------------------------------
def _link_hooks(*faults: Fault) -> TaffHooks:
    return unit_hooks(faults, telecommands_before={})["taff"]


def test_late_replies_arrive_whole_steps_later_and_lost_ones_never():
    hooks = _link_hooks(Fault("link_latency", 100.0, 200.0, delay_s=25.0), Fault("link_drop", 300.0, 340.0))
    seen = {}
    for k in range(1, 50):
        values = {"cmd_id": k}
        hooks.outputs(10.0 * k, values)
        seen[10 * k] = values["cmd_id"]
    assert [seen[t] for t in (90, 100, 110, 120, 130, 190, 200, 210, 220)] == [9, 9, 9, 9, 10, 16, 20, 21, 22]
    assert [seen[t] for t in (290, 300, 330, 340)] == [29, 29, 29, 34]
    assert hooks.replies_late == 10 and hooks.replies_lost == 4


def test_link_hooks_state_round_trips_through_a_checkpoint():
    faults = (Fault("link_latency", 0.0, 1000.0, delay_s=40.0),)
    hooks = _link_hooks(*faults)
    for k in range(1, 20):
        hooks.outputs(10.0 * k, {"cmd_id": k, "cmd_epoch": 1.5 * k})
    fresh = {"orbit": unit_hooks((), telecommands_before={})["orbit"], "gnss": unit_hooks((), telecommands_before={})["gnss"],
             "taff": _link_hooks(*faults)}
    tree = json.loads(json.dumps(HOOKS_STATE.dump({"orbit": fresh["orbit"], "gnss": fresh["gnss"], "taff": hooks}, "hooks")))
    HOOKS_STATE.check(tree, "hooks")
    HOOKS_STATE.restore(fresh, tree, "hooks")
    a, b = [], []
    for k in range(20, 40):
        va, vb = {"cmd_id": k, "cmd_epoch": 1.5 * k}, {"cmd_id": k, "cmd_epoch": 1.5 * k}
        hooks.outputs(10.0 * k, va)
        fresh["taff"].outputs(10.0 * k, vb)
        a.append(va)
        b.append(vb)
    assert a == b and np.isfinite([v["cmd_epoch"] for v in a]).all()


def test_the_target_itself_refuses_a_hello_of_another_build_naming_both(target_address):
    host, port = target_address().split(":")
    link = PacketLink(socket.create_connection((host, int(port)), timeout=5), sends=PacketType.TC, apids_in=(layout.APID_OUT,))
    _apid, greeting = link.receive()
    assert greeting[0] == layout.GREETING
    link.send(layout.APID_IN, msg.hello(layout.HELLO, bytes(32), bytes(32), "an old build"))
    _apid, reply = link.receive()
    r = msg.Reader(reply)
    assert r.take(struct.Struct(">B")) == (3,)
    assert re.search(r"different builds: client 'an old build' .*interface 000000000000.*target 'taff-cosim .*interface "
                     + layout.INTERFACE_DIGEST.hex()[:12], r.text())
    link.close()


def test_a_second_client_is_refused_as_busy_while_one_is_served(target_address):
    address = target_address()
    first = TargetClient(address)
    with pytest.raises(TargetRefused, match="busy: this target serves one client at a time"):
        TargetClient(address)
    first.free()
    _connect_when_free(address).free()


def _connect_when_free(address: str, **options) -> TargetClient:
    """A client of ``address`` once the previous client's session has ended (its thread closes the
    connection a moment after the client left); another refusal is raised."""
    for _ in range(100):
        try:
            return TargetClient(address, **options)
        except TargetRefused as exc:
            if "busy" not in str(exc):
                raise
            time.sleep(0.02)
    pytest.fail("the target stayed busy after its client left")


def test_a_polling_target_answers_as_a_sleeping_one():
    """--poll-ms changes when the target reads a request, never what it answers."""
    srv = server.listen("127.0.0.1", 0)
    threading.Thread(target=server.serve_forever, args=(srv, None), kwargs={"idle_timeout_s": 30.0, "poll_s": 0.002},
                     daemon=True).start()
    host, port = srv.getsockname()
    client = TargetClient(f"{host}:{port}")
    client.instantiate("taff")
    status, _ = client.initialize(0.0, None, _defaults(layout.PARAMETERS), _inputs_at(0))
    polled = [client.step(10.0 * k, 10.0, _inputs_at(k + 1))[2] for k in range(30)]
    client.free()
    local = Taff(instance_name="taff")
    local.setup_experiment(0.0, None, None)
    local.enter_initialization_mode()
    server._INPUTS.set(local, _inputs_at(0))
    local.exit_initialization_mode()
    slept = []
    for k in range(30):
        server._INPUTS.set(local, _inputs_at(k + 1))
        local.do_step(10.0 * k, 10.0)
        slept.append(tuple(server._OUTPUTS.get(local)))
    assert status == 0 and struct.pack(">" + layout.OUTPUTS.format[1:] * 30, *sum(polled, ())) == \
        struct.pack(">" + layout.OUTPUTS.format[1:] * 30, *sum(slept, ()))
