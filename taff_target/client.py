"""The client end of the link: one instance of the TAFF unit on a target, driven request by request.

:class:`TargetClient` connects (greeting, digest check, token proof), then mirrors the FMI calls
a master makes: :meth:`instantiate`, :meth:`initialize`, :meth:`step`, :meth:`get_state`,
:meth:`set_state`, :meth:`reset`, :meth:`terminate`, :meth:`free`.  Each call sends one request
and waits for its reply (the events the unit logged come first and are kept in :attr:`events`).
A target that closes, resets or stays silent past ``timeout_s`` raises :class:`LinkLost`
naming the address; a target that refuses the connection raises :class:`TargetRefused`.
"""

from __future__ import annotations

import socket
import time
from collections import deque
from pathlib import Path
from typing import Sequence

from taff_target import messages as msg
from taff_target.layout import (APID_EVENTS, APID_IN, APID_OUT, FREE, GET_STATE, GREETING, HELLO, INITIALIZE, INPUTS, INSTANTIATE,
                                INTERFACE_DIGEST, OUTPUTS, PARAMETERS, PROTOCOL_VERSION, REFUSED, REPLY, RESET, SET_STATE, STATUS,
                                STEP, TERMINATE, build_name)
from taff_target.packets import LinkLost, PacketLink, PacketRefused, PacketType
from taff_target.server import parse_address, proof, read_token

DEFAULT_TIMEOUT_S = 5.0
"""How long the client waits for a reply before it calls the link lost (s)."""


class TargetRefused(ConnectionError):
    """The target refused the connection or a request (the reason in the message)."""


class TargetClient:
    """One instance of the unit on the target at ``address`` (``HOST:PORT`` or ``tcp://HOST:PORT``)."""

    def __init__(self, address: str, *, token_file: Path | None = None, timeout_s: float = DEFAULT_TIMEOUT_S):
        self.host, self.port = parse_address(address)
        self.address = f"tcp://{self.host}:{self.port}"
        self.timeout_s = timeout_s
        self.events: deque[tuple[int, str, str]] = deque(maxlen=4096)
        """The latest events of the unit: (FMI status, category, message)."""
        self.target_build = ""
        try:
            sock = socket.create_connection((self.host, self.port), timeout=timeout_s)
        except OSError as exc:
            raise LinkLost(f"target {self.address}: cannot connect: {exc.strerror or exc}") from None
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.link = PacketLink(sock, sends=PacketType.TC, apids_in=(APID_OUT, APID_EVENTS))
        try:
            self._handshake(read_token(token_file) if token_file else None)
        except BaseException:
            self.link.close()
            raise

    def _handshake(self, token: bytes | None) -> None:
        data = self._receive_reply(GREETING)
        version, digest, nonce, required, self.target_build = msg.read_greeting(data)
        if version != PROTOCOL_VERSION or digest != INTERFACE_DIGEST:
            raise TargetRefused(f"target {self.address} is another build: target '{self.target_build}' (protocol {version}, interface "
                                f"{digest.hex()[:12]}), this client '{build_name()}' (protocol {PROTOCOL_VERSION}, interface "
                                f"{INTERFACE_DIGEST.hex()[:12]})")
        if required and token is None:
            raise TargetRefused(f"target {self.address} requires a token: give its shared secret (--token-file)")
        self.link.send(APID_IN, msg.hello(HELLO, INTERFACE_DIGEST, proof(token, nonce) if token else bytes(32), build_name()))
        r = msg.Reader(self._receive_reply(HELLO | REPLY))
        status, = r.take(msg._U8)
        reason = r.text()
        if status != 0:
            raise TargetRefused(f"target {self.address} refused the connection: {reason}")

    # -- one request, one reply -------------------------------------------------------------------
    def _receive_reply(self, code: int) -> bytes:
        try:
            while True:
                apid, data = self.link.receive()
                if apid == APID_EVENTS:
                    r = msg.Reader(data, 2)
                    self.events.append((data[1], r.text(), r.text()))
                    continue
                if data[0] == REFUSED:
                    raise TargetRefused(f"target {self.address} refused the request: {msg.Reader(data).text()}")
                if data[0] != code:
                    raise PacketRefused(f"reply 0x{data[0]:02X}, expected 0x{code:02X}")
                return data
        except LinkLost as exc:
            raise LinkLost(f"target {self.address}: {exc}") from None
        except PacketRefused as exc:
            raise LinkLost(f"target {self.address}: unreadable reply: {exc}") from None

    def request(self, message: bytes) -> bytes:
        """Send one request, return its reply (events kept aside)."""
        try:
            self.link.send(APID_IN, message)
        except LinkLost as exc:
            raise LinkLost(f"target {self.address}: {exc}") from None
        return self._receive_reply(message[0] | REPLY)

    # -- the FMI calls ----------------------------------------------------------------------------
    def instantiate(self, name: str, *, logging_on: bool = True) -> int:
        reply = self.request(bytes((INSTANTIATE,)) + msg.text(name) + bytes((int(logging_on),)))
        return reply[1]

    def initialize(self, start_time_s: float, stop_time_s: float | None, parameters: Sequence, inputs: Sequence) -> tuple[int, tuple]:
        """(status, outputs at the start time)."""
        stop = stop_time_s if stop_time_s is not None else 0.0
        reply = self.request(msg.INIT_REQUEST.pack(INITIALIZE, start_time_s, stop_time_s is not None, stop, *parameters, *inputs))
        values = msg.STATUS_OUTPUTS.unpack(reply)
        return values[1], values[2:]

    def step(self, t_s: float, h_s: float, inputs: Sequence) -> tuple[int, int, tuple]:
        """(status, the flight software's CPU time of the step (ns), outputs at t + h)."""
        values = msg.STEP_REPLY.unpack(self.request(msg.STEP_REQUEST.pack(STEP, t_s, h_s, *inputs)))
        return values[1], values[2], values[3:]

    def reset(self) -> int:
        return self.request(bytes((RESET,)))[1]

    def terminate(self) -> int:
        return self.request(bytes((TERMINATE,)))[1]

    def get_state(self) -> tuple[int, bytes]:
        r = msg.Reader(self.request(bytes((GET_STATE,))))
        status, = r.take(msg._U8)
        return status, r.blob()

    def set_state(self, data: bytes) -> tuple[int, tuple, tuple, tuple]:
        """(status, parameters, inputs, outputs after the state was applied)."""
        values = msg.ALL_VALUES.unpack(self.request(bytes((SET_STATE,)) + msg.blob(data)))
        p, i = len(PARAMETERS.variables), len(INPUTS.variables)
        return values[1], values[2:2 + p], values[2 + p:2 + p + i], values[2 + p + i:]

    def free(self) -> None:
        """End the instance and the connection (no reply awaited)."""
        try:
            self.link.send(APID_IN, bytes((FREE,)))
        except LinkLost:
            pass
        finally:
            self.link.close()

    def close(self) -> None:
        self.link.close()


def status_name(status: int) -> str:
    return STATUS[status] if 0 <= status < len(STATUS) else str(status)


__all__ = ["DEFAULT_TIMEOUT_S", "LinkLost", "TargetClient", "TargetRefused", "status_name"]
