"""Encoding and decoding of the link's message bodies (their layouts: :mod:`taff_target.layout`).

A body that is too short, too long or otherwise unreadable raises :class:`MessageError`; the
target answers it with a REFUSED message and goes on serving.
"""

from __future__ import annotations

import struct
from typing import Any, Sequence

from taff_target.layout import INPUTS, OUTPUTS, PARAMETERS, PROTOCOL_VERSION, Block

_U8, _U16, _U32, _U64 = struct.Struct(">B"), struct.Struct(">H"), struct.Struct(">I"), struct.Struct(">Q")
_TIMES = struct.Struct(">dd")
_SETUP = struct.Struct(">dBd")
_GREETING = struct.Struct(">H32s16sB")
_HELLO = struct.Struct(">H32s32s")


class MessageError(ValueError):
    """A message body that cannot be read (the reason in the message)."""


class Reader:
    """Reads a body front to back; every read checks the length left."""

    def __init__(self, data: bytes, offset: int = 1):
        self.data, self.at = data, offset

    def take(self, s: struct.Struct) -> tuple:
        end = self.at + s.size
        if end > len(self.data):
            raise MessageError(f"truncated: {len(self.data)} bytes, needs at least {end}")
        values = s.unpack_from(self.data, self.at)
        self.at = end
        return values

    def text(self) -> str:
        (n,) = self.take(_U16)
        return self.raw(n).decode("utf-8", "replace")

    def raw(self, n: int) -> bytes:
        end = self.at + n
        if end > len(self.data):
            raise MessageError(f"truncated: {len(self.data)} bytes, needs {end}")
        chunk = self.data[self.at:end]
        self.at = end
        return chunk

    def blob(self) -> bytes:
        (n,) = self.take(_U32)
        return self.raw(n)

    def block(self, block: Block) -> tuple:
        return self.take(_STRUCTS[block.name])

    def done(self) -> None:
        if self.at != len(self.data):
            raise MessageError(f"{len(self.data) - self.at} bytes beyond the end of the body")


_STRUCTS = {b.name: struct.Struct(b.format) for b in (PARAMETERS, INPUTS, OUTPUTS)}


def text(s: str) -> bytes:
    b = s.encode("utf-8")[:65535]
    return _U16.pack(len(b)) + b


def blob(b: bytes) -> bytes:
    return _U32.pack(len(b)) + b


def block(b: Block, values: Sequence[Any]) -> bytes:
    """The block's values on the wire (Booleans as 0/1)."""
    return _STRUCTS[b.name].pack(*values)


def greeting(code: int, digest: bytes, nonce: bytes, token_required: bool, build: str) -> bytes:
    return bytes((code,)) + _GREETING.pack(PROTOCOL_VERSION, digest, nonce, int(token_required)) + text(build)


def read_greeting(data: bytes) -> tuple[int, bytes, bytes, bool, str]:
    """(protocol version, digest, nonce, token required, target build)."""
    r = Reader(data)
    version, digest, nonce, required = r.take(_GREETING)
    build = r.text()
    r.done()
    return version, digest, nonce, bool(required), build


def hello(code: int, digest: bytes, proof: bytes, build: str) -> bytes:
    return bytes((code,)) + _HELLO.pack(PROTOCOL_VERSION, digest, proof) + text(build)


def read_hello(data: bytes) -> tuple[int, bytes, bytes, str]:
    """(protocol version, digest, proof, client build)."""
    r = Reader(data)
    version, digest, proof = r.take(_HELLO)
    build = r.text()
    r.done()
    return version, digest, proof, build


def status_reply(code: int, status: int, *rest: bytes) -> bytes:
    return bytes((code, status)) + b"".join(rest)


STEP_REQUEST = struct.Struct(">Bdd" + INPUTS.format[1:])
"""STEP: code, current time, step size, INPUTS (one pack, the hot path)."""
STEP_REPLY = struct.Struct(">BBQ" + OUTPUTS.format[1:])
"""STEP reply: code, status, CPU time (ns), OUTPUTS."""
INIT_REQUEST = struct.Struct(">BdBd" + PARAMETERS.format[1:] + INPUTS.format[1:])
"""INITIALIZE: code, start time, stop defined, stop time, PARAMETERS, INPUTS."""
STATUS_OUTPUTS = struct.Struct(">BB" + OUTPUTS.format[1:])
"""INITIALIZE reply: code, status, OUTPUTS."""
ALL_VALUES = struct.Struct(">BB" + PARAMETERS.format[1:] + INPUTS.format[1:] + OUTPUTS.format[1:])
"""SET_STATE reply: code, status, PARAMETERS, INPUTS, OUTPUTS."""
EVENT = struct.Struct(">BB")

__all__ = ["ALL_VALUES", "EVENT", "INIT_REQUEST", "MessageError", "Reader", "STATUS_OUTPUTS", "STEP_REPLY", "STEP_REQUEST", "blob", "block",
           "greeting", "hello", "read_greeting", "read_hello", "status_reply", "text"]
